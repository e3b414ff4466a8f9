# One training run per SLURM job, on one GPU (docs/cluster.md; needs the cluster extra):
#   python -m lightning_module.train -m experiment=paper_ablation trainer=gpu data.num_workers=8 \
#       hydra/launcher=slurm_gpu hydra.launcher.partition=gpu data.root=/shared/data/paper24
# A name of its own: a file named submitit_slurm could not extend the plugin's config (it would include itself).
defaults:
  - submitit_slurm

gpus_per_node: 1    # SLURM gives each job its own GPU (CUDA_VISIBLE_DEVICES): it is cuda:0 inside the job
tasks_per_node: 1   # one process per task: trainer=ddp on k GPUs wants gpus_per_node=k tasks_per_node=k
cpus_per_task: 8    # the trainer + data.num_workers=8 loaders: reading, not the GPU, bounds a run at 224 px
mem_gb: 32          # measured at 224 px on CPU: trainer 4.7 GB + ~1.9 GB per loader process (docs/cluster.md)
timeout_min: 60     # the longest run (4 trunks, N = 10,000, 10 epochs) is estimated at ~5 min on one GPU
