"""Dataset collection on the fake (simulator-free) backend: pure rules, end to end, resume, corruption."""

from __future__ import annotations

import csv
import importlib.util
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import h5py
import pytest
from hydra import compose, initialize_config_dir

from maniskill_tactile import keys
from maniskill_tactile.collect import (
    ScaleStats,
    balanced_counts,
    best_scale,
    collect,
    decide,
    plan_balance,
    take_rows,
)
from maniskill_tactile.dataset.index import read_index
from maniskill_tactile.dataset.shards import CorruptShardError
from maniskill_tactile.seeds import derive_seed

REPO = Path(__file__).resolve().parents[1]
OBJECTS = ["obj_a", "obj_b"]
TINY = [
    "attempt.backend=fake",
    "selection.attempts_per_scale=8",
    "selection.chunk_size=4",
    "selection.tactile_attempts=12",
    "collection.valid_per_object=10",
    "collection.max_attempts_per_object=40",
    "collection.chunk_size=5",
    "num_samples=null",
    "progress=false",
]


@pytest.fixture(scope="module")
def conf_dir(tmp_path_factory) -> Path:
    """The real collect.yaml, planner and tactile_randomization groups plus a 2-object ``objects=tiny`` set (independent of the catalog's
    object lists)."""
    d = tmp_path_factory.mktemp("conf")
    shutil.copy(REPO / "conf" / "collect.yaml", d / "collect.yaml")
    shutil.copytree(REPO / "conf" / "planner", d / "planner")
    shutil.copytree(REPO / "conf" / "tactile_randomization", d / "tactile_randomization")
    (d / "objects").mkdir()
    (d / "objects" / "tiny.yaml").write_text(
        f"ids: {OBJECTS}\nsource: auto\nycb_root: null\nscales: [0.6, 0.7, 0.8, 0.9]\n"
    )
    return d


def tiny_cfg(conf_dir: Path, out: Path, *extra: str):
    with initialize_config_dir(config_dir=str(conf_dir), version_base=None):
        return compose("collect", overrides=["objects=tiny", f"out={out}", *TINY, *extra])


def index_rows(root: Path) -> list[dict]:
    """index.csv as written on disk (strings)."""
    with open(root / "index.csv", newline="") as fh:
        return list(csv.DictReader(fh))


# --- pure rules ---------------------------------------------------------------------------------------------------
def test_balance_paper_example_and_edge_cases():
    assert balanced_counts(200, 500, 500) == (200, 300)  # the paper's 700 attempts with 200 successes
    assert balanced_counts(400, 300, 500) == (250, 250)
    assert balanced_counts(450, 50, 500) == (450, 50)
    assert balanced_counts(3, 2, 500) == (3, 2)
    assert sum(balanced_counts(7, 9, 5)) == 5


def test_plan_balance_unknown_rule_fixed_split_and_budget():
    counts = {"a": (400, 300), "b": (100, 200), "c": (600, 0)}
    plans = plan_balance(counts, max_per_object=500)
    assert (plans["a"].successes, plans["a"].failures, plans["a"].split) == (250, 250, "known")
    assert (plans["b"].total, plans["b"].split) == (300, "unknown")  # < 500 valid -> unknown (paper)
    assert (plans["c"].successes, plans["c"].failures) == (500, 0)
    fixed = plan_balance(counts, max_per_object=500, split={"b": "known", "c": "unknown"})
    assert [fixed[o].split for o in "abc"] == ["known", "known", "unknown"]
    budget = plan_balance({**counts, "d": (350, 250)}, max_per_object=500, num_samples=900)
    known = [budget[o].total for o in "acd"]
    assert sum(known) <= 900 and known == [300, 300, 300]  # water filling over the known objects
    assert budget["b"].total == 300 and budget["b"].split == "unknown"  # held-out objects are not budgeted
    assert (budget["d"].successes, budget["d"].failures) == (150, 150)
    with pytest.raises(ValueError, match="known"):
        plan_balance(counts, split={"a": "train"})


def test_take_rows_picks_earliest_of_each_class():
    labels = [1, 1, 0, 1, 0, 0, 1]
    assert take_rows(labels, 2, 1) == [0, 1, 2]
    assert take_rows(labels, 1, 3) == [0, 2, 4, 5]
    with pytest.raises(ValueError):
        take_rows(labels, 5, 0)


def test_selection_picks_best_scale_on_constructed_statistics():
    stats = [
        ScaleStats("x", 0.6, 100, 20, 90),
        ScaleStats("x", 0.7, 100, 45, 80),
        ScaleStats("x", 0.8, 100, 60, 70),
        ScaleStats("x", 0.9, 100, 60, 75),  # tie on success share: the higher valid share wins
    ]
    assert best_scale(stats, 0.25).scale == 0.9
    assert decide("x", stats, 0.25, tactile_valid=3, tactile_attempts=100).scale == 0.9
    low = [ScaleStats("y", s, 100, 25, 100) for s in (0.6, 0.7)]  # exactly 25 % is not > 25 %
    assert decide("y", low, 0.25, 10, 100).reason == "low_success"
    assert decide("x", stats, 0.25, tactile_valid=0, tactile_attempts=150).reason == "no_tactile"


def test_seeds_are_deterministic_and_distinct():
    s = derive_seed(0, "collect", "obj_a", 0.7, 3)
    assert s == derive_seed(0, "collect", "obj_a", 0.7000001, 3)
    others = {derive_seed(0, "selection", "obj_a", 0.7, 3), derive_seed(0, "collect", "obj_b", 0.7, 3),
              derive_seed(0, "collect", "obj_a", 0.8, 3), derive_seed(0, "collect", "obj_a", 0.7, 4),
              derive_seed(1, "collect", "obj_a", 0.7, 3)}  # fmt: skip
    assert s not in others and len(others) == 5
    assert 0 <= s < 2**31


# --- end to end -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_dataset(conf_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tiny")
    collect(tiny_cfg(conf_dir, out), command="pytest")
    return out


def test_tiny_collection_index_matches_shards(tiny_dataset):
    root = tiny_dataset
    rows = index_rows(root)
    assert rows and set(r["object_id"] for r in rows) == set(OBJECTS)
    for r in rows:
        with h5py.File(root / r["shard"], "r") as f:
            i = int(r["row"])
            # sample_id is the sample's own: object position in objects.ids x 10^6 + its attempt
            assert int(r["sample_id"]) == OBJECTS.index(r["object_id"]) * 1_000_000 + int(f["attempt"][i])
            assert f.attrs["complete"] and int(f.attrs["rows"]) == f[keys.LABEL].shape[0]
            assert int(f[keys.SEED][i]) == int(r["seed"])
            assert int(f[keys.LABEL][i]) == int(r["label"])
            assert f[keys.OBJECT_ID][i].decode() == r["object_id"]
            assert f[keys.SIDE_RGB].shape[1:] == (16, 16, 3) and f[keys.SIDE_RGB].chunks[0] == 1
            assert f[keys.SIDE_RGB].compression == "lzf"
    assert len({(r["shard"], r["row"]) for r in rows}) == len(rows)


def test_tiny_collection_balance_selection_and_card(tiny_dataset):
    root = tiny_dataset
    rows = index_rows(root)
    per_obj = Counter((r["object_id"], r["label"]) for r in rows)
    for o in OBJECTS:
        n_s, n_f = per_obj[(o, "1")], per_obj[(o, "0")]
        assert 0 < n_s + n_f <= 10
        valid = [(int(a), int(y)) for sh in sorted((root / "shards").glob(f"{o}-*.h5"))
                 for a, y in zip(h5py.File(sh)["attempt"][:], h5py.File(sh)[keys.LABEL][:], strict=True)]  # fmt: skip
        s, f = sum(y for _, y in valid), sum(1 - y for _, y in valid)
        assert (n_s, n_f) == balanced_counts(s, f, 10)
    with open(root / "selection" / "report.csv") as fh:
        report = list(csv.DictReader(fh))
    scales = (root / "selection" / "scales.yaml").read_text()
    for o in OBJECTS:
        mine = [r for r in report if r["object_id"] == o]
        best = max(
            mine, key=lambda r: (float(r["success_share"]), float(r["valid_share"]), -float(r["scale"]))
        )
        assert f"{o}: {float(best['scale'])}" in scales
        assert {r["scale"] for r in rows if r["object_id"] == o} == {f"{float(best['scale']):.4f}"}
    rejected = list(csv.DictReader(open(root / "rejected.csv")))
    assert rejected and all(r["reason"] in keys.REJECT_REASONS for r in rejected)
    card = (root / "README.md").read_text()
    assert "command: `pytest`" in card and "Resolved config" in card and "success share" in card
    for reason, n in Counter(r["reason"] for r in rejected).items():
        assert f"| {reason} | {n} |" in card


def test_rerun_only_redoes_missing_chunks_over_a_leftover_tmp(conf_dir, tiny_dataset, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(tiny_dataset, out)
    before = (out / "index.csv").read_text()
    lost = sorted((out / "shards").glob("obj_a-*.h5"))[-1]
    lost.unlink()  # as if killed while writing it: only a half-written temporary is left
    lost.with_name(lost.name + ".tmp").write_bytes(b"half a file")
    stamp = {p: p.stat().st_mtime_ns for p in (out / "shards").glob("*.h5")}
    collect(tiny_cfg(conf_dir, out), command="pytest")
    assert {p: p.stat().st_mtime_ns for p in (out / "shards").glob("*.h5") if p != lost} == stamp
    assert lost.exists() and not lost.with_name(lost.name + ".tmp").exists()
    assert (out / "index.csv").read_text() == before


def test_corrupt_shard_is_named_and_repair_rebuilds(conf_dir, tiny_dataset, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(tiny_dataset, out)
    before = (out / "index.csv").read_text()
    victim = sorted((out / "shards").glob("obj_b-*.h5"))[0]
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(CorruptShardError, match=victim.name):
        collect(tiny_cfg(conf_dir, out, "stage=merge"))
    collect(tiny_cfg(conf_dir, out, "stage=merge", "repair=true"))
    assert not victim.exists() and victim.with_name(victim.name + ".corrupt").exists()
    rows = index_rows(out)
    assert rows and victim.name not in {Path(r["shard"]).name for r in rows}
    collect(tiny_cfg(conf_dir, out))  # re-collects the set-aside chunk
    assert (out / "index.csv").read_text() == before


def test_resume_after_kill_gives_identical_index(conf_dir, tmp_path):
    reference = tmp_path / "reference"
    collect(tiny_cfg(conf_dir, reference), command="pytest")
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "maniskill_tactile.collect", f"hydra.searchpath=[file://{conf_dir}]", "objects=tiny",
           f"out={out}", *TINY, "attempt.fake.delay_s=0.05"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while len(list((out / "shards").glob("*.h5"))) < 2:
            assert proc.poll() is None, "collection ended before it could be killed"
            assert time.time() < deadline, "no shards appeared"
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (out / "index.csv").exists()  # it really died mid-run
    done = subprocess.run(cmd[:-1], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (out / "index.csv").read_text() == (reference / "index.csv").read_text()
    assert (out / "rejected.csv").read_text() == (reference / "rejected.csv").read_text()


def test_viewer_writes_a_grid_with_one_row_per_shown_sample(tiny_dataset, tmp_path):
    from maniskill_tactile.dataset.viewer import pick_rows, render_grid

    rows = pick_rows(read_index(tiny_dataset), 2)
    assert len(rows) == 4 and {r["object_id"] for r in rows} == set(OBJECTS)
    png = render_grid(tiny_dataset, per_object=2, out=tmp_path / "grid.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_scales_that_do_not_fit_the_gripper_are_not_attempted(conf_dir, tmp_path):
    collect(tiny_cfg(conf_dir, tmp_path, "stage=select", "+attempt.fake.unfit={obj_a: [0.6, 0.7, 0.8]}"))
    with open(tmp_path / "selection" / "report.csv") as fh:
        report = {(r["object_id"], r["scale"]): r for r in csv.DictReader(fh)}
    assert [report[("obj_a", f"{s}")]["attempts"] for s in (0.6, 0.7, 0.8, 0.9)] == ["0", "0", "0", "8"]
    assert report[("obj_b", "0.6")]["attempts"] == "8"
    assert not list((tmp_path / "selection" / "attempts").glob("obj_a-s0.60-*"))
    assert not (tmp_path / "index.csv").exists()  # stage=select stops before collection


def test_changed_chunking_or_seed_is_refused(conf_dir, tiny_dataset, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(tiny_dataset, out)
    with pytest.raises(ValueError, match="chunk_size or seed changed"):
        collect(tiny_cfg(conf_dir, out, "collection.chunk_size=7"))
    with pytest.raises(ValueError, match="chunk_size or seed changed"):
        collect(tiny_cfg(conf_dir, out, "seed=1", "selection.enabled=false", "selection.fixed_scale=0.7"))
    with pytest.raises(ValueError, match="selection.chunk_size"):
        collect(tiny_cfg(conf_dir, out, "selection.chunk_size=3"))
    with pytest.raises(ValueError, match="selection.chunk_size or seed"):
        collect(tiny_cfg(conf_dir, out, "seed=2"))


def test_repair_flag_becomes_an_override(monkeypatch):
    from maniskill_tactile.collect import cli

    monkeypatch.setattr(sys, "argv", ["collect", "out=x", "--repair"])
    cli._argv_flags()
    assert sys.argv == ["collect", "out=x", "repair=true"]


def test_bad_user_input_is_reported(conf_dir, tmp_path):
    with pytest.raises(ValueError, match="stage"):
        collect(tiny_cfg(conf_dir, tmp_path, "stage=everything"))
    with pytest.raises(ValueError, match="fixed_scale"):
        collect(tiny_cfg(conf_dir, tmp_path, "selection.enabled=false"))
    with pytest.raises(ValueError, match="no selection decision"):
        collect(tiny_cfg(conf_dir, tmp_path / "empty", "stage=merge"))


# --- scale-out (slow: spawned workers, Hydra multirun) and the real simulator ---------------------------------
def _cli(module: str, conf_dir, *args: str, multirun: bool = False) -> subprocess.CompletedProcess:
    flags = ["-m"] if multirun else []
    cmd = [
        sys.executable,
        "-m",
        module,
        *flags,
        f"hydra.searchpath=[file://{conf_dir}]",
        "objects=tiny",
        *args,
    ]
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


@pytest.mark.slow
def test_two_worker_processes_give_the_same_index(conf_dir, tiny_dataset, tmp_path):
    out = tmp_path / "w2"
    collect(tiny_cfg(conf_dir, out, "workers=2"), command="pytest")
    assert (out / "index.csv").read_text() == (tiny_dataset / "index.csv").read_text()


@pytest.mark.slow
def test_hydra_multirun_shards_plus_merge_give_the_same_index(conf_dir, tiny_dataset, tmp_path):
    out = tmp_path / "sharded"
    _cli("maniskill_tactile.collect", conf_dir, "shard=0,1", "num_shards=2", "hydra/launcher=joblib",
         "hydra.launcher.n_jobs=2", f"out={out}", *TINY, multirun=True)  # fmt: skip
    assert not (out / "index.csv").exists()  # shard jobs do not merge
    _cli("maniskill_tactile.collect.merge", conf_dir, f"out={out}", *TINY)
    assert (out / "index.csv").read_text() == (tiny_dataset / "index.csv").read_text()


@pytest.mark.sim
@pytest.mark.slow
def test_real_episode_end_to_end(tmp_path):
    if importlib.util.find_spec("maniskill_tactile.grasp.episode") is None:
        pytest.skip("the real grasp episode is not available")
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose("collect", overrides=[
            f"out={tmp_path}", "objects.ids=[005_tomato_soup_can]", "objects.source=proxy", "selection.enabled=false",
            "selection.fixed_scale=0.8", "collection.valid_per_object=2", "collection.max_attempts_per_object=2",
            "collection.chunk_size=2", "attempt.env.side_camera_size=64", "progress=false",
        ])  # fmt: skip
    summary = collect(cfg, command="pytest")
    assert summary.attempts == 2
    assert (tmp_path / "README.md").exists() and (tmp_path / "index.csv").exists()


def test_selection_off_with_catalog_default_scales(conf_dir, tmp_path):
    from maniskill_tactile.objects.catalog import get_spec

    ids = ["005_tomato_soup_can", "054_softball"]
    (conf_dir / "objects" / "two_real.yaml").write_text(
        f"ids: {ids}\nsource: auto\nycb_root: null\nscales: [0.6, 0.7, 0.8, 0.9]\n"
    )
    with initialize_config_dir(config_dir=str(conf_dir), version_base=None):
        cfg = compose("collect", overrides=["objects=two_real", f"out={tmp_path}", *TINY,
                                            "selection.enabled=false", "selection.fixed_scale=default"])
    collect(cfg)
    scales = {r["object_id"]: float(r["scale"]) for r in index_rows(tmp_path)}
    assert scales == pytest.approx({i: get_spec(i).default_scale for i in ids})


def test_the_planner_group_sets_every_attempts_first_choice(conf_dir, tmp_path):
    from omegaconf import OmegaConf

    default = OmegaConf.to_container(tiny_cfg(conf_dir, tmp_path).attempt, resolve=True)
    chosen = OmegaConf.to_container(tiny_cfg(conf_dir, tmp_path, "planner=grconvnet").attempt, resolve=True)
    assert default["planner"]["_target_"] == "maniskill_tactile.grasp.planner.AnalyticPlanner"
    assert chosen["planner"]["_target_"] == "maniskill_tactile.grasp.grconvnet.GRConvNetPlanner"


def test_the_collection_config_travels_with_the_dataset(tiny_dataset, tmp_path):
    from lightning_module.select_grasps import dataset_episode
    from maniskill_tactile.dataset.card import collection_config

    config = collection_config(tiny_dataset)
    assert config["attempt"]["backend"] == "fake" and config["out"] == str(tiny_dataset)
    # grasp selection grips like the dataset's attempts: the default collection draws a hold force per attempt
    assert dataset_episode(tiny_dataset) == {"hold_force_dist": {"kind": "log_uniform", "low": 1.0, "high": 4.0,
                                                                      "per_need": True, "cover": None}}
    assert collection_config(tmp_path) is None and dataset_episode(tmp_path) == {}


# --- the command line: a bad value ends in one line, before any folder; --help lists the collection's groups ------
def _real_cfg(*overrides: str):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        return compose("collect", overrides=list(overrides))


def test_an_unknown_object_id_is_named_with_the_closest_before_any_folder(tmp_path):
    from maniskill_tactile.collect.settings import ConfigError

    out = tmp_path / "ds"
    with pytest.raises(ConfigError, match=r"objects.ids=\['005_tomato_soup_cam'\].*closest to '005_tomato_soup_cam': "
                                          r"005_tomato_soup_can"):
        collect(_real_cfg(f"out={out}", "objects.ids=[005_tomato_soup_cam]"), command="pytest")
    with pytest.raises(ConfigError, match="objects.source='scan'"):
        collect(_real_cfg(f"out={out}", "objects.ids=[005_tomato_soup_can]", "objects.source=scan"), command="pytest")
    with pytest.raises(ConfigError, match=f"objects.ycb_root='{tmp_path}/nope'"):
        collect(_real_cfg(f"out={out}", "objects.ids=[005_tomato_soup_can]", f"objects.ycb_root={tmp_path}/nope"),
                command="pytest")  # fmt: skip
    assert not out.exists()


def _run_in(cwd: Path, module: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)  # fmt: skip


def test_the_cli_refuses_a_bad_id_in_one_line_and_leaves_no_folder(tmp_path):
    done = _run_in(tmp_path, "maniskill_tactile.collect", "objects.ids=[005_tomato_soup_cam]")  # out: data/paper24
    assert done.returncode == 1
    assert "objects.ids=['005_tomato_soup_cam'] is invalid" in done.stderr and "005_tomato_soup_can" in done.stderr
    assert "Traceback" not in done.stderr and "%|" not in done.stderr  # no traceback, no progress bar
    assert list(tmp_path.iterdir()) == []  # neither the dataset folder nor Hydra's logs/ under it


def test_help_lists_the_collections_groups_only(tmp_path):
    done = _run_in(tmp_path, "maniskill_tactile.collect", "--help")
    assert done.returncode == 0, done.stderr
    listed = done.stdout.split("== Configuration groups ==")[1].split("== Config ==")[0]
    assert [line.split(":")[0] for line in listed.splitlines() if ": " in line] == ["objects", "planner", "tactile_randomization"]
    assert "planner: analytic, ggcnn, grconvnet" in listed  # the options as Hydra lists them


# --- the dataset and the trainer's label choice ---------------------------------------------------------------------
def test_label_stable_reads_the_shards_column_and_old_datasets_fail_clearly(tiny_dataset, tmp_path):
    import shutil

    import h5py

    from lightning_module.data import GraspDataModule
    from maniskill_tactile.dataset.index import read_index, with_label

    index = read_index(tiny_dataset)
    assert with_label(tiny_dataset, index, "lift") is index
    stable = with_label(tiny_dataset, index, "stable")
    first = stable.iloc[0]
    with h5py.File(tiny_dataset / first["shard"], "r") as f:
        assert stable["label"].iloc[0] == f[keys.LABEL_STABLE][int(first["row"])]
    assert (stable["label"] <= stable["label_lift"]).all()  # stable implies lifted
    assert (stable["label_lift"] == index["label"]).all()
    with pytest.raises(ValueError, match="label must be one of"):
        with_label(tiny_dataset, index, "pose")
    with pytest.raises(ValueError, match="data.label"):
        GraspDataModule(str(tiny_dataset), ["force"], label="pose")
    old = tmp_path / "old"
    shutil.copytree(tiny_dataset, old)
    for shard in index["shard"].unique()[:1]:
        with h5py.File(old / shard, "a") as f:
            del f[keys.LABEL_STABLE]
    assert len(read_index(old)) == len(index)  # an old dataset still reads (the column is optional) ...
    with pytest.raises(ValueError, match="label=lift"):  # ... only the stable label is refused
        with_label(old, read_index(old), "stable")
    dm = GraspDataModule(str(old), ["force"], label="stable")
    with pytest.raises(ValueError, match="lack it"):
        dm.setup()
    GraspDataModule(str(old), ["force"], label="lift").setup()
    # a dataset with the column trains on it: every item's label is its row's label_stable
    dm = GraspDataModule(str(tiny_dataset), ["force"], label="stable")
    dm.setup()
    rows = dm.train_set.index
    for i in range(min(len(rows), 5)):
        with h5py.File(tiny_dataset / rows["shard"].iloc[i], "r") as f:
            assert dm.train_set[i]["label"] == float(f[keys.LABEL_STABLE][int(rows["row"].iloc[i])])
