"""The pose-stable label (the object's rotation and slip in the hand over the hold at the top) and the hold force
in units of what a centred grasp needs (issue 32, items 1 and 4)."""

import math

import numpy as np
import pytest
import torch
from mani_skill.utils.geometry.rotation_conversions import axis_angle_to_quaternion

import maniskill_tactile  # noqa: F401
from maniskill_tactile import keys
from maniskill_tactile.grasp.episode import (
    GRAVITY,
    EpisodeConfig,
    HoldForce,
    hand_motion,
    need_force,
    run_grasp_episode,
)
from maniskill_tactile.grasp.planner import AnalyticPlanner

BOX = "box:60x30x60@0.2"  # mu 0.6 (PRIMITIVE_FRICTION) with the pads' 2.0: PhysX's average 1.3


# --- analytic: the in-hand motion, the needed force ----------------------------------------------------------------
def test_hand_motion_is_the_angle_of_the_relative_rotation_and_the_com_distance():
    axis = torch.tensor([[0.0, 0.0, 1.0], [1.0, 1.0, 0.0], [0.3, -0.2, 0.9]])
    axis = axis / axis.norm(dim=1, keepdim=True)
    start = axis_angle_to_quaternion(torch.tensor([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0], [0.0, -1.2, 0.5]]))
    turn = axis_angle_to_quaternion(axis * torch.deg2rad(torch.tensor([30.0, 5.0, 170.0]))[:, None])
    from mani_skill.utils.geometry.rotation_conversions import quaternion_multiply

    end = quaternion_multiply(turn, start)
    com0 = torch.zeros(3, 3)
    com1 = torch.tensor([[0.003, 0.004, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -0.02]])
    deg, slip = hand_motion((start, com0), (end, com1))
    np.testing.assert_allclose(deg.numpy(), [30.0, 5.0, 170.0], atol=1e-3)
    np.testing.assert_allclose(slip.numpy(), [0.005, 0.0, 0.02], atol=1e-7)
    # q and -q are one rotation: no motion
    deg, _ = hand_motion((start, com0), (-start, com0))
    np.testing.assert_allclose(deg.numpy(), 0.0, atol=1e-3)


def test_need_force_is_the_weight_over_twice_the_friction():
    assert need_force(0.349, 1.25) == pytest.approx(0.349 * 9.81 / 2.5)
    np.testing.assert_allclose(need_force(np.array([0.1, 1.0]), np.array([1.0, 0.5])), [0.1 * GRAVITY / 2, GRAVITY])


def test_per_need_scales_the_draw_by_each_objects_needed_force():
    seeds = list(range(500))
    dist = HoldForce("log_uniform", 1.0, 4.0, per_need=True)
    m, mu = np.full(500, 0.3), np.full(500, 1.25)
    f = dist.forces(seeds, m, mu)
    unit = 0.3 * GRAVITY / 2.5
    assert f.min() >= unit and f.max() <= 4 * unit and np.median(f) == pytest.approx(2 * unit, rel=0.1)
    # the same seed, the same place in its range: reproducible from the attempt's seed, whatever the batch
    np.testing.assert_allclose(dist.forces([7], [0.3], [1.25]), f[7:8])
    # a slipperier object needs more: the ratio of the frictions
    np.testing.assert_allclose(dist.forces(seeds, m, np.full(500, 0.625)), 2 * f)
    # cover widens it as for per_weight
    cover = HoldForce("log_uniform", 1.0, 4.0, per_need=True, cover=[1.0, 8.0])
    assert cover.forces(seeds, m, mu).min() < 1.05 * min(unit, 1.0) and cover.forces(seeds, m, mu).max() > 7.9


@pytest.mark.parametrize("call, match", [
    (lambda: HoldForce("log_uniform", 1.0, 4.0, per_weight=True, per_need=True), "at most one"),
    (lambda: HoldForce("log_uniform", 1.0, 4.0, per_need=True).forces([1, 2], [0.3, 0.3]), "friction"),
    (lambda: HoldForce("log_uniform", 1.0, 4.0, per_need=True).forces([1, 2], [0.3, 0.3], [1.0, 0.0]), "friction"),
    (lambda: HoldForce("log_uniform", 1.0, 4.0, per_need=True).forces([1], None, [1.0]), "mass"),
    (lambda: EpisodeConfig(stable_hold_time=-0.1), "stable_hold_time"),
    (lambda: EpisodeConfig(stable_max_rotation=0), "stable_max_rotation"),
    (lambda: EpisodeConfig(stable_max_slip=float("nan")), "stable_max_slip"),
])  # fmt: skip
def test_bad_values_are_refused_naming_the_field(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# --- in the simulator ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def box(make_task_env):
    e = make_task_env(BOX)
    yield e
    e.close()


@pytest.mark.sim
def test_the_env_reports_the_friction_physx_combines(box, make_task_env):
    assert box.unwrapped.grip_friction.tolist() == pytest.approx([(2.0 + 0.6) / 2])
    e = make_task_env(BOX, object_friction=1.0)
    try:
        assert e.unwrapped.grip_friction.tolist() == pytest.approx([1.5])
    finally:
        e.close()


@pytest.mark.sim
def test_the_hold_leaves_the_lift_label_and_the_capture_as_they_were(box):
    """The lift label is read before the hold at the top, so the hold changes nothing the paper's label sees."""
    dist = HoldForce("fixed", 1.5, per_need=True)
    without = run_grasp_episode(box, [3], AnalyticPlanner(), config=EpisodeConfig(hold_force_dist=dist,
                                                                                  stable_hold_time=0.0))
    held = run_grasp_episode(box, [3], AnalyticPlanner(), config=EpisodeConfig(hold_force_dist=dist))
    assert held.label.tolist() == without.label.tolist() == [True]
    for k in (keys.LABEL, keys.PAD_FORCE, keys.HOLD_FORCE, keys.OBJECT_POSE, keys.TACTILE_LEFT_DEFORMATION):
        np.testing.assert_array_equal(held.sample[k], without.sample[k])
    assert held.sample[keys.NEED_FORCE].tolist() == pytest.approx([0.2 * GRAVITY / 2.6])
    assert held.sample[keys.HOLD_FORCE].tolist() == pytest.approx([1.5 * 0.2 * GRAVITY / 2.6])
    assert held.timings["hold"] > 0 and held.sample[keys.HOLD_ROTATION_DEG].dtype == np.float32


@pytest.mark.sim
def test_a_firm_centred_grasp_is_stable_and_a_grip_below_the_need_is_neither(box):
    firm = run_grasp_episode(box, [1], AnalyticPlanner(),
                             config=EpisodeConfig(hold_force_dist=HoldForce("fixed", 4.0, per_need=True)))
    assert firm.reject_reason == [""] and firm.label.tolist() == [True] and firm.label_stable.tolist() == [True]
    # a centred box held at 4 x its need barely moves in the hand: far below the thresholds
    assert firm.sample[keys.HOLD_ROTATION_DEG][0] < 2.0 and firm.sample[keys.HOLD_SLIP_MM][0] < 3.0
    assert firm.sample[keys.LABEL_STABLE].tolist() == [1]
    # a third of what friction needs to carry it: the box stays on the table (the hand rises without it)
    weak = run_grasp_episode(box, [1], AnalyticPlanner(),
                             config=EpisodeConfig(hold_force_dist=HoldForce("fixed", 0.3, per_need=True)))
    assert weak.label.tolist() == [False] and weak.label_stable.tolist() == [False]
    assert weak.sample[keys.HOLD_SLIP_MM][0] > 100  # the hand rose 0.18 m from the box


@pytest.mark.sim
def test_a_tight_slip_threshold_makes_the_same_lift_unstable(box):
    cfg = dict(hold_force_dist=HoldForce("fixed", 4.0, per_need=True))
    loose = run_grasp_episode(box, [1], AnalyticPlanner(), config=EpisodeConfig(**cfg))
    slip = float(loose.sample[keys.HOLD_SLIP_MM][0])
    tight = run_grasp_episode(box, [1], AnalyticPlanner(),
                              config=EpisodeConfig(**cfg, stable_max_slip=slip / 1000 / 2))
    assert tight.label.tolist() == [True] and tight.label_stable.tolist() == [math.isclose(slip, 0.0)]
