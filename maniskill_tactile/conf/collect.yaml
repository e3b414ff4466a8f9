# Dataset collection: python -m maniskill_tactile.collect out=data/paper24 workers=2
# Stages: select (object selection) -> collect (chunks of attempts -> shards) -> merge (balance, index, card).
defaults:
  - objects: paper24
  - planner: analytic  # planner=grconvnet: the learned detector (conf/planner/)
  - tactile_randomization: "off"  # "default": per-episode lights, gain, noise, background (conf/tactile_randomization/)
  - _self_

out: data/${hydra:runtime.choices.objects}  # dataset folder (relative to the working directory)
stage: all          # all | select | collect | merge  (all = select + collect, then merge when num_shards == 1)
num_samples: 10000  # budget on known-split samples (paper: 20 x 500); unknown objects on top (null = none)
workers: 1          # processes on this machine (each its own env); objects are the tasks
shard: 0            # this job's part of the objects when many jobs (machines) share the work ...
num_shards: 1       # ... objects[shard::num_shards]; then run stage=merge once
seed: 0             # base seed; every attempt's seed is derived from (seed, stage, object, scale, attempt)
repair: false       # merge: set damaged shards aside and index the intact ones
progress: true
# another host's lock (its pid cannot be checked from here) is stale once its heartbeat, refreshed every 30 s by the
# running job, is this old (null: never); a lock of this host is stale as soon as its process is gone
lock_expiry_s: 600
break_lock: false   # true: take over other hosts' locks at once, fresh or not (never a live process of this host)

selection:
  enabled: true
  scales: ${objects.scales}
  attempts_per_scale: 100
  chunk_size: 25
  min_success: 0.25    # keep an object if some scale has success share > this
  tactile_attempts: 150  # ... and a valid two-pad reading within this many attempts at its best scale
  skip_unfit_scales: true  # scales at which the object is wider than the open gripper get 0 attempts
  fixed_scale: null    # scale for every object when enabled=false ("default": each object's catalog default)
  scales_file: null    # YAML object -> scale (e.g. an edited selection/scales.yaml); overrides selection

collection:
  valid_per_object: 500       # stop an object once it has this many valid attempts ...
  max_attempts_per_object: 1500  # ... or after this many attempts
  chunk_size: 50              # attempts per work unit (= per shard file)
  compression: lzf            # lzf | gzip | none

balance:
  max_per_object: ${collection.valid_per_object}
  unknown_below: null   # objects with fewer valid attempts are "unknown" (default: max_per_object)
  split: null           # fix the split instead: {object_id: known|unknown}
  unknown_objects: null # ... or list the unknown objects (all others known)

attempt:
  backend: sim          # sim (ManiSkill env + run_grasp_episode) | fake (no simulator) | module:factory
  num_envs: 1           # attempts per env step batch
  env_id: TactileGraspStability-v1
  mesh_source: ${objects.source}
  ycb_root: ${objects.ycb_root}
  env:                  # extra gym.make kwargs
    obs_mode: none      # the episode renders its cameras itself, once per attempt
    control_mode: pd_joint_pos  # what run_grasp_episode drives
    side_camera_size: 224
    tactile:
      backend: raycast  # on a CPU; "camera" renders 4 extra pictures per capture (the batched path for a GPU)
  # chunk: a freshly built env per chunk of attempts; attempt: one per batch of num_envs attempts, so every label is
  # what the same grasp gives in a fresh env (a reused env carries PhysX state a seeded reset does not restore: the
  # same 100 attempts in two orders agreed on 99 pose-stable labels, scripts/probe_replay.py --replay reversed;
  # docs/task.md), at ~0.45 s more per attempt (env build)
  fresh_env: chunk
  torch_threads: 1      # per worker process: N workers on N cores must not oversubscribe them (null = torch default)
  planner: ${planner}   # the first choice of every attempt (the planner group above)
  perturbation:         # seeded grasp noise, so objects give failures as well as successes (null = none)
    _target_: maniskill_tactile.grasp.planner.GraspPerturbation
    # along_axis: spread along the footprint's principal axis as a real planner's grasps are (a centroid error, a
    # detector's other peaks, the ends, changes of cross-section; docs/grasps.md); isotropic: the 10 mm noise of
    # every dataset before it
    mode: along_axis
  episode_fn: maniskill_tactile.grasp.episode:run_grasp_episode
  # the grasp decides the outcome: close until >= 2 N on both pads (the paper), then hold a force drawn per attempt
  # around what a CENTRED grasp of the object needs, log-uniform 1-4 x need_force = m g / (2 mu) (per_need; mu the
  # pad-object static friction PhysX applies: the mean of the pad's 2.0 and the object's catalog friction, PhysX's
  # default average combine, as SAPIEN sets no other; docs/task.md). Why: with 0.15-4 x the weight the force alone
  # decided the outcome inside every object (within-object AUROC 0.97, issue 32); around the centred grasp's need,
  # a grasp with a lever arm of the weight (needing more) fails where a centred one holds, so within an
  # (object, force) bin the grasp's geometry decides. The Coulomb fit of the first grip study (weaker pad ~0.67 m g,
  # i.e. ~1.7 x need_force at mu 1.25) sits in the lower half of 1-4 x. The commanded force (newtons), the measured
  # pad forces and need_force are recorded per sample. Alternatives:
  #   {kind: log_uniform, low: 0.15, high: 4.0, per_weight: true}: x the weight, the grip study's datasets
  #   {kind: log_uniform, low: 0.4, high: 12.0}: the newton range of the first grip study; null = the fixed 2.5 N hold
  # Every attempt also holds still at the top for episode_config.stable_hold_time (0.5 s) for the pose-stable label
  # (keys.LABEL_STABLE: lifted, turned < stable_max_rotation deg and slid < stable_max_slip m in the hand).
  episode_config:
    _target_: maniskill_tactile.grasp.episode.EpisodeConfig
    # cover: [lo, hi] newtons every object's range also includes (min(low x unit, lo) .. max(high x unit, hi)), for a
    # predictor that grasp selection asks about fixed force levels (hold_forces=[1,2,4,8] -> cover: [1, 8])
    hold_force_dist: {kind: log_uniform, low: 1.0, high: 4.0, per_need: true, cover: null}
  fake:                 # FakeEnv fields for backend=fake
    image_size: 16
    tactile_size: [12, 10]
    delay_s: 0.0
    reject_share: 0.3

hydra:
  help:  # only this command's groups: conf/ also holds the training groups (train.yaml's help lists those)
    app_name: python -m maniskill_tactile.collect
    template: |
      ${hydra.help.app_name}: collect a grasp-stability dataset: object selection, attempts, merge (docs/collect.md)

      == Configuration groups ==
      Compose your configuration from those groups (group=option)

      ${groups_help:objects,planner,tactile_randomization}

      == Config ==
      Override anything in the config (foo.bar=value)

      $CONFIG

      ${hydra.help.footer}
  callbacks:
    check_first:  # every value checked before Hydra makes the log folder: a bad value leaves nothing behind
      _target_: maniskill_tactile.collect.cli.CheckFirst
  job:
    chdir: false
  run:
    dir: ${out}/logs/${now:%Y%m%d-%H%M%S}
  sweep:
    dir: ${out}/logs/multirun-${now:%Y%m%d-%H%M%S}
    subdir: shard${shard}
