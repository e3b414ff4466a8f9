"""Procedural stand-ins for the 24 YCB objects: trimesh primitives sized to the real objects.

Every stand-in is a list of **convex, watertight parts** in the object frame (origin at the bounding-box centre,
z up as the object rests, x along the longer horizontal side). Each part is its own convex hull, so the parts are
the collision decomposition: no coacd needed. The assembled shape is scaled per axis to exactly the catalog's
rest extents, so proportions below are sketches in millimetres, not measurements.

Stand-ins are named ``proxy:<id>`` wherever they appear; they are never passed off as the real scans.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh

from maniskill_tactile.objects.catalog import get_spec

_SECTIONS = 32  # round parts: enough facets that a grasp sees a curve, few enough for fast contacts


def _box(x, y, z, at=(0, 0, 0)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=(x, y, z), transform=trimesh.transformations.translation_matrix(at))


def _zcyl(dx, dy, h, at=(0, 0, 0), sections=_SECTIONS) -> trimesh.Trimesh:
    """Upright (elliptic) cylinder, diameters dx, dy, height h, centred at ``at``."""
    m = trimesh.creation.cylinder(radius=0.5, height=1.0, sections=sections)
    m.apply_scale((dx, dy, h))
    return m.apply_translation(at)


def _xprism(length, dy, dz, at=(0, 0, 0), sections=6) -> trimesh.Trimesh:
    """Prism along x with a regular ``sections``-gon cross-section scaled to (dy, dz), lying on a flat face
    (a hexagonal screwdriver handle does not roll off the table, a round one would)."""
    ang = np.arange(sections) * 2 * np.pi / sections + np.pi / sections  # offset: a flat face at the bottom
    ring = np.stack([np.cos(ang), np.sin(ang)], 1)
    ring = ring / np.ptp(ring, axis=0) * (dy, dz)
    pts = np.concatenate([np.c_[np.full(sections, -length / 2), ring], np.c_[np.full(sections, length / 2), ring]])
    return _hull(pts + np.asarray(at, float))


def _ellipsoid(dx, dy, dz, at=(0, 0, 0)) -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    # turn a facet to face straight down: resting on a vertex, the ball would roll onto a facet first
    down = m.face_normals[np.argmin(m.face_normals[:, 2])]
    m.apply_transform(trimesh.geometry.align_vectors(down, [0, 0, -1]))
    m.apply_scale((dx, dy, dz))
    return m.apply_translation(at)


def _hull(points) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, float))


def _ring(r_in_bot, r_out_bot, r_in_top, r_out_top, z0, z1, n=16) -> list[trimesh.Trimesh]:
    """A (possibly conical) round wall as ``n`` convex sectors: dish rims and jug walls are not convex."""
    parts = []
    for k in range(n):
        a = np.array([k, k + 1]) * 2 * np.pi / n
        cs = np.stack([np.cos(a), np.sin(a)], 1)
        pts = [np.r_[r * c, z] for c in cs for r, z in
               ((r_in_bot, z0), (r_out_bot, z0), (r_in_top, z1), (r_out_top, z1))]
        parts.append(_hull(pts))
    return parts


# --- one sketch per shape family (millimetres, roughly the real proportions) ----------------------------------


def _box_sketch(x, y, z):
    return [_box(x, y, z)]


def _can_sketch(x, y, z):
    return [_zcyl(x, y, z)]


def _bottle_sketch(x, y, z):
    body_h, shoulder_h = 0.70 * z, 0.12 * z
    neck = [_zcyl(0.30 * x, 0.30 * x, z - body_h - shoulder_h + 2, at=(0.1 * x, 0, z - (z - body_h - shoulder_h) / 2))]
    shoulder = _hull(np.r_[_zcyl(x, y, 1, at=(0, 0, body_h)).vertices,
                           _zcyl(0.36 * x, 0.36 * x, 1, at=(0.1 * x, 0, body_h + shoulder_h)).vertices])
    return [_zcyl(x, y, body_h, at=(0, 0, body_h / 2)), shoulder, *neck]


def _ball_sketch(x, y, z):
    return [_ellipsoid(x, y, z)]


def _pitcher_sketch(x, y, z):
    r, wall, base = x / 2, 6.0, 6.0
    return [_zcyl(x, x, base, at=(0, 0, base / 2)), *_ring(r - wall, r, r - wall, r, base - 0.5, z, n=20)]


def _plate_sketch(x, y, z):
    r, t, r_flat = x / 2, 4.0, 0.55 * x / 2
    return [_zcyl(2 * r_flat, 2 * r_flat, t, at=(0, 0, t / 2)), *_ring(r_flat - t, r_flat, r - t, r, 0.0, z, n=24)]


def _spoon_sketch(x, y, z):
    bowl_len = 0.32 * x
    bowl = _ellipsoid(bowl_len, y, z, at=(x / 2 - bowl_len / 2, 0, z / 2))
    handle = _box(x - 0.8 * bowl_len, 0.3 * y, 0.25 * z, at=(-0.4 * bowl_len, 0, 0.125 * z))
    return [bowl, handle]


def _screwdriver_sketch(x, y, z, flat_tip: bool):
    handle_len, shaft_d = 0.42 * x, 0.2 * y
    handle = _xprism(handle_len, y, z, at=(-x / 2 + handle_len / 2, 0, z / 2))
    shaft_len = x - handle_len
    shaft = _xprism(shaft_len + 2, shaft_d, shaft_d, at=(x / 2 - shaft_len / 2 - 1, 0, z / 2), sections=8)
    parts = [handle, shaft]
    if flat_tip:
        parts.append(_box(0.06 * x, 1.8 * shaft_d, 0.4 * shaft_d, at=(x / 2 - 0.03 * x, 0, z / 2)))
    return parts


def _scissors_sketch(x, y, z):
    loop_len, loop_w = 0.38 * x, y / 2
    loops = [_zcyl(loop_len, loop_w, z, at=(-x / 2 + loop_len / 2, s * loop_w / 2, z / 2)) for s in (-1, 1)]
    pivot_x, blade_z = -x / 2 + loop_len, 0.45 * z
    blades = [_hull([(pivot_x - 5, s * 0.2 * y, 0), (pivot_x - 5, s * 0.2 * y, blade_z), (pivot_x - 5, 0, 0),
                     (pivot_x - 5, 0, blade_z), (x / 2, s * 2, 0), (x / 2, s * 2, blade_z), (x / 2, 0, 0),
                     (x / 2, 0, blade_z)]) for s in (-1, 1)]
    return [*loops, *blades]


def _clamp_sketch(x, y, z):
    # a spring clamp lying flat: two handles splayed in a V from the jaws, a hub in the middle
    jaw_x, arm_w, arm_z = x / 2, 0.16 * y, 0.7 * z
    arms = [_hull([(jaw_x, s * 0.05 * y, 0), (jaw_x, s * (0.05 * y + arm_w), 0), (-x / 2, s * y / 2, 0),
                   (-x / 2, s * (y / 2 - arm_w), 0), (jaw_x, s * 0.05 * y, arm_z), (jaw_x, s * (0.05 * y + arm_w), arm_z),
                   (-x / 2, s * y / 2, arm_z), (-x / 2, s * (y / 2 - arm_w), arm_z)]) for s in (-1, 1)]
    hub = _zcyl(0.22 * x, 0.45 * y, z, at=(0.15 * x, 0, z / 2))
    return [*arms, hub]


def _marker_sketch(x, y, z):
    cap_len = 0.3 * x
    return [_xprism(x - cap_len + 1, 0.9 * y, 0.9 * z, at=(-cap_len / 2, 0, 0.45 * z), sections=8),
            _xprism(cap_len, y, z, at=(x / 2 - cap_len / 2, 0, z / 2), sections=8)]


def _drill_sketch(x, y, z):
    # lying on its side: barrel along x at the top (+y), handle down the middle, battery pack at the bottom
    barrel_y, battery_y = 0.33 * y, 0.2 * y
    handle_y = y - barrel_y - battery_y
    barrel = _box(x, barrel_y, z, at=(0, y / 2 - barrel_y / 2, z / 2))
    handle = _box(0.27 * x, handle_y + 2, 0.8 * z, at=(-0.1 * x, y / 2 - barrel_y - handle_y / 2, 0.4 * z))
    battery = _box(0.55 * x, battery_y, z, at=(-0.1 * x, -y / 2 + battery_y / 2, z / 2))
    return [barrel, handle, battery]


def _peg_board_sketch(x, y, z):
    board_z = 0.75 * z
    pegs = [_zcyl(8, 8, z - board_z + 1, at=(px, py, board_z + (z - board_z) / 2 - 0.5))
            for px in (-0.25 * x, 0, 0.25 * x) for py in (-0.25 * y, 0, 0.25 * y)]
    return [_box(x, y, board_z, at=(0, 0, board_z / 2)), *pegs]


_SKETCHES: dict[str, Callable[[float, float, float], list[trimesh.Trimesh]]] = {
    "002_master_chef_can": _can_sketch,
    "003_cracker_box": _box_sketch,
    "004_sugar_box": _box_sketch,
    "005_tomato_soup_can": _can_sketch,
    "006_mustard_bottle": _bottle_sketch,
    "008_pudding_box": _box_sketch,
    "009_gelatin_box": _box_sketch,
    "010_potted_meat_can": _box_sketch,
    "019_pitcher_base": _pitcher_sketch,
    "021_bleach_cleanser": _bottle_sketch,
    "022_windex_bottle": _bottle_sketch,
    "029_plate": _plate_sketch,
    "031_spoon": _spoon_sketch,
    "035_power_drill": _drill_sketch,
    "036_wood_block": _box_sketch,
    "037_scissors": _scissors_sketch,
    "040_large_marker": _marker_sketch,
    "043_phillips_screwdriver": lambda x, y, z: _screwdriver_sketch(x, y, z, flat_tip=False),
    "044_flat_screwdriver": lambda x, y, z: _screwdriver_sketch(x, y, z, flat_tip=True),
    "051_large_clamp": _clamp_sketch,
    "053_mini_soccer_ball": _ball_sketch,
    "054_softball": _ball_sketch,
    "071_nine_hole_peg_test": _peg_board_sketch,
    "077_rubiks_cube": _box_sketch,
}

STANDIN_COLORS: dict[str, tuple[float, float, float]] = {
    "002_master_chef_can": (0.2, 0.35, 0.7), "003_cracker_box": (0.8, 0.15, 0.1), "004_sugar_box": (0.9, 0.85, 0.3),
    "005_tomato_soup_can": (0.8, 0.1, 0.1), "006_mustard_bottle": (0.95, 0.8, 0.1), "008_pudding_box": (0.5, 0.3, 0.2),
    "009_gelatin_box": (0.85, 0.2, 0.3), "010_potted_meat_can": (0.2, 0.3, 0.6), "019_pitcher_base": (0.2, 0.4, 0.8),
    "021_bleach_cleanser": (0.9, 0.9, 0.9), "022_windex_bottle": (0.3, 0.6, 0.9), "029_plate": (0.9, 0.9, 0.85),
    "031_spoon": (0.8, 0.8, 0.8), "035_power_drill": (0.2, 0.5, 0.6), "036_wood_block": (0.75, 0.6, 0.4),
    "037_scissors": (0.2, 0.3, 0.8), "040_large_marker": (0.15, 0.15, 0.15), "043_phillips_screwdriver": (0.8, 0.4, 0.1),
    "044_flat_screwdriver": (0.8, 0.4, 0.1), "051_large_clamp": (0.9, 0.5, 0.1), "053_mini_soccer_ball": (0.95, 0.95, 0.95),
    "054_softball": (0.95, 0.95, 0.8), "071_nine_hole_peg_test": (0.7, 0.55, 0.35), "077_rubiks_cube": (0.3, 0.7, 0.3),
}


def standin_parts(object_id: str) -> list[trimesh.Trimesh]:
    """The stand-in's convex parts in the object frame, scaled per axis to the catalog's rest extents (metres)."""
    spec = get_spec(object_id)
    x, y, z = (v * 1000 for v in spec.rest_extents_m)
    parts = _SKETCHES[object_id](x, y, z)
    lo = np.min([p.bounds[0] for p in parts], axis=0)
    hi = np.max([p.bounds[1] for p in parts], axis=0)
    # per-axis fit: keeps every part convex and makes the extents exact, whatever the sketch's rounding
    fit = np.asarray(spec.rest_extents_m) / (hi - lo)
    out = []
    for p in parts:
        q = p.copy()
        q.apply_translation(-(lo + hi) / 2)
        q.vertices = q.vertices * fit
        q.fix_normals()
        out.append(q)
    return out


def standin_mesh(object_id: str) -> trimesh.Trimesh:
    """All parts in one mesh (watertight: each part is closed and they share no vertices)."""
    return trimesh.util.concatenate(standin_parts(object_id))
