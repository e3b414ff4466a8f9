#!/usr/bin/env bash
# Grasp selection with a predictor trained on grasp-selection candidates, after scripts/demo.sh:
#   1. record: run grasp selection on *other* episodes (seed 1, known objects) with the demo's best predictor and
#      write every candidate (rejected ones too) with its lift outcome as a dataset -- this run is also a
#      validation measurement of the demo's predictor;
#   2. train V+D+T(B) on those candidates (BCE + a pairwise ranking loss within each episode);
#   3. test: the ensemble of both predictors (mean P(success), validity rule, plain argmax) with K=12 candidates
#      on fresh test episodes (seeds 2 and 4, one process each, noisy first choice); the report pools the two and
#      replays each member alone and the first 6 candidates from the same episodes;
#   4. the report (the new selection tables land beside the demo's).
# Usage: scripts/selection_study.sh [--smoke] [--demo DIR]
#   default  45 min on this 2-core CPU ("[study] done in 2682 s": record 561 s, train 561 s, test 1552 s with
#            the two selection runs at once, report 8 s)
#   --smoke  a few minutes on runs/demo-smoke (CI runs it after the smoke demo)
set -euo pipefail
cd "$(dirname "$0")/.."
SMOKE=0
DEMO=""
while [ $# -gt 0 ]; do
  case "$1" in
    --smoke) SMOKE=1 ;;
    --demo) DEMO=$2; shift ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "selection_study.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
  shift
done
PY=.venv/bin/python
if [ "$SMOKE" = 1 ]; then
  DEMO=${DEMO:-runs/demo-smoke}; REC_EPISODES=3; TEST_EPISODES=2; K=3; TEST_K=4; EPOCHS=1; TEST_FRACTION=0.5
else
  DEMO=${DEMO:-runs/demo}; REC_EPISODES=20; TEST_EPISODES=20; K=6; TEST_K=12; EPOCHS=8; TEST_FRACTION=0.1
fi
MARGIN=0.1       # the recording's (validation) run, as in the demo
TEST_MARGIN=0.0  # the test: lift the most confident candidate
OUT="$DEMO/selection_study"    # candidates + the model trained on them (outside train/: not an ablation run)
SEL="$DEMO/train/selection"     # selection results: under train/, where the report looks
for need in "$DEMO/data/index.csv" "$DEMO/train/selection_noisy_planner/grasp_selection.json"; do
  [ -f "$need" ] || { echo "selection_study.sh: $need not found; run scripts/demo.sh$([ $SMOKE = 1 ] && echo ' --smoke') first" >&2; exit 1; }
done
# the demo's predictor: the checkpoint its selection runs used
best=$($PY -c 'import json,sys; print(json.load(open(sys.argv[1]))["checkpoint"])' \
  "$DEMO/train/selection_noisy_planner/grasp_selection.json")
echo "[study] demo's predictor: $best"
start=$(date +%s)
stage_start=$start
stage_done() { local now; now=$(date +%s); echo "[study]   ($1 took $(( now - stage_start )) s)"; stage_start=$now; }
COMMON=(dataset="$DEMO/data" env.side_camera_size=112 'first_choice_noise={}')

echo "[study] 1/4 record the candidates of $REC_EPISODES episodes per known object (seed 1) -> $OUT/candidates"
rm -rf "$OUT/candidates" "${SEL}_validation_demo_predictor"
$PY -m lightning_module.select_grasps checkpoint="$best" "${COMMON[@]}" k=$K margin=$MARGIN 'splits=[known]' seed=1 \
  episodes=$REC_EPISODES record="$OUT/candidates" out="${SEL}_validation_demo_predictor"
stage_done record

echo "[study] 2/4 train V+D+T(B) on the candidates -> $OUT/model"
rm -rf "$OUT/model"
$PY -m lightning_module.train experiment=cpu_small data.root="$OUT/candidates" modality=vision_depth_touch_both \
  data.test_fraction=$TEST_FRACTION data.n_folds=1 data.group_batches=true model.rank_weight=1.0 trainer.max_epochs=$EPOCHS \
  hydra.run.dir="$OUT/model"
stage_done train

echo "[study] 3/4 test the ensemble of both, K=$TEST_K, on $TEST_EPISODES episodes per object with seeds 2 and 4 -> ${SEL}_test_ensemble_seed{2,4}"
rm -rf "${SEL}_test_ensemble_seed2" "${SEL}_test_ensemble_seed4"
# two processes, one per core: the same rule on two sets of fresh episodes (the report pools them)
ENSEMBLE=("checkpoint=[$best,$OUT/model/checkpoints/model.ckpt]" "${COMMON[@]}" k=$TEST_K margin=$TEST_MARGIN episodes=$TEST_EPISODES)
$PY -m lightning_module.select_grasps "${ENSEMBLE[@]}" seed=4 out="${SEL}_test_ensemble_seed4" progress=false \
  > "$OUT/test_ensemble_seed4.log" 2>&1 &
seed4_pid=$!
$PY -m lightning_module.select_grasps "${ENSEMBLE[@]}" seed=2 out="${SEL}_test_ensemble_seed2"
wait $seed4_pid || { echo "[study] the seed-4 test failed; log: $OUT/test_ensemble_seed4.log" >&2; exit 1; }
tail -n 5 "$OUT/test_ensemble_seed4.log"
stage_done test

echo "[study] 4/4 report -> $DEMO/report"
$PY -m lightning_module.report "$DEMO/train" --dataset "$DEMO/data" --out "$DEMO/report"
stage_done report
echo "[study] done in $(( $(date +%s) - start )) s. Report: $DEMO/report/report.md"
