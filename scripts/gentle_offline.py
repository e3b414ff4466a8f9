"""The force-choosing rules of grasp selection, replayed offline on recorded squeeze-level candidates.

A restore run with ``hold_forces`` and ``record=DIR`` (docs/grasp_selection.md) lifts every grasp at every level
from the episode's start state and writes each candidate, image rows and lift label, as a dataset. This script
scores those candidates with predictors (checkpoint folders, ensembled, or ``object_force``: the per-object force
rule fitted on a training dataset) and replays `rule.choose_first_valid_gentle` at each tau: the first touch-valid
grasp (or, with ``--any-grasp``, the planner's first grasp), lifted at its first level with P >= tau, else at its
strongest. It prints each rule's lift success and mean commanded force beside the strongest fixed force (the first
grasp at the top level) -- the trade-off curve a tau is chosen on, on episodes the test run does not use.

    python scripts/gentle_offline.py runs/probe-study/candidates-seed2 \\
        --predictor reg=runs/grip-study11/train-regularised --predictor object_force=runs/grip-study11/data

No simulator: about 40 s for 1824 candidates and two ensembles on this 2-core CPU.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lightning_module.predictor import EnsemblePredictor, ObjectForcePredictor
from maniskill_tactile import keys
from maniskill_tactile.dataset.index import read_index
from maniskill_tactile.dataset.shards import ShardReader
from maniskill_tactile.grasp_selection.rule import choose_first_valid_gentle, first_valid_index

TAUS = (0.5, 0.7, 0.8, 0.9, 0.95, 0.98)


def load(spec: str):
    """NAME=PATH -> (name, predictor): PATH a folder of runs (every */checkpoints/model.ckpt, ensembled), or, for
    the name object_force, the dataset the per-object force rule is fitted on."""
    name, _, path = spec.partition("=")
    if not path:
        raise SystemExit(f"--predictor expects NAME=PATH, got {spec!r}")
    if name == "object_force":
        return name, ObjectForcePredictor.from_dataset(path)
    ckpts = sorted(Path(path).glob("*/checkpoints/model.ckpt"))
    if not ckpts:
        raise SystemExit(f"--predictor {spec}: no */checkpoints/model.ckpt under {path}")
    return name, EnsemblePredictor.from_checkpoints(ckpts, device="cpu")


def needs(predictor) -> set[str]:
    """The dataset keys a predictor reads (an ensemble: its members')."""
    members = getattr(predictor, "members", [predictor])
    return {k for m in members for k in getattr(m, "dataset_keys", {}).values()}


def episodes(root: Path, predictors: dict, levels: int):
    """[E, K x L] probabilities per predictor, valid, labels and commanded forces, one row per episode."""
    index = read_index(root, check_shards=False).sort_values(["object_id", "seed", "candidate"])
    reader = ShardReader(root)
    names = sorted({keys.HOLD_FORCE, keys.OBJECT_ID}.union(*(needs(p) for p in predictors.values())))
    rows = [dict(zip(names, reader.read(r.shard, r.row, names), strict=True))
            for r in tqdm(index.itertuples(), total=len(index), desc="read candidates", unit="cand")]  # fmt: skip
    reader.close()
    batch = {k: np.stack([r[k] for r in rows]) for k in names}
    probs = {n: np.concatenate([p.predict({k: v[i:i + 256] for k, v in batch.items()})
                                for i in range(0, len(rows), 256)]) for n, p in predictors.items()}  # fmt: skip
    per_episode = index.groupby(["object_id", "seed"]).size()
    width = int(per_episode.iloc[0])
    if (per_episode != width).any() or width % levels:
        raise SystemExit(f"{root}: episodes hold {sorted(set(per_episode))} candidates, expected one K x {levels}")
    shape = (-1, width)
    return ({n: p.reshape(shape) for n, p in probs.items()}, (index["reason"].fillna("") == "").to_numpy().reshape(shape),
            index["label"].to_numpy().reshape(shape).astype(bool), batch[keys.HOLD_FORCE].reshape(shape))  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("candidates", type=Path, help="a recorded candidate dataset (select_grasps record=, hold_forces)")
    ap.add_argument("--predictor", action="append", required=True, help="NAME=PATH (repeatable)")
    ap.add_argument("--levels", type=int, default=4, help="force levels per grasp in the recording (default 4)")
    ap.add_argument("--any-grasp", action="store_true", help="the planner's first grasp, valid or not")
    args = ap.parse_args(argv)
    predictors = dict(load(s) for s in args.predictor)
    probs, valid, label, force = episodes(args.candidates, predictors, args.levels)
    rows = np.arange(len(label))
    top = args.levels - 1
    first_valid = first_valid_index(valid, args.levels)  # the deployable protocol's first-valid arm
    print(f"{args.candidates}: {len(label)} episodes; strongest fixed (first grasp at {force[0, top]:g} N) "
          f"{label[:, top].mean():.3f}; first valid at its strongest level {label[rows, first_valid].mean():.3f}; "
          f"oracle {label.any(1).mean():.3f}, among touch-valid candidates {(label & valid).any(1).mean():.3f} "
          f"(held where first valid drops: {((label & valid).any(1) & ~label[rows, first_valid]).mean():.3f})")
    sel = np.ones_like(valid) if args.any_grasp else valid
    for name, p in probs.items():
        cells = []
        for tau in TAUS:
            chosen, _ = choose_first_valid_gentle(p, sel, tau, args.levels)
            cells.append(f"tau {tau}: {label[rows, chosen].mean():.3f} at {force[rows, chosen].mean():.2f} N")
        print(f"  {name:14s} " + " | ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
