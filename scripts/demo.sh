#!/usr/bin/env bash
# The main job on the embedded default (procedural stand-ins of the paper's 24 YCB objects), end to end:
#   set-up -> collect a small dataset (object selection on, a hold force drawn per attempt) -> train the paper's 9
#   modality sets + T(L)+F with 3-fold CV (64 px) -> report
#   -> grasp selection by the best predictor vs. the planner's first choice.
# Usage: scripts/demo.sh [--smoke] [--out DIR]
#   default  24 min measured on this 2-core CPU ("[demo] done in 1429 s" at 0.4.0: 24 objects, 20 valid attempts each, 10 sets x 3
#            folds, 2 selection runs of 3 episodes per object)
#   --smoke  a few minutes (3 objects, 2 modality sets x 3 folds, 1 epoch): what CI runs
# Re-running resumes the collection (nothing is re-simulated) and re-trains.
set -euo pipefail
cd "$(dirname "$0")/.."
SMOKE=0
OUT=""
while [ $# -gt 0 ]; do
  case "$1" in
    --smoke) SMOKE=1 ;;
    --out) OUT=$2; shift ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    *) echo "demo.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
  shift
done
bash scripts/setup.sh
PY=.venv/bin/python
if [ "$SMOKE" = 1 ]; then
  OUT=${OUT:-runs/demo-smoke}
  OBJECTS="objects.ids=[004_sugar_box,008_pudding_box,005_tomato_soup_can]"
  PER_OBJECT=8; CHUNK=4; MAX_ATTEMPTS=16; SEL=2
  SETS="vision,vision_depth_touch_both"; EPOCHS=1; EPISODES=2; K=3; MARGIN=0.1
  UNKNOWN="[005_tomato_soup_can]"
else
  OUT=${OUT:-runs/demo}
  OBJECTS="objects=paper24"
  PER_OBJECT=20; CHUNK=10; MAX_ATTEMPTS=40; SEL=6  # 24 / 48 before the landing check raised the yield (28 min)
  SETS="vision,depth,touch_left,touch_both,vision_depth,vision_touch_left,vision_touch_both,depth_touch_both,vision_depth_touch_both,touch_left_force"
  EPOCHS=4; EPISODES=3; K=6; MARGIN=0.1
  UNKNOWN="[003_cracker_box,009_gelatin_box,040_large_marker,077_rubiks_cube]"
fi
mkdir -p "$OUT"
start=$(date +%s)
stage_start=$start
stage_done() { local now; now=$(date +%s); echo "[demo]   ($1 took $(( now - stage_start )) s)"; stage_start=$now; }
echo "[demo] 1/4 collect -> $OUT/data"
# object selection as in the paper (keep an object if some scale holds in > 25 % of attempts, at its best scale),
# with SEL attempts per scale instead of 100; the decisions: $OUT/data/selection/report.md
$PY -m maniskill_tactile.collect "$OBJECTS" out="$OUT/data" workers=2 num_samples=null \
  selection.attempts_per_scale=$SEL selection.chunk_size=$SEL selection.tactile_attempts=$(( 2 * SEL )) \
  collection.valid_per_object=$PER_OBJECT collection.chunk_size=$CHUNK \
  collection.max_attempts_per_object=$MAX_ATTEMPTS \
  "balance.unknown_objects=$UNKNOWN" attempt.env.side_camera_size=112
stage_done collect

echo "[demo] 2/4 train {$SETS} x 3 folds -> $OUT/train"
rm -rf "$OUT/train"
$PY -m lightning_module.train -m experiment=cpu_small data.root="$OUT/data" \
  "modality=$SETS" data.fold=0,1,2 trainer.max_epochs=$EPOCHS \
  hydra.sweep.dir="$OUT/train"
stage_done train

echo "[demo] 3/4 grasp selection by the best predictor -> $OUT/train/selection_*"
best=$($PY - "$OUT/train" <<'PYEOF'
import json, sys
from pathlib import Path
runs = [json.loads(p.read_text()) | {"_dir": p.parent} for p in Path(sys.argv[1]).rglob("metrics.json")]
best = max(runs, key=lambda r: (r["test"]["acc"], r["modality"] == "vision_depth_touch_both"))
print(best["_dir"] / "checkpoints" / "model.ckpt")
PYEOF
)
echo "[demo]   predictor: $best"
# two planners: the analytic planner's own first choice, and a noisy planner (its first choice perturbed like the
# dataset's attempts); the predictor ranks K candidates around each. Every candidate is lifted, so each JSON also
# holds the random-pick rate (mean over the K) and the oracle (best of the K) of the same episodes.
for planner in analytic_planner noisy_planner; do
  noise=(); [ "$planner" = noisy_planner ] && noise=('first_choice_noise={}')
  $PY -m lightning_module.select_grasps checkpoint="$best" dataset="$OUT/data" episodes=$EPISODES k=$K \
    margin=$MARGIN out="$OUT/train/selection_$planner" env.side_camera_size=112 "${noise[@]}"
done
stage_done "grasp selection"

echo "[demo] 4/4 report -> $OUT/report"
$PY -m lightning_module.report "$OUT/train" --dataset "$OUT/data" --out "$OUT/report"
stage_done report
echo "[demo] done in $(( $(date +%s) - start )) s. Report: $OUT/report/report.md"
