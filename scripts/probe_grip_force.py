"""What grip force does the episode actually reach, and where does the squeeze go? Measure it in the simulator.

    PYTHONPATH=$PWD .venv/bin/python scripts/probe_grip_force.py trace --object 036_wood_block --force 10 --seeds 3000
    PYTHONPATH=$PWD .venv/bin/python scripts/probe_grip_force.py table --objects 031_spoon,036_wood_block \\
        --forces 2.5,5,10,20 --seeds 3000-3007

``trace`` prints one line per control step of an attempt: the finger joint positions and drive targets, the pad
normal forces, every body the object touches with the force it gets from it, and the object's height. ``table``
runs whole attempts (analytic planner + the collection's default perturbation) at several fixed hold forces and
prints kept / lifted counts with the commanded and measured pad forces. One simulator process, one env at a time.
"""

from __future__ import annotations

import argparse
import collections
import logging

import gymnasium as gym
import numpy as np
import torch

import maniskill_tactile  # noqa: F401  (registers the task)
from maniskill_tactile import keys
from maniskill_tactile.grasp.episode import EpisodeConfig, HoldForce, run_grasp_episode
from maniskill_tactile.grasp.planner import AnalyticPlanner, GraspPerturbation
from maniskill_tactile.objects import get_spec


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def episode_config(force: float, servo: str) -> EpisodeConfig:
    """``servo="weaker"``: the earlier hold (weaker pad, fixed 0.15 s); ``"squeeze"``: HoldForce (pads' mean)."""
    if servo == "weaker":
        return EpisodeConfig(hold_force=force)
    return EpisodeConfig(hold_force_dist=HoldForce("fixed", force))


def make_env(object_id: str, scale: float | None):
    if ":" in object_id:  # a primitive ("box:60x30x60@0.1"): sizes as given
        scale = 1.0
    return gym.make(
        "TactileGraspStability-v1",
        obs_mode="none",
        control_mode="pd_joint_pos",
        object_ids=[object_id],
        object_scales=[scale or get_spec(object_id).default_scale],
        tactile=dict(backend="raycast"),
    )


def object_contacts(base) -> dict[str, np.ndarray]:
    """Force (N, world) that each body in contact exerts on the object, summed over its contact points (CPU)."""
    px = base.scene.px
    obj = base.obj._bodies[0].entity
    out: dict[str, np.ndarray] = collections.defaultdict(lambda: np.zeros(3))
    for c in px.get_contacts():
        e0, e1 = c.bodies[0].entity, c.bodies[1].entity
        if obj not in (e0, e1):
            continue
        other, sign = (e1, 1.0) if e0 == obj else (e0, -1.0)  # impulse acts on bodies[0]
        out[other.name] += sign * np.sum([p.impulse for p in c.points], axis=0) / px.timestep
    return dict(out)


def trace(args) -> None:
    env = make_env(args.object, args.scale)
    base = env.unwrapped
    robot = base.agent.robot
    cfg = episode_config(args.force, args.servo)
    rows = []
    inner_step = base.step

    def step(action):
        out = inner_step(action)
        q = robot.get_qpos()[0, -2:].numpy()
        tgt = robot.get_drive_targets()[0, -2:].numpy()
        qf = robot.get_qf()[0, -2:].numpy()
        forces = base.pad_forces()[0].numpy()
        contacts = object_contacts(base)
        rows.append((q, tgt, qf, forces, contacts, float(base.obj.pose.p[0, 2])))
        return out

    base.step = step
    for seed in _seeds(args.seeds):
        rows.clear()
        r = run_grasp_episode(env, [seed], AnalyticPlanner(), GraspPerturbation(), cfg)
        print(f"== {args.object} seed={seed} hold_force={args.force} servo={args.servo} reason={r.reject_reason[0]!r} "
              f"label={int(r.label[0])} capture pad_force={np.round(r.sample[keys.PAD_FORCE][0], 2).tolist()} "
              f"width={float(r.sample[keys.GRIPPER_WIDTH][0]):.4f} mass={float(base.object_masses[0]):.3f}")
        for i, (q, tgt, qf, f, contacts, z) in enumerate(rows):
            if i < args.skip:
                continue
            cs = " ".join(f"{k.replace('panda_', '')}={np.round(v, 1).tolist()}" for k, v in sorted(contacts.items()))
            print(f"{i:3d} q={np.round(q * 1e3, 2).tolist()}mm tgt={np.round(tgt * 1e3, 2).tolist()}mm "
                  f"qf={np.round(qf, 1).tolist()} pads={np.round(f, 2).tolist()} z={z:.4f} | {cs}")
    env.close()


def table(args) -> None:
    seeds = _seeds(args.seeds)
    forces = [float(f) for f in args.forces.split(",")]
    print(f"seeds={seeds[0]}-{seeds[-1]} servo={args.servo} perturbation=GraspPerturbation() planner=AnalyticPlanner()")
    print("object | scale | mass kg | hold N | kept | lifted of kept | lifted of all | median pad N (min, max) at capture"
          " | kept with the palm/finger body on the object at capture | outcomes")
    for oid in args.objects.split(","):
        env = make_env(oid, args.scale)
        base = env.unwrapped
        scale = base.sub_scales[0]
        capture, palm = base.capture_sample, []

        def capture_and_look(capture=capture, palm=palm, base=base):
            # robot links other than the pads pressing on the object (> 1 N) when the sample is taken
            palm.append(any(np.linalg.norm(v) > 1.0 for k, v in object_contacts(base).items()
                            if "panda" in k and not k.endswith("_pad")))
            return capture()

        base.capture_sample = capture_and_look
        for f in forces:
            cfg = episode_config(f, args.servo)
            kept = lifted = lifted_all = palm_kept = 0
            pads = []
            reasons = collections.Counter()
            for seed in seeds:
                r = run_grasp_episode(env, [seed], AnalyticPlanner(), GraspPerturbation(), cfg)
                reasons[r.reject_reason[0] or "kept"] += 1
                lifted_all += int(r.label[0])
                if not r.reject_reason[0]:
                    kept += 1
                    palm_kept += int(palm[-1])
                    lifted += int(r.label[0])
                    pads.append(r.sample[keys.PAD_FORCE][0])
            p = np.array(pads) if pads else np.full((1, 2), np.nan)
            med = f"{np.median(p.min(1)):.1f}, {np.median(p.max(1)):.1f}"
            print(f"{oid} | {scale} | {float(base.object_masses[0]):.3f} | {f:g} | {kept}/{len(seeds)} | "
                  f"{lifted}/{kept} | {lifted_all}/{len(seeds)} | {med} | {palm_kept}/{kept} | {dict(reasons)}", flush=True)
        env.close()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("trace", help="one line per control step of an attempt")
    t.add_argument("--object", default="036_wood_block")
    t.add_argument("--force", type=float, default=10.0)
    t.add_argument("--seeds", default="3000")
    t.add_argument("--skip", type=int, default=0, help="control steps not printed at the start")
    t.add_argument("--scale", type=float, default=None)
    t.set_defaults(fn=trace)
    b = sub.add_parser("table", help="kept / lifted counts at fixed hold forces")
    b.add_argument("--objects", default="031_spoon,004_sugar_box,006_mustard_bottle,036_wood_block,021_bleach_cleanser")
    b.add_argument("--forces", default="2.5,5,10,20")
    b.add_argument("--seeds", default="3000-3007")
    b.add_argument("--scale", type=float, default=None)
    b.set_defaults(fn=table)
    for q in (t, b):
        q.add_argument("--servo", default="squeeze", choices=["squeeze", "weaker"],
                       help="squeeze: HoldForce('fixed', F), the pads' mean; weaker: EpisodeConfig(hold_force=F), the old hold")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.WARNING)
    args.fn(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
