# Stop when val/loss has not improved for `patience` epochs. Needs a validation split (data.val_fraction > 0):
# without one the validation loop runs on the test part, and stopping on it would leak.
#   python -m lightning_module.train callbacks=[default,early_stopping] data.val_fraction=0.125 ...
early_stopping:
  _target_: pytorch_lightning.callbacks.EarlyStopping
  monitor: val/loss
  mode: min
  patience: 3
  min_delta: 0.0
