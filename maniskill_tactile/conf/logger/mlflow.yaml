# MLflow with a local file store in <output_dir>/mlruns (no tracking server; mlflow ui --backend-store-uri
# file:<that folder>). One store for a whole sweep: logger.mlflow.tracking_uri=file:/abs/path/mlruns.
# Needs pip install mlflow.
#   python -m lightning_module.train logger=[csv,mlflow] ...
mlflow:
  _target_: pytorch_lightning.loggers.MLFlowLogger
  experiment_name: maniskill-tactile
  run_name: ${modality.name}_fold${data.fold}
  tracking_uri: file:${output_dir}/mlruns  # explicit, so a MLFLOW_TRACKING_URI server in the environment is not used
  log_model: false
