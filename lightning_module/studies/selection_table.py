"""How does the predictor's grasp choice compare with the cheap arms? One grasp-selection table per split: the
detector's first choice, first valid, random, oracle, the predictor and the clean analytic planner, on the same
scenes, with intervals that resample whole objects.

A deployable run lifts only what a robot would (its arms: first choice, strongest fixed, first valid, predictor), so
random and oracle come from a restore-protocol run of the same command and seed (every candidate lifted from the
start state), and the clean analytic planner from a deployable run with ``planner=analytic candidates=perturb``
(its first grasp at the episode's own force and at the strongest level, and the same predictor choosing among its
perturbed candidates). Runs with the same seed draw the same scenes; episodes are paired by (object, episode seed),
and a run that lacks one of the deployable runs' episodes is an error naming the file. Every input may also be
gzip-compressed (``.json.gz``).

    python -m lightning_module.studies.selection_table --deployable runs/selection/deployable-seed27/grasp_selection_deployable.json \\
        --restore runs/selection/restore-seed27/grasp_selection.json \\
        --clean runs/selection/analytic-seed27/grasp_selection_deployable.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from maniskill_tactile.grasp_selection.results import object_bootstrap, read_result

Key = tuple[str, str, int]  # (split, object, episode seed)


def episodes(path: Path, protocol: str) -> tuple[dict[Key, dict], str]:
    """({(split, object, seed): episode detail}, what the run was) of one run, checked to be of `protocol`."""
    result = read_result(path)
    if result.get("protocol", "restore") != protocol:
        raise SystemExit(f"{path}: protocol={result.get('protocol', 'restore')!r}, expected {protocol!r}")
    out = {}
    for split, v in result["splits"].items():
        for oid, o in v.get("per_object", {}).items():
            for e in o.get("episodes_detail", []):
                out[(split, oid, int(e["seed"]))] = e
    if not out:
        raise SystemExit(f"{path}: no per-episode details (episodes_detail) to pair")
    planner = result.get("config", {}).get("planner")
    return out, (f"{path.name}: {protocol}, seed {result.get('seed')}, planner {planner}, k={result.get('k')}, "
                 f"hold forces {result.get('hold_forces')}")


def load(paths: list[Path], protocol: str) -> dict[Key, dict]:
    out: dict[Key, dict] = {}
    for p in paths:
        eps, what = episodes(p, protocol)
        print(what)
        if out.keys() & eps.keys():
            raise SystemExit(f"{p}: its episodes repeat another {protocol} run's (the same seed given twice?)")
        out.update(eps)
    return out


def restore_arms(e: dict) -> dict[str, tuple[float, float | None]]:
    """Random and oracle of one restore episode: (success, mean commanded force) over all K x L candidates, and
    over the K grasps at the strongest level."""
    label, force = np.asarray(e["label"], float), np.asarray(e["hold_force"], float)
    top = force == force.max()
    return {"random": (label.mean(), force.mean()), "random_strongest": (label[top].mean(), force.max()),
            "oracle": (label.max(), None), "oracle_strongest": (label[top].max(), force.max())}


ROWS = (  # (row name, source, arm): the table's order
    ("detector first choice (episode's own force)", "deployable", "first_choice"),
    ("detector first choice at the strongest level", "deployable", "strongest_fixed"),
    ("first valid (touch rule, strongest level)", "deployable", "first_valid"),
    ("random candidate (K x L)", "restore", "random"),
    ("random grasp at the strongest level", "restore", "random_strongest"),
    ("oracle (some candidate holds)", "restore", "oracle"),
    ("oracle at the strongest level", "restore", "oracle_strongest"),
    ("clean analytic planner (episode's own force)", "clean", "first_choice"),
    ("clean analytic planner at the strongest level", "clean", "strongest_fixed"),
    ("predictor over the clean planner's candidates", "clean", "predictor"),
    ("predictor", "deployable", "predictor"),
)


def table(deployable: dict[Key, dict], sources: dict[str, tuple[list[Path], dict[Key, dict]]]) -> dict[str, list[dict]]:
    """{split: [row]} with each row's success, mean force and the predictor's gain over it (object-resampled);
    `sources` maps "restore" / "clean" to (the runs' paths, their pooled episodes)."""
    for name, (paths, eps) in sources.items():
        missing = deployable.keys() - eps.keys()
        if missing:
            raise SystemExit(f"{', '.join(map(str, paths))}: lacks {len(missing)} of the deployable runs' {len(deployable)} episodes "
                             f"(e.g. {sorted(missing)[0]}); give the {name} run of the same seeds and objects")
    out = {}
    for split in sorted({k[0] for k in deployable}):
        keys = sorted(k for k in deployable if k[0] == split)
        rows = []
        for row, source, arm in ROWS:
            if source != "deployable" and source not in sources:
                continue
            success, force = {}, []
            for k in keys:
                e = deployable[k] if source == "deployable" else sources[source][1][k]
                if source == "restore":
                    s, f = restore_arms(e)[arm]
                else:
                    s, f = e[f"{arm}_label"], e.get(f"{arm}_force")
                success.setdefault(k[1], []).append((float(s), float(deployable[k]["predictor_label"])))
                if f is not None:
                    force.append(float(f))
            rate = object_bootstrap({o: [s for s, _ in v] for o, v in success.items()})
            gain = object_bootstrap({o: [p - s for s, p in v] for o, v in success.items()})
            rows.append({"row": row, "episodes": len(keys), "success": rate,
                         "force": float(np.mean(force)) if force else None, "predictor_gain": gain})
        out[split] = rows
    return out


def render(tab: dict[str, list[dict]]) -> str:
    lines = []
    for split, rows in tab.items():
        lines.append(f"{split} ({rows[0]['episodes']} episodes, {len(rows)} rows; 95 % intervals resample whole objects)")
        lines.append(f"  {'arm':48s} {'lift success':>24s} {'mean force':>10s} {'predictor minus it':>26s}")
        for r in rows:
            s, g = r["success"], r["predictor_gain"]
            force = f"{r['force']:.2f} N" if r["force"] is not None else "-"
            gain = "" if r["row"] == "predictor" else f"{100 * g[0]:+6.1f} pp [{100 * g[1]:+.1f}, {100 * g[2]:+.1f}]"
            lines.append(f"  {r['row']:48s} {100 * s[0]:5.1f} % [{100 * s[1]:5.1f}, {100 * s[2]:5.1f}] "
                         f"{force:>10s} {gain:>26s}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lightning_module.studies.selection_table",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--deployable", type=Path, nargs="+", required=True,
                    help="the detector's deployable runs (grasp_selection_deployable.json or .json.gz), pooled")
    ap.add_argument("--restore", type=Path, nargs="*", default=[],
                    help="restore-protocol runs of the same seeds: random and oracle")
    ap.add_argument("--clean", type=Path, nargs="*", default=[],
                    help="deployable runs with planner=analytic candidates=perturb, same seeds: the clean planner")
    ap.add_argument("--json", type=Path, help="also write the table here")
    args = ap.parse_args(argv)
    sources = {name: (paths, load(paths, protocol)) for name, paths, protocol in
               (("restore", args.restore, "restore"), ("clean", args.clean, "deployable")) if paths}
    tab = table(load(args.deployable, "deployable"), sources)
    print(render(tab))
    if args.json:
        args.json.write_text(json.dumps(tab, indent=2))
        print(f"written: {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
