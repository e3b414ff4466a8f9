# One ResNet-18 trunk per modality, concat (sorted order), MLP 512*k -> 256 -> 1, BCEWithLogitsLoss, Adam.
_target_: lightning_module.module.GraspStabilityModule
modalities: ${modality.modalities}
image_size: ${image_size}
touch_source: ${data.touch_source}
depth_replicate: false  # true: 1-channel inputs repeated to 3 channels; false: 1-channel first conv
lr: 5.0e-4
weight_decay: 0.0
lr_schedule: null       # null = constant lr; cosine = per-step cosine decay to 0 over the fit
hidden_dim: 256
force_scale: log        # the force modality reads ln(newtons) (model.log_force: friction is a force/weight ratio); linear = newtons
dropout: 0.0
rank_weight: 0.0        # > 0: add a pairwise ranking loss within episodes (needs data.group_batches=true)
pretrained: null        # path to a local torchvision resnet18 state_dict; nothing is downloaded
augment:                # off, as in the paper
  hflip: 0.0
  shift: 0.0
  brightness: 0.0
  contrast: 0.0
