# The learning rate of every optimizer step in the loggers (lr-Adam), e.g. to see model.lr_schedule=cosine.
#   python -m lightning_module.train callbacks=[default,lr_monitor] ...
lr_monitor:
  _target_: pytorch_lightning.callbacks.LearningRateMonitor
  logging_interval: step
