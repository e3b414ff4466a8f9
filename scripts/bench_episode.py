"""Benchmark the grasp episode in one CPU process: attempts/s, kept samples/s, time per phase.

    .venv/bin/python scripts/bench_episode.py --attempts 30 --objects 005_tomato_soup_can,008_pudding_box

Rendering happens only at planning (overhead depth) and at the one capture per attempt (side camera + tactile).
The first attempt per env (shader compilation, mesh processing) is excluded as warm-up. Last line:
``seconds_per_attempt=<x>``.

``--no-stable-hold``: the attempt without the hold at the top for the pose-stable label (``stable_hold_time=0``).
``--compare-hold``: every seed twice, back to back in the same env, without and then with that hold; the last lines
are ``seconds_per_attempt_without_hold=<x>``, ``seconds_per_attempt=<y>`` (with it) and ``hold_cost=<y/x - 1>``.
"""

from __future__ import annotations

import argparse
import collections
import logging
import os
import time

import numpy as np
import torch
from tqdm import tqdm

from maniskill_tactile.envs.factory import make_env
from maniskill_tactile.grasp.episode import PHASES, EpisodeConfig, run_grasp_episode
from maniskill_tactile.grasp.planner import AnalyticPlanner, GraspPerturbation


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--objects",
        default="005_tomato_soup_can,008_pudding_box,036_wood_block",
        help="comma-separated catalog ids, or 'all' for the 24 catalog objects (20 known + 4 unknown)",
    )
    p.add_argument("--per-object", action="store_true", help="print a kept / success table per object")
    p.add_argument("--scale", type=float, default=None, help="default: each object's catalog default_scale")
    p.add_argument("--attempts", type=int, default=20, help="per object, after one warm-up attempt")
    p.add_argument("--tactile-backend", default="raycast", choices=["raycast", "camera"])
    p.add_argument("--no-perturbation", action="store_true")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads (1 = one core)")
    hold = p.add_mutually_exclusive_group()
    hold.add_argument("--no-stable-hold", action="store_true", help="no hold at the top (stable_hold_time=0)")
    hold.add_argument("--compare-hold", action="store_true", help="each seed without, then with the hold")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    logging.basicConfig(level=logging.WARNING)
    from maniskill_tactile.objects import get_spec

    planner = AnalyticPlanner()
    pert = None if args.no_perturbation else GraspPerturbation()
    phase = collections.defaultdict(float)
    reasons: collections.Counter = collections.Counter()
    kept = successes = total = 0
    wall = wall_without = 0.0
    with_hold = EpisodeConfig(stable_hold_time=0.0) if args.no_stable_hold else EpisodeConfig()
    without_hold = EpisodeConfig(stable_hold_time=0.0)
    from maniskill_tactile.objects.catalog import object_ids

    ids = object_ids() if args.objects == "all" else args.objects.split(",")
    table = []
    for oid in ids:
        scale = args.scale or get_spec(oid).default_scale
        obj_reasons: collections.Counter = collections.Counter()
        # the factory the collection uses: the scripted episode's settings (lift_start="marked", sparse reward)
        env = make_env(oid, scale, obs_mode="none", control_mode="pd_joint_pos",
                       tactile=dict(backend=args.tactile_backend))
        run_grasp_episode(env, [10**6], planner, pert, with_hold)  # warm-up
        for seed in tqdm(range(args.attempts), desc=oid, leave=False):
            if args.compare_hold:
                t = time.perf_counter()
                run_grasp_episode(env, [seed], planner, pert, without_hold)
                wall_without += time.perf_counter() - t
            t = time.perf_counter()
            r = run_grasp_episode(env, [seed], planner, pert, with_hold)
            wall += time.perf_counter() - t
            total += 1
            for k, v in r.timings.items():
                phase[k] += v
            reasons[r.reject_reason[0] or "kept"] += 1
            obj_reasons[r.reject_reason[0] or "kept"] += 1
            if not r.reject_reason[0]:
                kept += 1
                successes += int(r.label[0])
                obj_reasons["success"] += int(r.label[0])
        env.close()
        table.append((oid, scale, obj_reasons))
    if args.per_object:
        print("| object | scale | kept | success of kept | rejections |")
        print("|---|---|---|---|---|")
        for oid, scale, c in table:
            k = c["kept"]
            rej = {r: n for r, n in c.items() if r not in ("kept", "success")}
            share = f"{c['success'] / k:.2f}" if k else "–"
            print(f"| {oid} | {scale} | {k}/{args.attempts} | {share} | {rej} |")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"objects={','.join(ids)} tactile_backend={args.tactile_backend} perturbation={pert is not None} "
          f"stable_hold_time={with_hold.stable_hold_time}s")
    print(f"cpu_count={os.cpu_count()} load_avg_1min={load:.2f} torch_threads={torch.get_num_threads()}")
    print(
        f"attempts={total} kept={kept} success_among_kept={successes / max(kept, 1):.2f} outcomes={dict(reasons)}"
    )
    print(f"attempts_per_s={total / wall:.2f} kept_samples_per_s={kept / wall:.2f}")
    print("per-attempt seconds by phase: " + " ".join(f"{k}={phase[k] / total:.3f}" for k in PHASES))
    print(f"other={max(0.0, wall - sum(phase.values())) / total:.3f}")
    if args.compare_hold:
        print(f"seconds_per_attempt_without_hold={wall_without / total:.3f}")
    print(f"seconds_per_attempt={wall / total:.3f}")
    if args.compare_hold:
        print(f"hold_cost={wall / wall_without - 1:+.3f}")


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
