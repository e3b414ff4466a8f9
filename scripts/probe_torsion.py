"""Measured turn threshold of a clamped bar against the friction-law prediction (docs/contact.md), and optionally
issue 32's screwdriver probe through the project's own episode API.

Rig (`agents.pad_contact.Clamp`): two gel pads squeeze a bar with F; its centre of mass lies d from the closing
axis. Prediction: it turns when m g d > 2 mu F r_eff, mu PhysX's average of 2.0 and 0.6 (the pull test's reading
beside it), r_eff
of a uniform-pressure disc of the print's radius (point contact, one anchor: the patch radius acts), of a uniform
20 mm line (a round bar, two anchors) or of the 20 x 6 / 20 x 20 mm face rectangle (two anchors: the patch radius
does not act).

    python scripts/probe_torsion.py                      # the rig table (seconds)
    python scripts/probe_torsion.py --episode            # + the screwdriver probe (minutes on a CPU)
    python scripts/probe_torsion.py --episode --patch-radius 0.1   # ... with ManiSkill's old pad radius
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np

from maniskill_tactile.agents import pad_contact as pc

G = 9.81


def rig_table(radius: float) -> None:
    print(f"pads' torsional patch radius {radius * 1000:.2f} mm; print disc a = {pc.GEL_CONTACT_RADIUS * 1000:.2f} mm")
    print("| contact | F (N) | m (kg) | mu (pull test) | r_eff pred (mm) | d* pred (mm) | d* measured (mm) | measured / pred |")
    print("|---|---|---|---|---|---|---|---|")
    cases = (("point", 0.006, pc.disc_moment_radius(pc.GEL_CONTACT_RADIUS)), ("edge", 0.006, pc.line_moment_radius(0.020)),
             ("face", 0.006, pc.rectangle_moment_radius(0.020, 0.006)),
             ("face", 0.020, pc.rectangle_moment_radius(0.020, 0.020)))
    for contact, height, r_eff in cases:
        for force in (1.0, 2.5, 5.0):
            mass = (0.02 if height < 0.01 else 0.04) * force  # the lever stays inside the 120 mm half bar
            c = pc.Clamp(force=force, mass=mass, contact=contact, height=height, patch_radius=radius)
            mu = pc.pull_friction(c)
            pred = 2 * c.friction() * force * r_eff / (c.mass * G)  # mu: the configured combine (1.3)
            d = pc.turn_threshold(c)
            name = f"{contact} 20x{height * 1000:.0f}" if contact == "face" else contact
            print(f"| {name} | {force:.1f} | {c.mass:.3f} | {mu:.3f} | {r_eff * 1000:.2f} | {pred * 1000:.1f} | "
                  f"{d * 1000:.1f} | {d / pred:.2f} |")


def screwdriver_probe(radius: float, forces, offsets, seed: int, scale: float, scene_config: dict) -> None:
    """Issue 32's probe: the flat-screwdriver stand-in, the analytic grasp moved along the handle by each offset,
    held at each pad force; rotation about the closing axis relative to the hand (capture -> after the lift)."""
    import torch
    from mani_skill.utils.structs.pose import Pose

    import maniskill_tactile  # noqa: F401  (registers the robot and the task)
    from maniskill_tactile.agents.panda_digit import PandaDigit
    from maniskill_tactile.envs.factory import make_env
    from maniskill_tactile.grasp.episode import (
        EpisodeConfig,
        HoldForce,
        execute_grasp,
        lift_and_label,
        plan_grasp,
        reset_episode,
    )
    from maniskill_tactile.grasp.planner import AnalyticPlanner

    for link in PandaDigit.urdf_config["link"].values():
        link.update(patch_radius=radius, min_patch_radius=radius)
    env = make_env("044_flat_screwdriver", scale, mesh_source="proxy", obs_mode="none", control_mode="pd_joint_pos",
                   tactile=dict(backend="raycast"), **(dict(sim_config=dict(scene_config=scene_config)) if scene_config else {}))
    base = env.unwrapped
    carried = {round(sh.get_min_patch_radius(), 6) for pad in base.agent.pad_links for body in pad._bodies
               for sh in body.get_collision_shapes()}
    print(f"screwdriver stand-in, seed {seed}, scale {scale}; the pads' patch radius in the env: {sorted(carried)} m; "
          f"scene config {scene_config or 'the task default'}")

    def hand_relative(obj_pose):
        tcp = base.agent.tcp.pose
        return (tcp.inv() * Pose.create(obj_pose)).to_transformation_matrix()[0, :3, :3].cpu().numpy()

    def attempt(force, offset):
        cfg = EpisodeConfig(hold_force_dist=HoldForce("fixed", low=force))
        cmd = reset_episode(env, [seed])
        g = plan_grasp(env, AnalyticPlanner(), None, [seed], cfg, cmd)
        along = torch.stack([-torch.sin(g.yaw), torch.cos(g.yaw), torch.zeros_like(g.yaw)], dim=1)
        g = replace(g, center=g.center + offset * along)
        ex = execute_grasp(env, g, cfg, cmd, seeds=[seed])
        r0 = hand_relative(ex.obj_pose)
        label = bool(lift_and_label(env, ex, cfg)[0])
        r1 = hand_relative(base.obj.pose.raw_pose)
        return np.degrees(np.arccos(np.clip((np.trace(r1 @ r0.T) - 1) / 2, -1, 1))), label

    first = attempt(forces[0], offsets[-2])  # replayed at the end, after every other attempt in this env
    print("| pad force | " + " | ".join(f"{o * 1000:.0f} mm" for o in offsets) + " |")
    print("|---|" + "---|" * len(offsets))
    for force in forces:
        cells = []
        for offset in offsets:
            turn, label = attempt(force, offset)
            cells.append(f"{turn:.1f}° {'✓' if label else '✗'}")
        print(f"| {force:.1f} N | " + " | ".join(cells) + " |")
    again = attempt(forces[0], offsets[-2])
    print(f"replay of {forces[0]:.1f} N at {offsets[-2] * 1000:.0f} mm: first {first[0]:.1f}° {first[1]}, after the "
          f"table {again[0]:.1f}° {again[1]}")
    env.close()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--patch-radius", type=float, default=pc.TORSION_RADIUS, help="pads' torsional patch radius, m")
    p.add_argument("--episode", action="store_true", help="also run the screwdriver probe (minutes)")
    p.add_argument("--no-rig", action="store_true", help="skip the rig table")
    p.add_argument("--forces", type=float, nargs="+", default=[1.0, 2.5])
    p.add_argument("--offsets", type=float, nargs="+", default=[0.0, 0.01, 0.02, 0.03, 0.04], help="m along the handle")
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--scene-config", type=json.loads, default={}, help='ManiSkill SceneConfig fields as JSON, e.g. '
                   '\'{"enable_enhanced_determinism": true}\'')
    p.add_argument("--scale", type=float, default=0.8)
    a = p.parse_args(argv)
    if not a.no_rig:
        rig_table(a.patch_radius)
    if a.episode:
        screwdriver_probe(a.patch_radius, a.forces, a.offsets, a.seed, a.scale, a.scene_config)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
