"""Analytic tests of the pure-torch tactile model (no simulator)."""

import math

import pytest
import torch

from maniskill_tactile.tactile import model
from maniskill_tactile.tactile.config import TactileSensorConfig

CFG = TactileSensorConfig()  # the default, pressure-based gel
TACTO = TactileSensorConfig(gel_model="tacto")  # TACTO's force-only calibration, kept for comparison
H, W, P = CFG.height, CFG.width, CFG.pixel_size
K = CFG.gel_stiffness  # N/m^3


def far(n=1):
    return torch.full((n, H, W), math.inf)


def sphere_distance(radius, center=(0.0, 0.0), gap=0.0):
    """Distance from the gel to a sphere whose nearest point touches the gel (plus ``gap``) at ``center``."""
    x, y = model.pixel_centers(CFG, dtype=torch.float64)
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    r2 = (xx - center[0]) ** 2 + (yy - center[1]) ** 2
    d = radius - torch.sqrt((radius**2 - r2).clamp(min=0))
    return torch.where(r2 < radius**2, d + gap, torch.full_like(d, math.inf))[None].float()


def test_tacto_flat_face_gives_uniform_patch_of_calibrated_depth_over_overlap_only():
    distance = far()
    distance[0, 40:100, 30:70] = 0.0  # a flat face touching the gel over a 60 x 40 px rectangle
    for force in (1.0, 2.0, 5.0):
        deformation = model.deformation_from_distance(distance, torch.tensor([force]), TACTO)
        expected = min(force * TACTO.gel_compliance, TACTO.max_indentation)
        inside = deformation[0, 40:100, 30:70]
        assert torch.allclose(inside, torch.full_like(inside, expected))
        outside = deformation.clone()
        outside[0, 40:100, 30:70] = 0
        assert outside.abs().max() == 0


def test_tacto_two_newtons_on_a_flat_face_pass_the_paper_validity_rule_by_far():
    distance = torch.zeros(1, H, W)
    deformation = model.deformation_from_distance(distance, torch.tensor([2.0]), TACTO)
    assert deformation.max() > 3 * model.VALID_DEPTH_THRESHOLD  # "well over" 0.1 mm, not TACTO's exactly-0.1 mm
    # even a 4 x 4 mm face is far above the 100 px count
    small = far()
    n = int(0.004 / P)
    small[0, :n, :n] = 0.0
    count = model.deformed_pixel_count(model.deformation_from_distance(small, torch.tensor([2.0]), TACTO))
    assert count.item() == n * n > model.VALID_MIN_PIXELS


def test_tacto_sphere_print_is_a_disc_of_radius_sqrt_2Rd():
    radius, force = 0.02, 4.0
    depth = TACTO.indentation(force)
    deformation = model.deformation_from_distance(sphere_distance(radius), torch.tensor([force]), TACTO)
    disc_radius = math.sqrt((deformation > 0).sum().item() / math.pi) * P
    assert abs(disc_radius - math.sqrt(2 * radius * depth)) < 1.5 * P
    assert deformation.max().item() == pytest.approx(depth, rel=1e-3)


def test_tacto_penetration_does_not_deepen_the_print():
    distance = torch.full((1, H, W), -0.0003)
    deformation = model.deformation_from_distance(distance, torch.tensor([2.0]), TACTO)
    assert torch.allclose(deformation, torch.full_like(deformation, TACTO.indentation(2.0)))


def test_tacto_a_sunk_sphere_keeps_its_print_shape():
    radius, force = 0.02, 4.0
    depth = TACTO.indentation(force)
    touching = model.deformation_from_distance(sphere_distance(radius), torch.tensor([force]), TACTO)
    sunk = model.deformation_from_distance(sphere_distance(radius, gap=-0.0007), torch.tensor([force]), TACTO)
    # penetration is part of the indentation, not a plateau (1e-6: no pixel centre sits on the exact apex)
    assert torch.allclose(sunk, touching, atol=1e-6)
    assert sunk.max().item() == pytest.approx(depth, rel=1e-3)


def test_tacto_a_touching_pad_closes_a_small_gap_but_not_a_large_one():
    # the seen mesh may lie a little inside the collision geometry: a pad that feels a force is in contact
    radius, force = 0.02, 4.0
    touching = model.deformation_from_distance(sphere_distance(radius), torch.tensor([force]), TACTO)
    gapped = model.deformation_from_distance(
        sphere_distance(radius, gap=0.5 * TACTO.contact_gap), torch.tensor([force]), TACTO
    )
    assert torch.allclose(gapped, touching, atol=1e-6)
    # farther than the contact gap: not what presses the pad, the print only reaches what the indentation reaches
    gap, strong = TACTO.contact_gap + 0.0002, 6.0
    assert TACTO.indentation(strong) > gap  # so the expected print below is not trivially empty
    far_off = model.deformation_from_distance(sphere_distance(radius, gap=gap), torch.tensor([strong]), TACTO)
    assert far_off.max().item() == pytest.approx(TACTO.indentation(strong) - gap, abs=1e-6)
    # no force, no print, however close
    assert model.deformation_from_distance(sphere_distance(radius, gap=1e-4), torch.tensor([0.0]), TACTO).max() == 0


def test_tacto_deformation_grows_monotonically_with_force_and_saturates():
    distance = sphere_distance(0.015).repeat(7, 1, 1)
    forces = torch.tensor([0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 50.0])
    deformation = model.deformation_from_distance(distance, forces, TACTO)
    total = deformation.flatten(1).sum(1)
    assert total[0] == 0
    assert torch.all(total[1:] >= total[:-1])
    assert torch.all(total[1:6] > total[:5])  # strictly below saturation
    assert deformation.max() <= TACTO.max_indentation + 1e-9
    assert torch.all(deformation[1:] >= deformation[:-1])  # pointwise, too


def test_tacto_forces_below_threshold_and_no_contact_give_zero():
    d1 = model.deformation_from_distance(torch.zeros(1, H, W), torch.tensor([TACTO.min_force / 2]), TACTO)
    d2 = model.deformation_from_distance(far(), torch.tensor([10.0]), TACTO)
    assert d1.abs().max() == 0 and d2.abs().max() == 0


# ------------------------------------------------------------------------------ pressure-based gel (the default)
def paraboloid_distance(radius, center=(0.0, 0.0)):
    """Distance r^2 / 2R of a sphere's paraboloid approximation, under which a Winkler gel is exactly analytic."""
    x, y = model.pixel_centers(CFG, dtype=torch.float64)
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    return (((xx - center[0]) ** 2 + (yy - center[1]) ** 2) / (2 * radius))[None].float()


def disc_tolerance(a):
    """Relative bound on the pixel sum of a paraboloid print of contact radius ``a`` vs its integral.

    Midpoint rule per pixel: inside the contact the quadratic costs p^4/(12R) per pixel, A_c p^2/(12R) in all;
    a pixel cut by the contact circle errs by at most slope x its half-diagonal x its area, (a/R)(p/sqrt2)p^2, and
    all such pixels lie in the annulus a +- sqrt2 p, so there are at most 4 sqrt2 pi a / p of them. Over the
    print's volume pi a^4 / (4R) that is (16 + 1/3) p^2 / a^2, and the solved approach (force ~ delta^2) errs by
    half of it.
    """
    return (16 + 1 / 3) * P**2 / a**2


def test_flat_punch_is_pressed_uniformly_by_F_over_kA():
    distance = far()
    distance[0, 40:100, 30:70] = 0.0  # a flat face touching the gel over a 60 x 40 px rectangle
    area = 60 * 40 * P**2
    for force in (0.5, 1.0, 2.0, 5.0):
        deformation = model.deformation_from_distance(distance, torch.tensor([force]), CFG)
        inside = deformation[0, 40:100, 30:70]
        expected = force / (K * area)
        assert expected < CFG.max_indentation  # not clipped, so the formula is what is tested
        assert torch.allclose(inside, torch.full_like(inside, expected), rtol=1e-5)
        deformation[0, 40:100, 30:70] = 0
        assert deformation.abs().max() == 0


def test_a_flat_face_twice_as_large_is_pressed_half_as_deep():
    # the TACTO model presses both the same; a pressure-based gel spreads the force
    small, large = far(), far()
    small[0, 40:80, 30:70] = 0.0
    large[0, 40:120, 30:70] = 0.0
    d_small = model.deformation_from_distance(small, torch.tensor([3.0]), CFG).max()
    d_large = model.deformation_from_distance(large, torch.tensor([3.0]), CFG).max()
    assert d_small.item() == pytest.approx(2 * d_large.item(), rel=1e-5)


@pytest.mark.parametrize("radius, force", [(0.01, 0.5), (0.02, 2.0), (0.05, 5.0)])
def test_paraboloid_gives_F_equal_k_pi_R_delta_squared_and_a_disc_of_radius_sqrt_2R_delta(radius, force):
    delta = math.sqrt(force / (K * math.pi * radius))
    a = math.sqrt(2 * radius * delta)
    assert delta < CFG.max_indentation and 2 * a < CFG.gel_width  # the whole disc lies on the unclipped gel
    deformation = model.deformation_from_distance(paraboloid_distance(radius), torch.tensor([force]), CFG)
    solved = deformation.max().item()  # the apex sits between pixel centres: add its depth back below
    apex_gap = (P / 2) ** 2 * 2 / (2 * radius)  # the four centre pixels lie p/sqrt2 from the apex
    assert solved + apex_gap == pytest.approx(delta, rel=disc_tolerance(a) / 2)
    # pixel centres inside the disc: the count errs by at most the pixels within p/sqrt2 of its rim
    a_px = math.sqrt((deformation > 0).sum().item() / math.pi) * P
    assert abs(a_px - a) <= math.sqrt(2) * P + a * disc_tolerance(a) / 4
    # the force balance itself is exact up to float rounding
    assert (deformation.double().sum() * K * P**2).item() == pytest.approx(force, rel=1e-5)


def test_real_sphere_follows_the_spherical_cap_volume():
    # the exact sphere carries k * pi * delta^2 * (R - delta / 3): the paraboloid formula is its small-delta limit
    radius, force = 0.015, 3.0
    delta = math.sqrt(force / (K * math.pi * radius))
    for _ in range(20):  # fixed point of the cap formula
        delta = math.sqrt(force / (K * math.pi * (radius - delta / 3)))
    deformation = model.deformation_from_distance(sphere_distance(radius), torch.tensor([force]), CFG)
    a = math.sqrt(delta * (2 * radius - delta))
    apex_gap = radius - math.sqrt(radius**2 - P**2 / 2)
    assert deformation.max().item() + apex_gap == pytest.approx(delta, rel=disc_tolerance(a) / 2)
    # the cap term is really resolved here: it moves delta by more than the tolerance
    assert delta / math.sqrt(force / (K * math.pi * radius)) - 1 > disc_tolerance(a) / 2


def test_depth_and_area_of_a_print_both_grow_with_force():
    forces = torch.tensor([0.25, 0.5, 1.0, 2.0, 4.0, 8.0])
    for distance in (sphere_distance(0.015), paraboloid_distance(0.04)):
        deformation = model.deformation_from_distance(distance.repeat(len(forces), 1, 1), forces, CFG)
        depth = deformation.flatten(1).amax(1)
        area = (deformation > 0).flatten(1).sum(1)
        assert torch.all(depth[1:] > depth[:-1]) and torch.all(area[1:] > area[:-1])
        # Winkler sphere: depth ~ F^(1/2), so doubling the force deepens by sqrt 2 (to the pixel tolerance)
        ratio = depth[1:] / depth[:-1]
        assert torch.allclose(ratio, torch.full_like(ratio, math.sqrt(2)), rtol=0.06)


def test_batched_rows_are_solved_independently():
    shapes = [sphere_distance(0.01), paraboloid_distance(0.03, center=(0.003, -0.004)), far(), torch.zeros(1, H, W)]
    forces = torch.tensor([1.0, 6.0, 3.0, 2.5])
    batched = model.deformation_from_distance(torch.cat(shapes), forces, CFG)
    for i, shape in enumerate(shapes):
        single = model.deformation_from_distance(shape, forces[i : i + 1], CFG)
        assert torch.allclose(batched[i : i + 1], single, rtol=1e-6, atol=1e-10), i
    carried = batched.double().flatten(1).sum(1) * K * P**2
    assert torch.allclose(carried, torch.tensor([1.0, 6.0, 0.0, 2.5], dtype=torch.float64), rtol=1e-5)
    # the same distances under a different force give a different print: no row leaks into another
    swapped = model.deformation_from_distance(torch.cat(shapes), forces.flip(0), CFG)
    assert not torch.allclose(swapped[0], batched[0])


def test_pressure_gel_zero_force_and_no_contact_give_no_print():
    d = sphere_distance(0.015)
    for force in (0.0, CFG.min_force / 2):
        assert model.deformation_from_distance(d, torch.tensor([force]), CFG).abs().max() == 0
    assert model.deformation_from_distance(far(), torch.tensor([10.0]), CFG).abs().max() == 0
    # farther than the gel can be pressed in (and than the contact gap): nothing to print, however strong
    away = sphere_distance(0.015, gap=CFG.max_indentation + CFG.contact_gap)
    assert model.deformation_from_distance(away, torch.tensor([50.0]), CFG).abs().max() == 0
    assert model.approach_from_force(far(0), torch.zeros(0), K, P**2, CFG.max_indentation).shape == (0,)


def test_force_beyond_what_the_gel_can_take_is_clipped_at_max_indentation():
    # a 2 x 2 mm face would need F / (k A) = 50 N / (4e7 * 4e-6) = 0.31 m: the print saturates at the cap instead
    distance = far()
    n = int(round(0.002 / P))
    distance[0, :n, :n] = 0.0
    deformation = model.deformation_from_distance(distance, torch.tensor([50.0]), CFG)
    assert torch.allclose(deformation[0, :n, :n], torch.full((n, n), CFG.max_indentation))
    assert deformation.max() <= CFG.max_indentation <= CFG.gel_thickness
    carried = (deformation.double().sum() * K * P**2).item()
    assert carried == pytest.approx(K * (n * P) ** 2 * CFG.max_indentation, rel=1e-5) and carried < 50.0


def test_pressure_gel_keeps_penetration_and_gap_rules():
    # the rigid solver's penetration and the mesh-vs-collision gap are handled before the solve, as for TACTO
    radius, force = 0.02, 4.0
    touching = model.deformation_from_distance(sphere_distance(radius), torch.tensor([force]), CFG)
    sunk = model.deformation_from_distance(sphere_distance(radius, gap=-0.0007), torch.tensor([force]), CFG)
    gapped = model.deformation_from_distance(sphere_distance(radius, gap=0.5 * CFG.contact_gap), torch.tensor([force]), CFG)
    assert torch.allclose(sunk, touching, atol=1e-6) and torch.allclose(gapped, touching, atol=1e-6)


def test_max_approach_bounds_every_solved_print():
    forces = torch.tensor([0.0, 0.01, 1.0, 5.0, 80.0])
    bound = model.max_approach(forces, CFG)
    deformation = model.deformation_from_distance(sphere_distance(0.005).repeat(5, 1, 1), forces, CFG)
    assert torch.all(deformation.flatten(1).amax(1) <= bound + 1e-9)
    assert bound[0] == 0 and bound[1] == 0  # below min_force: nothing needs to be looked at
    assert torch.equal(model.max_approach(forces, TACTO), TACTO.indentation(forces))


def test_validity_rule_under_the_pressure_gel():
    # ">= 100 px deformed by > 0.1 mm" becomes, for a flat face of area A, F > k A t: a mean pressure above k t
    # (4 kPa by default). A face over the whole image needs 2.13 N, so the paper's 2 N close alone can fail it.
    t, n_min = model.VALID_DEPTH_THRESHOLD, model.VALID_MIN_PIXELS
    full = H * W * P**2
    f_min = K * full * t
    assert 2.0 < f_min < 2.2
    face = torch.zeros(2, H, W)
    counts = model.deformed_pixel_count(model.deformation_from_distance(face, torch.tensor([0.99, 1.01]) * f_min, CFG))
    assert counts.tolist() == [0, H * W]
    # a sphere passes once its disc above t holds 100 px: 2 pi R (delta - t) = 100 p^2, i.e. from under 0.1 N on
    # (R = 15 mm: 0.03 N, below min_force, so any sensed force passes; R = 50 mm: 0.075 N)
    radius = 0.05
    delta = t + n_min * P**2 / (2 * math.pi * radius)
    f_sphere = K * math.pi * radius * delta**2
    assert CFG.min_force < 0.8 * f_sphere and f_sphere < 0.1
    forces = torch.tensor([0.8, 1.25]) * f_sphere
    counts = model.deformed_pixel_count(model.deformation_from_distance(paraboloid_distance(radius).repeat(2, 1, 1), forces, CFG))
    assert counts[0] < n_min < counts[1]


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


def test_groups_solve_and_draw_each_batch_as_its_own_call():
    # the sensor passes all pads at once (groups / noise_draws); each pad must get the numbers of its own call,
    # which one joint batch does not always give (it keeps stepping a pad that has converged)
    g = torch.Generator().manual_seed(0)
    x, y = model.pixel_centers(CFG, dtype=torch.float64)
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    joint_differs = 0
    for case in range(200):
        maps = []
        for _ in range(2):
            r = float(torch.rand(1, generator=g)) * 0.05 + 0.003
            cx, cy = ((torch.rand(2, generator=g) - 0.5) * 0.02).tolist()
            d = ((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * r)
            d = d + torch.rand(d.shape, generator=g, dtype=torch.float64) * 1e-5 * (case % 2)
            maps.append(torch.where(d < 0.003, d, torch.full_like(d, math.inf)).float())
        dist, forces = torch.stack(maps), torch.rand(2, generator=g) * 10
        alone = torch.cat([model.deformation_from_distance(dist[k : k + 1], forces[k : k + 1], CFG) for k in range(2)])
        assert torch.equal(model.deformation_from_distance(dist, forces, CFG, groups=2), alone), case
        joint_differs += not torch.equal(model.deformation_from_distance(dist, forces, CFG), alone)
        if case % 20 == 0:
            g1, g2 = torch.Generator().manual_seed(case), torch.Generator().manual_seed(case)
            rgb = model.render_rgb(alone, CFG, g1, noise_draws=2)
            assert torch.equal(rgb, torch.cat([model.render_rgb(alone[k : k + 1], CFG, g2) for k in range(2)]))
            assert torch.equal(g1.get_state(), g2.get_state())
    assert joint_differs > 0  # the test can tell grouped from joint solving
    with pytest.raises(ValueError, match="groups=2"):
        model.deformation_from_distance(far(3), torch.ones(3), CFG, groups=2)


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
        (dict(gel_model="hertz"), "gel_model"),
        (dict(gel_modulus=0.0), "gel_modulus"),
        (dict(gel_thickness=0.0015, camera_offset=0.001), "max_indentation"),
    ],
)
def test_config_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        TactileSensorConfig(**kwargs)


def test_config_defaults_are_tactos_digit():
    cfg = TactileSensorConfig()
    assert (cfg.height, cfg.width) == (160, 120)
    assert cfg.gel_width == 0.020 and cfg.gel_height == pytest.approx(0.0267, abs=1e-4)
    assert cfg.light_angles == (30.0, 150.0, 270.0) and cfg.noise_sigma == 7.0
    # square pixels spanning the whole gel face, TACTO's image over panda_digit's pad
    assert cfg.pixel_size * cfg.width == pytest.approx(cfg.gel_width)
    assert cfg.pixel_size * cfg.height == pytest.approx(cfg.gel_height)


def test_a_gel_taller_than_the_image_warns_of_its_unseen_strips():
    with pytest.warns(UserWarning, match="1.7 mm strips"):
        TactileSensorConfig(gel_height=0.030)
