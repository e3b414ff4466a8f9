"""The package imports, registers with ManiSkill, and SAPIEN renders on this machine."""

import numpy as np
import pytest


def test_package_imports():
    import maniskill_tactile

    assert maniskill_tactile.__version__


def test_doctor_reports_render_device(capsys):
    from maniskill_tactile import doctor

    assert doctor.main([]) == 0
    out = capsys.readouterr().out
    assert "render device" in out and "NONE" not in out


@pytest.mark.sim
def test_sapien_camera_renders_non_constant_image():
    import sapien

    scene = sapien.Scene()
    scene.set_ambient_light([0.3, 0.3, 0.3])
    scene.add_directional_light([0.2, 0.2, -1], [1.0, 1.0, 1.0])
    builder = scene.create_actor_builder()
    builder.add_box_visual(half_size=[0.1, 0.1, 0.1], material=sapien.render.RenderMaterial(base_color=[1, 0, 0, 1]))
    builder.build_static(name="box")
    cam = scene.add_camera("cam", 64, 48, 1.0, 0.01, 10.0)
    cam.set_local_pose(sapien.Pose([-0.5, 0, 0.0]))
    scene.update_render()
    cam.take_picture()
    rgb = cam.get_picture("Color")[..., :3]
    assert rgb.shape == (48, 64, 3)
    assert np.ptp(rgb) > 0.1, "rendered image is constant"
    pos = cam.get_picture("Position")  # float camera-frame positions: the tactile depth source
    assert pos.dtype == np.float32 and np.isclose(-pos[24, 32, 2], 0.4, atol=1e-3)
