"""The convex decomposition's error against the scan and the repair of flaps: no simulator (``python -m
maniskill_tactile.check``'s paths are in tests/test_check.py, its trial grasps in tests/test_objects_check_sim.py)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from maniskill_tactile.objects import builder, processing, quality


def box(x, y, z, centre=(0.0, 0.0, 0.0)):
    return trimesh.creation.box(extents=[x, y, z], transform=trimesh.transformations.translation_matrix(centre))


def test_exact_hull_has_no_error():
    b = box(0.1, 0.05, 0.03)
    err = quality.decomposition_error(b, [b])
    assert err.excess_max_mm < 1e-6 and err.missing_max_mm < 1e-6


def test_inflated_hull_shows_as_excess_and_shrunk_hull_as_missing():
    scan = box(0.1, 0.05, 0.03)
    # faces 2 mm out along x only: the x faces lie 2 mm off the scan, the other faces touch it
    err = quality.decomposition_error(scan, [box(0.104, 0.05, 0.03)])
    assert err.excess_max_mm == pytest.approx(2.0, abs=1e-6) and err.missing_max_mm < 1e-6
    # a shrunk hull: scan material outside it (missing), and its x faces 2 mm off the scan, inside (excess is the
    # parts' distance from the scan on either side)
    err = quality.decomposition_error(scan, [box(0.096, 0.05, 0.03)])
    assert err.missing_max_mm == pytest.approx(2.0, abs=1e-6) and err.excess_max_mm == pytest.approx(2.0, abs=1e-6)


def test_faces_two_parts_share_are_not_the_outer_surface():
    scan = box(0.1, 0.05, 0.03)
    halves = [box(0.05, 0.05, 0.03, (-0.025, 0, 0)), box(0.05, 0.05, 0.03, (0.025, 0, 0))]
    err = quality.decomposition_error(scan, halves)
    # the cut at x = 0 lies 15-25 mm inside the scan; it must not count as a place PhysX touches
    assert err.excess_max_mm < 1e-6 and err.missing_max_mm < 1e-6
    points = quality.union_surface_points(halves)
    on_cut = (np.abs(points[:, 0]) < 1e-9) & (np.abs(points[:, 1]) < 0.0249) & (np.abs(points[:, 2]) < 0.0149)
    assert not on_cut.any()


def test_surface_distance_is_exact_for_points_off_a_face():
    b = box(0.1, 0.05, 0.03)
    pts = np.array([[0.0, 0.0, 0.015 + 0.003], [0.05 + 0.004, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert quality.surface_distance(pts, b) == pytest.approx([0.003, 0.004, 0.015], abs=1e-9)


def test_repair_removes_a_flap_and_closes_the_scan():
    b = trimesh.creation.box(extents=[0.1, 0.05, 0.03])
    # a triangle hanging off one edge of the box (a third face on that edge): what merging a textured scan's
    # seam vertices left on the mustard bottle's rebuilt nontextured.ply
    e = b.edges_unique[0]
    apex = b.vertices[e].mean(0) + [0.0, 0.0, 0.001]
    flap = trimesh.Trimesh(np.vstack([b.vertices, apex]), np.vstack([b.faces, [e[0], e[1], len(b.vertices)]]),
                           process=False)
    assert not flap.is_watertight
    fixed = processing.repair(flap, "flap")
    assert fixed.is_watertight and len(fixed.faces) == len(b.faces)


def test_repair_keeps_an_open_rim():
    cup = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    cup.update_faces(cup.face_normals[:, 2] < 0.5)  # drop the top: a 4-edge hole, not a flap
    n = len(cup.faces)
    assert len(processing.repair(cup, "cup").faces) >= n


def test_bounded_decomposition_meets_its_bound_and_is_cached(tmp_path):
    # a 50 x 40 x 30 mm box with a 20 mm square 3 mm deep pocket in its top: one hull would fill the pocket
    outer = box(0.05, 0.04, 0.03)
    mesh = outer.subdivide().subdivide().subdivide()
    top = (mesh.vertices[:, 2] > 0.0149) & (np.abs(mesh.vertices[:, 0]) < 0.011) & (np.abs(mesh.vertices[:, 1]) < 0.011)
    mesh.vertices[top, 2] -= 0.003
    hits = processing.CACHE_STATS["hits"]
    d = processing.bounded_decomposition(mesh, cache=tmp_path)
    assert d.bound_met == processing.DECOMPOSITION_BOUND.met_by(d.error)
    again = processing.bounded_decomposition(mesh, cache=tmp_path)
    assert processing.CACHE_STATS["hits"] == hits + 1 and again.error == d.error and again.params == d.params
    # the error the cache reports is the error of the parts it returns
    assert quality.decomposition_error(mesh, again.parts).excess_p95_mm == pytest.approx(d.error.excess_p95_mm)


@pytest.mark.shared_data
@pytest.mark.slow
def test_shared_scans_and_the_rebuilt_mustard_meet_the_decomposition_bound(shared_ycb, tmp_path):
    # the mustard bottle rebuilt the plain way, as many users' scans come: seam vertices of textured.obj merged
    raw = trimesh.load(shared_ycb / "006_mustard_bottle" / "google_16k" / "textured.obj", force="mesh", process=False)
    plain = trimesh.Trimesh(raw.vertices, raw.faces, process=False)
    plain.merge_vertices()
    assert not plain.is_watertight
    d = tmp_path / "006_mustard_bottle" / "google_16k"
    d.mkdir(parents=True)
    plain.export(d / "nontextured.ply")
    prep = builder.prepare_object("006_mustard_bottle", "ycb_folder", tmp_path)
    assert prep.surface.is_watertight
    assert prep.decomposition.bound_met, prep.decomposition.error
    for oid in ("004_sugar_box", "006_mustard_bottle", "037_scissors", "044_flat_screwdriver", "054_softball"):
        dec = builder.prepare_object(oid, "ycb_folder", shared_ycb).decomposition
        assert dec.bound_met, (oid, dec.error)
