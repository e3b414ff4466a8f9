# The run's two checkpoints. Add options with a list that keeps default first:
#   python -m lightning_module.train callbacks=[default,early_stopping,lr_monitor] ...
# and tune one with its key (callbacks.early_stopping.patience=5) or drop one (~callbacks.last_checkpoint).
defaults:
  - model_checkpoint
  - last_checkpoint
