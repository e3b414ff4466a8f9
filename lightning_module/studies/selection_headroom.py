"""How much could choosing among the detector's first K grasps gain over the cheap arms at most?

Reads restore-protocol results (`select_grasps protocol=restore`, every candidate lifted from the start state) and
prints, per split and for each K of ``--k``, from the first K candidates of each episode (detector peaks keep
their order whatever k the run used, so one run at the largest K answers every smaller one): the first choice's
and first valid's lift success, the oracle (some candidate holds), the oracle among touch-valid candidates, and
the oracle's headroom over first valid -- the most any predictor's pick can gain over first valid. With
``hold_forces`` the candidates of one grasp are its levels; ``--level`` picks one (default: the strongest). A result
file may also be gzip-compressed (``.json.gz``).

    python -m lightning_module.studies.selection_headroom runs/k8-s1/grasp_selection.json --k 4 8
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from maniskill_tactile.grasp_selection.results import read_result
from maniskill_tactile.grasp_selection.rule import first_valid_index


def headroom(result: dict, ks, level: int = -1) -> dict:
    """{split: {k: {"episodes", "first_choice", "first_valid", "oracle", "oracle_valid"}}}, success shares."""
    n_lv = len(result.get("hold_forces") or []) or 1
    out = {}
    for split, v in result["splits"].items():
        eps = [e for d in v["per_object"].values() for e in d["episodes_detail"]]
        if not eps:
            continue
        lab = np.array([e["label"] for e in eps], dtype=bool).reshape(len(eps), -1, n_lv)[:, :, level]
        val = np.array([e["valid"] for e in eps], dtype=bool).reshape(len(eps), -1, n_lv)[:, :, level]
        out[split] = {}
        for k in ks:
            if k > lab.shape[1]:
                raise ValueError(f"split {split}: K = {k} but the run has {lab.shape[1]} grasps per episode")
            lk, vk = lab[:, :k], val[:, :k]
            fv = first_valid_index(vk, 1)  # the first touch-valid grasp, else the first grasp
            out[split][k] = {"episodes": len(eps), "first_choice": float(lk[:, 0].mean()),
                             "first_valid": float(lk[np.arange(len(eps)), fv].mean()),
                             "oracle": float(lk.any(1).mean()), "oracle_valid": float((lk & vk).any(1).mean())}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lightning_module.studies.selection_headroom",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("results", type=Path, nargs="+", help="restore-protocol grasp_selection.json (or .json.gz) files")
    ap.add_argument("--k", type=int, nargs="+", default=[4], help="candidate counts to report (default 4)")
    ap.add_argument("--level", type=int, default=-1, help="force level index with hold_forces (default strongest)")
    args = ap.parse_args(argv)
    for path in args.results:
        result = read_result(path)
        if result.get("protocol", "restore") != "restore":
            raise SystemExit(f"{path}: protocol={result['protocol']!r}; the headroom needs every candidate lifted "
                             "(protocol=restore)")
        try:
            table = headroom(result, args.k, args.level)
        except ValueError as e:
            raise SystemExit(f"{path}: {e}") from None
        for split, rows in table.items():
            for k, r in rows.items():
                print(f"{path} {split} K={k} ({r['episodes']} episodes): first choice {100 * r['first_choice']:.1f}, "
                      f"first valid {100 * r['first_valid']:.1f}, oracle {100 * r['oracle']:.1f} (headroom over "
                      f"first valid {100 * (r['oracle'] - r['first_valid']):+.1f} pp), oracle among touch-valid "
                      f"{100 * r['oracle_valid']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
