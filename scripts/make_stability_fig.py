"""The stability study's figures: pose-stable success against the grasp's visible lever (or, with the lift probe,
the moment per force its left shear field carries), one line per force bin.

    python scripts/make_stability_fig.py runs/stability-study/data docs/results/stability-study/lever_by_force.png
    python scripts/make_stability_fig.py runs/probe-study/data docs/results/stability-study/probe_moment_by_force.png \
        --x probe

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
# mm of moment per newton of grip: near mu x r_eff (1.3 x 4.1 mm = 5.3 mm, env.hand_load's cap) the pad slips
MOMENT_EDGES = (0.0, 2.0, 4.0, 5.0, 5.6, 8.0)  # the last bin takes everything beyond 5.6 (a stronger left pad)
X = {"lever": ("visible_lever", LEVER_EDGES, "visible lever of the grasp (mm)", "lever"),
     "probe": ("probe_moment_per_force", MOMENT_EDGES, "moment per force in the left shear field at the probe (mm)",
               "moment/force")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--label", default="stable", choices=("lift", "stable"))
    ap.add_argument("--x", default="lever", choices=tuple(X), help="the x axis: the visible lever, or the lift "
                    "probe's moment per force (a dataset collected with the probe and shear)")
    args = ap.parse_args(argv)
    key, edges, xlabel, short = X[args.x]
    f = sample_features(args.dataset, "known", args.label)
    if "need_force" not in f or key not in f:
        raise SystemExit(f"{args.dataset}: the shards lack need_force or {key} (collected before 0.4.0, or without "
                         "the lift probe?)")
    ratio, lever, y = f["hold_force"] / f["need_force"], np.minimum(f[key], edges[-1]), f["label"]
    mids = [(a + b) / 2 for a, b in zip(edges[:-1], edges[1:], strict=True)]
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    print("| hold force / need | " + " | ".join(f"{short} {a:g}-{b:g} mm" for a, b in
                                              zip(edges[:-1], edges[1:], strict=True)) + " |")
    print("|---" * len(edges) + "|")
    for lo, hi in zip(FORCE_EDGES[:-1], FORCE_EDGES[1:], strict=True):
        in_f = (ratio >= lo) & (ratio < hi if hi < FORCE_EDGES[-1] else ratio <= hi)
        shares, cells = [], []
        for i, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
            m = in_f & (lever >= a) & ((lever < b) if i < len(edges) - 2 else (lever <= b))
            shares.append(y[m].mean() if m.sum() >= 5 else np.nan)
            cells.append(f"{100 * y[m].mean():.0f} % ({m.sum()})" if m.sum() >= 5 else f"– ({m.sum()})")
        print(f"| {lo:g}-{hi:g} x | " + " | ".join(cells) + " |")
        ax.plot(mids, 100 * np.array(shares), marker="o", label=f"{lo:g}–{hi:g} × need")
    ax.set_xlabel(xlabel)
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
