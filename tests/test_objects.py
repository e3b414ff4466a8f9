"""Object catalog, stand-ins, mesh sources, processing and their errors (no simulator)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
import trimesh

from maniskill_tactile.objects import builder, processing
from maniskill_tactile.objects.catalog import CATALOG, get_spec, object_ids
from maniskill_tactile.objects.config import ObjectSetConfig
from maniskill_tactile.objects.sources import describe_mesh_sources, resolve_mesh
from maniskill_tactile.objects.standins import standin_parts

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def isolated(tmp_path, monkeypatch):
    """Own cache, no ManiSkill download, no YCB root from the environment, fresh memo."""
    monkeypatch.setenv("MST_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("MS_ASSET_DIR", str(tmp_path / "no_maniskill"))
    monkeypatch.delenv("MST_YCB_ROOT", raising=False)
    builder._prepare_cached.cache_clear()
    monkeypatch.setattr("maniskill_tactile.objects.sources._LOGGED", set())
    yield
    builder._prepare_cached.cache_clear()


# --- catalog ---------------------------------------------------------------------------------------------------


def test_catalog_has_the_papers_split():
    assert len(CATALOG) == 24
    assert len(object_ids("known")) == 20 and len(object_ids("unknown")) == 4
    assert set(object_ids("unknown")) == {"003_cracker_box", "009_gelatin_box", "040_large_marker",
                                          "077_rubiks_cube"}
    hollow = {k for k, s in CATALOG.items() if s.hollow}
    assert hollow == {"019_pitcher_base", "053_mini_soccer_ball", "054_softball", "006_mustard_bottle",
                      "021_bleach_cleanser", "022_windex_bottle", "029_plate"}
    assert get_spec("005_tomato_soup_can").mass_kg == pytest.approx(0.349)
    assert get_spec("005_tomato_soup_can").extents_m == pytest.approx((0.102, 0.068, 0.067))


def test_get_spec_lists_valid_ids():
    with pytest.raises(KeyError, match="005_tomato_soup_can"):
        get_spec("005_tomato_can")
    with pytest.raises(ValueError, match="split"):
        object_ids("train")


def test_default_scale_fits_the_panda():
    for s in CATALOG.values():
        assert s.nominal_grasp_width_m * s.default_scale <= 0.08, s.id


# --- stand-ins -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("object_id", list(CATALOG))
def test_standin_matches_catalog(object_id):
    spec = get_spec(object_id)
    parts = standin_parts(object_id)
    assert all(p.is_watertight and p.is_convex for p in parts)
    mesh = trimesh.util.concatenate(parts)
    assert mesh.is_watertight
    assert sorted(mesh.extents, reverse=True) == pytest.approx(spec.extents_m, abs=1e-6)
    assert mesh.bounds.sum(0) == pytest.approx(np.zeros(3), abs=1e-9)  # origin at the bbox centre
    prep = builder.prepare_object(object_id, source="proxy")
    assert prep.display_name == f"proxy:{object_id}"
    assert prep.mass.mass == pytest.approx(spec.mass_kg)
    moments, _ = prep.mass.principal()
    assert (moments > 0).all()
    a, b, c = sorted(moments)
    assert a + b >= c * (1 - 1e-6)  # triangle inequality: a physical rigid body


# --- mass properties ----------------------------------------------------------------------------------------------


def test_shell_inertia_of_a_sphere_is_two_thirds_mr2():
    r, m = 0.05, 0.2
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=r)
    mp = processing.shell_mass_properties(sphere, m)
    assert np.diag(mp.inertia) == pytest.approx([2 / 3 * m * r * r] * 3, rel=0.01)
    assert mp.com == pytest.approx(np.zeros(3), abs=1e-9)


def test_solid_inertia_of_a_box_and_parallel_axis():
    m, (a, b, c) = 2.0, (0.1, 0.2, 0.3)
    halves = [trimesh.creation.box((a, b, c / 2)).apply_translation((0, 0, s * c / 4)) for s in (-1, 1)]
    mp = processing.solid_mass_properties(halves, m)
    expect = m / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    assert np.diag(mp.inertia) == pytest.approx(expect, rel=1e-6)
    scaled = mp.scaled(0.5)
    assert np.diag(scaled.inertia) == pytest.approx(expect * 0.25, rel=1e-6)


def test_hollow_standin_uses_shell_inertia():
    prep = builder.prepare_object("054_softball", source="proxy")
    r = 0.0953 / 2
    assert np.diag(prep.mass.inertia).mean() == pytest.approx(2 / 3 * 0.191 * r * r, rel=0.05)


# --- real-layout folders generated here -----------------------------------------------------------------------


def _fake_can(yaw=0.4, offset=(0.03, -0.05, 0.0)) -> trimesh.Trimesh:
    """A tomato-soup-can-sized box standing on z = 0, yawed and off-centre like a raw scan."""
    m = trimesh.creation.box((0.068, 0.067, 0.102)).apply_translation((0, 0, 0.051))
    m.apply_transform(trimesh.transformations.rotation_matrix(yaw, (0, 0, 1)))
    return m.apply_translation(offset)


def _ycb_folder(root: Path, object_id="005_tomato_soup_can", mesh=None, plain=True) -> Path:
    d = root / object_id / "google_16k"
    d.mkdir(parents=True)
    mesh = _fake_can() if mesh is None else mesh
    mesh.export(d / "textured.obj")
    if plain:
        mesh.export(d / "nontextured.ply")
    return d


def test_official_ycb_layout_loads_centred_and_yaw_aligned(tmp_path):
    _ycb_folder(tmp_path / "ycb")
    r = resolve_mesh("005_tomato_soup_can", "auto", tmp_path / "ycb")
    assert r.source == "ycb_folder" and r.collision_path.name == "nontextured.ply"
    prep = builder.prepare_object("005_tomato_soup_can", "auto", tmp_path / "ycb")
    assert prep.surface.is_watertight
    assert prep.surface.extents == pytest.approx([0.068, 0.067, 0.102], abs=1e-6)
    assert prep.surface.bounds.sum(0) == pytest.approx(np.zeros(3), abs=1e-9)
    assert builder.rest_height("005_tomato_soup_can", 0.5, "auto", tmp_path / "ycb") == pytest.approx(
        0.051 * 0.5, abs=2e-3)
    # the same transform maps the visual file into the object frame
    vis = trimesh.load(prep.visual_file, force="mesh").apply_transform(prep.visual_transform)
    assert vis.bounds == pytest.approx(prep.surface.bounds, abs=1e-6)
    assert builder.object_mesh("005_tomato_soup_can", 0.5, "auto", tmp_path / "ycb").extents == pytest.approx(
        [0.034, 0.0335, 0.051], abs=1e-6)


def test_maniskill_layout_is_used_first_and_as_is(tmp_path, monkeypatch):
    monkeypatch.setenv("MS_ASSET_DIR", str(tmp_path / "ms"))
    root = tmp_path / "ms" / "data" / "assets" / "mani_skill2_ycb"
    d = root / "models" / "004_sugar_box"
    d.mkdir(parents=True)
    halves = [trimesh.creation.box((0.092, 0.045, 0.088)).apply_translation((0, 0, z)) for z in (0.044, 0.132)]
    trimesh.util.concatenate(halves).export(d / "collision.ply")  # two convex parts, ManiSkill style
    trimesh.creation.box((0.092, 0.045, 0.176)).apply_translation((0, 0, 0.088)).export(d / "textured.obj")
    (root / "info_pick_v0.json").write_text(json.dumps({"004_sugar_box": {"scales": [1.0]}}))
    _ycb_folder(tmp_path / "ycb", "004_sugar_box", trimesh.creation.box((0.092, 0.045, 0.176)))
    r = resolve_mesh("004_sugar_box", "auto", tmp_path / "ycb")
    assert r.source == "maniskill" and r.collision_is_convex_parts
    misses = processing.CACHE_STATS["misses"]
    prep = builder.prepare_object("004_sugar_box", "auto")
    assert len(prep.parts) == 2 and processing.CACHE_STATS["misses"] == misses  # used as-is: no coacd
    assert sorted(prep.surface.extents, reverse=True) == pytest.approx([0.176, 0.092, 0.045], abs=1e-6)
    assert [r[0] for r in describe_mesh_sources()][:1] == ["ycb meshes (maniskill)"]
    assert "1/24" in describe_mesh_sources()[0][1]


def test_auto_without_real_meshes_uses_standins_and_says_so(caplog):
    with caplog.at_level(logging.INFO, logger="maniskill_tactile.objects.sources"):
        r = resolve_mesh("037_scissors")
    assert (r.source, r.display_name) == ("proxy", "proxy:037_scissors")
    assert "proxy" in caplog.text
    rows = dict(describe_mesh_sources())
    assert "stand-ins" in rows["ycb meshes (used)"]


def test_auto_warns_when_a_given_folder_lacks_an_object(tmp_path, caplog):
    _ycb_folder(tmp_path / "ycb")
    with caplog.at_level(logging.WARNING):
        r = resolve_mesh("037_scissors", "auto", tmp_path / "ycb")
    assert r.source == "proxy" and "037_scissors" in caplog.text


def test_ycb_root_from_environment(tmp_path, monkeypatch):
    _ycb_folder(tmp_path / "ycb")
    monkeypatch.setenv("MST_YCB_ROOT", str(tmp_path / "ycb"))
    assert resolve_mesh("005_tomato_soup_can").source == "ycb_folder"
    assert "1/24" in dict(describe_mesh_sources())["ycb meshes (folder)"]


# --- every bad input raises its error ------------------------------------------------------------------------------


def test_missing_folders_and_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        resolve_mesh("005_tomato_soup_can", "auto", tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="mani_skill2_ycb"):
        resolve_mesh("005_tomato_soup_can", "maniskill")
    with pytest.raises(ValueError, match="MST_YCB_ROOT"):
        resolve_mesh("005_tomato_soup_can", "ycb_folder")
    (tmp_path / "ycb").mkdir()
    with pytest.raises(FileNotFoundError, match="005_tomato_soup_can"):
        resolve_mesh("005_tomato_soup_can", "ycb_folder", tmp_path / "ycb")
    (tmp_path / "ycb" / "005_tomato_soup_can" / "google_16k").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="textured.obj"):
        resolve_mesh("005_tomato_soup_can", "ycb_folder", tmp_path / "ycb")
    with pytest.raises(FileNotFoundError, match="missing.ply"):
        processing.load_mesh(tmp_path / "missing.ply", "x")
    with pytest.raises(ValueError, match="mesh source"):
        resolve_mesh("005_tomato_soup_can", "internet")


def test_unreadable_mesh_names_the_file(tmp_path):
    d = _ycb_folder(tmp_path / "ycb", plain=False)
    (d / "textured.obj").write_bytes(b"\x00\x01 not a mesh \xff" * 10)
    with pytest.raises(ValueError, match="textured.obj"):
        builder.prepare_object("005_tomato_soup_can", "ycb_folder", tmp_path / "ycb")


def test_empty_and_degenerate_meshes(tmp_path):
    empty = tmp_path / "empty.ply"
    trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)).export(empty)
    with pytest.raises(ValueError, match="empty"):
        processing.load_mesh(empty, "x")
    flat = tmp_path / "flat.ply"
    trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], [[0, 1, 2], [1, 3, 2]]).export(flat)
    with pytest.raises(ValueError, match="degenerate"):
        processing.load_mesh(flat, "x")


def test_millimetre_mesh_is_rejected(tmp_path):
    _ycb_folder(tmp_path / "ycb", mesh=_fake_can().apply_scale(1000))
    with pytest.raises(ValueError, match="millimetres") as e:
        builder.prepare_object("005_tomato_soup_can", "ycb_folder", tmp_path / "ycb")
    assert "nontextured.ply" in str(e.value)


def test_too_wide_for_the_gripper():
    assert builder.allowed_scales("002_master_chef_can", max_opening=0.08, source="proxy") == [0.6, 0.7]
    with pytest.raises(ValueError, match="too wide"):
        builder.allowed_scales("002_master_chef_can", max_opening=0.05, source="proxy")
    with pytest.raises(ValueError, match="proxy:002_master_chef_can"):
        ObjectSetConfig(ids=["002_master_chef_can"], source="proxy", scales=[0.8, 0.9]).allowed_scales(0.08)


# --- decomposition cache --------------------------------------------------------------------------------------


def test_second_build_hits_the_decomposition_cache(tmp_path):
    _ycb_folder(tmp_path / "ycb")
    hits, misses = processing.CACHE_STATS["hits"], processing.CACHE_STATS["misses"]
    first = builder.prepare_object("005_tomato_soup_can", "ycb_folder", tmp_path / "ycb")
    assert processing.CACHE_STATS["misses"] == misses + 1
    builder._prepare_cached.cache_clear()  # as a new process would
    second = builder.prepare_object("005_tomato_soup_can", "ycb_folder", tmp_path / "ycb")
    assert processing.CACHE_STATS["hits"] == hits + 1 and processing.CACHE_STATS["misses"] == misses + 1
    assert second.parts_file == first.parts_file
    assert sum(len(p.faces) for p in second.parts) == sum(len(p.faces) for p in first.parts)
    # different coacd parameters are a different cache entry
    builder.prepare_object("005_tomato_soup_can", "ycb_folder", tmp_path / "ycb",
                           processing.CoacdParams(threshold=0.2))
    assert processing.CACHE_STATS["misses"] == misses + 2


# --- Hydra config group ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name,expected", [("paper24", object_ids()), ("known20", object_ids("known")),
                                           ("unknown4", object_ids("unknown"))])
def test_config_group_composes(name, expected):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(REPO / "conf" / "objects"), version_base=None):
        cfg = compose(config_name=name)
    objs = ObjectSetConfig.from_cfg(cfg)
    assert objs.ids == expected and objs.scales == [0.6, 0.7, 0.8, 0.9] and objs.source == "auto"


def test_custom_config_and_typos():
    import yaml

    raw = yaml.safe_load((REPO / "conf" / "objects" / "custom_example.yaml").read_text())
    assert ObjectSetConfig.from_cfg(raw).source == "ycb_folder"
    with pytest.raises(ValueError, match="scale"):
        ObjectSetConfig.from_cfg({"ids": ["004_sugar_box"], "scale": [0.8]})
    with pytest.raises(KeyError, match="valid ids"):
        ObjectSetConfig(ids=["004_sugar"])


def test_obj_material_with_trailing_space_gets_a_fixed_copy(tmp_path):
    d = tmp_path / "m"
    d.mkdir()
    trimesh.creation.box((0.05, 0.05, 0.05)).export(d / "textured.obj")
    text = (d / "textured.obj").read_text()
    (d / "textured.obj").write_text("mtllib textured.mtl\n" + text)
    (d / "textured.mtl").write_text("newmtl material_0\nmap_Kd texture_map.jpg \n")
    with pytest.raises(FileNotFoundError, match="texture_map.jpg"):
        processing.prepare_visual(d / "textured.obj", "x")
    (d / "texture_map.jpg").write_bytes(b"jpg")
    fixed = processing.prepare_visual(d / "textured.obj", "x")
    assert fixed != d / "textured.obj" and fixed.read_text() == (d / "textured.obj").read_text()
    assert (fixed.parent / "textured.mtl").read_text().splitlines()[1] == "map_Kd texture_map.jpg"
    assert (d / "textured.mtl").read_text().endswith("jpg \n")  # the user's file is untouched
    assert processing.prepare_visual(d / "textured.obj", "x") == fixed
