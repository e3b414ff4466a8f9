"""What does one modality set add over another on the same test rows? Paired accuracy gaps between trained sets.

Reads a training sweep (the run folders of ``lightning_module.train -m``, each with ``metrics.json`` and
``predictions.csv``) and, for each ``--pair WITH:WITHOUT`` of modality config names, joins the two sets' test
predictions on (fold, sample_id) -- the folds of one sweep split the same rows whatever the set -- and prints the
accuracy of each, their difference paired sample by sample, and its 95 % interval from a bootstrap that resamples
whole objects (`baselines.cluster_bootstrap`), on the known and on the unknown objects. Runs of one modality set
at several budgets are read at the largest.

    python -m lightning_module.studies.set_gaps runs/stability-study/train \\
        --pair touch_left_force:force --pair vision_touch_left_force:vision_force
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from lightning_module.baselines import cluster_bootstrap, rule_correctness


def load_sweep(root: Path) -> dict[str, pd.DataFrame]:
    """{modality name: predictions of its runs at the largest budget, with a ``fold`` column}."""
    runs: dict[str, list[tuple[int, int, pd.DataFrame]]] = {}
    for metrics_path in sorted(Path(root).glob("*/metrics.json")):
        m = json.loads(metrics_path.read_text())
        pred_path = metrics_path.parent / "predictions.csv"
        if not pred_path.exists():
            raise FileNotFoundError(f"{pred_path}: a run without predictions.csv cannot be paired")
        pred = pd.read_csv(pred_path).assign(fold=int(m["fold"]))
        runs.setdefault(m["modality"], []).append((int(m["n_samples"]), int(m["fold"]), pred))
    if not runs:
        raise FileNotFoundError(f"{root}: no */metrics.json (expected the run folders of a training sweep)")
    out = {}
    for name, rs in runs.items():
        top = max(n for n, _, _ in rs)
        out[name] = pd.concat([p for n, _, p in rs if n == top], ignore_index=True)
    return out


def gap(with_set: pd.DataFrame, without_set: pd.DataFrame, split: str, seed: int = 0) -> dict | None:
    """Paired accuracy of two sets on their shared test rows of ``split``; None where they share none."""
    key = ["fold", "sample_id"]
    a = rule_correctness(with_set[with_set["split"] == split])
    b = rule_correctness(without_set[without_set["split"] == split])
    j = a.merge(b[key + ["correct_model", "label"]], on=key, suffixes=("", "_b"))
    if not len(j):
        return None
    if (j["label"] != j["label_b"]).any():
        raise ValueError("the two sets' predictions disagree on labels of the same (fold, sample_id): they were "
                         "trained on different labels or datasets")
    ok_a, ok_b = j["correct_model"].to_numpy(float), j["correct_model_b"].to_numpy(float)
    lo, hi = cluster_bootstrap(ok_a - ok_b, j["object_id"].to_numpy(), seed=seed)
    return {"rows": len(j), "objects": j["object_id"].nunique(), "with": ok_a.mean(), "without": ok_b.mean(),
            "gap": (ok_a - ok_b).mean(), "lo": lo, "hi": hi}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lightning_module.studies.set_gaps",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("sweep", type=Path, help="a training sweep folder (run folders with metrics.json)")
    ap.add_argument("--pair", action="append", required=True, metavar="WITH:WITHOUT",
                    help="two modality config names, e.g. touch_left_force:force (repeatable)")
    args = ap.parse_args(argv)
    sets = load_sweep(args.sweep)
    print("| pair | split | rows (objects) | with % | without % | gap (pp) [95 % CI, objects] |")
    print("|---|---|---|---|---|---|")
    for pair in args.pair:
        names = pair.split(":")
        if len(names) != 2 or not all(names):
            ap.error(f"--pair {pair!r}: expected WITH:WITHOUT, two modality names")
        missing = [n for n in names if n not in sets]
        if missing:
            ap.error(f"--pair {pair!r}: no runs of {missing} in {args.sweep} (it has {sorted(sets)})")
        for split in ("known", "unknown"):
            g = gap(sets[names[0]], sets[names[1]], split)
            if g is not None:
                print(f"| {names[0]} vs {names[1]} | {split} | {g['rows']} ({g['objects']}) | {100 * g['with']:.1f} "
                      f"| {100 * g['without']:.1f} | {100 * g['gap']:+.1f} [{100 * g['lo']:+.1f}, {100 * g['hi']:+.1f}] |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
