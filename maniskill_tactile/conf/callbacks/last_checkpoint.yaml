# checkpoints/last.ckpt: the full training state (weights, optimizer, lr scheduler, loop position, callback and RNG
# states), overwritten at every epoch end; what ckpt_path=last resumes from (docs/training.md, "Resuming").
last_checkpoint:
  _target_: lightning_module.train.ResumeCheckpoint
  dirpath: ${output_dir}/checkpoints
  filename: last
  save_top_k: 1
  save_weights_only: false
  enable_version_counter: false
  every_n_train_steps: null  # e.g. 500 for long epochs: resumable mid-epoch, but not exactly (docs/training.md)
