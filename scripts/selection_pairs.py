"""Every arm of grasp-selection runs made on the same scenes, paired by (object, episode seed), with 95 % intervals
that resample whole objects (`results.object_bootstrap`): each arm's success and its gain over a reference arm.

    .venv/bin/python scripts/selection_pairs.py --ref restore:first_valid \\
        restore=runs/stability-selection/restore/grasp_selection.json \\
        lever=runs/stability-selection/restore-lever/grasp_selection.json \\
        clean=runs/stability-selection/restore-clean/grasp_selection.json \\
        deployable=runs/stability-selection/deployable/grasp_selection_deployable.json

Each ``NAME=PATH`` is a run (restore or deployable JSON, made with the same seed, objects and episodes); its arms
are those `results.object_gain_interval` knows (first_choice, first_valid, predictor; oracle for restore runs).
Runs lacking one another's episodes are refused. The success counts whatever label the runs scored (their
``label``, printed).
"""

from __future__ import annotations

import argparse

from maniskill_tactile.grasp_selection.results import _arm_labels, object_bootstrap, read_result


def arms(path: str, split: str) -> tuple[dict, str]:
    """({(object, seed): {arm: 0/1}}, the label the run scored) of one run's `split`."""
    r = read_result(path)
    eps = {(o, int(e["seed"])): _arm_labels(e) for o, v in r["splits"][split]["per_object"].items()
           for e in v["episodes_detail"]}
    return eps, r.get("label", "lift")


def by_object(values: dict) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for (obj, _), v in sorted(values.items()):
        out.setdefault(obj, []).append(float(v))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="NAME=PATH of each run")
    ap.add_argument("--ref", required=True, help="NAME:ARM the gains are over (e.g. restore:first_valid)")
    ap.add_argument("--split", default="known")
    args = ap.parse_args(argv)
    runs = {}
    for item in args.runs:
        name, _, path = item.partition("=")
        if not path:
            raise SystemExit(f"selection_pairs: runs are NAME=PATH, got {item!r}")
        runs[name] = arms(path, args.split)
    ref_run, _, ref_arm = args.ref.partition(":")
    if ref_run not in runs:
        raise SystemExit(f"selection_pairs: --ref {args.ref!r} names no run among {list(runs)}")
    keys = runs[ref_run][0].keys()
    for name, (eps, _) in runs.items():
        if eps.keys() != keys:
            raise SystemExit(f"selection_pairs: run {name!r} has other episodes than {ref_run!r} (same seed, objects "
                             "and episodes needed)")
    ref = {k: runs[ref_run][0][k][ref_arm] for k in keys}
    print(f"{args.split}: {len(keys)} episodes, {len({k[0] for k in keys})} objects; labels "
          + ", ".join(f"{n}={lab}" for n, (_, lab) in runs.items()) + "; 95 % intervals resample whole objects")
    print(f"  {'run:arm':28s} {'success %':>22s}   minus {args.ref}")
    for name, (eps, _) in runs.items():
        for arm in eps[next(iter(keys))]:
            s = object_bootstrap(by_object({k: eps[k][arm] for k in keys}))
            g = object_bootstrap(by_object({k: eps[k][arm] - ref[k] for k in keys}))
            print(f"  {name + ':' + arm:28s} {100 * s[0]:5.1f} [{100 * s[1]:5.1f}, {100 * s[2]:5.1f}]   "
                  f"{100 * g[0]:+5.1f} pp [{100 * g[1]:+.1f}, {100 * g[2]:+.1f}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
