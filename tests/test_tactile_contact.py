"""The gel images what physics touches: the ray caster sees the collision hulls (not the visual mesh), and a pad
pressed at 2 N on its imaged face prints (`TactileSensor.imaged_forces`: the force that presses where the sensor
looks, not on the pad's edges or end face; the image spans the whole gel face)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from maniskill_tactile import keys
from maniskill_tactile.envs.factory import make_env
from maniskill_tactile.grasp import episode as ep
from maniskill_tactile.grasp.planner import AnalyticPlanner, GraspPerturbation
from maniskill_tactile.objects.catalog import get_spec
from maniskill_tactile.tactile.config import TactileSensorConfig
from maniskill_tactile.tactile.probe import TactileProbeEnv

pytestmark = pytest.mark.sim

CFG = ep.EpisodeConfig()
INSET = 0.004  # m: farther than the deepest reach of the gel (max_indentation 2 mm + contact_gap 1 mm)


def _record_widths(env) -> list[float]:
    """The list that, from now on, gets the gripper width (m, sub-scene 0) each time the env's pad forces are read:
    once per control step of the close and the hold. Clear it between attempts."""
    base = env.unwrapped
    widths: list[float] = []
    read = base.pad_forces

    def recording():
        widths.append(float(base.gripper_width()[0]))
        return read()

    base.pad_forces = recording
    return widths


def _largest_widening(widths: list[float], control_freq: float, config) -> float:
    """m: the largest opening between two recorded control steps within the first ``close_timeout`` of steps (the
    close, and the start of the hold where the close ended sooner); 0 with fewer than two widths."""
    n = int(np.ceil(config.close_timeout * control_freq))
    return float(np.diff(widths[:n]).max()) if len(widths[:n]) > 1 else 0.0


@pytest.fixture
def isolated(tmp_path, monkeypatch):
    monkeypatch.setenv("MST_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("MS_ASSET_DIR", str(tmp_path / "no_maniskill"))
    monkeypatch.delenv("MST_YCB_ROOT", raising=False)


def attempt(env, seed: int, inset: float = 0.0):
    """One scripted grasp; (force on each pad's imaged gel face [2] (`imaged_forces(inset=...)`), deformed pixels [2],
    reject reason) at the capture."""
    planner, pert = AnalyticPlanner(), GraspPerturbation()
    cmd = ep.reset_episode(env, [seed])
    grasp = ep.plan_grasp(env, planner, pert, [seed])
    ex = ep.execute_grasp(env, grasp, CFG, cmd, {}, [seed])
    forces = env.unwrapped.tactile.imaged_forces(env.unwrapped.obj, inset=inset)[0]
    return forces, ep._deformed_pixels(CFG, ex.data)[0], ep.reject_reasons(ex, CFG)[0]


def test_a_visual_inset_from_its_hull_still_prints_under_the_ray_caster(tmp_path, isolated):
    oid = "009_gelatin_box"
    extents = np.array(get_spec(oid).rest_extents_m)
    d = tmp_path / "ycb" / oid / "google_16k"
    d.mkdir(parents=True)
    trimesh.creation.box(extents).export(d / "nontextured.ply")  # the collision source
    trimesh.creation.box(extents - 2 * INSET).export(d / "textured.obj")  # the visual, 4 mm inside on every face
    env = make_env(oid, get_spec(oid).default_scale, obs_mode="none", control_mode="pd_joint_pos",
                   mesh_source="ycb_folder", ycb_root=str(tmp_path / "ycb"), tactile=dict(backend="raycast"))
    try:
        scale = get_spec(oid).default_scale
        imaged = env.unwrapped.tactile._meshes[0]
        # the ray caster was handed the hull: the visual would lie INSET inside it, beyond the gel's reach
        np.testing.assert_allclose(imaged.extents, extents * scale, atol=1e-3)
        forces, pixels, reason = attempt(env, 0)
    finally:
        env.close()
    assert (forces >= CFG.force_threshold).all(), f"the grasp did not press both pads: {forces.tolist()}"
    assert (pixels >= CFG.min_deformed_pixels).all(), (pixels.tolist(), reason)


@pytest.fixture(scope="module")
def probe():
    env = TactileProbeEnv(obs_mode="none", shape="box", size=(0.01, 0.01, 0.02), render_mode=None,
                          sensor_configs=dict(width=8, height=8), tactile_cfg=TactileSensorConfig(backend="raycast"))
    env.reset(seed=0)
    yield env
    env.close()


def press(env, along: float, depth: float = 0.0005, inset: float = 0.0):
    """Push the (kinematic) box ``depth`` m into the left pad with its face centred ``along`` m up the pad (towards
    the fingertip), one physics step; (whole-pad force, imaged force (`imaged_forces(inset=...)`), deformation
    pixels) of the left pad."""
    env.place_against_pad(0, -depth, offset=(0.0, along))
    env.scene.step()
    whole = float(env.agent.pad_forces(env.obj)[0, 0])
    imaged = env.tactile.imaged_forces(env.obj, inset=inset)[0]
    out = env.tactile.capture(torch.tensor([[float(imaged[0]), 0.0]]), env.obj)
    return whole, float(imaged[0]), int((out[keys.TACTILE_LEFT][keys.DEFORMATION][0] > CFG.deform_threshold).sum())


def test_the_imaged_force_is_the_whole_pad_force_when_the_contact_is_in_the_image(probe):
    whole, imaged, pixels = press(probe, along=0.0)
    assert whole > 0.5
    assert imaged == pytest.approx(whole, rel=1e-4)
    assert pixels >= CFG.min_deformed_pixels


def test_the_image_covers_the_whole_gel_so_a_contact_on_its_fingertip_end_prints(probe):
    cfg = probe.tactile.cfg
    assert cfg.pixel_size * cfg.height == pytest.approx(cfg.gel_height)
    assert cfg.pixel_size * cfg.width == pytest.approx(cfg.gel_width)
    # the box's lower face ends 1 mm before the gel's fingertip end: it presses only the gel's last millimetre
    # (where TACTO's 30 mm gel had an unseen 1.7 mm strip), over the pad's whole width (the box is 20 mm wide)
    strip = 0.001
    along = cfg.gel_height / 2 - strip + 0.02  # the box's half height is 20 mm (pad z)
    whole, imaged, pixels = press(probe, along=along)
    assert whole > 0.5, "the box should press the pad"
    assert imaged == pytest.approx(whole, rel=1e-4)
    # a flat face: a uniform patch of the rows within 1 mm of the end, all columns
    rows = strip / cfg.pixel_size  # 6
    assert abs(pixels - rows * cfg.width) <= cfg.width, pixels
    assert pixels >= CFG.min_deformed_pixels


def test_an_inset_leaves_out_a_contact_on_the_gels_last_millimetre_only(probe):
    cfg = probe.tactile.cfg
    along = cfg.gel_height / 2 - 0.001 + 0.02  # the box presses only the gel's last millimetre, as above
    whole, imaged, _ = press(probe, along=along)
    assert imaged == pytest.approx(whole, rel=1e-4) and whole > 0.5
    # 2 mm inside the edges the footprint ends before that strip: the contact no longer counts
    _, inset_2mm, _ = press(probe, along=along, inset=0.002)
    assert inset_2mm == 0.0
    # a contact centred on the gel counts whatever the inset
    centred, inset_centred, _ = press(probe, along=0.0, inset=0.002)
    assert inset_centred == pytest.approx(centred, rel=1e-4) and centred > 0.5


@pytest.mark.shared_data
@pytest.mark.slow
def test_a_pad_pressed_at_2n_on_a_shared_scan_prints(shared_ycb, isolated):
    # the flat screwdriver lying on the table: its shaft is the thin feature that met only the fingertip strip.
    # A contact counts when it reaches 1 mm inside the gel's edges: at the edge itself the rigid contact and the gel
    # disagree (seed 2007 under the flat-section planner: the handle's flare on the right pad's corner, 4 N at the
    # corner point, 2.8 mm into the gel over 20 px, 15 px printed; docs/objects.md). Seeds run in this order in one
    # env (an attempt's physics depends on the one before it).
    oid = "044_flat_screwdriver"
    env = make_env(oid, get_spec(oid).default_scale, obs_mode="none", control_mode="pd_joint_pos",
                   mesh_source="ycb_folder", ycb_root=str(shared_ycb), tactile=dict(backend="raycast"))
    pressed = 0
    try:
        for seed in range(2000, 2008):
            forces, pixels, reason = attempt(env, seed, inset=0.001)
            if (forces >= CFG.force_threshold).all():
                pressed += 1
                assert (pixels >= CFG.min_deformed_pixels).all(), (seed, forces.tolist(), pixels.tolist(), reason)
    finally:
        env.close()
    assert pressed >= 1, "no attempt pressed both pads at 2 N: the check above never ran"


@pytest.mark.shared_data
@pytest.mark.slow
def test_closing_on_a_scan_never_throws_the_fingers_apart(shared_ycb, isolated):
    # the shared scissors scan, three attempts of the check tool's default run (seed 0: attempts 9, 20 and 27, as the
    # collection backend draws them) that lost their print under ManiSkill's 20 mm contact offsets: in one physics
    # step PhysX made a pad-hull contact 50 mm from the pad with a 40 mm penetration, the fingers opened by 14-44 mm
    # and the object came down on the fingertips (docs/objects.md). A constant-speed close only narrows the opening,
    # so it may never widen by more than the fingers' settling (measured: <= 0.2 mm with the env's default
    # grip_contact_offset, 13.9-43.7 mm with `grip_contact_offset=0.02`). The first close_timeout's worth of control
    # steps also covers the start of the hold.
    from maniskill_tactile.check import collection_attempt_config
    from maniskill_tactile.collect.backends import make_backend

    oid = "037_scissors"
    attempt_cfg, _, _ = collection_attempt_config([])
    backend = make_backend(dict(attempt_cfg, mesh_source="ycb_folder", ycb_root=str(shared_ycb)))
    env = backend.env(oid, get_spec(oid).default_scale, fresh=True)
    widths = _record_widths(env)
    try:
        for seed in (1379894828, 917361628, 1271891075):
            widths.clear()
            r = backend.episode_fn(env, [seed], backend.planner, backend.perturbation)
            assert len(widths) > 1, (seed, "the close read no pad forces")
            opened = _largest_widening(widths, env.unwrapped.control_freq, CFG)
            assert opened < 0.002, (seed, round(opened * 1000, 1), r.reject_reason[0])
            assert r.reject_reason[0] == "", (seed, r.reject_reason[0])
    finally:
        env.close()
