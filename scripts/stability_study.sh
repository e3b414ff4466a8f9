#!/usr/bin/env bash
# The stability study (issue 32): does touch see what decides a grasp once the label is the object's pose in the
# hand, grasps spread along the object and the hold force sits around what a centred grasp needs?
#   1. collect the 24 stand-ins with the collection defaults (hold force log-uniform 1-4 x need_force = m g / (2 mu),
#      grasps spread along the footprint's principal axis, a 0.5 s hold at the top for the pose-stable label) and
#      the paper's object selection on, >= 60 valid attempts per object;
#   2. train the sets that answer the question (V, T(L), F, T(L)+F, V+F, V+T(L)+F) x 3 folds at 64 px on the
#      pose-stable label (data.label=stable), every known sample;
#   3. the report (every learned set beside per-object majority, the Coulomb rule, the per-object force threshold
#      and the lever rule, object-resampled intervals) and the causes study on both labels (within-(object,
#      force-bin) AUROCs, how many objects have both outcomes inside one force bin);
#   4. the force sets F, T(L)+F, V+T(L)+F again under experiment=cpu_regularised (a validation split, the best epoch
#      on it, 16 epochs, augmentation, dropout), and their report.
# Usage: scripts/stability_study.sh [--smoke] [--no-regularised] [--out DIR] [--probe [--scales FILE]]
#   default  stages 1-3 about 20 min on this 2-core CPU ("done in 1213 s" at 0.4.0), stage 4 about 30 more
#   --smoke  minutes: 3 objects, 2 sets, 1 epoch
#   --probe  the lift probe (docs/results/probe-study): the collection also reads both pads, with their
#            shear fields, after a 1 cm lift (EpisodeConfig.probe_height=0.01, sensor shear on); stage 2 trains F
#            and the probe's sets (F, T(L)+S+F, V+F, V+T(L)+S+F, T(L)+F at the probe), stage 3 prints the touch
#            gaps at the probe; stage 4 regularises F, T(L)+S+F at the probe and the pre-lift T(L)+F; default out
#            runs/probe-study; stages 1-3 about 70 min on 2 busy cores, stage 4 about 60. --scales FILE:
#            objects and scales from an earlier selection (e.g. runs/stability-study/data/selection/scales.yaml)
#            instead of selecting again
# Re-running resumes the collection (nothing is re-simulated) and re-trains.
set -euo pipefail
cd "$(dirname "$0")/.."
SMOKE=0
REGULARISED=1
PROBE=0
SCALES=""
OUT=""
while [ $# -gt 0 ]; do
  case "$1" in
    --smoke) SMOKE=1 ;;
    --no-regularised) REGULARISED=0 ;;
    --probe) PROBE=1 ;;
    --scales) SCALES=$2; shift ;;
    --out) OUT=$2; shift ;;
    -h|--help) sed -n '2,24p' "$0"; exit 0 ;;
    *) echo "stability_study.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
  shift
done
bash scripts/setup.sh
PY=.venv/bin/python
NAME=$([ "$PROBE" = 1 ] && echo probe-study || echo stability-study)
if [ "$SMOKE" = 1 ]; then
  OUT=${OUT:-runs/$NAME-smoke}
  OBJECTS="objects.ids=[004_sugar_box,036_wood_block,005_tomato_soup_can]"; UNKNOWN="[005_tomato_soup_can]"
  SEL_ATTEMPTS=4; SEL_CHUNK=4; TACTILE_ATTEMPTS=8; PER_OBJECT=6; CHUNK=6; MAX_ATTEMPTS=12
  SETS="touch_left,touch_left_force"; EPOCHS=1; REG_SETS="touch_left_force"; REG_EPOCHS=2
else
  OUT=${OUT:-runs/$NAME}
  OBJECTS="objects=paper24"; UNKNOWN="[003_cracker_box,009_gelatin_box,040_large_marker,077_rubiks_cube]"
  SEL_ATTEMPTS=20; SEL_CHUNK=20; TACTILE_ATTEMPTS=40; PER_OBJECT=60; CHUNK=20; MAX_ATTEMPTS=180
  SETS="vision,touch_left,force,touch_left_force,vision_force,vision_touch_left_force"; EPOCHS=4
  REG_SETS="force,touch_left_force,vision_touch_left_force"; REG_EPOCHS=16
fi
EXTRA=()
# the touch gaps set_gaps prints (paired on the same test rows, object-resampled intervals), of stage 2 and stage 4
if [ "$SMOKE" = 1 ]; then GAPS=(--pair touch_left_force:touch_left); REG_GAPS=(); else
  GAPS=(--pair touch_left_force:force --pair vision_touch_left_force:vision_force)
  REG_GAPS=(--pair touch_left_force:force --pair vision_touch_left_force:force)
fi
if [ "$PROBE" = 1 ]; then
  EXTRA=(+attempt.env.tactile.shear=true +attempt.episode_config.probe_height=0.01)
  if [ "$SMOKE" = 1 ]; then
    SETS="probe_force,probe_touch_left_shear_force"; REG_SETS="probe_touch_left_shear_force"
    GAPS=(--pair probe_touch_left_shear_force:probe_force); REG_GAPS=()
  else
    SETS="force,probe_force,probe_touch_left_shear_force,vision_probe_force,vision_probe_touch_left_shear_force,probe_touch_left_force"
    REG_SETS="probe_force,probe_touch_left_shear_force,touch_left_force"
    GAPS=(--pair probe_touch_left_shear_force:probe_force --pair probe_touch_left_force:probe_force
          --pair vision_probe_touch_left_shear_force:vision_probe_force --pair probe_force:force
          --pair probe_touch_left_shear_force:probe_touch_left_force)
    REG_GAPS=(--pair probe_touch_left_shear_force:probe_force --pair probe_touch_left_shear_force:touch_left_force
              --pair touch_left_force:probe_force)
  fi
fi
if [ -n "$SCALES" ]; then
  [ -f "$SCALES" ] || { echo "stability_study.sh: --scales $SCALES: no such file" >&2; exit 2; }
  EXTRA+=(selection.scales_file="$SCALES")
fi
mkdir -p "$OUT"
start=$(date +%s)
stage_start=$start
stage_done() { local now; now=$(date +%s); echo "[stability-study]   ($1 took $(( now - stage_start )) s)"; stage_start=$now; }

echo "[stability-study] 1/4 collect ($([ -n "$SCALES" ] && echo "objects and scales from $SCALES" || echo "object selection on")) -> $OUT/data"
$PY -m maniskill_tactile.collect "$OBJECTS" out="$OUT/data" workers=2 num_samples=null \
  selection.attempts_per_scale=$SEL_ATTEMPTS selection.chunk_size=$SEL_CHUNK \
  selection.tactile_attempts=$TACTILE_ATTEMPTS \
  collection.valid_per_object=$PER_OBJECT collection.chunk_size=$CHUNK \
  collection.max_attempts_per_object=$MAX_ATTEMPTS \
  "balance.unknown_objects=$UNKNOWN" attempt.env.side_camera_size=112 ${EXTRA[@]+"${EXTRA[@]}"}
stage_done collect

echo "[stability-study] 2/4 train {$SETS} x 3 folds on the pose-stable label -> $OUT/train"
rm -rf "$OUT/train"
$PY -m lightning_module.train -m experiment=cpu_small data.root="$OUT/data" data.label=stable \
  "modality=$SETS" data.fold=0,1,2 trainer.max_epochs=$EPOCHS hydra.sweep.dir="$OUT/train"
stage_done train

echo "[stability-study] 3/4 report and causes -> $OUT/report"
$PY -m lightning_module.report "$OUT/train" --dataset "$OUT/data" --out "$OUT/report"
for label in stable lift; do
  $PY -m lightning_module.studies.grip_causes "$OUT/data" --split known --label $label --out "$OUT/report/causes_$label.md"
done
$PY -m lightning_module.studies.set_gaps "$OUT/train" "${GAPS[@]}" | tee "$OUT/report/set_gaps.md"
stage_done report
if [ "$REGULARISED" = 1 ]; then
  echo "[stability-study] 4/4 {$REG_SETS} x 3 folds, experiment=cpu_regularised -> $OUT/train-regularised"
  rm -rf "$OUT/train-regularised"
  $PY -m lightning_module.train -m experiment=cpu_regularised data.root="$OUT/data" data.label=stable \
    "modality=$REG_SETS" data.fold=0,1,2 trainer.max_epochs=$REG_EPOCHS hydra.sweep.dir="$OUT/train-regularised"
  $PY -m lightning_module.report "$OUT/train-regularised" --dataset "$OUT/data" --out "$OUT/report-regularised"
  if [ ${#REG_GAPS[@]} -gt 0 ]; then
    $PY -m lightning_module.studies.set_gaps "$OUT/train-regularised" "${REG_GAPS[@]}" \
      | tee "$OUT/report-regularised/set_gaps.md"
  fi
  stage_done regularised
fi
echo "[stability-study] done in $(( $(date +%s) - start )) s. Report: $OUT/report/report.md; touch gaps: $OUT/report/set_gaps.md; causes: $OUT/report/causes_{stable,lift}.md$([ "$REGULARISED" = 1 ] && echo "; regularised force sets: $OUT/report-regularised/report.md"); dropped objects: $OUT/data/selection/report.md"
