#!/usr/bin/env bash
# The grip study: does the grasp, not the object, decide the outcome once the grip force varies?
#   1. collect the 24 stand-ins with a per-attempt hold force (the collection default, log-uniform; see
#      docs/task.md) and the paper's object selection on (> 25 % success at some scale; objects that never pass
#      are dropped and reported in <out>/data/selection/report.md), >= 60 valid attempts per object;
#   2. train the ablation (the paper's 9 modality sets + T(L)+F, F and V+F) x 3 folds at 64 px, at three budgets N;
#   3. the report: Tables I-III beside per-object majority, the mass rule and always-majority, within-object
#      AUROC, object-resampled intervals, and accuracy vs N;
#   4. the force sets (F, V+F, T(L)+F) again at every sample under experiment=cpu_regularised (a validation split,
#      the best epoch on it, 16 epochs, augmentation, dropout; docs/results/grip-study/recipe.md), and their report.
# Usage: scripts/grip_study.sh [--smoke] [--no-regularised] [--out DIR]
#   default  about 80 min on this 2-core CPU (measured at 0ab9429, idle: collect 498 s, 108 training runs 4076 s,
#            report 7 s), plus stage 4 (9 runs, ~30 min; --no-regularised skips it)
#   --smoke  minutes: 3 objects, 2 sets, 1 epoch, one budget
# Re-running resumes the collection (nothing is re-simulated) and re-trains.
set -euo pipefail
cd "$(dirname "$0")/.."
SMOKE=0
REGULARISED=1
OUT=""
while [ $# -gt 0 ]; do
  case "$1" in
    --smoke) SMOKE=1 ;;
    --no-regularised) REGULARISED=0 ;;
    --out) OUT=$2; shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "grip_study.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
  shift
done
bash scripts/setup.sh
PY=.venv/bin/python
if [ "$SMOKE" = 1 ]; then
  OUT=${OUT:-runs/grip-study-smoke}
  OBJECTS="objects.ids=[004_sugar_box,036_wood_block,005_tomato_soup_can]"; UNKNOWN="[005_tomato_soup_can]"
  SEL_ATTEMPTS=4; SEL_CHUNK=4; TACTILE_ATTEMPTS=8; PER_OBJECT=6; CHUNK=6; MAX_ATTEMPTS=12
  SETS="touch_left,touch_left_force"; EPOCHS=1; BUDGETS="null"; REG_SETS="touch_left_force"; REG_EPOCHS=2
else
  OUT=${OUT:-runs/grip-study}
  OBJECTS="objects=paper24"; UNKNOWN="[003_cracker_box,009_gelatin_box,040_large_marker,077_rubiks_cube]"
  SEL_ATTEMPTS=20; SEL_CHUNK=20; TACTILE_ATTEMPTS=40; PER_OBJECT=60; CHUNK=20; MAX_ATTEMPTS=180
  SETS="vision,depth,touch_left,touch_both,vision_depth,vision_touch_left,vision_touch_both,depth_touch_both,vision_depth_touch_both,touch_left_force,force,vision_force"
  REG_SETS="force,vision_force,touch_left_force"; REG_EPOCHS=16
  EPOCHS=4; BUDGETS="300,600,null"  # null = every known sample (60 per object that selection keeps: 990 at 0ab9429)
fi
mkdir -p "$OUT"
start=$(date +%s)
stage_start=$start
stage_done() { local now; now=$(date +%s); echo "[grip-study]   ($1 took $(( now - stage_start )) s)"; stage_start=$now; }

echo "[grip-study] 1/4 collect (object selection on) -> $OUT/data"
$PY -m maniskill_tactile.collect "$OBJECTS" out="$OUT/data" workers=2 num_samples=null \
  selection.attempts_per_scale=$SEL_ATTEMPTS selection.chunk_size=$SEL_CHUNK \
  selection.tactile_attempts=$TACTILE_ATTEMPTS \
  collection.valid_per_object=$PER_OBJECT collection.chunk_size=$CHUNK \
  collection.max_attempts_per_object=$MAX_ATTEMPTS \
  "balance.unknown_objects=$UNKNOWN" attempt.env.side_camera_size=112
stage_done collect

echo "[grip-study] 2/4 train {$SETS} x 3 folds x N in {$BUDGETS} -> $OUT/train"
rm -rf "$OUT/train"
$PY -m lightning_module.train -m experiment=cpu_small data.root="$OUT/data" \
  "modality=$SETS" data.fold=0,1,2 "data.n_samples=$BUDGETS" trainer.max_epochs=$EPOCHS \
  hydra.sweep.dir="$OUT/train"
stage_done train

echo "[grip-study] 3/4 report -> $OUT/report"
$PY -m lightning_module.report "$OUT/train" --dataset "$OUT/data" --out "$OUT/report"
stage_done report

if [ "$REGULARISED" = 1 ]; then
  echo "[grip-study] 4/4 {$REG_SETS} x 3 folds, every sample, experiment=cpu_regularised -> $OUT/train-regularised"
  rm -rf "$OUT/train-regularised"
  $PY -m lightning_module.train -m experiment=cpu_regularised data.root="$OUT/data" \
    "modality=$REG_SETS" data.fold=0,1,2 trainer.max_epochs=$REG_EPOCHS hydra.sweep.dir="$OUT/train-regularised"
  $PY -m lightning_module.report "$OUT/train-regularised" --dataset "$OUT/data" --out "$OUT/report-regularised"
  stage_done regularised
fi
echo "[grip-study] done in $(( $(date +%s) - start )) s. Report: $OUT/report/report.md$([ "$REGULARISED" = 1 ] && echo "; regularised force sets: $OUT/report-regularised/report.md"); dropped objects: $OUT/data/selection/report.md"
