# @package _global_
# cpu_small with a validation split and regularisation, for the small grip-study budgets where a randomly
# initialised vision trunk memorises its ~700 training rows in 4-8 epochs (train acc 99.9 %, validation ~76 %):
# 1/8 of the training rows held out (a 70/10/20 fold), the epoch of lowest validation loss kept, 16 epochs with a
# cosine schedule, dropout 0.5 in the head, weight decay 1e-4, and image augmentation (flip, shift, brightness,
# contrast). About 4x cpu_small's time per run. Measured on the grip study's data: docs/results/grip-study/recipe.md
#   python -m lightning_module.train -m experiment=cpu_regularised data.root=DATA modality=vision_force data.fold=0,1,2
defaults:
  - cpu_small

data:
  val_fraction: 0.125
checkpoint:
  select: best
model:
  lr_schedule: cosine
  dropout: 0.5
  weight_decay: 1.0e-4
  augment:
    hflip: 0.5
    shift: 0.1
    brightness: 0.2
    contrast: 0.2
trainer:
  max_epochs: 16
