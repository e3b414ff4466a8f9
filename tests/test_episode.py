"""The scripted grasp episode on primitives of known size and mass (analytic expectations)."""

import math

import numpy as np
import pytest
import torch

import maniskill_tactile  # noqa: F401
from maniskill_tactile import keys
from maniskill_tactile.grasp.episode import EpisodeConfig, HoldForce, run_grasp_episode
from maniskill_tactile.grasp.planner import AnalyticPlanner, Grasp, GraspPerturbation

pytestmark = pytest.mark.sim

# 60 x 30 x 60 mm box: the 30 mm side fits the 80 mm opening; 0.1 kg needs far less than the grip's friction
LIGHT_BOX = "box:60x30x60@0.1"
# 1.5 kg needs 14.7 N of friction; two pads at the 2.5 N hold give at most 2 x 2.5 x mu_eff ~ 6.5 N
HEAVY_BOX = "box:60x30x60@1.5"


@pytest.fixture(scope="module")
def light(make_task_env):
    e = make_task_env(LIGHT_BOX)
    yield e
    e.close()


class Beside(AnalyticPlanner):
    """The analytic grasp moved 10 cm along its closing direction: both fingers close on air."""

    def plan(self, depth, intrinsic, cam2world) -> Grasp:
        g = super().plan(depth, intrinsic, cam2world)
        shift = 0.10 * torch.stack([torch.cos(g.yaw), torch.sin(g.yaw), torch.zeros_like(g.yaw)], dim=1)
        return Grasp(g.center + shift, g.yaw, g.height, g.width, g.quality)


def test_centred_grasp_on_a_light_box_succeeds(light):
    r = run_grasp_episode(light, [1], AnalyticPlanner())
    assert r.reject_reason == [""]
    assert r.label.tolist() == [True]
    s = r.sample
    assert (s[keys.PAD_FORCE] >= 2.0).all()
    # the fingers stopped on the box's 30 mm faces
    assert float(s[keys.GRIPPER_WIDTH][0]) == pytest.approx(0.030, abs=0.003)
    assert s[keys.LABEL].tolist() == [1] and s[keys.OBJECT_ID].tolist() == [LIGHT_BOX]
    assert set(r.timings) == {"reset", "plan", "approach", "close", "sense", "lift", "hold"}
    info = light.unwrapped.evaluate()
    assert float(info["grip_rise"][0]) > 0.15
    assert float(info["obj_rise"][0]) >= 0.8 * float(info["grip_rise"][0])


def test_sample_has_every_dataset_key(light):
    r = run_grasp_episode(light, [2], AnalyticPlanner())
    wanted = {
        keys.SIDE_RGB,
        keys.SIDE_DEPTH,
        keys.TACTILE_LEFT_RGB,
        keys.TACTILE_RIGHT_RGB,
        keys.TACTILE_LEFT_DEFORMATION,
        keys.TACTILE_RIGHT_DEFORMATION,
        keys.PAD_FORCE,
        keys.HOLD_FORCE,
        keys.GRIPPER_WIDTH,
        keys.GRASP,
        keys.GRASP_LEVER,
        keys.OBJECT_POSE,
        keys.OBJECT_ID,
        keys.MESH_SOURCE,
        keys.SCALE,
        keys.SEED,
        keys.LABEL,
        keys.NEED_FORCE,
        keys.GRASP_ALONG,
        keys.GRASP_HALF_LENGTH,
        keys.GRASP_SPREAD,
        keys.HOLD_ROTATION_DEG,
        keys.HOLD_SLIP_MM,
        keys.LABEL_STABLE,
    }
    assert set(r.sample) == wanted
    assert r.sample[keys.HOLD_FORCE].tolist() == [EpisodeConfig().hold_force]  # no distribution: the fixed 2.5 N
    assert all(len(v) == 1 for v in r.sample.values())
    assert r.sample[keys.SIDE_RGB].dtype == np.uint8 and r.sample[keys.SIDE_DEPTH].dtype == np.float32
    assert r.sample[keys.GRASP].shape == (1, 6) and r.sample[keys.OBJECT_POSE].shape == (1, 7)
    # the planner aims at the box's middle: its visible centroid lies (almost) on the closing axis
    assert 0.0 <= r.sample[keys.GRASP_LEVER][0] < 0.003


def test_seeded_episodes_are_reproducible(light):
    pert = GraspPerturbation(position_std=0.01, yaw_std=0.3, height_std=0.005, seed=3)
    a = run_grasp_episode(light, [7], AnalyticPlanner(), pert)
    run_grasp_episode(light, [8], AnalyticPlanner(), pert)  # something else in between
    b = run_grasp_episode(light, [7], AnalyticPlanner(), pert)
    assert a.reject_reason == b.reject_reason and a.label.tolist() == b.label.tolist()
    for k in (
        keys.GRASP,
        keys.OBJECT_POSE,
        keys.PAD_FORCE,
        keys.GRIPPER_WIDTH,
        keys.SIDE_DEPTH,
        keys.TACTILE_LEFT_RGB,
    ):
        np.testing.assert_allclose(a.sample[k], b.sample[k], atol=1e-5, err_msg=k)


def test_grasp_beside_the_object_is_rejected_as_missed(light):
    r = run_grasp_episode(light, [1], Beside())
    assert r.reject_reason == [keys.REJECT_MISSED]
    assert (r.sample[keys.PAD_FORCE] < 0.2).all()
    assert r.label.tolist() == [False]


def test_weak_grasp_on_a_heavy_box_slips(make_task_env):
    e = make_task_env(HEAVY_BOX)
    try:
        r = run_grasp_episode(e, [1], AnalyticPlanner(), config=EpisodeConfig(hold_force=2.5))
        info = e.unwrapped.evaluate()
    finally:
        e.close()
    assert (r.sample[keys.PAD_FORCE] >= 2.0).all()  # a valid 2 N grasp...
    assert r.label.tolist() == [False]  # ...that does not hold 1.5 kg
    assert float(info["obj_rise"][0]) < 0.5 * float(info["grip_rise"][0])


def test_controller_needs_joint_position_control(make_task_env):
    e = make_task_env(LIGHT_BOX, control_mode="pd_ee_delta_pose")
    try:
        with pytest.raises(ValueError, match="pd_joint_pos"):
            run_grasp_episode(e, [0], AnalyticPlanner())
    finally:
        e.close()


def test_yaw_of_the_executed_grasp_matches_the_box(make_task_env):
    # the planner's closing direction is the box's short side: perpendicular to its long (60 mm) x axis
    e = make_task_env("box:80x30x50@0.1")
    try:
        r = run_grasp_episode(e, [4], AnalyticPlanner())
        q = r.sample[keys.OBJECT_POSE][0, 3:]
    finally:
        e.close()
    box_yaw = 2 * math.atan2(q[3], q[0])
    d = (r.sample[keys.GRASP][0, 3] - (box_yaw + math.pi / 2) + math.pi / 2) % math.pi - math.pi / 2
    assert abs(d) < math.radians(5)
    assert r.label.tolist() == [True]


@pytest.mark.parametrize("force", [2.5, 10.0, 20.0])
def test_commanded_hold_force_is_measured_on_both_pads(light, force):
    # a centred grasp on a rigid box: nothing but the two pads pushes it sideways, so each pad carries the squeeze.
    # Before the squeeze servo, 10 N was captured as ~4 N / ~8 N (the 0.15 s hold ramped at <= 1 N per step)
    cfg = EpisodeConfig(hold_force_dist=HoldForce("fixed", force))
    r = run_grasp_episode(light, [1], AnalyticPlanner(), config=cfg)
    assert r.reject_reason == [""] and r.label.tolist() == [True]
    assert r.sample[keys.HOLD_FORCE].tolist() == [force]
    np.testing.assert_allclose(r.sample[keys.PAD_FORCE][0], [force, force], rtol=0.10)
    # ... and still after the lift (the servo keeps the squeeze while the box hangs in the grip)
    np.testing.assert_allclose(light.unwrapped.pad_forces()[0].numpy(), [force, force], rtol=0.10)


def test_a_firmer_grip_lifts_the_box_the_2_5_N_grip_drops(make_task_env):
    # 1.5 kg needs 14.7 N of friction: 2 pads x 2.5 N x mu ~1.3 give ~6.5 N (slips), 2 x 10 N x 1.3 ~ 26 N (holds)
    e = make_task_env(HEAVY_BOX)
    try:
        weak = run_grasp_episode(e, [1], AnalyticPlanner(), config=EpisodeConfig(hold_force_dist=HoldForce("fixed", 2.5)))
        firm = run_grasp_episode(e, [1], AnalyticPlanner(), config=EpisodeConfig(hold_force_dist={"low": 10.0}))
    finally:
        e.close()
    assert weak.reject_reason == [""] and firm.reject_reason == [""]
    assert weak.label.tolist() == [False] and firm.label.tolist() == [True]


def test_a_hold_below_the_2_N_close_is_judged_by_the_close(light):
    # the paper's rule is "close until >= 2 N on both pads"; a drawn hold force may then relax below it: the
    # attempt stays valid (the close reached 2 N), both pads still touch at the capture, and 1 N holds 0.1 kg
    # (needs ~0.5 N of squeeze at the gel's friction)
    r = run_grasp_episode(light, [1], AnalyticPlanner(), config=EpisodeConfig(hold_force_dist=HoldForce("fixed", 1.0)))
    assert r.reject_reason == [""], r.reject_reason
    assert (r.sample[keys.PAD_FORCE][0] < 2.0).all() and (r.sample[keys.PAD_FORCE][0] > 0.5).all()
    assert r.label.tolist() == [True]


def test_a_hold_in_units_of_the_weight_decides_alike_for_a_light_and_a_heavy_box(light, make_task_env):
    # Coulomb on two pads: the box hangs when 2 mu F >= m g, i.e. F >= m g / (2 mu) ~ 0.38 m g at the pair's
    # mu ~1.3. So 0.6 m g holds both boxes and 0.2 m g drops the heavy one (2.9 N for 1.5 kg, where 0.6 m g of the
    # light one is 0.59 N): the multiple of the weight, not the newtons, decides
    def run(env, ratio):
        return run_grasp_episode(env, [1], AnalyticPlanner(),
                                 config=EpisodeConfig(hold_force_dist=HoldForce("fixed", ratio, per_weight=True)))

    light_firm = run(light, 0.6)
    assert light_firm.sample[keys.HOLD_FORCE].tolist() == pytest.approx([0.6 * 0.1 * 9.81])
    # the servo brings the weaker pad to it (the other carries a little more of the box's lean)
    assert light_firm.sample[keys.PAD_FORCE][0].min() == pytest.approx(0.589, rel=0.10)
    heavy = make_task_env(HEAVY_BOX)
    try:
        heavy_firm, heavy_weak = run(heavy, 0.6), run(heavy, 0.2)
    finally:
        heavy.close()
    assert heavy_firm.sample[keys.HOLD_FORCE].tolist() == pytest.approx([0.6 * 1.5 * 9.81])
    assert [r.reject_reason for r in (light_firm, heavy_firm, heavy_weak)] == [[""]] * 3
    assert light_firm.label.tolist() == [True] and heavy_firm.label.tolist() == [True]
    assert heavy_weak.label.tolist() == [False]


def test_squeeze_to_re_servos_a_held_grasp_without_opening(light):
    # a squeeze test: grip the box at 2 N, then 8 N with the hand closed. The centred grasp on a rigid box puts
    # each pad at the commanded force (as above); the gripper closes further, by the gel's and the finger drive's
    # compliance, and the capture is re-taken at the new force
    from maniskill_tactile.grasp.episode import (
        execute_grasp,
        lift_and_label,
        plan_grasp,
        reset_episode,
        squeeze_to,
    )

    cfg = EpisodeConfig(hold_force_dist=HoldForce("fixed", 2.0))
    cmd = reset_episode(light, [1])
    ex = execute_grasp(light, plan_grasp(light, AnalyticPlanner()), cfg, cmd)
    np.testing.assert_allclose(light.unwrapped.pad_forces()[0].numpy(), [2.0, 2.0], rtol=0.10)
    w2, first_capture = ex.width.clone(), ex.data
    assert squeeze_to(light, ex, 8.0, cfg) is ex
    np.testing.assert_allclose(light.unwrapped.pad_forces()[0].numpy(), [8.0, 8.0], rtol=0.10)
    assert ex.hold_force.tolist() == [8.0] and ex.data is not first_capture
    assert float(ex.width[0]) < float(w2[0])
    assert lift_and_label(light, ex, cfg).tolist() == [True]
    # the legacy fixed-force servo has no commanded force to move
    legacy = execute_grasp(light, plan_grasp(light, AnalyticPlanner()), EpisodeConfig(), reset_episode(light, [1]))
    with pytest.raises(ValueError, match="hold_force_dist"):
        squeeze_to(light, legacy, 8.0)
