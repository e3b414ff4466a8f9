# One training run per Ray task, on one GPU (docs/cluster.md; needs the cluster extra: hydra-ray-launcher, ray):
#   python -m lightning_module.train -m experiment=paper_ablation trainer=gpu data.num_workers=8 \
#       hydra/launcher=ray_gpu data.root=/shared/data/paper24
# Ray runs as many jobs at once as there are free GPUs and gives each its own (CUDA_VISIBLE_DEVICES): on one
# multi-GPU machine too. A name of its own: a file named ray could not extend the plugin's config.
defaults:
  - ray

ray:
  init:
    address: null   # null: the cluster `ray start --head` started on this machine if any, else a new local one
  remote:
    num_gpus: 1
    num_cpus: 8     # the trainer + data.num_workers=8 loaders. No memory request: GPUs bound how many jobs share
                    # a machine (~20 GB host memory each at 224 px, docs/cluster.md)
