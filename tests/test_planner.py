"""Grasp planners on analytic depth images (no simulator)."""

import math

import numpy as np
import pytest
import torch
from synthetic_camera import CAM_H, camera

from maniskill_tactile.grasp.ggcnn import GGCNN, GGCNNPlanner, best_pixel, post_process, prepare_depth
from maniskill_tactile.grasp.planner import AnalyticPlanner, Grasp, GraspPerturbation, deproject, wrap_yaw


def _box_depth(center, yaw, length, width, height, size=300):
    """Depth of a table (z=0) with a box (footprint length x width, rotated by yaw) seen from the camera."""
    k, c2w = camera(size)
    table = deproject(torch.full((1, size, size), CAM_H), k, c2w)[0]  # where each pixel ray meets z = 0
    # rays are near-vertical; intersect each with the box top plane instead where its footprint covers it
    top = deproject(torch.full((1, size, size), CAM_H - height), k, c2w)[0]
    rel = top[..., :2] - torch.tensor(center)
    c, s = math.cos(yaw), math.sin(yaw)
    u = rel[..., 0] * c + rel[..., 1] * s
    v = -rel[..., 0] * s + rel[..., 1] * c
    inside = (u.abs() <= length / 2) & (v.abs() <= width / 2)
    depth = torch.where(inside, torch.full_like(u, CAM_H - height), torch.full_like(u, CAM_H))
    assert torch.allclose(table[..., 2], torch.zeros(size, size), atol=1e-5)
    return depth[None], k, c2w


@pytest.mark.parametrize("yaw", [0.0, 0.4, -1.1, 1.4])
def test_analytic_planner_closes_across_the_narrow_axis(yaw):
    depth, k, c2w = _box_depth((0.03, -0.05), yaw, length=0.10, width=0.04, height=0.06)
    g = AnalyticPlanner(stride=1).plan(depth, k, c2w)
    expected = wrap_yaw(torch.tensor([yaw + math.pi / 2]))
    err = torch.remainder(g.yaw - expected + math.pi / 2, math.pi) - math.pi / 2
    assert abs(float(err)) < math.radians(3)
    assert torch.allclose(g.center[0, :2], torch.tensor([0.03, -0.05]), atol=0.003)
    # measured width = the box's 4 cm (to a pixel) + the planner's margin
    assert float(g.width) == pytest.approx(0.04 + AnalyticPlanner.width_margin, abs=0.004)
    assert float(g.height) == pytest.approx(0.06, abs=1e-4)
    assert float(g.center[0, 2]) == pytest.approx(0.06 - AnalyticPlanner.grasp_depth, abs=1e-4)
    assert 0.0 < float(g.quality) <= 1.0


def test_analytic_planner_strided_matches_full_resolution():
    depth, k, c2w = _box_depth((-0.02, 0.04), 0.7, length=0.09, width=0.05, height=0.03)
    full, strided = (
        AnalyticPlanner(stride=1).plan(depth, k, c2w),
        AnalyticPlanner(stride=2).plan(depth, k, c2w),
    )
    assert torch.allclose(full.center, strided.center, atol=0.002)
    assert float(full.yaw - strided.yaw) == pytest.approx(0.0, abs=math.radians(2))


def test_analytic_planner_is_batched_and_flags_empty_scenes():
    box, k, c2w = _box_depth((0.0, 0.0), 0.0, 0.08, 0.03, 0.05)
    empty = torch.full_like(box, CAM_H)
    g = AnalyticPlanner().plan(torch.cat([box, empty]), k.repeat(2, 1, 1), c2w.repeat(2, 1, 1))
    assert g.center.shape == (2, 3) and g.yaw.shape == (2,)
    assert float(g.quality[0]) > 0 and float(g.quality[1]) == 0.0


def test_perturbation_is_seeded_per_attempt():
    g = Grasp(
        torch.zeros(3, 3) + 0.05,
        torch.zeros(3),
        torch.full((3,), 0.06),
        torch.full((3,), 0.05),
        torch.ones(3),
    )
    p = GraspPerturbation(position_std=0.01, yaw_std=0.3, height_std=0.005, seed=7)
    a, b = p.apply(g, [1, 2, 3]), p.apply(g, [1, 2, 3])
    assert torch.equal(a.center, b.center) and torch.equal(a.yaw, b.yaw)
    c = p.apply(g, [3, 2, 1])  # attempt 3 gets the same draw wherever it sits in the batch
    assert torch.equal(c.center[0], a.center[2])
    assert not torch.equal(a.center[0], a.center[1])
    assert (a.center[:, 2] >= p.min_tcp_z).all()


def test_perturbed_pads_never_rise_above_a_low_objects_top():
    from maniskill_tactile.grasp.planner import MIN_TCP_Z, PAD_HALF_HEIGHT

    n = 400
    low = Grasp(torch.tensor([[0.0, 0.0, MIN_TCP_Z]]).repeat(n, 1), torch.zeros(n), torch.full((n,), 0.010),
                torch.full((n,), 0.05), torch.ones(n))
    tall = Grasp(torch.tensor([[0.0, 0.0, 0.08]]).repeat(n, 1), torch.zeros(n), torch.full((n,), 0.10),
                 torch.full((n,), 0.05), torch.ones(n))
    p = GraspPerturbation(height_std=0.005)
    z_low = p.apply(low, list(range(n))).center[:, 2]
    # the pad's lower edge stays min_overlap below the 10 mm top, and some draws were capped there
    lower_edge = z_low - PAD_HALF_HEIGHT
    assert (lower_edge <= 0.010 - p.min_overlap + 1e-7).all()
    assert (lower_edge > 0.010 - p.min_overlap - 1e-7).sum() > 0.05 * n
    # on a tall object the cap is far above every draw: the plain Gaussian noise (seeded as before)
    z_tall = p.apply(tall, list(range(n))).center[:, 2]
    uncapped = GraspPerturbation(height_std=0.005, min_overlap=-1.0).apply(tall, list(range(n))).center[:, 2]
    assert torch.equal(z_tall, uncapped)


def test_ggcnn_maps_have_the_input_shape():
    net = GGCNN()
    outs = net(torch.randn(2, 1, 300, 300))
    assert [tuple(o.shape) for o in outs] == [(2, 1, 300, 300)] * 4


def test_post_processing_picks_the_quality_argmax():
    q = torch.zeros(2, 1, 300, 300)
    q[0, 0, 40, 250] = 5.0
    q[1, 0, 200, 10] = 5.0
    angle = torch.full_like(q, 0.3)
    qf, ang, width = post_process(q, torch.cos(2 * angle), torch.sin(2 * angle), torch.full_like(q, 0.2))
    r, c = best_pixel(qf)
    assert r.tolist() == [40, 200] and c.tolist() == [250, 10]
    assert torch.allclose(ang[:, 100, 100], torch.tensor(0.3), atol=1e-5)
    assert torch.allclose(width[:, 100, 100], torch.tensor(0.2 * 150), atol=1e-3)


def test_ggcnn_planner_grasps_at_its_best_pixel(tmp_path):
    torch.manual_seed(0)
    path = tmp_path / "ggcnn.pt"
    torch.save(GGCNN().state_dict(), path)
    planner = GGCNNPlanner(path)
    depth, k, c2w = _box_depth((0.0, 0.0), 0.3, 0.08, 0.04, 0.05)
    q, _, _, (r0, c0) = planner.maps(depth)
    r, c = best_pixel(q)
    g = planner.plan(depth, k, c2w)
    expected = deproject(depth, k, c2w)[0, int(r) + r0, int(c) + c0]
    assert torch.allclose(g.center[0, :2], expected[:2], atol=1e-6)
    assert 0.0 <= float(g.width) <= planner.max_opening


def test_ggcnn_weights_must_exist_and_match(tmp_path):
    with pytest.raises(FileNotFoundError):
        GGCNNPlanner(tmp_path / "missing.pt")
    torch.save({"foo": torch.zeros(1)}, tmp_path / "bad.pt")
    with pytest.raises(ValueError):
        GGCNNPlanner(tmp_path / "bad.pt")


def test_prepare_depth_fills_holes_and_centres():
    d = torch.full((1, 320, 310), 0.6)
    d[0, 100, 100] = 0.0
    x, origin = prepare_depth(d)
    assert x.shape == (1, 1, 300, 300) and origin == (10, 5)
    assert torch.allclose(x, torch.zeros_like(x), atol=1e-6)
    assert np.isfinite(x.numpy()).all()


def _layered_depth(layers, size=300):
    """Depth of flat-topped layers ``[(height, inside(xy) -> bool mask), ...]`` on the table: each pixel ray meets
    the highest layer whose footprint it crosses at that layer's height (exact for flat tops)."""
    k, c2w = camera(size)
    depth = torch.full((size, size), CAM_H)
    for height, inside in sorted(layers, key=lambda layer: layer[0]):
        pts = deproject(torch.full((1, size, size), CAM_H - height), k, c2w)[0]
        depth = torch.where(inside(pts[..., :2]), torch.full_like(depth, CAM_H - height), depth)
    return depth[None], k, c2w


def test_analytic_planner_grips_a_bottle_by_its_body_not_its_neck():
    # a 60 x 40 mm body 0.10 m tall with a 15 mm neck up to 0.14 m: the pads must go below the body's top
    body = (0.10, lambda xy: (xy[..., 0].abs() <= 0.03) & (xy[..., 1].abs() <= 0.02))
    neck = (0.14, lambda xy: (xy[..., 0].abs() <= 0.0075) & (xy[..., 1].abs() <= 0.0075))
    depth, k, c2w = _layered_depth([body, neck])
    g = AnalyticPlanner(stride=1).plan(depth, k, c2w)
    assert float(g.height) == pytest.approx(0.14, abs=1e-4)  # the recorded top is still the very top
    assert float(g.center[0, 2]) == pytest.approx(0.10 - AnalyticPlanner.grasp_depth, abs=1e-3)
    assert float(g.width) == pytest.approx(0.04 + AnalyticPlanner.width_margin, abs=0.004)
    # level_quantile=1 is the plain "below the top" rule
    top = AnalyticPlanner(stride=1, level_quantile=1.0).plan(depth, k, c2w)
    assert float(top.center[0, 2]) == pytest.approx(0.14 - AnalyticPlanner.grasp_depth, abs=1e-3)


def test_analytic_planner_grasps_a_wide_jug_across_its_wall():
    # a 120 mm jug (too wide to close around) with a 6 mm wall, 0.10 m tall, on a 6 mm base
    centre = torch.tensor([0.02, -0.03])

    def radius(xy):
        return torch.linalg.norm(xy - centre, dim=-1)

    depth, k, c2w = _layered_depth([(0.006, lambda xy: radius(xy) <= 0.06),
                                    (0.10, lambda xy: (radius(xy) <= 0.06) & (radius(xy) >= 0.054))])
    g = AnalyticPlanner(stride=1).plan(depth, k, c2w)
    # on the wall, closing across it (radially), opened to the wall's thickness plus the margin
    r = float(torch.linalg.norm(g.center[0, :2] - centre))
    assert r == pytest.approx(0.057, abs=0.003)
    radial = torch.atan2(*(g.center[0, :2] - centre).flip(0))
    err = torch.remainder(g.yaw[0] - radial + math.pi / 2, math.pi) - math.pi / 2
    assert abs(float(err)) < math.radians(5)
    assert float(g.width) == pytest.approx(0.006 + AnalyticPlanner.width_margin, abs=0.004)
    assert float(g.center[0, 2]) == pytest.approx(0.10 - AnalyticPlanner.grasp_depth, abs=1e-3)


def test_a_wide_flat_box_is_not_mistaken_for_a_rim():
    depth, k, c2w = _box_depth((0.0, 0.0), 0.3, length=0.12, width=0.10, height=0.05)
    g = AnalyticPlanner(stride=1).plan(depth, k, c2w)
    assert torch.allclose(g.center[0, :2], torch.zeros(2), atol=0.003)  # centred, not at an edge
    assert float(g.quality) == 0.0  # and honestly reported as not fitting


def test_analytic_planner_keeps_a_width_step_out_from_under_the_pads():
    # a flat screwdriver, lying: a 40 x 36 mm handle, 25 mm tall, on an 88 x 8 mm shaft, 12 mm tall (x in
    # [-88, 0]). The footprint's centroid lies ~1 mm from the step, so pads centred there (20 mm wide) press the
    # handle's end with their side edge, outside the imaged gel, with nothing in front of the gel (issue 15: the
    # flat screwdriver and scissors scans). The grasp must sit on a section that stays flat under the pads.
    handle = (0.025, lambda xy: (xy[..., 0] >= 0.0) & (xy[..., 0] <= 0.04) & (xy[..., 1].abs() <= 0.018))
    shaft = (0.012, lambda xy: (xy[..., 0] >= -0.088) & (xy[..., 0] <= 0.0) & (xy[..., 1].abs() <= 0.004))
    depth, k, c2w = _layered_depth([shaft, handle])
    planner = AnalyticPlanner(stride=1)
    g = planner.plan(depth, k, c2w)
    x = float(g.center[0, 0])
    pixel = CAM_H / 362.0
    # the 20 mm pads lie on one section but for at most a fifth of their width (before: centred on the step)
    assert abs(x) >= 0.010 - 0.2 * 0.020
    assert abs(float(g.center[0, 1])) < 0.003  # centred across the bar
    on_handle = x > 0
    local_width, local_top = (0.036, 0.025) if on_handle else (0.008, 0.012)
    assert float(g.width) == pytest.approx(local_width + planner.width_margin, abs=2 * pixel)
    # the recorded top is the one under the pads (the perturbation keeps the pads overlapping *that*)
    assert float(g.height) == pytest.approx(local_top, abs=1e-4)
    # and a plain box is still grasped at its centroid
    box = AnalyticPlanner(stride=1).plan(*_box_depth((0.01, -0.02), 0.5, length=0.12, width=0.03, height=0.02))
    assert torch.allclose(box.center[0, :2], torch.tensor([0.01, -0.02]), atol=0.003)


def _points(depth, k, c2w):
    return deproject(depth, k, c2w).flatten(1, 2)


def test_open_pads_clear_sees_a_pad_landing_on_the_object():
    from maniskill_tactile.grasp.planner import MIN_TCP_Z, PAD_DEPTH, PAD_HALF_WIDTH, open_pads_clear

    # a 10 mm high bar, 30 mm wide across the closing line (x), lying along y
    pts = _points(*_box_depth((0.0, 0.0), math.pi / 2, length=0.20, width=0.030, height=0.010))
    open_w = torch.tensor([0.060])

    def grasp(x, z=MIN_TCP_Z, yaw=0.0):
        return Grasp(torch.tensor([[x, 0.0, z]]), torch.tensor([yaw]), torch.tensor([0.010]),
                     torch.tensor([0.040]), torch.ones(1))

    # centred: the open pads (gel faces at +-30 mm) come down on the table beside the bar
    assert open_pads_clear(grasp(0.0), pts, open_w).item()
    # shifted 20 mm across: the right pad's footprint (10..25.2 mm from the bar's centre) covers the bar's edge at 15 mm
    assert not open_pads_clear(grasp(-0.020), pts, open_w).item()
    # shifted beyond the pad's depth: the bar lies between the gel face and the TCP again, or past the pad
    assert open_pads_clear(grasp(-0.015 - 0.030 - PAD_DEPTH - 0.002), pts, open_w).item()
    # high enough that the pad's lower edge stays above the bar's top
    assert open_pads_clear(grasp(-0.020, z=0.010 + 0.0134 + 0.0011), pts, open_w).item()
    # turned a quarter: the bar now runs along the closing line, under both pads within their half-width
    assert not open_pads_clear(grasp(0.0, yaw=math.pi / 2), pts, open_w).item()
    # a bar narrower than the pad's half-width offset along the pad: beyond the pad's side, nothing is hit
    thin = _points(*_box_depth((0.0, PAD_HALF_WIDTH + 0.004), 0.0, length=0.20, width=0.004, height=0.010))
    assert open_pads_clear(grasp(0.0), thin, open_w).item()


def test_apply_clear_redraws_only_the_landings():
    from maniskill_tactile.grasp.planner import open_pads_clear

    # a 10 mm high wall 35-70 mm to the +x side; the planned grasp's +x pad spans 15-30.2 mm, clear of it, and the
    # perturbation's shift or turn puts it on the wall in some draws
    pts = _points(*_box_depth((0.0525, 0.0), 0.0, length=0.035, width=0.20, height=0.010))
    n = 64
    g = Grasp(torch.tensor([[0.0, 0.0, 0.0154]]).repeat(n, 1), torch.zeros(n), torch.full((n,), 0.010),
              torch.full((n,), 0.020), torch.ones(n))
    open_w = torch.full((n,), 0.030)
    p = GraspPerturbation(position_std=0.01, yaw_std=0.25, seed=3)
    seeds = list(range(100, 100 + n))
    once = p.apply(g, seeds)
    before = open_pads_clear(once, pts, open_w)
    assert 0 < int((~before).sum()) < n  # some first draws land on the wall
    out, draws = p.apply_clear(g, seeds, pts, open_w)
    after = open_pads_clear(out, pts, open_w)
    # clear first draws are kept bit for bit; the landings got a later draw that is clear
    assert torch.equal(out.center[before], once.center[before]) and (draws[before] == 0).all()
    assert after.all() and (draws[~before] > 0).all()
    # the redraw is seeded: the same attempt gets the same grasp again, alone or in another batch
    i = int(torch.nonzero(~before)[0])
    one = Grasp(g.center[i:i + 1], g.yaw[i:i + 1], g.height[i:i + 1], g.width[i:i + 1], g.quality[i:i + 1])
    alone, d1 = p.apply_clear(one, [seeds[i]], pts, open_w[:1])
    assert torch.equal(alone.center[0], out.center[i]) and int(d1[0]) == int(draws[i])
    # redraws=0: the first draw, landing or not
    none, d0 = GraspPerturbation(position_std=0.01, yaw_std=0.25, seed=3, redraws=0).apply_clear(g, seeds, pts, open_w)
    assert torch.equal(none.center, once.center) and (d0 == 0).all()


def test_grasp_lever_is_the_centroids_distance_from_the_closing_axis_and_survives_perturbation():
    # closing along x (yaw 0) through the origin: a centroid 2 cm along the axis has no lever, 2 cm across it 2 cm
    centre = torch.zeros(4, 3)
    yaw = torch.tensor([0.0, 0.0, math.pi / 2, math.pi / 4])
    xy = torch.tensor([[0.02, 0.0], [0.0, 0.02], [0.0, 0.02], [0.01, 0.01]])
    g = Grasp(centre, yaw, torch.full((4,), 0.03), torch.full((4,), 0.05), torch.ones(4), object_xy=xy)
    torch.testing.assert_close(g.lever(), torch.tensor([0.0, 0.02, 0.0, 0.0]))
    assert Grasp(centre, yaw, g.height, g.width, g.quality).lever() is None
    moved = GraspPerturbation(seed=3).apply(g, [1, 2, 3, 4])
    torch.testing.assert_close(moved.object_xy, xy)  # the noise moves the grasp, not the object it was planned on
    assert not torch.allclose(moved.lever(), g.lever())
    cleared, _ = GraspPerturbation(seed=3).apply_clear(g, [1, 2, 3, 4], torch.full((4, 1, 3), float("nan")),
                                                        torch.full((4,), 0.06))  # fmt: skip
    torch.testing.assert_close(cleared.object_xy, xy)


def test_visible_centroid_of_a_box_seen_from_above_is_its_centre():
    from maniskill_tactile.grasp.episode import _object_points, visible_centroid

    depth, k, c2w = _box_depth((0.03, -0.01), 0.5, 0.08, 0.03, 0.04)
    xy = visible_centroid(_object_points(depth, {"intrinsic": k, "cam2world": c2w}))
    torch.testing.assert_close(xy, torch.tensor([[0.03, -0.01]]), atol=1e-3, rtol=0)
