"""``python -m maniskill_tactile.dataset.export`` (issue 33): the Hugging Face export loads with
``datasets.load_from_disk`` and every row's images, maps and label equal the shard's (exact pixels); the parquet
index reads back with pandas with the index's rows and columns; OUT in the way and non-datasets fail clearly."""

from __future__ import annotations

import os

os.environ.setdefault("HF_DATASETS_OFFLINE", "1")  # before datasets is imported: no network, ever
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import logging  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from lightning_module.fake_data import make_fake_dataset  # noqa: E402
from maniskill_tactile import keys  # noqa: E402
from maniskill_tactile.dataset.export import ExportError, export, main  # noqa: E402
from maniskill_tactile.dataset.index import read_index, write_index  # noqa: E402
from maniskill_tactile.dataset.shards import ShardReader  # noqa: E402
from maniskill_tactile.dataset.validate import DatasetError  # noqa: E402

datasets = pytest.importorskip("datasets")
IMAGES = (keys.SIDE_RGB, keys.TACTILE_LEFT_RGB, keys.TACTILE_RIGHT_RGB)
MAPS = (keys.SIDE_DEPTH, keys.TACTILE_LEFT_DEFORMATION, keys.TACTILE_RIGHT_DEFORMATION)
VECTORS = (keys.PAD_FORCE, keys.HOLD_FORCE, keys.GRASP, keys.OBJECT_POSE, keys.MESH_SOURCE, keys.LABEL)


@pytest.fixture(scope="module")
def fake(tmp_path_factory) -> Path:
    """15 samples in 3 shards, the index rows shuffled across shards (the export must keep the index's order)."""
    root = make_fake_dataset(tmp_path_factory.mktemp("fake") / "ds", n_samples=12, n_unknown=3, side_size=(8, 8),
                             tactile_size=(8, 6), rows_per_shard=5)  # fmt: skip
    index = read_index(root)
    write_index(root, index.sample(frac=1.0, random_state=1).to_dict("records"))
    return root


def test_hf_export_round_trips_against_the_shards(fake, tmp_path):
    out = export(fake, tmp_path / "hf", "hf", progress=False)
    ds = datasets.load_from_disk(str(out))
    index = read_index(fake)
    assert len(ds) == len(index) and ds.column_names[: len(index.columns)] == list(index.columns)
    assert all(isinstance(ds.features[k], datasets.Image) for k in IMAGES)
    assert all(isinstance(ds.features[k], datasets.Array2D) for k in MAPS)
    reader = ShardReader(fake)
    for row, want in zip(ds, index.to_dict("records"), strict=True):
        assert {k: row[k] for k in index.columns} == want  # the index's order and values
        names = (*IMAGES, *MAPS, *VECTORS)
        shard = dict(zip(names, reader.read(want["shard"], want["row"], names), strict=True))
        for k in IMAGES:
            assert np.array_equal(np.asarray(row[k]), shard[k]), k  # PNG: every pixel
        for k in MAPS:
            got = np.asarray(row[k], np.float32)
            assert got.dtype == shard[k].dtype and np.array_equal(got, shard[k]), k  # float32 metres, bit-exact
        assert row[keys.LABEL] == shard[keys.LABEL] == want["label"]
        assert np.array_equal(np.asarray(row[keys.PAD_FORCE], np.float32), shard[keys.PAD_FORCE])
        assert row[keys.MESH_SOURCE] == shard[keys.MESH_SOURCE].decode()
    reader.close()


def test_parquet_index_reads_back_with_pandas(fake, tmp_path):
    out = export(fake, tmp_path / "index.parquet", "parquet", progress=False)
    back = pd.read_parquet(out)
    index = read_index(fake)
    pd.testing.assert_frame_equal(back[list(index.columns)], index)
    assert not set(back.columns) & {*IMAGES, *MAPS}  # metadata only
    reader = ShardReader(fake)
    for r in back.itertuples():
        force, hold = reader.read(r.shard, r.row, (keys.PAD_FORCE, keys.HOLD_FORCE))
        assert np.array_equal(np.asarray(r.pad_force, np.float32), force) and np.float32(r.hold_force) == hold
    reader.close()


def test_out_in_the_way_and_folders_that_are_not_datasets_fail_clearly(fake, tmp_path, caplog):
    out = tmp_path / "index.parquet"
    out.write_text("an older export")
    with pytest.raises(ExportError, match="exists and is not empty: pass --overwrite"):
        export(fake, out, "parquet", progress=False)
    export(fake, out, "parquet", overwrite=True, progress=False)
    assert len(pd.read_parquet(out)) == 15 and not list(tmp_path.glob(".index.parquet.*"))  # no temp left
    with pytest.raises(ExportError, match="is \\(or holds\\) the dataset"):
        export(fake, fake.parent, "hf", overwrite=True, progress=False)
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="index.csv not found: expected a dataset folder"):
        export(tmp_path / "empty", tmp_path / "x", "hf", progress=False)
    broken = shutil.copytree(fake, tmp_path / "broken")
    next((broken / "shards").glob("*.h5")).unlink()
    with pytest.raises(DatasetError, match="failed validation"):
        export(broken, tmp_path / "y", "hf", progress=False)
    with caplog.at_level(logging.ERROR):
        assert main([str(tmp_path / "empty"), "--format", "hf", str(tmp_path / "z")]) == 1
    assert "error: " in caplog.text and "index.csv not found" in caplog.text
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists() and not (tmp_path / "z").exists()


def test_missing_datasets_names_the_extra(fake, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "datasets", None)  # what `import datasets` does where it is not installed
    with pytest.raises(ImportError, match=r'pip install "maniskill-tactile\[export\]"'):
        export(fake, tmp_path / "hf", "hf", progress=False)
