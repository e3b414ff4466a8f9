"""The gel pads' contact material, and a two-pad clamp rig that measures what it does (pull and slip tests).

PhysX resists a turn about a contact's normal in two ways (PhysX 5 ``PxShape::setTorsionalPatchRadius`` docs): a
friction patch whose contact points are spread (a face contact: measured, even a 20 x 2 mm one) gets two friction
anchors, whose tangential friction makes the moment; a patch with one anchor (a point contact) turns freely unless
one of its shapes carries a torsional patch radius, which adds a torsional friction limited by the larger of the
two shapes' ``max(minTorsionalPatchRadius, sqrt(torsionalPatchRadius * penetration))`` ("only active if the
friction patch has a single anchor point", TGS solver only).

ManiSkill's Panda gives its fingers ``patch_radius = min_patch_radius = 0.1 m``: every one-anchor contact resisted
a turn as a ~100 mm disc would, so a point contact was locked against rotation while a face or a round bar's line
(two anchors) turned. A DIGIT gel's contact is a print of ~120 mm^2 (the flat-screwdriver handle's prints: 115-124 mm^2
at 1-2.5 N), an equivalent disc of radius ``a = sqrt(A / pi) = 6.2 mm``, whose friction moment under uniform
pressure is ``(2/3) mu N a``. PhysX's one-anchor moment, measured with the `Clamp` rig below, is ``0.51-0.54 mu N r``
per contact (F 1-5 N, r 4-8 mm; the shapes' larger radius counts), not the ``mu N r`` its docs suggest, so the pads
carry ``r = (2/3) a / 0.5 = 8.2 mm`` (`TORSION_RADIUS`). Both PhysX values are set to it: the penetration term
``sqrt(r * penetration)`` stays below ``r`` for any penetration under ``r`` (the pads sink < 0.1 mm). Face and line
contacts (two anchors) do not use it: their moment comes from the anchors (a 20 x 6 mm face: 5.9-6.7 mm x mu N, a
uniform rectangle's is 5.4 mm). docs/contact.md has the measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

GEL_FRICTION = 2.0
"""static = dynamic friction of the gel material (ManiSkill's Panda finger material); PhysX combines it with the
object's by averaging (``PxCombineMode::eAVERAGE``, its default): 1.3 against the catalog's 0.6"""
GEL_PRINT_AREA = 120e-6
"""m^2: a DIGIT gel's typical print of a grasped handle (115-124 mm^2 at 1-2.5 N, issue 32's probe)"""
GEL_CONTACT_RADIUS = math.sqrt(GEL_PRINT_AREA / math.pi)
"""m: the radius of the disc of that area (6.2 mm)"""
PHYSX_TORSION_SHARE = 0.5
"""PhysX's one-anchor torsional friction moment over mu N r (measured 0.51-0.54, docs/contact.md)"""
TORSION_RADIUS = 2.0 / 3.0 * GEL_CONTACT_RADIUS / PHYSX_TORSION_SHARE
"""m: the pads' torsional patch radius: PhysX then resists a one-anchor turn with ~(2/3) mu N a, the moment of a
uniform-pressure disc of the print's radius a (8.2 mm)"""
PAD_MATERIAL = dict(material="gripper", patch_radius=TORSION_RADIUS, min_patch_radius=TORSION_RADIUS)
"""per-link URDF config of a gel-padded finger (ManiSkill ``urdf_config`` ``link`` entry)"""
GRIPPER_MATERIALS = dict(gripper=dict(static_friction=GEL_FRICTION, dynamic_friction=GEL_FRICTION, restitution=0.0))
"""the ``urdf_config`` ``_materials`` entry that names ``PAD_MATERIAL``'s material"""


def combined_friction(a: float, b: float) -> float:
    """PhysX's default friction combine rule (``eAVERAGE``)."""
    return 0.5 * (a + b)


def disc_moment_radius(a: float) -> float:
    """m: ``r_eff`` of a uniform-pressure disc of radius ``a``: its friction moment is ``mu N r_eff``, 2a/3."""
    return 2.0 * a / 3.0


def line_moment_radius(length: float) -> float:
    """m: ``r_eff`` of a uniform line load of ``length`` (mean distance from its middle), length / 4."""
    return length / 4


def rectangle_moment_radius(w: float, h: float, n: int = 400) -> float:
    """m: ``r_eff`` (mean distance from the centre) of a uniform-pressure w x h rectangle: friction moment
    ``mu N r_eff`` (midpoint rule on an n x n grid)."""
    x = (np.arange(n) + 0.5) / n - 0.5
    gx, gy = np.meshgrid(x * w, x * h)
    return float(np.hypot(gx, gy).mean())


# ------------------------------------------------------------------------------------------------ the clamp rig
@dataclass(frozen=True)
class Clamp:
    """Two gel pads (the robot's 20 x 26.7 mm DIGIT face, its material and patch radii) squeezing a bar.

    The left pad is fixed; the right pad slides along the closing axis (world y) only and is pushed with a
    constant ``force``, like a force-controlled finger. The bar (``length`` along x, ``width`` between the pads,
    ``height`` along z, the catalog's friction) is clamped at its middle; its centre of mass sits ``lever`` m
    along x from the clamp's axis. Nothing else touches it. The solver settings are ManiSkill's
    ``SceneConfig`` defaults (the task's) unless a function is given others as ``scene_config``."""

    force: float = 2.5  # N pressing each pad
    lever: float = 0.0  # m, centre of mass from the closing axis, along the bar
    mass: float = 0.05  # kg
    length: float = 0.24
    width: float = 0.02
    height: float = 0.006  # 20 x 6 mm = 120 mm^2 of face contact: a typical print's area
    bar_friction: float = 0.6
    bar_patch_radius: float = 0.0  # m, the bar's own torsional patch radius (objects carry none)
    contact: str = "face"  # "face": the bar's side faces touch the pads; "point": a 3 mm ball on each side does;
    # "edge": a round bar (a capsule of diameter ``width``) touches each pad along a line across its width
    patch_radius: float = TORSION_RADIUS
    gel_friction: float = GEL_FRICTION
    pad_width: float = 0.020
    pad_height: float = 0.080 / 3
    sim_freq: int = 100
    contact_offset: float = 0.001  # the task's grip_contact_offset for robot and object shapes

    def friction(self) -> float:
        """mu between gel and bar (PhysX's combine rule)."""
        return combined_friction(self.gel_friction, self.bar_friction)



NUB_RADIUS = 0.003  # m, the balls of a point-contact bar


def _scene(sim_freq: int, **scene_config):
    import sapien
    import sapien.physx as physx
    from mani_skill.utils.structs.types import SceneConfig

    cfg = SceneConfig(**scene_config)  # the task's defaults (ManiSkill's), as BaseEnv applies them
    physx.set_scene_config(gravity=np.zeros(3), bounce_threshold=cfg.bounce_threshold, enable_pcm=cfg.enable_pcm,
                           enable_tgs=cfg.enable_tgs, enable_ccd=cfg.enable_ccd,
                           enable_enhanced_determinism=cfg.enable_enhanced_determinism,
                           enable_friction_every_iteration=cfg.enable_friction_every_iteration)
    physx.set_body_config(solver_position_iterations=cfg.solver_position_iterations,
                          solver_velocity_iterations=cfg.solver_velocity_iterations, sleep_threshold=cfg.sleep_threshold)
    scene = sapien.Scene([physx.PhysxCpuSystem()])
    scene.set_timestep(1.0 / sim_freq)
    return scene


def _build(c: Clamp, **scene_config):
    """(scene, the sliding pad's body, the bar's body) at rest, the pads just touching the bar."""
    import sapien
    import sapien.physx as physx

    scene = _scene(c.sim_freq, **scene_config)
    gel = physx.PhysxMaterial(c.gel_friction, c.gel_friction, 0.0)
    half_pad = (c.pad_width / 2, 0.0025, c.pad_height / 2)
    pads = []
    for side in (-1, 1):
        b = scene.create_actor_builder()
        b.add_box_collision(half_size=half_pad, material=gel, patch_radius=c.patch_radius,
                            min_patch_radius=c.patch_radius)
        b.set_physx_body_type("static" if side < 0 else "dynamic")
        pad = b.build(name=f"pad{side:+d}")
        pad.set_pose(sapien.Pose([0.0, side * (c.width / 2 + half_pad[1]), 0.0]))
        pads.append(pad)
    b = scene.create_actor_builder()
    bar_material = physx.PhysxMaterial(c.bar_friction, c.bar_friction, 0.0)
    if c.contact == "point":  # a narrower bar, touching each pad with one ball only
        b.add_box_collision(half_size=(c.length / 2, c.width / 2 - NUB_RADIUS, c.height / 2), material=bar_material)
        for side in (-1, 1):
            b.add_sphere_collision(sapien.Pose([0.0, side * (c.width / 2 - NUB_RADIUS), 0.0]), NUB_RADIUS,
                                   material=bar_material, patch_radius=c.bar_patch_radius,
                                   min_patch_radius=c.bar_patch_radius)
    elif c.contact == "edge":
        b.add_capsule_collision(radius=c.width / 2, half_length=c.length / 2, material=bar_material)
    elif c.contact == "face":
        b.add_box_collision(half_size=(c.length / 2, c.width / 2, c.height / 2), material=bar_material)
    else:
        raise ValueError(f"Clamp.contact must be 'face', 'edge' or 'point', got {c.contact!r}")
    bar = b.build(name="bar")
    body = bar.find_component_by_type(physx.PhysxRigidDynamicComponent)
    body.set_mass(c.mass)
    body.set_cmass_local_pose(sapien.Pose([c.lever, 0.0, 0.0]))
    inertia = c.mass / 12 * np.array([c.width**2 + c.height**2, c.length**2 + c.height**2, c.length**2 + c.width**2])
    body.set_inertia(inertia)
    right = pads[1].find_component_by_type(physx.PhysxRigidDynamicComponent)
    right.set_mass(0.01)  # the robot's pad mass (digit_urdf.PAD_MASS); a 1 kg pad makes the pull test erratic
    right.set_locked_motion_axes([True, False, True, True, True, True])  # slides along y only
    for actor in (*pads, bar):
        for comp in actor.components:
            if isinstance(comp, physx.PhysxRigidBaseComponent):
                for shape in comp.collision_shapes:
                    shape.set_contact_offset(c.contact_offset)
                    shape.set_rest_offset(0.0)
    return scene, right, body


def _run(c: Clamp, load, seconds: float, settle: float = 0.2, **scene_config):
    """Clamp the bar, then apply ``load(t) -> (force [3], torque [3])`` on it (world, at its centre of mass) for
    ``seconds``; [steps, 7] bar poses (p, wxyz) after each step of the load."""
    scene, right, bar = _build(c, **scene_config)
    squeeze = np.array([0.0, -c.force, 0.0])
    n_settle, n = int(round(settle * c.sim_freq)), int(round(seconds * c.sim_freq))
    poses = []
    for i in range(n_settle + n):
        right.add_force_torque(squeeze, np.zeros(3))
        if i >= n_settle:
            f, tau = load((i - n_settle) / c.sim_freq)
            bar.add_force_torque(np.asarray(f, dtype=np.float64), np.asarray(tau, dtype=np.float64))
        scene.step()
        if i >= n_settle:
            p = bar.entity_pose
            poses.append(np.concatenate([p.p, p.q]))
    return np.array(poses)


def _turn_deg(poses: np.ndarray) -> np.ndarray:
    """[steps] rotation (deg) of the bar about the closing axis (world y) from its first pose."""
    w, x, y, z = poses[:, 3:].T
    pitch = np.arctan2(2 * (w * y - z * x), 1 - 2 * (y * y + x * x))
    return np.degrees(np.abs(pitch - pitch[0]))


def weight_turn(c: Clamp, hold: float = 1.0, ramp: float = 0.3, **scene_config) -> float:
    """deg the bar turns about the closing axis while its weight (m g at its centre of mass, ramped in over
    ``ramp`` s, then held ``hold`` s) pulls at lever ``c.lever``. The rig's scene has no gravity: the weight is
    applied as the force m g at the bar's centre of mass, so its moment about the clamp is m g d."""
    weight = c.mass * 9.81

    def load(t):
        s = min(1.0, t / ramp)
        # the force at the (offset) centre of mass: add_force_torque acts there
        return (0.0, 0.0, -weight * s), (0.0, 0.0, 0.0)

    return float(_turn_deg(_run(c, load, ramp + hold, **scene_config))[-1])


def turn_threshold(c: Clamp, hold: float = 1.0, turned: float = 20.0, **scene_config) -> float:
    """m: the smallest lever (bisection over [0, length / 2]) at which the bar turns more than ``turned`` deg
    under its weight in ``hold`` s; ``length / 2`` when it never does. 20 deg: well above the solver's creep of a
    one-anchor contact below its limit (~0.1 deg/s per mm of lever at 0.05 kg), well below a break-away's turn."""
    lo, hi = 0.0, c.length / 2
    if weight_turn(replace(c, lever=hi), hold, **scene_config) <= turned:
        return hi
    for _ in range(9):
        mid = 0.5 * (lo + hi)
        if weight_turn(replace(c, lever=mid), hold, **scene_config) > turned:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def pull_friction(c: Clamp, rate: float = 0.5, slid: float = 0.002, **scene_config) -> float:
    """mu measured by a pull test: a force along the pads' plane (x, through the centre of mass, no weight) grows
    by ``rate`` x the expected sliding friction 2 mu F per second; the force when the bar has slid ``slid`` m, over
    the clamp's total normal force 2F. (Slower pulls read ~3 % lower: the solver lets a held bar creep.)"""
    per_s = rate * 2 * c.force * c.friction()
    poses = _run(c, lambda t: ((per_s * t, 0.0, 0.0), (0.0, 0.0, 0.0)), 2.0 / rate, **scene_config)
    moved = np.nonzero(poses[:, 0] - poses[0, 0] > slid)[0]
    if not len(moved):
        return float("inf")
    return per_s * (moved[0] / c.sim_freq) / (2 * c.force)
