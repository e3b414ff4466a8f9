# checkpoints/model.ckpt: the evaluated model (what metrics.json, the predictor and the report use). train.py sets
# its monitor from checkpoint.select: none (the last epoch) or val/loss (the best epoch on the validation split).
model_checkpoint:
  _target_: pytorch_lightning.callbacks.ModelCheckpoint
  dirpath: ${output_dir}/checkpoints
  filename: model
  mode: min
  save_top_k: 1
  save_weights_only: ${checkpoint.weights_only}
  enable_version_counter: false  # overwrite model.ckpt, never model-v1.ckpt
