_target_: lightning_module.data.GraspDataModule
root: ${oc.env:MST_DATASET,data/dataset}  # a v1 dataset folder (docs/dataset_format.md)
modalities: ${modality.modalities}
touch_source: rgb     # rgb | deformation
label: lift           # lift (the paper's: the object rose with the hand) | stable (lifted, and it neither turned nor slid in the hand during the hold at the top; docs/task.md)
n_samples: null       # known-object budget N (null = all), drawn stratified by object + label
fold: 0
n_folds: 3
test_fraction: 0.2    # fold k tests on the k-th of 1/test_fraction stratified parts
val_fraction: 0.0     # 1/P of the training rows held out for checkpoint.select=best (0.125 -> 70/10/20); 0 = none
split_seed: 0         # the same for every modality set, so they share splits
batch_size: 32        # global, all processes together: each of W = devices x num_nodes DDP processes loads 32 / W
num_workers: 4        # DataLoader processes; capped at the cores this process may use
norm_samples: 256
pin_memory: false
group_batches: false # true: training batches of whole episodes (grasp-selection candidates), for model.rank_weight
