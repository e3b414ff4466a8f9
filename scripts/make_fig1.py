"""A picture like Fig. 1 of Chumbley et al. (2022): left tactile, right tactile and side camera for one grasp.

    .venv/bin/python scripts/make_fig1.py [--out docs/img/fig1.png] [--scene auto|task|probe] [--backend camera]

``task`` grasps with the scripted ``TactileGraspStability-v1`` episode; ``probe`` (the fallback of ``auto`` while
the task cannot be built) closes ``panda_digit`` under physics on a floating sphere or box in a minimal scene.
The bottom row shows the metric deformation maps behind the two tactile images.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np
import torch

from maniskill_tactile import keys

log = logging.getLogger("make_fig1")


def from_task(backend: str, seed: int) -> tuple[dict, str]:
    import gymnasium as gym

    import maniskill_tactile  # noqa: F401
    from maniskill_tactile.grasp import AnalyticPlanner
    from maniskill_tactile.grasp.episode import run_grasp_episode

    env = gym.make("TactileGraspStability-v1", num_envs=1, control_mode="pd_joint_pos", tactile=dict(backend=backend))
    result = run_grasp_episode(env, [seed], AnalyticPlanner())
    s = result.sample
    data = {
        keys.TACTILE_LEFT: (s[keys.TACTILE_LEFT_RGB][0], s[keys.TACTILE_LEFT_DEFORMATION][0]),
        keys.TACTILE_RIGHT: (s[keys.TACTILE_RIGHT_RGB][0], s[keys.TACTILE_RIGHT_DEFORMATION][0]),
        keys.SIDE_CAMERA: s[keys.SIDE_RGB][0],
        "forces": s[keys.PAD_FORCE][0],
    }
    env.close()
    return data, f"TactileGraspStability-v1, {s[keys.OBJECT_ID][0]}, label={int(result.label[0])}"


def from_probe(backend: str, shape: str, force: float = 4.0) -> tuple[dict, str]:
    from maniskill_tactile.tactile.config import TactileSensorConfig
    from maniskill_tactile.tactile.probe import GRASP_QPOS, TactileProbeEnv

    size = 0.02 if shape == "sphere" else (0.015, 0.015, 0.02)
    env = TactileProbeEnv(obs_mode="rgb", shape=shape, size=size, kinematic=False, render_mode=None,
                          control_mode="pd_joint_pos", tactile_cfg=TactileSensorConfig(backend=backend))
    env.reset(seed=0)
    agent, obj = env.agent, env.obj
    for body in obj._bodies:
        body.disable_gravity = True  # held mid-air: the picture is about the contact, not the lift
    center = (agent.pad_links[0].pose.p + agent.pad_links[1].pose.p) / 2
    obj.set_pose(type(obj.pose).create_from_pq(p=center, q=torch.tensor([[1.0, 0, 0, 0]])))
    # the gripper PD (stiffness 1e3 N/m) squeezes with ~force N when its target lies force/1e3 inside the object;
    # its action is normalised from [-0.01, 0.04] m to [-1, 1]
    half = size if shape == "sphere" else size[1]
    target = half - force / agent.gripper_stiffness
    close = torch.tensor(np.r_[GRASP_QPOS[:7], 2 * (target + 0.01) / 0.05 - 1], dtype=torch.float32)[None]
    for _ in range(40):
        obs = env.step(close)[0]
    forces = agent.pad_forces(obj)
    tactile = env.tactile.capture(forces, obj)
    data = {side: (tactile[side][keys.RGB][0].numpy(), tactile[side][keys.DEFORMATION][0].numpy())
            for side in keys.TACTILE_SENSORS}
    data[keys.SIDE_CAMERA] = obs["sensor_data"][keys.SIDE_CAMERA]["rgb"][0].numpy()
    data["forces"] = forces[0].numpy()
    env.close()
    return data, f"minimal scene, panda_digit squeezing a floating {shape}"


def draw(data: dict, title: str, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(9, 6.2))
    grid = fig.add_gridspec(2, 3, height_ratios=[1, 1])
    for col, side in enumerate(keys.TACTILE_SENSORS):
        rgb, deformation = data[side]
        ax = fig.add_subplot(grid[0, col])
        ax.imshow(rgb)
        ax.set_title(f"{side.replace('_', ' ')} ({data['forces'][col]:.1f} N)")
        ax.axis("off")
        ax = fig.add_subplot(grid[1, col])
        im = ax.imshow(np.asarray(deformation) * 1e3, cmap="magma", vmin=0)
        ax.set_title(f"deformation, {int((np.asarray(deformation) > 1e-4).sum())} px > 0.1 mm")
        ax.axis("off")
        fig.colorbar(im, ax=ax, fraction=0.046, label="mm")
    ax = fig.add_subplot(grid[:, 2])
    ax.imshow(data[keys.SIDE_CAMERA])
    ax.set_title("side camera")
    ax.axis("off")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    log.info("wrote %s", out)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("docs/img/fig1.png"))
    parser.add_argument("--scene", choices=("auto", "task", "probe"), default="auto")
    parser.add_argument("--backend", choices=("camera", "raycast"), default="camera")
    parser.add_argument("--shape", choices=("sphere", "box"), default="sphere")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    data = None
    if args.scene in ("auto", "task"):
        try:
            data, title = from_task(args.backend, args.seed)
        except Exception as exc:
            if args.scene == "task":
                raise
            log.warning("TactileGraspStability-v1 unavailable (%s: %s); using the minimal probe scene",
                        type(exc).__name__, exc)
    if data is None:
        data, title = from_probe(args.backend, args.shape)
    draw(data, title, args.out)


if __name__ == "__main__":
    main()
