"""The lift probe (issue 32, item 5b): a second reading of both pads after a ~1 cm lift, with the object hanging in
the hand, and the load the pads then carry (`TactileGraspStability.hand_load`): half the weight each, and half the
weight's moment about the hand's closing axis as a torsion, capped by friction."""

from dataclasses import replace

import numpy as np
import pytest
import torch

import maniskill_tactile  # noqa: F401
from maniskill_tactile import keys
from maniskill_tactile.agents.pad_contact import GEL_CONTACT_RADIUS, disc_moment_radius
from maniskill_tactile.grasp.episode import (
    GRAVITY,
    EpisodeConfig,
    HoldForce,
    episode_sample,
    execute_grasp,
    lift_and_label,
    plan_grasp,
    reset_episode,
    run_grasp_episode,
)
from maniskill_tactile.grasp.planner import AnalyticPlanner
from maniskill_tactile.tactile import model

BOX = "box:60x30x60@0.2"  # 0.2 kg; the pads' 2.0 with the box's 0.6: mu 1.3
MASS, MU = 0.2, 1.3
FIRM = dict(hold_force_dist=HoldForce("fixed", 4.0, per_need=True))  # 4 x m g / (2 mu) = 3.0 N a pad


@pytest.mark.parametrize("kw, match", [
    (dict(probe_height=-0.01), "probe_height"),
    (dict(probe_height=0.18), "lift_height"),
    (dict(probe_hold_time=float("nan")), "probe_hold_time"),
])  # fmt: skip
def test_bad_probe_settings_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        EpisodeConfig(**kw)


@pytest.fixture(scope="module")
def box(make_task_env):
    e = make_task_env(BOX, tactile=dict(backend="raycast", shear=True))
    yield e
    e.close()


def _held(env, seed: int, along: float):
    """A firm analytic grasp of the box moved `along` m along its long side (the box's x), closed and held."""
    cfg = EpisodeConfig(**FIRM)
    cmd = reset_episode(env, [seed])
    grasp = plan_grasp(env, AnalyticPlanner(), None, [seed], cfg, cmd)
    # across the closing direction (the grasp's yaw), in the table's plane: the planner closes across the box's
    # narrow side, so this runs along its long one
    long_side = torch.stack([-torch.sin(grasp.yaw), torch.cos(grasp.yaw), torch.zeros_like(grasp.yaw)], dim=1)
    grasp = replace(grasp, center=grasp.center + along * long_side)
    return cfg, execute_grasp(env, grasp, cfg, cmd, seeds=[seed])


@pytest.mark.sim
def test_hand_load_is_half_the_weight_and_half_its_moment_on_each_pad(box):
    base = box.unwrapped
    assert base.grip_friction.tolist() == pytest.approx([MU])
    for along in (0.0, 0.01):
        _, ex = _held(box, 2, along)
        forces = base.pad_forces()
        tangential, torsion = base.hand_load(forces)
        assert tangential.shape == (1, 2, 2) and torsion.shape == (1, 2)
        # in each gel frame the weight's half: (0, 0, -m g / 2) in the world, rotated
        half = torch.tensor([[[0.0, 0.0, -MASS * GRAVITY / 2]] * 2])
        np.testing.assert_allclose(tangential.numpy(), base.tactile.in_gel_frame(half)[..., :2].numpy(), atol=1e-5)
        # the moment about the closing axis: m g x the lever (the TCP's offset from the centre of mass), halved;
        # the pads face each other, so they read it with opposite signs
        com = base.obj.pose.p + torch.as_tensor(base.object_com_local)
        lever = float(torch.linalg.norm((com - base.agent.tcp.pose.p)[0, :2]))
        assert lever == pytest.approx(along, abs=2.5e-3)
        assert float(torsion[0, 0]) == pytest.approx(-float(torsion[0, 1]), abs=1e-7)
        cap = MU * float(forces.min()) * disc_moment_radius(GEL_CONTACT_RADIUS)
        assert abs(float(torsion[0, 0])) == pytest.approx(min(MASS * GRAVITY * lever / 2, cap), rel=0.05, abs=2e-5)
        if along:
            assert MASS * GRAVITY * lever / 2 < cap  # below the cap: the torsion is the moment itself
            assert abs(float(torsion[0, 0])) > 5e-3


@pytest.mark.sim
def test_friction_caps_what_a_pad_carries(box):
    base = box.unwrapped
    _held(box, 2, 0.02)
    light = torch.full((1, 2), 0.05)  # N: a pad pressed this lightly carries at most mu x 0.05 N
    tangential, torsion = base.hand_load(light)
    assert torch.allclose(tangential.norm(dim=-1), torch.full((1, 2), MU * 0.05), rtol=1e-5)
    assert torch.allclose(torsion.abs(), torch.full((1, 2), MU * 0.05 * disc_moment_radius(GEL_CONTACT_RADIUS)),
                          rtol=1e-5)
    zero_t, zero_m = base.hand_load(torch.zeros(1, 2))
    assert torch.count_nonzero(zero_t) == 0 and torch.count_nonzero(zero_m) == 0


@pytest.mark.sim
def test_the_probe_reads_both_pads_with_their_shear_after_the_small_lift(box):
    base = box.unwrapped
    cfg, ex = _held(box, 2, 0.01)
    z_capture = float(base.obj.pose.p[0, 2])
    before = {k: v.clone() for k, v in ex.data[keys.TACTILE_LEFT].items()}
    probe_cfg = replace(cfg, probe_height=0.01)
    seen = {}
    capture_probe = base.capture_probe

    def spy():
        seen["z"] = float(base.obj.pose.p[0, 2])
        seen["load"] = base.hand_load()
        return capture_probe()

    base.capture_probe = spy
    try:
        label = lift_and_label(box, ex, probe_cfg)
    finally:
        del base.capture_probe
    assert label.tolist() == [True] and ex.label_stable.tolist() == [True]
    assert seen["z"] - z_capture == pytest.approx(0.01, abs=3e-3)  # the object rose with the hand
    sample = episode_sample(box, [2], ex, label)
    for k in (keys.PROBE_TACTILE_LEFT_RGB, keys.PROBE_TACTILE_RIGHT_RGB):
        assert sample[k].shape == sample[keys.TACTILE_LEFT_RGB].shape and sample[k].dtype == np.uint8
    for k in (keys.PROBE_TACTILE_LEFT_DEFORMATION, keys.PROBE_TACTILE_RIGHT_DEFORMATION):
        assert sample[k].shape == sample[keys.TACTILE_LEFT_DEFORMATION].shape and (sample[k] > 1e-4).sum() > 100
    shear = sample[keys.PROBE_TACTILE_LEFT_SHEAR]
    assert shear.shape == sample[keys.TACTILE_LEFT_DEFORMATION].shape + (2,) and shear.dtype == np.float32
    assert sample[keys.PROBE_PAD_FORCE].shape == (1, 2) and (sample[keys.PROBE_PAD_FORCE] > 1.0).all()
    # the capture before the probe is what it was; the field is the model's of the probe's print and load
    assert torch.equal(ex.data[keys.TACTILE_LEFT][keys.DEFORMATION], before[keys.DEFORMATION])
    tangential, torsion = seen["load"]
    cfg_t = base.tactile.cfg
    expected = model.shear_field(torch.from_numpy(sample[keys.PROBE_TACTILE_LEFT_DEFORMATION]), tangential[:, 0],
                                 cfg_t, torsion[:, 0])
    np.testing.assert_allclose(shear, expected.numpy(), rtol=1e-4, atol=1e-9)
    # its integral: the weight's half times t / G
    integral = shear[0].astype(np.float64).sum(axis=(0, 1)) * cfg_t.pixel_size**2
    np.testing.assert_allclose(np.linalg.norm(integral), MASS * GRAVITY / 2 * cfg_t.gel_thickness / cfg_t.shear_modulus,
                               rtol=0.05)


@pytest.mark.sim
def test_without_the_probe_a_sample_has_no_probe_columns(box):
    plain = run_grasp_episode(box, [2], AnalyticPlanner(), config=EpisodeConfig(**FIRM))
    assert not [k for k in plain.sample if k.startswith(keys.PROBE_PREFIX)]


# --- learning: the probe's modalities ------------------------------------------------------------------------------
def test_probe_modalities_read_the_probe_columns_and_a_shear_field_is_a_two_channel_image():
    from lightning_module.data import dataset_keys, to_tensor

    got = dataset_keys([keys.PROBE_FORCE_MODALITY, keys.PROBE_SHEAR_LEFT, keys.PROBE_TOUCH_LEFT])
    assert got == {keys.PROBE_FORCE_MODALITY: keys.PROBE_PAD_FORCE, keys.PROBE_SHEAR_LEFT: keys.PROBE_TACTILE_LEFT_SHEAR,
                   keys.PROBE_TOUCH_LEFT: keys.PROBE_TACTILE_LEFT_RGB}
    assert dataset_keys([keys.PROBE_TOUCH_LEFT], "deformation")[keys.PROBE_TOUCH_LEFT] == \
        keys.PROBE_TACTILE_LEFT_DEFORMATION
    field = np.zeros((6, 4, 2), dtype=np.float32)
    field[2, 3] = (1e-4, -2e-4)
    t = to_tensor(keys.PROBE_SHEAR_LEFT, field)
    assert t.shape == (2, 6, 4) and float(t[0, 2, 3]) == pytest.approx(1e-4) and float(t[1, 2, 3]) == pytest.approx(-2e-4)
    assert to_tensor(keys.PROBE_FORCE_MODALITY, np.array([1.0, 2.0], dtype=np.float32)).shape == (2,)


def test_a_mirrored_shear_field_negates_its_x_and_gets_no_brightness():
    from lightning_module.model import BatchAugment

    x = torch.randn(3, 2, 5, 7)
    flip = BatchAugment(hflip=1.0)
    mirrored = flip(x, field=True)
    assert torch.equal(mirrored[:, 0], -x[:, 0].flip(-1)) and torch.equal(mirrored[:, 1], x[:, 1].flip(-1))
    assert torch.equal(flip(x), x.flip(-1))  # an image only mirrors
    torch.manual_seed(0)
    assert torch.equal(BatchAugment(brightness=0.5)(x, field=True), x)
    assert not torch.equal(BatchAugment(brightness=0.5)(x), x)


def test_the_causes_study_reads_back_the_moment_a_shear_field_carries():
    from lightning_module.studies.grip_causes import field_moment
    from maniskill_tactile.tactile.config import TactileSensorConfig

    cfg = TactileSensorConfig()
    d = torch.zeros(1, cfg.height, cfg.width)
    d[0, 30:100, 20:70] = 2e-4
    d[0, 50:60, 70:90] = 1e-4  # not symmetric: the centroid is not the face's centre
    for moment in (3e-3, -1.2e-3):
        u = model.shear_field(d, torch.tensor([[0.4, -0.7]]), cfg, torsion=torch.tensor([moment]))
        assert field_moment(u[0].numpy(), d[0].numpy(), cfg) == pytest.approx(moment, rel=1e-4)
    assert field_moment(np.zeros((cfg.height, cfg.width, 2)), np.zeros((cfg.height, cfg.width)), cfg) == 0.0


def test_a_probe_checkpoint_predicts_from_the_probe_columns_as_training_read_them():
    from lightning_module.data import to_tensor
    from lightning_module.module import GraspStabilityModule
    from lightning_module.predictor import GraspStabilityPredictor

    mods = [keys.PROBE_FORCE_MODALITY, keys.PROBE_SHEAR_LEFT, keys.PROBE_TOUCH_LEFT]
    channels = {keys.PROBE_FORCE_MODALITY: 2, keys.PROBE_SHEAR_LEFT: 2, keys.PROBE_TOUCH_LEFT: 3}
    norm = {m: {"mean": [0.0] * c, "std": [1.0] * c} for m, c in channels.items()}
    predictor = GraspStabilityPredictor(GraspStabilityModule(mods, channels, norm, image_size=32), device="cpu")
    rng = np.random.default_rng(0)
    batch = {keys.PROBE_PAD_FORCE: rng.uniform(1, 5, (3, 2)).astype(np.float32),
             keys.PROBE_TACTILE_LEFT_SHEAR: rng.normal(0, 1e-4, (3, 20, 16, 2)).astype(np.float32),
             keys.PROBE_TACTILE_LEFT_RGB: rng.integers(0, 255, (3, 20, 16, 3), dtype=np.uint8)}
    model_batch = predictor.to_model_batch(batch)
    for m, key in predictor.dataset_keys.items():
        for i in range(3):
            assert torch.equal(model_batch[m][i], to_tensor(m, batch[key][i]))
    p = predictor.predict(batch)
    assert p.shape == (3,) and np.isfinite(p).all()
    with pytest.raises(ValueError, match="shear"):
        predictor.to_model_batch({**batch, keys.PROBE_TACTILE_LEFT_SHEAR: batch[keys.PROBE_TACTILE_LEFT_SHEAR][..., 0]})
