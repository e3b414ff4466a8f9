# Lightning's CSVLogger (the default): <output_dir>/csv/metrics.csv and hparams.yaml, what the best-epoch check and
# a user's plots read. Several loggers at once: logger=[csv,tensorboard]; none: logger=[].
csv:
  _target_: pytorch_lightning.loggers.CSVLogger
  save_dir: ${output_dir}
  name: csv
  version: ""  # no version_N folder: one run, one folder
