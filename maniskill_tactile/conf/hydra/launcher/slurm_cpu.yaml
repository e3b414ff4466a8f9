# One collection shard (or one CPU training run) per SLURM job, no GPU (docs/cluster.md; needs the cluster extra):
#   python -m maniskill_tactile.collect -m shard='range(0,6)' num_shards=6 workers=4 hydra/launcher=slurm_cpu \
#       out=/shared/data/paper24
#   python -m maniskill_tactile.collect.merge out=/shared/data/paper24
defaults:
  - submitit_slurm

tasks_per_node: 1
cpus_per_task: 4    # one per collection worker (workers=4): each worker runs its own simulator
mem_gb: 8           # measured: ~1.1 GB per simulator process (docs/cluster.md), + the parent
timeout_min: 120    # a paper24 shard of 4 objects on 4 workers: ~20 min from the measured seconds per attempt
