"""The stability study's figure: pose-stable success against the grasp's visible lever, one line per force bin.

    python scripts/make_stability_fig.py runs/stability-study/data docs/results/stability-study/lever_by_force.png

Known objects; the hold force in multiples of what a centred grasp needs (`need_force`), the lever from the
overhead image (the visible centroid's distance to the closing axis, the number a planner has). Prints the table
it draws."""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lightning_module.studies.grip_causes import sample_features  # noqa: E402

FORCE_EDGES = (1.0, 1.5, 2.0, 3.0, 4.0)  # x need_force
LEVER_EDGES = (0.0, 5.0, 10.0, 20.0, 40.0)  # mm


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--label", default="stable", choices=("lift", "stable"))
    args = ap.parse_args(argv)
    f = sample_features(args.dataset, "known", args.label)
    if "need_force" not in f or "visible_lever" not in f:
        raise SystemExit(f"{args.dataset}: the shards lack need_force or the visible lever (collected before 0.4.0?)")
    ratio, lever, y = f["hold_force"] / f["need_force"], f["visible_lever"], f["label"]
    mids = [(a + b) / 2 for a, b in zip(LEVER_EDGES[:-1], LEVER_EDGES[1:], strict=True)]
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    print("| hold force / need | " + " | ".join(f"lever {a:g}-{b:g} mm" for a, b in
                                              zip(LEVER_EDGES[:-1], LEVER_EDGES[1:], strict=True)) + " |")
    print("|---" * len(LEVER_EDGES) + "|")
    for lo, hi in zip(FORCE_EDGES[:-1], FORCE_EDGES[1:], strict=True):
        in_f = (ratio >= lo) & (ratio < hi if hi < FORCE_EDGES[-1] else ratio <= hi)
        shares, cells = [], []
        for a, b in zip(LEVER_EDGES[:-1], LEVER_EDGES[1:], strict=True):
            m = in_f & (lever >= a) & (lever < b)
            shares.append(y[m].mean() if m.sum() >= 5 else np.nan)
            cells.append(f"{100 * y[m].mean():.0f} % ({m.sum()})" if m.sum() >= 5 else f"– ({m.sum()})")
        print(f"| {lo:g}-{hi:g} x | " + " | ".join(cells) + " |")
        ax.plot(mids, 100 * np.array(shares), marker="o", label=f"{lo:g}–{hi:g} × need")
    ax.set_xlabel("visible lever of the grasp (mm)")
    ax.set_ylabel(f"{args.label} success (%)")
    ax.set_ylim(0, 100)
    ax.legend(title="hold force", fontsize=8)
    ax.set_title(f"{len(y)} known samples, {len(set(f['object_id']))} objects", fontsize=9)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
