# Weights & Biases, offline: nothing leaves the machine; the run is written to <output_dir>/wandb and
# `wandb sync <output_dir>/wandb/offline-run-*` uploads it later. Needs pip install wandb.
#   python -m lightning_module.train logger=[csv,wandb] ...
wandb:
  _target_: pytorch_lightning.loggers.WandbLogger
  save_dir: ${output_dir}
  offline: true
  project: maniskill-tactile
  name: ${modality.name}_fold${data.fold}
  log_model: false  # checkpoints stay in <output_dir>/checkpoints
