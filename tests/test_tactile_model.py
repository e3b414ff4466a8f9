"""Analytic tests of the pure-torch tactile model (no simulator)."""

import math

import pytest
import torch

from maniskill_tactile.tactile import model
from maniskill_tactile.tactile.config import TactileSensorConfig

CFG = TactileSensorConfig()
H, W, P = CFG.height, CFG.width, CFG.pixel_size


def far(n=1):
    return torch.full((n, H, W), math.inf)


def sphere_distance(radius, center=(0.0, 0.0), gap=0.0):
    """Distance from the gel to a sphere whose nearest point touches the gel (plus ``gap``) at ``center``."""
    x, y = model.pixel_centers(CFG, dtype=torch.float64)
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    r2 = (xx - center[0]) ** 2 + (yy - center[1]) ** 2
    d = radius - torch.sqrt((radius**2 - r2).clamp(min=0))
    return torch.where(r2 < radius**2, d + gap, torch.full_like(d, math.inf))[None].float()


def test_flat_face_gives_uniform_patch_of_calibrated_depth_over_overlap_only():
    distance = far()
    distance[0, 40:100, 30:70] = 0.0  # a flat face touching the gel over a 60 x 40 px rectangle
    for force in (1.0, 2.0, 5.0):
        deformation = model.deformation_from_distance(distance, torch.tensor([force]), CFG)
        expected = min(force * CFG.gel_compliance, CFG.max_indentation)
        inside = deformation[0, 40:100, 30:70]
        assert torch.allclose(inside, torch.full_like(inside, expected))
        outside = deformation.clone()
        outside[0, 40:100, 30:70] = 0
        assert outside.abs().max() == 0


def test_two_newtons_on_a_flat_face_pass_the_paper_validity_rule_by_far():
    distance = torch.zeros(1, H, W)
    deformation = model.deformation_from_distance(distance, torch.tensor([2.0]), CFG)
    assert deformation.max() > 3 * model.VALID_DEPTH_THRESHOLD  # "well over" 0.1 mm, not TACTO's exactly-0.1 mm
    # even a 4 x 4 mm face is far above the 100 px count
    small = far()
    n = int(0.004 / P)
    small[0, :n, :n] = 0.0
    count = model.deformed_pixel_count(model.deformation_from_distance(small, torch.tensor([2.0]), CFG))
    assert count.item() == n * n > model.VALID_MIN_PIXELS


def test_sphere_print_is_a_disc_of_radius_sqrt_2Rd():
    radius, force = 0.02, 4.0
    depth = CFG.indentation(force)
    deformation = model.deformation_from_distance(sphere_distance(radius), torch.tensor([force]), CFG)
    disc_radius = math.sqrt((deformation > 0).sum().item() / math.pi) * P
    assert abs(disc_radius - math.sqrt(2 * radius * depth)) < 1.5 * P
    assert deformation.max().item() == pytest.approx(depth, rel=1e-3)


def test_penetration_does_not_deepen_the_print():
    distance = torch.full((1, H, W), -0.0003)
    deformation = model.deformation_from_distance(distance, torch.tensor([2.0]), CFG)
    assert torch.allclose(deformation, torch.full_like(deformation, CFG.indentation(2.0)))


def test_a_sunk_sphere_keeps_its_print_shape():
    radius, force = 0.02, 4.0
    depth = CFG.indentation(force)
    touching = model.deformation_from_distance(sphere_distance(radius), torch.tensor([force]), CFG)
    sunk = model.deformation_from_distance(sphere_distance(radius, gap=-0.0007), torch.tensor([force]), CFG)
    # penetration is part of the indentation, not a plateau (1e-6: no pixel centre sits on the exact apex)
    assert torch.allclose(sunk, touching, atol=1e-6)
    assert sunk.max().item() == pytest.approx(depth, rel=1e-3)


def test_a_touching_pad_closes_a_small_gap_but_not_a_large_one():
    # the seen mesh may lie a little inside the collision geometry: a pad that feels a force is in contact
    radius, force = 0.02, 4.0
    touching = model.deformation_from_distance(sphere_distance(radius), torch.tensor([force]), CFG)
    gapped = model.deformation_from_distance(
        sphere_distance(radius, gap=0.5 * CFG.contact_gap), torch.tensor([force]), CFG
    )
    assert torch.allclose(gapped, touching, atol=1e-6)
    # farther than the contact gap: not what presses the pad, the print only reaches what the indentation reaches
    gap, strong = CFG.contact_gap + 0.0002, 6.0
    assert CFG.indentation(strong) > gap  # so the expected print below is not trivially empty
    far_off = model.deformation_from_distance(sphere_distance(radius, gap=gap), torch.tensor([strong]), CFG)
    assert far_off.max().item() == pytest.approx(CFG.indentation(strong) - gap, abs=1e-6)
    # no force, no print, however close
    assert model.deformation_from_distance(sphere_distance(radius, gap=1e-4), torch.tensor([0.0]), CFG).max() == 0


def test_deformation_grows_monotonically_with_force_and_saturates():
    distance = sphere_distance(0.015).repeat(7, 1, 1)
    forces = torch.tensor([0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 50.0])
    deformation = model.deformation_from_distance(distance, forces, CFG)
    total = deformation.flatten(1).sum(1)
    assert total[0] == 0
    assert torch.all(total[1:] >= total[:-1])
    assert torch.all(total[1:6] > total[:5])  # strictly below saturation
    assert deformation.max() <= CFG.max_indentation + 1e-9
    assert torch.all(deformation[1:] >= deformation[:-1])  # pointwise, too


def test_forces_below_threshold_and_no_contact_give_zero():
    d1 = model.deformation_from_distance(torch.zeros(1, H, W), torch.tensor([CFG.min_force / 2]), CFG)
    d2 = model.deformation_from_distance(far(), torch.tensor([10.0]), CFG)
    assert d1.abs().max() == 0 and d2.abs().max() == 0


def test_no_contact_rgb_is_background_plus_noise_of_sigma():
    bg = model.background(CFG)
    assert 20 < bg.min() and bg.max() < 235  # noise is not clipped, so the std is measurable
    g = torch.Generator().manual_seed(3)
    rgb = model.render_rgb(torch.zeros(8, H, W), CFG, g).float()
    residual = rgb - bg
    assert abs(residual.mean().item()) < 0.05
    # rounding to integers adds 1/12 to the variance
    assert residual.std().item() == pytest.approx(math.sqrt(CFG.noise_sigma**2 + 1 / 12), abs=0.05)
    assert torch.equal(model.render_rgb(torch.zeros(2, H, W), CFG), bg.round().to(torch.uint8).expand(2, H, W, 3))


def test_contact_changes_the_image_only_where_the_gel_is_pressed():
    deformation = model.deformation_from_distance(sphere_distance(0.01), torch.tensor([3.0]), CFG)
    rgb = model.render_rgb(deformation, CFG).float()
    bg = model.background(CFG).round()
    changed = (rgb - bg).abs().amax(-1) > 2
    assert changed.sum() > 200
    pressed = model.gaussian_blur(deformation, CFG.shading_blur_px + 1) > 0  # the blur spreads the shading a bit
    assert not (changed & ~pressed.bool()).any()


def test_rgb_shading_window_equals_full_frame_shading():
    # render_rgb shades only a window around the print; the full-frame formula must give the same image
    dist = torch.cat([sphere_distance(0.01, center=(0.004, -0.006)), sphere_distance(0.03, center=(-0.009, 0.012)),
                      far()])  # two prints (one at the border) and an untouched pad
    deformation = model.deformation_from_distance(dist, torch.tensor([3.0, 5.0, 2.0]), CFG)
    rgb = model.render_rgb(deformation, CFG).float()
    height = -model.gaussian_blur(deformation, CFG.shading_blur_px)
    dirs = torch.tensor(CFG.light_directions)
    colors = torch.tensor(CFG.light_colors)
    flat = dirs[:, 2].clamp(min=0.0) @ colors
    diff = model.shade(model.normals_from_height(height, CFG.pixel_size), CFG) - flat
    full = (model.background(CFG) + 255.0 * CFG.shading_gain * diff).round().clamp(0, 255)
    assert (rgb - full).abs().max() <= 1.0  # float rounding at .5 at most
    assert (rgb != full).float().mean() < 1e-3
    assert (rgb[0] != model.background(CFG).round()).any()  # the print really is drawn


def test_normals_of_a_tilted_plane_and_flat_shading():
    x, y = model.pixel_centers(CFG)
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    height = (0.1 * xx - 0.2 * yy)[None]
    n = model.normals_from_height(height, P)
    expected = torch.tensor([-0.1, 0.2, 1.0]) / math.sqrt(1.05)
    assert torch.allclose(n[0, 1:-1, 1:-1], expected.expand(H - 2, W - 2, 3), atol=1e-4)
    flat = torch.zeros(1, 2, 2, 3)
    flat[..., 2] = 1
    s = model.shade(flat, CFG)
    elev = math.sin(math.radians(CFG.light_elevation))
    assert torch.allclose(s, torch.full_like(s, elev))  # R, G, B lights each contribute sin(elevation)


def test_batch_of_n_equals_n_single_runs():
    forces = torch.tensor([0.0, 1.0, 3.0, 7.0])
    distance = torch.cat([sphere_distance(0.01 + 0.005 * i, center=(0.001 * i, 0.0)) for i in range(4)])
    batched = model.deformation_from_distance(distance, forces, CFG)
    rgb_b = model.render_rgb(batched, CFG, torch.Generator().manual_seed(1))
    g = torch.Generator().manual_seed(1)
    for i in range(4):
        single = model.deformation_from_distance(distance[i : i + 1], forces[i : i + 1], CFG)
        assert torch.equal(single, batched[i : i + 1])
        assert torch.equal(model.render_rgb(single, CFG, g), rgb_b[i : i + 1])


def test_noise_uses_only_the_passed_generator():
    state = torch.random.get_rng_state()
    a = model.render_rgb(torch.zeros(1, H, W), CFG, torch.Generator().manual_seed(5))
    b = model.render_rgb(torch.zeros(1, H, W), CFG, torch.Generator().manual_seed(5))
    assert torch.equal(a, b)
    assert torch.equal(state, torch.random.get_rng_state())


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no cuda"))])
def test_shapes_dtypes_devices(device):
    distance = sphere_distance(0.01).repeat(3, 1, 1).to(device)
    deformation = model.deformation_from_distance(distance, torch.tensor([1.0, 2.0, 3.0], device=device), CFG)
    rgb = model.render_rgb(deformation, CFG, torch.Generator(device=device).manual_seed(0))
    assert deformation.shape == (3, H, W) and deformation.dtype == torch.float32
    assert rgb.shape == (3, H, W, 3) and rgb.dtype == torch.uint8
    assert deformation.device.type == rgb.device.type == device
    assert model.normals_from_height(deformation, P).shape == (3, H, W, 3)
    assert model.deformed_pixel_count(deformation).shape == (3,)


def test_input_validation():
    with pytest.raises(ValueError, match="force"):
        model.deformation_from_distance(torch.zeros(2, H, W), torch.tensor([1.0]), CFG)
    with pytest.raises(ValueError, match="config expects"):
        model.render_rgb(torch.zeros(1, 10, 10), CFG)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(backend="opengl"), "backend"),
        (dict(height=0), "height"),
        (dict(gel_compliance=-1.0), "gel_compliance"),
        (dict(depth_range=0.001, max_indentation=0.002), "depth_range"),
        (dict(light_colors=((1, 0, 0),)), "light_colors"),
        (dict(noise_sigma=-1), "noise_sigma"),
    ],
)
def test_config_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        TactileSensorConfig(**kwargs)


def test_config_defaults_are_tactos_digit():
    cfg = TactileSensorConfig()
    assert (cfg.height, cfg.width) == (160, 120)
    assert (cfg.gel_width, cfg.gel_height) == (0.020, 0.030)
    assert cfg.light_angles == (30.0, 150.0, 270.0) and cfg.noise_sigma == 7.0
    assert cfg.pixel_size * cfg.width == pytest.approx(cfg.gel_width)
    assert cfg.pixel_size * cfg.height <= cfg.gel_height
