# Data parallel over every GPU of num_nodes machines (Lightning's DDP; NCCL on GPUs). data.batch_size stays the
# global batch: each of the devices x num_nodes processes loads batch_size / (devices x num_nodes) per step.
#   python -m lightning_module.train trainer=ddp                       # all GPUs of this machine
#   python -m lightning_module.train trainer=ddp trainer.num_nodes=2   # under SLURM / torchrun, 2 machines
# On CPU (gloo): trainer=ddp_cpu.
defaults:
  - default
accelerator: gpu
devices: -1
num_nodes: 1
strategy: ddp          # Lightning picks the process-group backend: nccl on CUDA, gloo on CPU
sync_batchnorm: true   # BatchNorm statistics over the global batch, as on one device
precision: 16-mixed
