# DDP on CPU processes over gloo: a 2-process run on one machine, or a check of the multi-GPU code path without one.
#   python -m lightning_module.train trainer=ddp_cpu torch_threads=1 data.num_workers=0
defaults:
  - ddp
accelerator: cpu
devices: 2
strategy:
  _target_: pytorch_lightning.strategies.DDPStrategy
  process_group_backend: gloo
precision: 32-true     # fp16 autocast does not run on CPU
sync_batchnorm: false  # torch's SyncBatchNorm runs on GPUs only: each process normalises its own batch_size / devices
