"""Replay check of the pose-stable label: the same grasps run twice, labels compared.

    .venv/bin/python scripts/probe_replay.py                   # 5 objects x 20 seeds = 100 cases, 2 runs each
    .venv/bin/python scripts/probe_replay.py --replay reversed # run B: the seeds in reverse order in one env

A case is (object at its catalog default scale, attempt seed): the seed fixes the object's placement, the grasp
perturbation and the drawn hold force, so two runs of a case are the same grasp. Run A is the collection's: one
freshly built env per object runs its seeds in increasing order (the collection builds one per chunk of 50). Run B
replays each case: ``--replay fresh`` (default) in a new env built for that one attempt; ``--replay reversed`` in
one new env per object running the seeds in decreasing order (every attempt then follows other attempts than in A:
state a seeded reset does not restore shows as a disagreement on both sides); ``--replay both-fresh`` a new env
per attempt in A too (the simulator's own determinism). Printed: the share of cases whose pose-stable label (and whose lift label, and reject reason) agree, the
largest differences of the in-hand rotation and slip, every disagreeing case, and the distributions of rotation and
slip among the kept attempts the lift label calls successes (what the stable label's thresholds cut). Last line:
``stable_label_agreement=<share>``.
"""

from __future__ import annotations

import argparse
import json
import logging

import numpy as np
import torch
from tqdm import tqdm

from maniskill_tactile import keys
from maniskill_tactile.envs.factory import make_env
from maniskill_tactile.grasp.episode import EpisodeConfig, HoldForce, run_grasp_episode
from maniskill_tactile.grasp.planner import AnalyticPlanner, GraspPerturbation
from maniskill_tactile.objects import get_spec

OBJECTS = "044_flat_screwdriver,036_wood_block,006_mustard_bottle,037_scissors,005_tomato_soup_can"
QUANTILES = (0.5, 0.9, 0.95, 0.99, 1.0)


REPLAYS = ("fresh", "reversed", "both-fresh")


def run(ids, seeds, cfg, fresh_per_attempt: bool, reverse: bool, tactile_backend: str) -> dict:
    """{(object, seed): (lift label, stable label, rotation deg, slip mm, reject reason)} of one run."""
    planner, pert = AnalyticPlanner(), GraspPerturbation()
    out = {}

    def new_env(oid):
        return make_env(oid, get_spec(oid).default_scale, obs_mode="none", control_mode="pd_joint_pos",
                        tactile=dict(backend=tactile_backend))

    for oid in ids:
        order = list(reversed(seeds)) if reverse else list(seeds)
        env = None if fresh_per_attempt else new_env(oid)
        for seed in tqdm(order, desc=f"{oid} ({'B' if reverse else 'A'})", leave=False):
            if fresh_per_attempt:
                env = new_env(oid)
            r = run_grasp_episode(env, [seed], planner, pert, cfg)
            s = r.sample
            out[(oid, seed)] = (bool(r.label[0]), bool(r.label_stable[0]), float(s[keys.HOLD_ROTATION_DEG][0]),
                                float(s[keys.HOLD_SLIP_MM][0]), r.reject_reason[0])
            if fresh_per_attempt:
                env.close()
        if not fresh_per_attempt:
            env.close()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--objects", default=OBJECTS, help="comma-separated catalog ids")
    p.add_argument("--seeds", type=int, default=20, help="cases per object (attempt seeds 0..N-1)")
    p.add_argument("--replay", default="fresh", choices=REPLAYS, help="how run B replays the cases")
    p.add_argument("--low", type=float, default=1.0, help="hold force, log-uniform, x need_force (per_need)")
    p.add_argument("--high", type=float, default=4.0)
    p.add_argument("--stable-hold-time", type=float, default=EpisodeConfig.stable_hold_time)
    p.add_argument("--tactile-backend", default="raycast", choices=["raycast", "camera"])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default=None, help="write every case's two results here (JSON)")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    logging.basicConfig(level=logging.WARNING)
    ids, seeds = args.objects.split(","), range(args.seeds)
    cfg = EpisodeConfig(hold_force_dist=HoldForce("log_uniform", args.low, args.high, per_need=True),
                        stable_hold_time=args.stable_hold_time)
    a = run(ids, seeds, cfg, args.replay == "both-fresh", False, args.tactile_backend)
    b = run(ids, seeds, cfg, args.replay != "reversed", args.replay == "reversed", args.tactile_backend)
    cases = sorted(a)
    same_stable = [a[c][1] == b[c][1] for c in cases]
    same_lift = [a[c][0] == b[c][0] for c in cases]
    same_reason = [a[c][4] == b[c][4] for c in cases]
    d_rot = np.array([abs(a[c][2] - b[c][2]) for c in cases])
    d_slip = np.array([abs(a[c][3] - b[c][3]) for c in cases])
    print(f"objects={args.objects} seeds={args.seeds} cases={len(cases)} replay={args.replay}"
          f" hold_force=log_uniform {args.low}-{args.high} x need_force stable_hold_time={args.stable_hold_time}s")
    print(f"lift_label_agreement={np.mean(same_lift):.3f} reject_reason_agreement={np.mean(same_reason):.3f}")
    print(f"max |d rotation|={np.nanmax(d_rot):.2f} deg, median {np.nanmedian(d_rot):.3f}; "
          f"max |d slip|={np.nanmax(d_slip):.2f} mm, median {np.nanmedian(d_slip):.3f}")
    for c, ok in zip(cases, same_stable, strict=True):
        if not ok or a[c][0] != b[c][0]:
            print(f"  disagree {c}: A={a[c]} B={b[c]}")
    kept = [c for c in cases if not a[c][4]]
    lifted = [c for c in kept if a[c][0]]
    rot = np.array([a[c][2] for c in lifted])
    slip = np.array([a[c][3] for c in lifted])
    print(f"run A: kept={len(kept)} lift_success={len(lifted)} stable={sum(a[c][1] for c in kept)}")
    if len(lifted):
        print("rotation deg among lifted, quantiles " + " ".join(f"q{q:g}={np.quantile(rot, q):.2f}" for q in QUANTILES))
        print("slip mm among lifted, quantiles " + " ".join(f"q{q:g}={np.quantile(slip, q):.2f}" for q in QUANTILES))
        edges = [0, 1, 2, 5, 10, 20, 45, 180]
        print("rotation histogram " + " ".join(f"[{lo},{hi}):{int(((rot >= lo) & (rot < hi)).sum())}"
                                               for lo, hi in zip(edges, edges[1:], strict=False)))
        edges = [0, 1, 2, 5, 10, 20, 50, 1000]
        print("slip histogram " + " ".join(f"[{lo},{hi}):{int(((slip >= lo) & (slip < hi)).sum())}"
                                           for lo, hi in zip(edges, edges[1:], strict=False)))
    if args.out:
        fields = ("lift", "stable", "rotation_deg", "slip_mm", "reason")
        with open(args.out, "w") as f:
            json.dump([{"object_id": c[0], "seed": c[1], "A": dict(zip(fields, a[c], strict=True)),
                        "B": dict(zip(fields, b[c], strict=True))} for c in cases], f, indent=1)
    print(f"stable_label_agreement={np.mean(same_stable):.3f}")


if __name__ == "__main__":
    main()
