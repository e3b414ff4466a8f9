# TensorBoard event files in <output_dir>/tensorboard (tensorboard --logdir outputs/). Needs pip install tensorboard.
#   python -m lightning_module.train logger=[csv,tensorboard] ...
tensorboard:
  _target_: pytorch_lightning.loggers.TensorBoardLogger
  save_dir: ${output_dir}
  name: tensorboard
  version: ""
  default_hp_metric: false  # no placeholder hp_metric=-1 row
