"""The shear (marker displacement) field: analytic checks of ``model.shear_field`` and its sensor wiring."""

import math

import pytest
import torch

from maniskill_tactile import keys
from maniskill_tactile.tactile import model
from maniskill_tactile.tactile.config import TactileSensorConfig

CFG = TactileSensorConfig()
P = CFG.pixel_size
A_PX = P * P


def flat_face(rows=slice(40, 90), cols=slice(30, 80), depth=1e-4, n=1):
    d = torch.zeros(n, CFG.height, CFG.width)
    d[:, rows, cols] = depth
    return d


def sphere_print(radius=0.015, approach=4e-4, centre=(80, 60)):
    x, y = model.pixel_centers(CFG, dtype=torch.float64)
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    cy, cx = y[centre[0]], x[centre[1]]
    r2 = (xx - cx) ** 2 + (yy - cy) ** 2
    gap = radius - torch.sqrt((radius**2 - r2).clamp(min=0.0))
    gap = torch.where(r2 < radius**2, gap, torch.full_like(gap, math.inf))
    return (approach - gap).clamp(min=0.0)[None].float()


def test_shear_modulus_default_and_validation():
    assert CFG.shear is False
    assert CFG.shear_modulus == pytest.approx(CFG.gel_modulus / 3)
    assert TactileSensorConfig(gel_shear_modulus=5e4).shear_modulus == 5e4
    for bad in (0.0, -1.0, math.inf, math.nan, "1e5", True):
        with pytest.raises(ValueError, match="gel_shear_modulus"):
            TactileSensorConfig(gel_shear_modulus=bad)


def test_uniform_face_with_pure_tangential_load_gives_uniform_field_of_the_right_size():
    d = flat_face()
    area = 50 * 50 * A_PX
    force = torch.tensor([[0.8, -0.3]])
    u = model.shear_field(d, force, CFG)
    assert u.shape == (1, CFG.height, CFG.width, 2) and u.dtype == torch.float32
    expected = force[0].double() * CFG.gel_thickness / (CFG.shear_modulus * area)
    inside = u[0, 40:90, 30:80].reshape(-1, 2).double()
    assert torch.allclose(inside, expected.expand_as(inside), rtol=1e-6, atol=0)
    outside = u[0].clone()
    outside[40:90, 30:80] = 0
    assert torch.count_nonzero(outside) == 0
    # 0.8 N over 50 x 50 px (~69 mm^2) of a 5 mm gel with G = 67 kPa: ~0.86 mm along +x
    assert 0.5e-3 < float(u[0, 60, 50, 0]) < 1.2e-3


def test_field_integrates_to_force_times_thickness_over_modulus():
    force = torch.tensor([[0.5, 1.5], [-2.0, 0.25]])
    for d in (torch.cat([flat_face(), flat_face(rows=slice(0, 10), cols=slice(0, 120))]),
              torch.cat([sphere_print(), sphere_print(0.008, 2e-4, (20, 100))])):
        u = model.shear_field(d, force, CFG)
        integral = u.double().sum(dim=(1, 2)) * A_PX
        assert torch.allclose(integral, force.double() * CFG.gel_thickness / CFG.shear_modulus, rtol=1e-5)


def test_sphere_field_peaks_at_the_centre_and_follows_the_pressure():
    d = sphere_print()
    u = model.shear_field(d, torch.tensor([[0.0, 1.0]]), CFG)
    mag = u[0].norm(dim=-1)
    assert int(mag.argmax()) == int(d[0].argmax())
    assert torch.count_nonzero(u[0, ..., 0]) == 0  # all along y
    pressed = d[0] > 0
    ratio = (u[0, ..., 1][pressed] / d[0][pressed]).double()
    assert torch.allclose(ratio, ratio.mean().expand_as(ratio), rtol=1e-5)
    assert torch.equal(mag > 0, pressed)


def test_zero_force_or_no_contact_gives_zero():
    assert torch.count_nonzero(model.shear_field(flat_face(), torch.zeros(1, 2), CFG)) == 0
    u = model.shear_field(torch.zeros(2, CFG.height, CFG.width), torch.tensor([[1.0, 1.0], [3.0, 0.0]]), CFG)
    assert torch.count_nonzero(u) == 0 and torch.isfinite(u).all()


def test_direction_rotates_with_the_load_and_size_scales_with_it():
    d = flat_face()
    for angle in range(0, 360, 30):
        a = math.radians(angle)
        f = torch.tensor([[math.cos(a), math.sin(a)]]) * 1.3
        u = model.shear_field(d, f, CFG)[0, 60, 50].double()
        assert math.degrees(math.atan2(float(u[1]), float(u[0]))) % 360 == pytest.approx(angle, abs=1e-4)
    u1 = model.shear_field(d, torch.tensor([[1.0, 0.0]]), CFG)
    u2 = model.shear_field(d, torch.tensor([[2.0, 0.0]]), CFG)
    assert torch.allclose(u2, 2 * u1)
    # a stiffer gel moves less, a thicker one more
    stiff = model.shear_field(d, torch.tensor([[1.0, 0.0]]), TactileSensorConfig(gel_shear_modulus=2 * CFG.shear_modulus))
    assert torch.allclose(stiff, u1 / 2)


def _moment_about_centroid(d, u):
    """(net force [N,2], moment [N]) of the traction a field ``u`` implies, about the print's pressure centroid."""
    x, y_up = model.pixel_centers(CFG, dtype=torch.float64)
    yy, xx = torch.meshgrid(-y_up, x, indexing="ij")
    tau = u.double() * CFG.shear_modulus / CFG.gel_thickness
    w = d.double()
    cx = (w * xx).sum(dim=(1, 2)) / w.sum(dim=(1, 2))
    cy = (w * yy).sum(dim=(1, 2)) / w.sum(dim=(1, 2))
    rx, ry = xx[None] - cx[:, None, None], yy[None] - cy[:, None, None]
    moment = ((rx * tau[..., 1] - ry * tau[..., 0]) * A_PX).sum(dim=(1, 2))
    return tau.sum(dim=(1, 2)) * A_PX, moment


def test_pure_torsion_on_a_uniform_face_is_a_rigid_turn_carrying_the_moment_and_no_force():
    d = flat_face()
    moment = torch.tensor([2e-3])  # 2 mN m: a 30 mm lever of a 0.13 kg object shared by two pads
    u = model.shear_field(d, torch.zeros(1, 2), CFG, torsion=moment)
    net, carried = _moment_about_centroid(d, u)
    assert torch.allclose(net, torch.zeros_like(net), atol=1e-12)
    assert float(carried[0]) == pytest.approx(2e-3, rel=1e-6)
    # a rigid turn of a uniform face: u = omega z x (r - c), omega = M t / (G J), J = a^4 / 6 of the square face
    side = 50 * P
    omega = 2e-3 * CFG.gel_thickness / (CFG.shear_modulus * (50 * 50 * A_PX) * side**2 / 6)
    # pixel (row 65, col 60): 5.5 px right of the face's centre column (54.5), 0.5 px below its centre row (64.5)
    rx, ry = (60 - 54.5) * P, (65 - 64.5) * P
    assert float(u[0, 65, 60, 0]) == pytest.approx(-omega * ry, rel=2e-3)
    assert float(u[0, 65, 60, 1]) == pytest.approx(omega * rx, rel=2e-3)
    # positive moment turns +x towards +y: right of the centre the surface moves down the rows
    assert float(u[0, 64, 79, 1]) > 0 and float(u[0, 64, 30, 1]) < 0
    assert torch.count_nonzero(u[0][d[0] == 0]) == 0


def test_torsion_and_force_superpose_and_the_moment_follows_a_sphere_print():
    d = sphere_print()
    force, moment = torch.tensor([[0.4, 1.0]]), torch.tensor([-1.5e-3])
    both = model.shear_field(d, force, CFG, torsion=moment)
    assert torch.allclose(both, model.shear_field(d, force, CFG) + model.shear_field(d, torch.zeros(1, 2), CFG,
                                                                                      torsion=moment), atol=1e-12)
    net, carried = _moment_about_centroid(d, both)
    assert torch.allclose(net, force.double(), rtol=1e-5)
    assert float(carried[0]) == pytest.approx(-1.5e-3, rel=1e-5)
    assert torch.count_nonzero(model.shear_field(torch.zeros_like(d), force, CFG, torsion=moment)) == 0
    with pytest.raises(ValueError, match="torsion"):
        model.shear_field(d, force, CFG, torsion=torch.zeros(2))


def test_bad_shapes_raise():
    with pytest.raises(ValueError):
        model.shear_field(torch.zeros(CFG.height, CFG.width), torch.zeros(1, 2), CFG)
    with pytest.raises(ValueError):
        model.shear_field(flat_face(n=2), torch.zeros(3, 2), CFG)


# ------------------------------------------------------------------------------------------- in a scene
@pytest.fixture(scope="module")
def box_env():
    from maniskill_tactile.tactile.probe import TactileProbeEnv

    env = TactileProbeEnv(obs_mode="none", shape="box", size=(0.005, 0.01, 0.004), render_mode=None,
                          sensor_configs=dict(width=8, height=8))
    env.reset(seed=0)
    yield env
    env.close()


@pytest.mark.sim
def test_gel_plane_projection_inverts_the_pad_frames(box_env):
    import numpy as np

    sensor = box_env.tactile
    local = torch.tensor([[0.7, -0.2, -3.0], [-0.1, 0.4, -2.0]], dtype=torch.float64)  # per pad, gel frame
    world = []
    for i, link in enumerate(sensor.links):
        rot = link._objs[0].entity_pose.to_transformation_matrix()[:3, :3] @ sensor._gel_rot[i]
        world.append(torch.from_numpy(np.asarray(rot)) @ local[i])
    got = sensor._in_gel_plane(torch.stack(world)[None])
    assert got.shape == (1, 2, 2)
    assert torch.allclose(got[0].double(), local[:, :2], atol=1e-6)


@pytest.mark.sim
def test_capture_adds_shear_only_when_enabled(box_env):
    box_env.place_against_pad(0, -0.0005, offset=(0.001, 0.002))
    box_env.scene.step()
    sensor = box_env.tactile
    forces = sensor.pad_forces(box_env.obj)
    assert float(forces[0, 0]) > 0.05
    off = sensor.capture(forces, box_env.obj)
    assert all(keys.SHEAR not in reading for reading in off.values())
    sensor.cfg.shear = True
    try:
        on = sensor.capture(forces, box_env.obj)
        tangential = sensor.pad_tangential_forces(box_env.obj)
        bare = sensor.capture()
    finally:
        sensor.cfg.shear = False
    assert tangential.shape == (1, 2, 2) and tangential.dtype == torch.float32
    for i, name in enumerate(sensor.names):
        u = on[name][keys.SHEAR]
        assert u.shape == (1, CFG.height, CFG.width, 2) and u.dtype == torch.float32
        assert torch.equal(on[name][keys.DEFORMATION], off[name][keys.DEFORMATION])
        expected = model.shear_field(on[name][keys.DEFORMATION], tangential[:, i], sensor.cfg)
        assert torch.equal(u, expected)
        assert torch.count_nonzero(u[0][on[name][keys.DEFORMATION][0] == 0]) == 0
        assert keys.SHEAR in bare[name]
        given = torch.tensor([[[0.3, -0.1], [0.0, 0.2]]])
        sensor.cfg.shear = True
        try:
            passed = sensor.capture(forces, box_env.obj, tangential=given)
        finally:
            sensor.cfg.shear = False
        assert torch.equal(passed[name][keys.SHEAR],
                           model.shear_field(passed[name][keys.DEFORMATION], given[:, i], sensor.cfg))
    assert all(keys.SHEAR not in r for r in sensor.capture(forces, box_env.obj, tangential=given).values())


@pytest.mark.sim
def test_physx_contact_impulses_carry_no_friction():
    """Documents the limit of the contact-impulse tangential force (docs/tactile.md): a box squeezed between the
    pads holds its weight by friction, yet the reported impulses lie along the contact normals. Should SAPIEN report
    friction one day, this fails and the docs' caveat (and ``pad_tangential_forces``) should be revisited."""
    import numpy as np

    from maniskill_tactile.tactile.probe import TactileProbeEnv

    env = TactileProbeEnv(obs_mode="none", shape="box", size=(0.01, 0.015, 0.01), kinematic=False, render_mode=None,
                          sensor_configs=dict(width=8, height=8), control_mode="pd_joint_pos")
    try:
        env.reset(seed=0)
        agent, obj = env.agent, env.obj
        obj._bodies[0].disable_gravity = True
        env.place_against_pad(0, 0.005)
        center = (agent.pad_links[0].pose.p + agent.pad_links[1].pose.p) / 2
        obj.set_pose(type(obj.pose).create_from_pq(p=center, q=torch.tensor([[1.0, 0, 0, 0]])))
        action = torch.tensor(np.r_[agent.robot.get_qpos()[0, :7].numpy(), -1.0], dtype=torch.float32)[None]
        for _ in range(30):
            env.step(action)
        obj._bodies[0].disable_gravity = False
        z0 = float(obj.pose.p[0, 2])
        for _ in range(20):
            env.step(action)
        assert abs(float(obj.pose.p[0, 2]) - z0) < 2e-3  # held: friction carries the weight
        assert (env.tactile.pad_forces(obj) > 5.0).all()
        tangential = env.tactile.pad_tangential_forces(obj)
        weight = float(obj._bodies[0].mass) * 9.81
        assert float(tangential.norm(dim=-1).sum()) < 0.1 * weight
    finally:
        env.close()
