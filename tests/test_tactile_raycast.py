"""The ray caster casts only the rays that can hit, and ``capture`` only as far as anything can press the gel:
neither may change a single number (every pixel cast through the whole slab gives the same maps and prints)."""

import numpy as np
import pytest
import torch
import trimesh
from transforms3d.quaternions import quat2mat

from maniskill_tactile import keys
from maniskill_tactile.tactile import model
from maniskill_tactile.tactile.config import TactileSensorConfig
from maniskill_tactile.tactile.probe import TactileProbeEnv
from maniskill_tactile.tactile.sensor import _View

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def sphere_env():
    env = TactileProbeEnv(obs_mode="none", shape="sphere", size=0.015, render_mode=None,
                          sensor_configs=dict(width=8, height=8), tactile_cfg=TactileSensorConfig(backend="raycast"))
    env.reset(seed=0)
    yield env
    env.close()


def meshes():
    noisy = trimesh.creation.icosphere(subdivisions=4, radius=0.012)
    noisy.vertices += np.random.default_rng(1).normal(scale=3e-4, size=noisy.vertices.shape)  # a scan-like surface
    return {"fine sphere": trimesh.creation.icosphere(subdivisions=5, radius=0.015), "noisy sphere": noisy,
            "box": trimesh.creation.box(extents=(0.03, 0.01, 0.02)), "cylinder": trimesh.creation.cylinder(0.008, 0.05)}


def test_culled_ray_cast_equals_casting_every_pixel(sphere_env):
    sensor = sphere_env.tactile
    cfg = sensor.cfg
    every = np.arange(cfg.height * cfg.width)
    rng = np.random.default_rng(0)
    culled = 0
    for name, mesh in meshes().items():
        rm = sensor._ray_mesh(mesh)
        reach = float(np.max(mesh.extents)) / 2
        for _ in range(12):
            q = rng.normal(size=4)
            rot = quat2mat(q / np.linalg.norm(q))
            # the mesh centre in front of the gel, anywhere over the image (or past its edge), nearest point -1..3 mm
            trans = np.array([rng.uniform(-0.012, 0.012), rng.uniform(-0.015, 0.015),
                              reach + rng.uniform(-0.005, 0.003)])
            view = _View(rm, rot, trans)
            for limit in (0.002, 0.003, cfg.depth_range):
                out = np.full((cfg.height, cfg.width), np.inf, dtype=np.float32)
                sensor._raycast_one(view, limit, out)
                full = sensor._cast(view, every, limit).astype(np.float32).reshape(cfg.height, cfg.width)
                assert np.array_equal(out, full), (name, limit)
                culled += len(sensor._pixels_under(rm, view.verts, -cfg.camera_offset, limit)) < every.size
    assert culled > 0  # the culling did skip rays


def test_capture_prints_equal_those_of_the_whole_slab(sphere_env):
    sensor = sphere_env.tactile
    rng = np.random.default_rng(1)
    shifted = 0
    try:
        for gel_model in ("pressure", "tacto"):
            sensor.cfg.gel_model = gel_model
            for case in range(16):
                # touching (the model re-zeroes at the nearest point), sunk in, or in front within the contact gap
                gap = (0.0, -4e-4, 3e-4, 8e-4)[case % 4]
                offset = (rng.uniform(-0.008, 0.008), rng.uniform(-0.01, 0.01))
                sphere_env.place_against_pad(case % 2, gap, offset=offset)
                forces = torch.tensor([[rng.choice([0.03, 0.5, 2.0, 5.0, 15.0]), rng.choice([0.0, 1.0, 5.0])]])
                obs = sensor.capture(forces, sphere_env.obj)
                whole = sensor.distance_maps(sphere_env.obj, {n: sensor.cfg.depth_range for n in sensor.names})
                for i, name in enumerate(sensor.names):
                    expected = model.deformation_from_distance(whole[name], forces[:, i], sensor.cfg)
                    assert torch.equal(obs[name][keys.DEFORMATION], expected), (gel_model, case, name)
                    shifted += bool(gap > 0 and expected.max() > 0)
    finally:
        sensor.cfg.gel_model = "pressure"
    assert shifted > 0  # prints across the contact gap were checked
