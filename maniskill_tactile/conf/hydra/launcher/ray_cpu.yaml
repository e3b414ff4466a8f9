# One collection shard (or one CPU training run) per Ray task, no GPU (docs/cluster.md; needs the cluster extra):
#   python -m maniskill_tactile.collect -m shard='range(0,6)' num_shards=6 workers=4 hydra/launcher=ray_cpu \
#       out=/shared/data/paper24
#   python -m maniskill_tactile.collect.merge out=/shared/data/paper24
defaults:
  - ray

ray:
  init:
    address: null   # null: the cluster `ray start --head` started on this machine if any, else a new local one
  remote:
    num_cpus: 4     # one per collection worker (workers=4): each worker runs its own simulator
