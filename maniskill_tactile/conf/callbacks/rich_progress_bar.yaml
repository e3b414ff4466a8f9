# Lightning's rich progress bar instead of the tqdm one (needs the rich package; trainer.enable_progress_bar=true).
#   python -m lightning_module.train callbacks=[default,rich_progress_bar] ...
rich_progress_bar:
  _target_: pytorch_lightning.callbacks.RichProgressBar
