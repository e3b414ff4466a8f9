"""How often each planner's first choice lifts, per object: the analytic planner vs GR-ConvNet variants.

    PYTHONPATH=$PWD .venv/bin/python scripts/bench_planners.py --attempts 8 \
        --objects 005_tomato_soup_can,008_pudding_box --planners analytic,grconv

Every planner sees the same scenes (episode seeds 0..attempts-1 per object, no perturbation) and runs the repo's
scripted episode (`run_grasp_episode`); a lift counts whatever the validity rule says (as in grasp selection).
GR-ConvNet gets the overhead camera's rendered RGB and depth (`RGBDPlanner` below: the planner interface passes
depth only, see docs/grconvnet.md for the wiring). Prints a markdown table per object and a JSON line at the end.
One sim process; one env per object.
"""

from __future__ import annotations

import argparse
import collections
import json
import logging
import time

import gymnasium as gym
import torch

import maniskill_tactile  # noqa: F401  (registers the task)
from maniskill_tactile import keys
from maniskill_tactile.grasp.episode import run_grasp_episode
from maniskill_tactile.grasp.grconvnet import GRConvNetPlanner
from maniskill_tactile.grasp.planner import AnalyticPlanner, GraspPlanner

WHITE, GREY = (255, 255, 255), (128, 128, 128)
CAMERA = dict(sheet_rgb=None, object_rgb=None)  # the sim camera's own colours
VARIANTS = {
    # the first prototype: native pixels, crop on the image centre, camera colours, raw mask, pixel height
    "proto": dict(CAMERA, pixel_size=None, centre_on_object=False, mask_erosion=0, level_quantile=None),
    # + crop centred on the object, zoomed to Cornell's pixel size, mask eroded
    "camera": dict(CAMERA, level_quantile=None),
    # + the table painted white (Cornell's objects lie on a white sheet) and the grasp level rule
    "sheet": dict(sheet_rgb=WHITE, object_rgb=None),
    # grey objects on a white sheet, the grasp height from the best pixel's surface alone
    "grey_pixel_z": dict(level_quantile=None, recentre=False, plateau=None),
    # grey objects on a white sheet (depth + mask only), the grasp level rule: the net's own argmax
    "grey_argmax": dict(recentre=False, plateau=None),
    # + the grasp moved to the middle of its closing line's run across the object; runs that do not fit rejected
    "grey_recentre": dict(plateau=None),
    # + ties on the flat quality map broken toward the silhouette's centroid, without recentring
    "grey_plateau": dict(recentre=False),
    # the planner's defaults: recentred, and ties broken toward the centroid
    "grey": dict(),
    # grey, with the grasp centre kept twice as far (~7 mm) from the silhouette's edge
    "grey_erode6": dict(mask_erosion=6, recentre=False, plateau=None),
}


class RGBDPlanner(GraspPlanner):
    """Feeds a GR-ConvNet planner the overhead camera's rendered RGB-D, whatever depth `plan_grasp` passes."""

    def __init__(self, env, planner: GRConvNetPlanner):
        self.env, self.planner = env.unwrapped, planner

    def plan(self, depth, intrinsic, cam2world):
        color, pos = self.env._render_cameras([keys.OVERHEAD_CAMERA], ["Color", "Position"])[keys.OVERHEAD_CAMERA]
        rgb = (color[..., :3].clamp(0, 1) * 255).round()
        return self.planner.plan(-pos[..., 2].float(), intrinsic, cam2world, rgb=rgb)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--objects", default="005_tomato_soup_can,008_pudding_box,036_wood_block,006_mustard_bottle")
    p.add_argument("--planners", default="analytic,proto,camera,sheet,grey", help="analytic and/or " + ",".join(VARIANTS))
    p.add_argument("--attempts", type=int, default=8, help="per object and planner")
    p.add_argument("--seed0", type=int, default=0, help="first episode seed")
    p.add_argument("--out", default=None, help="write the per-attempt results as JSON here")
    args = p.parse_args()
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.ERROR)
    from maniskill_tactile.objects import get_spec

    names = args.planners.split(",")
    bad = [n for n in names if n != "analytic" and n not in VARIANTS]
    if bad:
        raise SystemExit(f"--planners: unknown {bad}; choose from analytic, {', '.join(VARIANTS)}")
    nets = {n: GRConvNetPlanner(**VARIANTS[n]) for n in names if n != "analytic"}
    rows, records = [], []
    t0 = time.perf_counter()
    for oid in args.objects.split(","):
        scale = get_spec(oid).default_scale
        env = gym.make(
            "TactileGraspStability-v1", obs_mode="none", control_mode="pd_joint_pos",
            object_ids=[oid], object_scales=[scale],
        )
        planners = {n: AnalyticPlanner() if n == "analytic" else RGBDPlanner(env, nets[n]) for n in names}
        for name, planner in planners.items():
            outcome: collections.Counter = collections.Counter()
            for seed in range(args.seed0, args.seed0 + args.attempts):
                r = run_grasp_episode(env, [seed], planner)
                lifted, reason = bool(r.label[0]), r.reject_reason[0] or "kept"
                outcome["lifted"] += lifted
                outcome[reason] += 1
                g = r.sample[keys.GRASP][0].tolist()
                records.append(dict(object=oid, planner=name, seed=seed, lifted=lifted, reason=reason, grasp=g))
            rows.append((oid, scale, name, outcome))
            logging.getLogger("bench").error("%s %s %s (%.0f s)", oid, name, dict(outcome), time.perf_counter() - t0)
        env.close()
    print("| object | scale | planner | lifted | reasons (validity rule) |")
    print("|---|---|---|---|---|")
    for oid, scale, name, c in rows:
        reasons = {k: v for k, v in c.items() if k != "lifted"}
        print(f"| {oid} | {scale} | {name} | {c['lifted']}/{args.attempts} | {reasons} |")
    totals = {n: sum(c["lifted"] for _, _, m, c in rows if m == n) for n in names}
    n_obj = len(args.objects.split(","))
    print("totals: " + ", ".join(f"{n} {v}/{n_obj * args.attempts}" for n, v in totals.items()))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(records, f, indent=1)
    print(json.dumps(dict(totals=totals, attempts=n_obj * args.attempts, seconds=round(time.perf_counter() - t0))))


if __name__ == "__main__":
    main()
