"""The gel pads' contact against the analytic friction laws (issue 32, item 3): a pull test gives the combined
friction coefficient, and a slip test gives the lever at which a clamped bar turns under its own weight.

The rig is `agents.pad_contact.Clamp`: two pads with the robot's gel face (20 x 26.7 mm), material and torsional
patch radius, the task's contact offset and ManiSkill's solver settings, squeezing a bar with a constant force F.
A bar of mass m whose centre of mass lies d from the closing axis turns when m g d exceeds the friction moment of
both pads, 2 mu F r_eff (r_eff: the pad's moment per mu N; a uniform-pressure disc of radius a has r_eff = 2a/3).
"""

from dataclasses import replace

import pytest

from maniskill_tactile.agents import pad_contact as pc

pytestmark = pytest.mark.sim

G = 9.81


def predicted_lever(c: pc.Clamp, r_eff: float) -> float:
    """m: the lever at which m g d equals the two pads' friction moment 2 mu F r_eff."""
    return 2 * c.friction() * c.force * r_eff / (c.mass * G)


def turns(c: pc.Clamp, lever: float) -> bool:
    return pc.weight_turn(replace(c, lever=lever)) > 20.0


def test_patch_radius_reproduces_the_prints_disc():
    a = pc.GEL_CONTACT_RADIUS
    assert a == pytest.approx(6.18e-3, abs=0.05e-3)  # sqrt(120 mm^2 / pi)
    assert pc.PAD_MATERIAL["patch_radius"] == pc.PAD_MATERIAL["min_patch_radius"] == pc.TORSION_RADIUS
    assert pc.PHYSX_TORSION_SHARE * pc.TORSION_RADIUS == pytest.approx(pc.disc_moment_radius(a))
    assert pc.rectangle_moment_radius(0.02, 0.02) == pytest.approx(0.3826 * 0.02, rel=1e-3)  # a square's mean radius


@pytest.mark.parametrize("force", [1.0, 2.5, 5.0])
def test_pull_test_gives_physx_average_of_the_two_frictions(force):
    c = pc.Clamp(force=force)
    assert c.friction() == pytest.approx(1.3)  # (2.0 gel + 0.6 catalog) / 2
    assert pc.pull_friction(c) == pytest.approx(c.friction(), rel=0.06)


@pytest.mark.parametrize("force", [1.0, 2.5, 5.0])
def test_point_contact_turns_at_the_prints_friction_moment(force):
    # one ball per pad: one friction anchor, so only the torsional patch radius resists the turn; the weight
    # (0.2 N/N of squeeze) stays far below the pads' 2 mu F of sliding friction
    c = pc.Clamp(force=force, mass=0.02 * force, contact="point")
    d = predicted_lever(c, pc.disc_moment_radius(pc.GEL_CONTACT_RADIUS))
    assert 0.7 * d > 0.005 and 1.3 * d < c.length / 2
    assert not turns(c, 0.7 * d)
    assert turns(c, 1.3 * d)


def test_point_contact_without_a_patch_radius_spins_freely():
    c = pc.Clamp(mass=0.05, contact="point", patch_radius=0.0)
    assert pc.weight_turn(replace(c, lever=0.005)) > 20.0


def test_maniskills_old_radius_locked_point_contacts():
    # the radius the pads carried before: a point contact at a 100 mm lever did not turn
    c = pc.Clamp(mass=0.05, contact="point", patch_radius=0.1)
    assert not turns(c, 0.1)


def test_face_contact_turns_near_a_uniform_rectangles_moment():
    # a 20 x 6 mm face (120 mm^2, a typical print): two friction anchors, the patch radius does not count; PhysX's
    # anchors resist 1.1-1.25 x a uniform-pressure rectangle's moment, so the bracket is 0.7 / 1.5
    c = pc.Clamp(mass=0.05, contact="face", height=0.006)
    d = predicted_lever(c, pc.rectangle_moment_radius(0.020, 0.006))
    assert not turns(c, 0.7 * d)
    assert turns(c, 1.5 * d)
    assert pc.turn_threshold(c) == pytest.approx(pc.turn_threshold(replace(c, patch_radius=0.1)))


# ------------------------------------------------------------------------------------------------ on the robot
# A 160 x 20 x 20 mm bar gripped across its middle by the analytic planner at a fixed 2.5 N (HoldForce servo): each
# pad meets a 20 x 20 mm face (two friction anchors). The mass and, once held, the centre of mass are set on the
# bar's body, so one env serves every case.
BAR = "box:160x20x20@0.2"
HOLD = 2.5


@pytest.fixture(scope="module")
def bar_env(make_task_env):
    env = make_task_env(BAR)
    yield env
    env.close()


def _hold_and_lift(env, mass: float, lever: float = 0.0) -> tuple[float, float, bool]:
    """(deg turned about the closing axis relative to the hand, m the bar rose, lifted) for one grasp at HOLD N."""
    import numpy as np
    import sapien
    from mani_skill.utils.structs.pose import Pose

    from maniskill_tactile.grasp.episode import (
        EpisodeConfig,
        HoldForce,
        execute_grasp,
        lift_and_label,
        plan_grasp,
        reset_episode,
    )
    from maniskill_tactile.grasp.planner import AnalyticPlanner

    base = env.unwrapped
    body = base.obj._bodies[0]
    cfg = EpisodeConfig(hold_force_dist=HoldForce("fixed", low=HOLD))
    cmd = reset_episode(env, [1])
    body.set_mass(mass)
    body.set_cmass_local_pose(sapien.Pose())
    g = plan_grasp(env, AnalyticPlanner(), None, [1], cfg, cmd)
    ex = execute_grasp(env, g, cfg, cmd, seeds=[1])
    yaw = float(g.yaw[0])
    along = np.array([-np.sin(yaw), np.cos(yaw), 0.0])  # the bar's long axis, across the closing direction
    rot = base.obj.pose.to_transformation_matrix()[0, :3, :3].cpu().numpy()
    body.set_cmass_local_pose(sapien.Pose(rot.T @ along * lever))  # held: its centre of mass moves lever along it

    def in_hand(raw_pose):
        return (base.agent.tcp.pose.inv() * Pose.create(raw_pose)).to_transformation_matrix()[0, :3, :3].cpu().numpy()

    r0, z0 = in_hand(ex.obj_pose), float(ex.obj_pose[0, 2])
    lift_and_label(env, ex, cfg)
    r1 = in_hand(base.obj.pose.raw_pose)
    turn = float(np.degrees(np.arccos(np.clip((np.trace(r1 @ r0.T) - 1) / 2, -1, 1))))
    rise = float(base.obj.pose.p[0, 2]) - z0
    body.set_cmass_local_pose(sapien.Pose())
    return turn, rise, rise > 0.8 * EpisodeConfig().lift_height


def test_the_robots_pads_carry_the_gel_patch_radius(bar_env):
    pads = bar_env.unwrapped.agent.pad_links
    shapes = [sh for pad in pads for body in pad._bodies for sh in body.get_collision_shapes()]
    assert shapes
    for sh in shapes:
        assert sh.get_patch_radius() == pytest.approx(pc.TORSION_RADIUS)
        assert sh.get_min_patch_radius() == pytest.approx(pc.TORSION_RADIUS)
        assert sh.get_physical_material().static_friction == pytest.approx(pc.GEL_FRICTION)


def test_robot_pull_test_lifts_below_and_drops_above_the_friction_limit(bar_env):
    # the lift pulls the bar along the pads' plane: it stays in the hand while m g < 2 mu F, but the lift's start
    # accelerates it too (this bar: slid 13 mm at 0.7 x, dropped at 0.9 x; a 60 x 30 x 60 box: held at 0.98 x,
    # dropped at 1.28 x), hence 0.5 / 1.5
    mu = pc.combined_friction(pc.GEL_FRICTION, 0.6)
    limit = 2 * mu * HOLD / G  # kg
    assert _hold_and_lift(bar_env, 0.5 * limit)[2]
    assert not _hold_and_lift(bar_env, 1.5 * limit)[2]


def test_robot_slip_test_turns_near_the_faces_friction_moment(bar_env):
    # two 20 x 20 mm faces: a uniform rectangle's r_eff is 7.65 mm; the rig's anchors resist 1.3-1.4 x that (this
    # bar: < 4 deg up to 1.2 x, 40 deg at 1.4 x), and the lift's acceleration adds to the weight's moment: 0.7 / 1.7
    mass = 0.2
    d = 2 * pc.combined_friction(pc.GEL_FRICTION, 0.6) * HOLD * pc.rectangle_moment_radius(0.02, 0.02) / (mass * G)
    turn_below, _, lifted = _hold_and_lift(bar_env, mass, 0.7 * d)
    assert lifted and turn_below < 5.0
    assert _hold_and_lift(bar_env, mass, 1.7 * d)[0] > 20.0
