"""GraspPerturbation(mode="along_axis"): grasps spread along the overhead footprint's principal axis (no simulator)."""

import dataclasses
import math

import numpy as np
import pytest
import torch
from synthetic_camera import CAM_H, camera

from maniskill_tactile.grasp.planner import (
    MIN_TCP_Z,
    PAD_HALF_HEIGHT,
    SPREAD_COMPONENTS,
    AnalyticPlanner,
    Grasp,
    GraspPerturbation,
    deproject,
    open_pads_clear,
)

PIXEL = CAM_H / 362.0  # the synthetic camera's pixel on the table, m (1.8 mm)


def _bars_depth(parts, yaw, size=300):
    """Depth of the table with boxes ``(start, end, width, height)`` laid end to end along the direction ``yaw``
    through the origin (start/end: m along it)."""
    k, c2w = camera(size)
    c, s = math.cos(yaw), math.sin(yaw)
    depth = torch.full((size, size), CAM_H)
    for start, end, width, height in parts:
        top = deproject(torch.full((1, size, size), CAM_H - height), k, c2w)[0]
        u = top[..., 0] * c + top[..., 1] * s
        v = -top[..., 0] * s + top[..., 1] * c
        inside = (u >= start) & (u <= end) & (v.abs() <= width / 2)
        depth = torch.where(inside, torch.minimum(depth, torch.full_like(depth, CAM_H - height)), depth)
    return depth[None], k, c2w


def _planned(depth, k, c2w, n):
    """The analytic plan of the one image, repeated for n attempts (the visible centroid as `object_xy`)."""
    g = AnalyticPlanner(stride=1).plan(depth, k, c2w)

    def rep(x):
        return x if x.ndim == 0 else x.expand(n, *x.shape[1:])

    f = g.footprint
    f = dataclasses.replace(f, **{x.name: rep(getattr(f, x.name)) for x in dataclasses.fields(f) if x.name != "offsets"})
    return Grasp(rep(g.center), rep(g.yaw), rep(g.height), rep(g.width), rep(g.quality), rep(f.centroid), f)


def _axes(g: Grasp, yaw: float):
    """(along, across) [B] m of the grasps' centres in the bar's frame."""
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = g.center[:, 0], g.center[:, 1]
    return x * c + y * s, -x * s + y * c


YAW = 0.6
BAR = [(-0.10, 0.10, 0.02, 0.03)]  # 200 x 20 mm, 30 mm high


def test_along_axis_draw_is_reproducible_per_attempt_and_leaves_the_isotropic_stream_alone():
    depth, k, c2w = _bars_depth(BAR, YAW)
    g = _planned(depth, k, c2w, 3)
    p = GraspPerturbation(mode="along_axis", seed=7)
    a, b = p.apply(g, [1, 2, 3]), p.apply(g, [1, 2, 3])
    assert torch.equal(a.center, b.center) and torch.equal(a.yaw, b.yaw) and torch.equal(a.spread, b.spread)
    c = p.apply(g, [3, 2, 1])  # attempt 3 gets the same grasp wherever it sits in the batch
    assert torch.equal(c.center[0], a.center[2]) and torch.equal(c.width[0], a.width[2])
    assert not torch.equal(a.center[0], a.center[1])
    assert not torch.equal(GraspPerturbation(mode="along_axis", seed=8).apply(g, [1, 2, 3]).center, a.center)
    # the default mode is the old isotropic noise, bit for bit, and marks no along-axis component
    iso = GraspPerturbation(seed=7).apply(g, [1, 2, 3])
    noise = torch.as_tensor(np.stack([np.random.default_rng([7, s]).standard_normal(4) for s in (1, 2, 3)]),
                            dtype=g.center.dtype)
    assert torch.allclose(iso.center[:, :2], g.center[:, :2] + 0.01 * noise[:, :2])
    assert (iso.spread == -1).all()


def test_grasps_spread_along_a_long_bar_not_across_and_stay_on_it():
    depth, k, c2w = _bars_depth(BAR, YAW)
    n = 600
    g = _planned(depth, k, c2w, n)
    p = GraspPerturbation(mode="along_axis")
    out = p.apply(g, list(range(n)))
    along, across = _axes(out, YAW)
    iso_along, _ = _axes(GraspPerturbation().apply(g, list(range(n))), YAW)
    # along the bar: far wider than the isotropic noise (median 6.7 mm, ~0 beyond 30 mm)
    assert float(along.abs().median()) > 2.5 * float(iso_along.abs().median())
    assert float((along.abs() > 0.03).float().mean()) > 0.15 > float((iso_along.abs() > 0.03).float().mean())
    # across: only the small noise (plus a pixel of the section's middle)
    assert float(across.abs().max()) < 4 * p.across_std + PIXEL
    # inside the footprint: the pads' centre at least end_inset (less a slice) inside the bar's ends
    assert float(along.abs().max()) <= 0.10 - p.end_inset + AnalyticPlanner.flat_bin / 2 + PIXEL
    # the same offset from Grasp.along_offset (signed, from the centroid)
    axis = torch.tensor([math.cos(YAW), math.sin(YAW)])
    sign = float(torch.sign(g.footprint.major[0] @ axis))  # the eigenvector's sign is arbitrary
    assert torch.allclose(sign * out.along_offset(), along - float(g.footprint.centroid[0] @ axis), atol=1e-5)
    assert float(out.half_length()[0]) == pytest.approx(0.10, abs=2 * PIXEL)
    # a whole grasp: closing across the bar, its opening, above the table, pads below the top
    err = torch.remainder(out.yaw - (YAW + math.pi / 2) + math.pi / 2, math.pi) - math.pi / 2
    assert float(err.abs().max()) < 5 * p.yaw_std
    assert torch.allclose(out.width, torch.full((n,), 0.02 + AnalyticPlanner.width_margin), atol=2 * PIXEL)
    assert (out.center[:, 2] >= MIN_TCP_Z).all() and (out.center[:, 2] - PAD_HALF_HEIGHT < 0.03).all()


def test_the_mixture_shares_and_the_ends():
    depth, k, c2w = _bars_depth(BAR, YAW)
    n = 2000
    g = _planned(depth, k, c2w, n)
    p = GraspPerturbation(mode="along_axis")
    out = p.apply(g, list(range(n)))
    # a bar of one cross-section has no step: the step share goes to uniform
    counts = torch.bincount(out.spread, minlength=len(SPREAD_COMPONENTS)).float() / n
    expect = torch.tensor([0.4, 0.3 + 0.1, 0.2, 0.0])
    assert torch.allclose(counts, expect, atol=0.035), counts
    along, _ = _axes(out, YAW)
    reach = 0.10 - p.end_inset
    near_end = (reach - along.abs()) <= p.end_band + AnalyticPlanner.flat_bin
    assert bool(near_end[out.spread == 2].all())  # every end draw lies in the end band ...
    lower = along[out.spread == 2] < 0
    assert 0.4 < float(lower.float().mean()) < 0.6  # ... at both ends
    # the whole set: at least the end share near the ends, the aim share near the centre
    assert float(near_end.float().mean()) >= 0.2
    assert float((along.abs() < 0.02).float().mean()) > 0.35


def test_step_component_lands_on_a_change_of_cross_section_that_the_planner_avoids():
    # a screwdriver: a 30 mm wide, 25 mm high handle on -90..0 mm, a 10 mm wide, 10 mm high shaft on 0..80 mm
    depth, k, c2w = _bars_depth([(-0.09, 0.0, 0.03, 0.025), (0.0, 0.08, 0.01, 0.01)], YAW)
    n = 200
    g = _planned(depth, k, c2w, n)
    planned_along, _ = _axes(g, YAW)
    out = GraspPerturbation(mode="along_axis", shares=(0, 0, 0, 1)).apply(g, list(range(n)))
    along, _ = _axes(out, YAW)
    assert (out.spread == 3).all()
    assert float((along - 0.0).abs().max()) < 0.010 + AnalyticPlanner.flat_bin + PIXEL  # the pads span the step
    assert float((planned_along[0] - 0.0).abs()) > 0.015  # the flat-section rule keeps the plain grasp off it
    # on the thin shaft the pads go lower (below its 10 mm top) with the lower edge still above the table
    shaft = GraspPerturbation(mode="along_axis", shares=(0, 0, 1, 0)).apply(g, list(range(n)))
    s_along, _ = _axes(shaft, YAW)
    far = s_along > 0.03
    assert bool(far.any())
    assert (shaft.center[far, 2] - PAD_HALF_HEIGHT < 0.010 - GraspPerturbation.min_overlap + 1e-6).all()
    assert (shaft.center[:, 2] - PAD_HALF_HEIGHT >= 0.002 - 1e-6).all()
    assert torch.allclose(shaft.width[far], torch.tensor(0.01 + AnalyticPlanner.width_margin), atol=2 * PIXEL)


def test_a_round_footprint_has_no_axis_and_gets_isotropic_noise():
    k, c2w = camera(300)
    top = deproject(torch.full((1, 300, 300), CAM_H - 0.05), k, c2w)[0]
    depth = torch.where(top[..., :2].norm(dim=-1) < 0.03, CAM_H - 0.05, CAM_H)[None]
    n = 300
    g = _planned(depth, k, c2w, n)
    out = GraspPerturbation(mode="along_axis").apply(g, list(range(n)))
    assert (out.spread == -1).all()
    d = (out.center[:, :2] - g.center[:, :2]).norm(dim=1)
    assert 0.008 < float(d.median()) < 0.016  # Rayleigh median of 10 mm per axis: 11.8 mm


def test_apply_clear_keeps_along_axis_grasps_clear_with_their_own_opening():
    # the bar planned on; the points the pads are checked against also hold a tall post beside the bar's +end
    # (30-45 mm across, where an open pad comes down)
    depth, k, c2w = _bars_depth(BAR, 0.0)
    n = 200
    g = _planned(depth, k, c2w, n)
    post, _, _ = _bars_depth([(0.05, 0.10, 0.015, 0.06)], 0.0)
    post = torch.roll(post, shifts=-int(round(0.0375 / PIXEL)), dims=2)  # image columns run along -world y
    pts = deproject(torch.minimum(depth, post), k, c2w).flatten(1, 2).expand(n, -1, -1)
    p = GraspPerturbation(mode="along_axis")

    def opening(gr):
        return (gr.width + 0.03).clamp(max=0.08)

    first = p.apply(g, list(range(n)))
    out, draws = p.apply_clear(g, list(range(n)), pts, opening)
    clear0 = open_pads_clear(first, pts, opening(first))
    assert (~clear0).any()
    after = open_pads_clear(out, pts, opening(out))
    assert float(after.float().mean()) > float(clear0.float().mean())
    assert torch.equal(out.center[clear0], first.center[clear0]) and (draws[clear0] == 0).all()
    assert torch.equal(out.width[~clear0 & after], p.apply(g, list(range(n)), draws.tolist()).width[~clear0 & after])


def test_bad_settings_and_a_grasp_without_footprint_are_refused():
    with pytest.raises(ValueError, match="mode"):
        GraspPerturbation(mode="gauss")
    with pytest.raises(ValueError, match="shares"):
        GraspPerturbation(mode="along_axis", shares=(1.0, 0.0))
    g = Grasp(torch.zeros(1, 3), torch.zeros(1), torch.full((1,), 0.03), torch.full((1,), 0.04), torch.ones(1))
    with pytest.raises(ValueError, match="footprint"):
        GraspPerturbation(mode="along_axis").apply(g, [0])
    assert g.along_offset() is None and g.half_length() is None
