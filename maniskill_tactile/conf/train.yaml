# python -m lightning_module.train [group=option ...] [key=value ...]  (see docs/training.md)
defaults:
  - data: default
  - modality: vision_depth_touch_both
  - model: resnet18_fusion
  - trainer: default
  - callbacks: default  # checkpoints/model.ckpt + last.ckpt; more: callbacks=[default,early_stopping,lr_monitor]
  - logger: csv         # csv/metrics.csv; more: logger=[csv,tensorboard] (also wandb, mlflow: offline)
  - _self_
  - experiment: null

seed: 0              # training seed (init, shuffling); splits use data.split_seed
image_size: 224      # square side the trunks see; 64 / 112 for CPU runs
torch_threads: null  # e.g. 2 on a shared CPU
output_dir: ${hydra:runtime.output_dir}
checkpoint:
  weights_only: true  # model.ckpt without optimizer state (~45 MB per trunk); last.ckpt always holds the full state
  select: last        # last | best (lowest val/loss on the validation split; needs data.val_fraction > 0)
ckpt_path: null       # resume: a full-state checkpoint, or last = <output_dir>/checkpoints/last.ckpt (fresh if none)

hydra:
  help:  # only this command's groups: conf/ also holds the collection groups (collect.yaml's help lists those)
    app_name: python -m lightning_module.train
    template: |
      ${hydra.help.app_name}: train and evaluate a grasp-stability model (docs/training.md)

      == Configuration groups ==
      Compose your configuration from those groups (group=option)

      ${groups_help:data,modality,model,trainer,callbacks,logger,experiment}

      == Config ==
      Override anything in the config (foo.bar=value)

      $CONFIG

      ${hydra.help.footer}
  callbacks:
    check_first:  # the dataset and the data values checked before Hydra makes the run folder
      _target_: lightning_module.train.CheckFirst
  run:
    dir: outputs/train/${now:%Y-%m-%d_%H-%M-%S}_${modality.name}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${modality.name}_n${data.n_samples}_fold${data.fold}  # job.num: extra sweep keys never collide
  job:
    chdir: false
