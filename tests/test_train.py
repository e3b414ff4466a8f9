"""The trainer on a tiny generated dataset: fast_dev_run for all nine modality sets, the DataModule's splits,
config composition of the ablation, and that an optimiser step on the model reduces the loss."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from lightning_module.data import GraspDataModule
from lightning_module.fake_data import make_fake_dataset
from lightning_module.train import train
from maniskill_tactile import keys
from maniskill_tactile.dataset.index import read_index

CONF = Path(__file__).resolve().parents[1] / "conf"
MODALITY_SETS = {
    "vision": ["vision"],
    "depth": ["depth"],
    "touch_left": ["touch_left"],
    "touch_both": ["touch_left", "touch_right"],
    "vision_depth": ["depth", "vision"],
    "vision_touch_left": ["touch_left", "vision"],
    "vision_touch_both": ["touch_left", "touch_right", "vision"],
    "depth_touch_both": ["depth", "touch_left", "touch_right"],
    "vision_depth_touch_both": ["depth", "touch_left", "touch_right", "vision"],
    "touch_left_force": ["force", "touch_left"],
    "vision_force": ["force", "vision"],
    "vision_touch_left_force": ["force", "touch_left", "vision"],
    "vision_hold": ["hold", "vision"],
}
# what the grip study's friction law needs, and its commanded-force variant, run beside the ablation
NOT_IN_THE_ABLATION = {"vision_force", "vision_touch_left_force", "vision_hold"}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return make_fake_dataset(tmp_path_factory.mktemp("ds"), n_samples=60, n_unknown=10, side_size=(32, 32),
                             tactile_size=(40, 30), rows_per_shard=25)


def _cfg(overrides, **kw):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("train", overrides=overrides, **kw)


def _tiny_overrides(root, out, *extra):
    return [f"data.root={root}", f"output_dir={out}", "image_size=32", "data.batch_size=4", "data.num_workers=0",
            "data.norm_samples=8", "trainer.fast_dev_run=true", "trainer.accelerator=cpu",
            "trainer.enable_progress_bar=false", "trainer.enable_model_summary=false", *extra]


# one set also exercises the options: deformation maps as touch, depth replicated to 3 channels
OPTIONS = {"depth_touch_both": ["data.touch_source=deformation", "model.depth_replicate=true"]}


@pytest.mark.parametrize("name", list(MODALITY_SETS))
def test_fast_dev_run_every_modality_set(tiny, tmp_path, name):
    m = train(_cfg(_tiny_overrides(tiny, tmp_path, f"modality={name}", *OPTIONS.get(name, []))))
    assert m["modality"] == name and m["modalities"] == MODALITY_SETS[name]
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    for field in ("modality", "modalities", "n_samples", "fold", "seed", "test", "per_object", "unknown", "confusion"):
        assert field in on_disk, field
    assert set(on_disk["test"]) >= {"acc", "balanced_acc", "auroc", "n"}
    assert set(on_disk["unknown"]) >= {"acc", "balanced_acc", "auroc", "n", "per_object"}
    assert on_disk["n_samples"] == 60 and on_disk["test"]["n"] == 4  # fast_dev_run: one batch
    assert sum(on_disk["confusion"].values()) == on_disk["test"]["n"]
    assert (tmp_path / "metrics.csv").read_text().splitlines()[0].count("test.acc") == 1
    hp = torch.load(m["checkpoint"], map_location="cpu", weights_only=False)["hyper_parameters"]
    assert hp["modalities"] == MODALITY_SETS[name] and hp["image_size"] == 32
    if name in OPTIONS:
        assert m["touch_source"] == "deformation" and hp["depth_replicate"]
        assert hp["in_channels"] == {"depth": 1, "touch_left": 1, "touch_right": 1}


def test_datamodule_splits(tiny):
    dm = GraspDataModule(tiny, ["touch_left", "vision"], n_samples=40, fold=1, split_seed=3, batch_size=8)
    dm.setup()
    index = read_index(tiny)
    train_ids = set(dm.train_set.index["sample_id"])
    test_ids = set(dm.test_set.index["sample_id"])
    known = set(index.loc[index["split"] == "known", "sample_id"])
    assert not train_ids & test_ids and len(train_ids) == 32 and len(test_ids) == 8
    assert train_ids | test_ids <= known
    assert set(dm.unknown_set.index["object_id"]) == set(index.loc[index["split"] == "unknown", "object_id"])
    assert dm.in_channels == {"touch_left": 3, "vision": 3}
    stats = dm.norm_stats["vision"]
    assert len(stats["mean"]) == 3 and all(0 < s for s in stats["std"])
    batch = next(iter(dm.test_dataloader()))
    assert batch["vision"].shape == (8, 3, 32, 32) and batch["vision"].dtype == torch.uint8
    assert batch["touch_left"].shape == (8, 3, 40, 30) and batch["label"].shape == (8,)


def test_workers_open_hdf5_lazily_and_read_the_same(tiny):
    def first_batch(workers):
        dm = GraspDataModule(tiny, ["depth"], batch_size=6, num_workers=workers)
        dm.setup()
        return next(iter(dm.test_dataloader()))

    a, b = first_batch(0), first_batch(2)
    assert torch.equal(a["depth"], b["depth"]) and a["object_id"] == b["object_id"]


def test_missing_dataset_fields_are_named(tiny, tmp_path):
    (tmp_path / "index.csv").write_text("sample_id,object_id\n0,a\n")
    with pytest.raises(ValueError, match="missing columns"):
        read_index(tmp_path)
    with pytest.raises(FileNotFoundError, match="index.csv"):
        read_index(tmp_path / "nope")


def test_paper_ablation_lists_10x4x3_jobs():
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    cfg = _cfg(["experiment=paper_ablation"], return_hydra_config=True)
    params = cfg.hydra.sweeper.params
    parsed = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
    jobs = [tuple(job) for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]
    assert len(jobs) == 10 * 4 * 3 == len(set(jobs))  # the paper's 9 sets + T(L)+F
    assert {j[0].split("=")[1] for j in jobs} == set(MODALITY_SETS) - NOT_IN_THE_ABLATION
    assert {j[1] for j in jobs} == {f"data.n_samples={n}" for n in (1000, 2500, 5000, 10000)}
    assert cfg.image_size == 224 and cfg.trainer.max_epochs == 10
    assert cfg.model.lr == 5e-4 and cfg.data.batch_size == 32 and cfg.data.n_folds == 3


@pytest.mark.parametrize("name", list(MODALITY_SETS))
def test_one_modality_list_drives_data_and_model(name):
    cfg = _cfg(["experiment=paper_ablation", f"modality={name}"])
    assert list(cfg.data.modalities) == list(cfg.model.modalities) == MODALITY_SETS[name]


def test_optimiser_step_reduces_loss(tiny):
    from lightning_module.module import GraspStabilityModule

    torch.manual_seed(0)
    dm = GraspDataModule(tiny, ["touch_left"], batch_size=16, norm_samples=16)
    dm.setup()
    module = GraspStabilityModule(["touch_left"], dm.in_channels, dm.norm_stats, image_size=32)
    batch = next(iter(dm.train_dataloader()))
    opt = module.configure_optimizers()
    losses = []
    for _ in range(8):
        loss = module.model_step(batch, train=True)[0]
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert np.isfinite(losses).all() and losses[-1] < 0.5 * losses[0]


def test_force_modality_is_a_vector_through_data_model_and_predictor(tiny, tmp_path):
    from lightning_module.predictor import GraspStabilityPredictor

    dm = GraspDataModule(tiny, ["force"], batch_size=8, norm_samples=16)
    dm.setup()
    assert dm.in_channels == {"force": 2} and len(dm.norm_stats["force"]["mean"]) == 2
    batch = next(iter(dm.train_dataloader()))
    assert batch["force"].shape == (8, 2) and batch["force"].dtype == torch.float32
    m = train(_cfg(_tiny_overrides(tiny, tmp_path, "modality=force")))
    pred = GraspStabilityPredictor.from_checkpoint(m["checkpoint"], device="cpu")
    p = pred.predict({keys.PAD_FORCE: np.array([[2.0, 2.5], [9.0, 8.0]], np.float32)})
    assert p.shape == (2,) and np.all((p > 0) & (p < 1))
    with pytest.raises(ValueError, match="pad_force"):
        pred.predict({keys.PAD_FORCE: np.zeros((2, 3), np.float32)})


def test_hold_modality_reads_the_commanded_force_as_a_one_channel_vector(tiny, tmp_path):
    from lightning_module.predictor import GraspStabilityPredictor

    dm = GraspDataModule(tiny, ["hold", "vision"], batch_size=8, norm_samples=16)
    dm.setup()
    assert dm.in_channels["hold"] == 1 and dm.keys["hold"] == keys.HOLD_FORCE
    batch = next(iter(dm.train_dataloader()))
    assert batch["hold"].shape == (8, 1) and batch["hold"].dtype == torch.float32
    m = train(_cfg(_tiny_overrides(tiny, tmp_path, "modality=vision_hold")))
    pred = GraspStabilityPredictor.from_checkpoint(m["checkpoint"], device="cpu")
    rgb = np.zeros((2, 32, 32, 3), np.uint8)
    # the predictor takes the command as a grasp selection batch has it: one float per sample
    p = pred.predict({keys.SIDE_RGB: rgb, keys.HOLD_FORCE: np.array([1.0, 8.0], np.float32)})
    assert p.shape == (2,) and np.all((p > 0) & (p < 1))
    with pytest.raises(ValueError, match="hold_force"):
        pred.predict({keys.SIDE_RGB: rgb, keys.HOLD_FORCE: np.zeros((2, 2), np.float32)})


def test_log_force_scale_standardises_the_log_and_old_checkpoints_stay_linear():
    from lightning_module.model import FORCE_FLOOR, FusionNet, VectorPreprocess

    f = torch.tensor([[0.1, 1.0], [10.0, 0.0]])
    pre = VectorPreprocess(2, [0.0, 0.0], [math.log(10.0)] * 2, scale="log")
    # ln(0.1)/ln(10) = -1, ln(10)/ln(10) = 1; a pad reading 0 N reads as the floor
    np.testing.assert_allclose(pre(f).numpy(), [[-1.0, 0.0], [1.0, math.log(FORCE_FLOOR) / math.log(10.0)]], atol=1e-6)
    lin = VectorPreprocess(2, [1.0, 1.0], [2.0, 2.0])
    np.testing.assert_allclose(lin(f).numpy(), [[-0.45, 0.0], [4.5, -0.5]], atol=1e-6)
    norm = {"force": {"mean": [0.0, 0.0], "std": [1.0, 1.0]}}  # stats of a checkpoint written before the log scale
    assert FusionNet(["force"], {"force": 2}, 16, norm).pre["force"].scale == "linear"
    with pytest.raises(ValueError, match="log_mean"):
        FusionNet(["force"], {"force": 2}, 16, norm, force_scale="log")


def test_datamodule_records_the_log_force_statistics(tiny):
    dm = GraspDataModule(tiny, ["force"], batch_size=8, norm_samples=16)
    dm.setup()
    st = dm.norm_stats["force"]
    rows = [dm.train_set.raw(int(i))["force"] for i in np.random.default_rng(dm.split_seed).permutation(
        len(dm.train_set))[:16]]
    logs = np.log(np.maximum(np.array(rows, np.float64), 0.01))
    np.testing.assert_allclose(st["log_mean"], logs.mean(0), rtol=1e-5)
    np.testing.assert_allclose(st["log_std"], logs.std(0, ddof=1), rtol=1e-4)


@pytest.mark.slow
def test_force_alone_learns_the_fake_force_signal(tmp_path):
    # the fake generator adds 3 N to both pads of a successful grasp: the forces alone separate the labels
    root = make_fake_dataset(tmp_path / "ds", n_samples=300, n_unknown=40, side_size=(16, 16), tactile_size=(20, 15))
    over = [f"data.root={root}", f"output_dir={tmp_path / 'run'}", "image_size=16", "modality=force",
            "data.num_workers=0", "trainer.max_epochs=15", "trainer.accelerator=cpu",
            "trainer.enable_progress_bar=false"]
    m = train(_cfg(over))
    assert m["test"]["acc"] > 0.8 and m["test"]["auroc"] > 0.85


@pytest.mark.slow
def test_training_learns_the_fake_signal(tmp_path):
    root = make_fake_dataset(tmp_path / "ds", n_samples=300, n_unknown=40, side_size=(32, 32),
                             tactile_size=(40, 30))
    over = [f"data.root={root}", f"output_dir={tmp_path / 'run'}", "image_size=32", "modality=touch_left",
            "data.num_workers=0", "trainer.max_epochs=6", "trainer.accelerator=cpu",
            "trainer.enable_progress_bar=false"]
    m = train(_cfg(over))
    assert m["test"]["acc"] > 0.7 and m["test"]["auroc"] > 0.75


def test_local_pretrained_weights_and_one_channel_stem(tmp_path):
    from torchvision.models import resnet18

    from lightning_module.model import make_trunk

    torch.manual_seed(1)
    ref = resnet18(weights=None)
    torch.save(ref.state_dict(), tmp_path / "r18.pt")
    rgb = make_trunk(3, str(tmp_path / "r18.pt"))
    assert torch.equal(rgb.layer4[1].conv2.weight, ref.layer4[1].conv2.weight)
    one = make_trunk(1, str(tmp_path / "r18.pt"))
    assert torch.allclose(one.conv1.weight, ref.conv1.weight.mean(1, keepdim=True))
    assert one(torch.zeros(2, 1, 32, 32)).shape == (2, 512)
    with pytest.raises(FileNotFoundError, match="nothing is downloaded"):
        make_trunk(3, str(tmp_path / "missing.pt"))


def test_augmentation_off_by_default_and_changes_batches_when_on():
    from lightning_module.model import BatchAugment

    x = torch.randn(4, 3, 16, 16)
    assert not BatchAugment().active
    aug = BatchAugment(hflip=1.0)
    assert torch.equal(aug(x), x.flip(-1))
    jitter = BatchAugment(shift=0.2, brightness=0.5, contrast=0.3)
    y = jitter(x)
    assert y.shape == x.shape and not torch.allclose(y, x)


def test_mismatched_modality_lists_raise(tiny, tmp_path):
    cfg = _cfg(_tiny_overrides(tiny, tmp_path, "modality=vision", "model.modalities=[depth]"))
    with pytest.raises(ValueError, match="data.modalities"):
        train(cfg)


def test_group_batches_hold_whole_groups_and_reshuffle():
    from lightning_module.data import GroupBatchSampler

    groups = np.repeat([30, 10, 20, 50, 40], [3, 3, 2, 3, 3])
    s = GroupBatchSampler(groups, batch_size=7, seed=1)
    n = len(s)
    first, second = list(s), list(s)
    assert len(first) == n
    for batches in (first, second):
        flat = [i for b in batches for i in b]
        assert sorted(flat) == list(range(len(groups)))  # every row once per epoch
        for b in batches:
            assert len(b) <= 7 and all(set(np.flatnonzero(groups == groups[i])) <= set(b) for i in b)
    assert first != second  # groups reshuffled between epochs


def test_pairwise_rank_loss_orders_held_above_failed_within_a_group_only():
    from lightning_module.module import pairwise_rank_loss

    label = torch.tensor([1.0, 0.0, 1.0, 0.0])
    group = torch.tensor([7, 7, 8, 9])  # one pair: (0, 1); rows 2 and 3 are in different groups
    right = pairwise_rank_loss(torch.tensor([2.0, -2.0, -5.0, 5.0]), label, group)
    wrong = pairwise_rank_loss(torch.tensor([-2.0, 2.0, 5.0, -5.0]), label, group)
    torch.testing.assert_close(right, torch.nn.functional.softplus(torch.tensor(-4.0)))
    torch.testing.assert_close(wrong, torch.nn.functional.softplus(torch.tensor(4.0)))
    logits = torch.zeros(4, requires_grad=True)
    none = pairwise_rank_loss(logits, label, torch.arange(4))
    none.backward()
    assert none.item() == 0.0 and logits.grad is not None


def test_candidate_datasets_split_by_episode(tiny, tmp_path):
    import shutil

    root = tmp_path / "cand"
    shutil.copytree(tiny, root)
    index = read_index(root)
    index["seed"] = index["sample_id"] // 4  # pretend each 4 rows are one episode's candidates
    index["candidate"] = index["sample_id"] % 4
    index.to_csv(root / "index.csv", index=False)
    dm = GraspDataModule(root, ["touch_left"], batch_size=8, group_batches=True)
    dm.setup()
    train_g, test_g = set(dm.train_set.index["seed"]), set(dm.test_set.index["seed"])
    assert train_g and test_g and not train_g & test_g
    batch = next(iter(dm.train_dataloader()))
    assert "group" in batch and len(batch["group"]) <= 8
    assert all((batch["group"] == g).sum() == (dm.train_set.index["seed"] == int(g)).sum() for g in batch["group"])
    # the ranking term trains end to end from the config (fast_dev_run: one step)
    m = train(_cfg(_tiny_overrides(root, tmp_path / "run", "modality=touch_left", "data.group_batches=true",
                                   "model.rank_weight=1.0")))
    hp = torch.load(m["checkpoint"], map_location="cpu", weights_only=False)["hyper_parameters"]
    assert hp["rank_weight"] == 1.0
    # fast_dev_run predicts one test batch: at least its first, complete episode is replayed
    assert 1 <= m["held_out_selection"]["episodes"] <= len(test_g)


def test_held_out_selection_replays_the_choice_on_recorded_episodes():
    import pandas as pd

    from lightning_module.metrics import held_out_selection

    index = pd.DataFrame({
        "seed": [1, 1, 1, 2, 2, 2, 3, 3],  # episode 3 is incomplete: not counted
        "candidate": [0, 1, 2, 0, 1, 2, 0, 1],
        "label": [0, 1, 1, 1, 0, 0, 1, 1],
        "reason": ["", "one_finger", "missed", None, "", "", "", ""],
    })
    prob = [0.2, 0.6, 0.9, 0.5, 0.4, 0.3, 0.1, 0.1]
    m = held_out_selection(prob, index)
    # ep 1: the missed 0.9 is skipped, the one-finger 0.6 is chosen and held; ep 2: the first choice holds
    assert m == {"episodes": 2, "planner_success": 0.5, "predictor_success": 1.0, "oracle_success": 1.0}
    assert held_out_selection(prob, index, skip_reasons=keys.REJECT_REASONS)["predictor_success"] == 0.5
    assert held_out_selection(prob, index.drop(columns="candidate")) is None


def test_metrics_record_the_training_rows_per_object_and_label(tiny, tmp_path):
    """The report's baselines learn from ``train_counts``: the fold's training rows, not its test rows."""
    m = train(_cfg(_tiny_overrides(tiny, tmp_path, "modality=depth", "data.n_samples=40", "data.fold=2",
                                   "data.split_seed=5")))
    dm = GraspDataModule(tiny, ["depth"], n_samples=40, fold=2, split_seed=5)
    dm.setup()
    rows = dm.train_set.index
    expect = {o: [int((g["label"] == 0).sum()), int((g["label"] == 1).sum())] for o, g in rows.groupby("object_id")}
    on_disk = json.loads((tmp_path / "metrics.json").read_text())["train_counts"]
    assert on_disk == m["train_counts"] == expect
    assert sum(map(sum, on_disk.values())) == m["n_train"] == 32
    assert all(f + s > 0 for f, s in on_disk.values()) and len(on_disk) == rows["object_id"].nunique()


def test_validation_split_comes_from_the_training_rows_only(tiny):
    dm = GraspDataModule(tiny, ["depth"], n_samples=40, fold=1, split_seed=3, val_fraction=0.25)
    dm.setup()
    plain = GraspDataModule(tiny, ["depth"], n_samples=40, fold=1, split_seed=3)
    plain.setup()
    ids = {name: set(s.index["sample_id"]) for name, s in (("train", dm.train_set), ("val", dm.val_set),
                                                          ("test", dm.test_set))}
    # the test part is the one without a validation split; train + val are its training rows, a quarter held out
    assert ids["test"] == set(plain.test_set.index["sample_id"])
    assert ids["train"] | ids["val"] == set(plain.train_set.index["sample_id"])
    assert not ids["train"] & ids["val"] and (len(ids["train"]), len(ids["val"])) == (24, 8)
    assert next(iter(dm.val_dataloader()))["sample_id"].tolist()[0] in ids["val"]
    assert plain.val_set is None and next(iter(plain.val_dataloader()))["sample_id"].tolist()[0] in ids["test"]
    for bad in (0.3, 1.0, -0.1, True):
        with pytest.raises(ValueError, match="data.val_fraction"):
            GraspDataModule(tiny, ["depth"], val_fraction=bad)


def test_best_checkpoint_needs_a_validation_split_and_is_what_is_evaluated(tiny, tmp_path):
    with pytest.raises(ValueError, match="needs a validation split"):
        train(_cfg(_tiny_overrides(tiny, tmp_path / "a", "modality=force", "checkpoint.select=best")))
    over = [f"data.root={tiny}", f"output_dir={tmp_path / 'b'}", "modality=force", "data.num_workers=0",
            "data.norm_samples=8", "data.val_fraction=0.25", "checkpoint.select=best", "model.lr_schedule=cosine",
            "trainer.max_epochs=4", "trainer.accelerator=cpu", "trainer.enable_progress_bar=false",
            "trainer.enable_model_summary=false"]
    m = train(_cfg(over))
    assert m["checkpoint_select"] == "best" and 0 <= m["best_epoch"] < 4 and m["n_val"] == m["val"]["n"] > 0
    # the kept epoch is the one of lowest validation loss in the run's own log, and the checkpoint holds it
    log = __import__("pandas").read_csv(tmp_path / "b" / "csv" / "metrics.csv").dropna(subset=["val/loss"])
    assert m["best_epoch"] == int(log.loc[log["val/loss"].idxmin(), "epoch"])
    assert m["val"]["loss"] == pytest.approx(log["val/loss"].min(), rel=1e-3)
    # the baselines learn from every non-test row
    assert sum(map(sum, m["train_counts"].values())) == m["n_train"] + m["n_val"]


def test_the_regularised_cpu_experiment_selects_on_its_own_validation_split(tiny, tmp_path):
    cfg = _cfg(_tiny_overrides(tiny, tmp_path, "experiment=cpu_regularised", "modality=vision"))
    assert cfg.checkpoint.select == "best" and cfg.data.val_fraction > 0 and cfg.model.augment.hflip > 0
    m = train(cfg)
    # (fast_dev_run predicts one batch of each split)
    assert m["checkpoint_select"] == "best" and m["n_val"] > 0 and 0 < m["val"]["n"] <= m["n_val"]


def test_loader_workers_are_capped_at_the_usable_cores(tiny, monkeypatch):
    import lightning_module.data as data

    monkeypatch.setattr(data, "usable_cores", lambda: 2)
    assert GraspDataModule(tiny, ["depth"], num_workers=4).num_workers == 2  # data/default.yaml's 4 on 2 cores
    assert GraspDataModule(tiny, ["depth"], num_workers=1).num_workers == 1
    assert GraspDataModule(tiny, ["depth"], num_workers=0).num_workers == 0


def _train_cli(cwd: Path, *args: str):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "lightning_module.train", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300)  # fmt: skip


def test_a_missing_dataset_is_refused_in_one_line_before_hydra_makes_the_run_folder(tmp_path, monkeypatch):
    monkeypatch.delenv("MST_DATASET", raising=False)
    done = _train_cli(tmp_path, f"data.root={tmp_path / 'nope'}")
    assert done.returncode == 1
    assert f"data.root={tmp_path / 'nope'}: no dataset there" in done.stderr and "fake_data" in done.stderr
    assert "Traceback" not in done.stderr
    assert list(tmp_path.iterdir()) == []  # no outputs/train/<date>_<modality>/


def test_help_lists_the_training_groups_only(tmp_path):
    done = _train_cli(tmp_path, "--help")
    assert done.returncode == 0, done.stderr
    listed = done.stdout.split("== Configuration groups ==")[1].split("== Config ==")[0]
    groups = [line.split(":")[0] for line in listed.splitlines() if ": " in line]
    assert groups == ["data", "modality", "model", "trainer", "callbacks", "logger", "experiment"]  # not objects, planner
    assert "experiment: cpu_ablation, cpu_regularised, cpu_small, paper, paper_ablation" in listed


def test_fake_data_cli_writes_exactly_n_rows(tmp_path, capsys):
    from lightning_module.fake_data import main

    main([str(tmp_path / "a"), "--n-samples", "40", "--side-size", "8", "8", "--tactile-size", "8", "6"])
    index = read_index(tmp_path / "a")
    assert len(index) == 40 and (index["split"] == "unknown").sum() == 40 // 6
    main([str(tmp_path / "b"), "--n-samples", "7", "--n-unknown", "0", "--side-size", "8", "8",
          "--tactile-size", "8", "6"])  # fmt: skip
    assert len(read_index(tmp_path / "b")) == 7
    for bad in (["--n-samples", "0"], ["--n-samples", "5", "--n-unknown", "5"]):
        with pytest.raises(SystemExit):
            main([str(tmp_path / "c"), *bad])
        assert "--n-samples" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()
