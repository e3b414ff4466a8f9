"""DDP on CPU (gloo): the global batch and the validation split divided over the processes, every rank logging and
checkpointing by the same val/loss, and 2-process runs against 1-process ones on the same data."""

import json
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import pytorch_lightning as pl
import torch
from hydra import compose, initialize_config_dir

from lightning_module.data import GraspDataModule
from lightning_module.fake_data import make_fake_dataset
from lightning_module.train import train

CONF = Path(__file__).resolve().parents[1] / "conf"
GLOBAL_BATCH = 8


class RankProbe(pl.Callback):
    """Writes what one rank saw to ``out/rank<r>.json``: per epoch the validation values it logged (val/loss is what
    its ModelCheckpoint compares) and the validation sample ids it evaluated; at the end its best score and
    optimizer steps."""

    def __init__(self, out: str):
        self.out, self.epochs, self.ids = Path(out), [], []

    def on_validation_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0):
        if not trainer.sanity_checking:
            self.ids += batch["sample_id"].tolist()

    def on_validation_end(self, trainer, pl_module):
        if not trainer.sanity_checking:
            m = trainer.callback_metrics
            self.epochs.append({"val_loss": float(m["val/loss"]), "val_acc": float(m["val/acc"]),
                                "val_auroc": float(m["val/auroc"]), "ids": self.ids})
        self.ids = []

    def on_fit_end(self, trainer, pl_module):
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / f"rank{trainer.global_rank}.json").write_text(json.dumps({
            "world_size": trainer.world_size, "steps": trainer.global_step, "epochs": self.epochs,
            "best_score": float(trainer.checkpoint_callback.best_model_score)}))


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    # 86 known rows: fold 0 with a 1/8 validation split is 60 training / 9 validation / 17 test rows, so the
    # training rows split evenly over 2 processes (no padded repeats) and the validation rows do not (9 = 5 + 4)
    return make_fake_dataset(tmp_path_factory.mktemp("ds"), n_samples=86, n_unknown=6, side_size=(32, 32),
                             tactile_size=(40, 30), rows_per_shard=50)


def test_global_batch_and_validation_split_are_divided_over_the_processes(ds):
    dm = GraspDataModule(ds, ["force"], batch_size=GLOBAL_BATCH, val_fraction=0.125, norm_samples=8)
    seen = []
    for rank in (0, 1):
        dm.trainer = SimpleNamespace(world_size=2, global_rank=rank)  # what a DDP Trainer tells each process
        dm.setup("fit")
        assert dm.train_dataloader().batch_size == GLOBAL_BATCH // 2
        seen.append([i for b in dm.val_dataloader() for i in b["sample_id"].tolist()])
    val_ids = sorted(dm.val_set.index["sample_id"])
    assert len(val_ids) == 9 and not set(seen[0]) & set(seen[1])
    assert sorted(seen[0] + seen[1]) == val_ids  # each once: a padding sampler would repeat one (10 rows)
    dm.teardown("fit")  # after the fit (train.py's one-device evaluation): the whole split, the whole batch
    assert dm.train_dataloader().batch_size == GLOBAL_BATCH
    assert sorted(i for b in dm.val_dataloader() for i in b["sample_id"].tolist()) == val_ids

    odd = GraspDataModule(ds, ["force"], batch_size=9)
    odd.trainer = SimpleNamespace(world_size=2, global_rank=0)
    with pytest.raises(ValueError, match=r"data.batch_size=9 is the global batch .* 2 processes"):
        odd.setup("fit")


def _run(ds, out: Path, *overrides) -> tuple[dict, list[dict]]:
    """train() on ``ds`` (3 epochs, global batch 8, the best epoch on the validation split); returns its metrics
    and the RankProbe record of each rank."""
    base = [f"data.root={ds}", f"output_dir={out}", "image_size=32", f"data.batch_size={GLOBAL_BATCH}",
            "data.num_workers=0", "data.norm_samples=8", "data.val_fraction=0.125", "checkpoint.select=best",
            "trainer.max_epochs=3", "torch_threads=1", "trainer.enable_progress_bar=false",
            "trainer.enable_model_summary=false",
            f"+callbacks.rank_probe._target_={RankProbe.__module__}.{RankProbe.__qualname__}",
            f"+callbacks.rank_probe.out={out / 'ranks'}"]
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=[*base, *overrides])
    m = train(cfg)
    ranks = [json.loads(p.read_text()) for p in sorted((out / "ranks").glob("rank*.json"))]
    return m, ranks


@pytest.fixture
def restore_process():
    """Leaves this process as it was after DDP ran from it (a process group, MASTER_* variables, torch threads)."""
    env, threads = dict(os.environ), torch.get_num_threads()
    yield
    if torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()
    os.environ.clear()
    os.environ.update(env)
    torch.set_num_threads(threads)


def _check_ranks_agree(m: dict, ranks: list[dict], val_ids: list[int]) -> None:
    """Both ranks logged the same validation values every epoch, each validation row was evaluated exactly once,
    both kept the same epoch, and what that epoch logged is the one-device evaluation of the kept model on the
    whole split."""
    r0, r1 = ranks
    assert r0["world_size"] == r1["world_size"] == 2
    for e0, e1 in zip(r0["epochs"], r1["epochs"], strict=True):
        assert [e0[k] for k in ("val_loss", "val_acc", "val_auroc")] == [e1[k] for k in ("val_loss", "val_acc",
                                                                                           "val_auroc")]
        assert not set(e0["ids"]) & set(e1["ids"]) and sorted(e0["ids"] + e1["ids"]) == val_ids
    losses = [e["val_loss"] for e in r0["epochs"]]
    assert r0["best_score"] == r1["best_score"] == min(losses)
    best = r0["epochs"][m["best_epoch"]]
    assert m["best_epoch"] == int(np.argmin(losses)) and m["val"]["n"] == len(val_ids)
    # float32 logits in the loop, float64 probabilities in train.py's evaluation
    logged = {k: best[f"val_{k}"] for k in ("loss", "acc", "auroc")}
    assert {k: m["val"][k] for k in logged} == pytest.approx(logged, abs=1e-5)


def _predictions(out: Path) -> pd.DataFrame:
    return pd.read_csv(out / "predictions.csv").sort_values(["split", "sample_id"]).reset_index(drop=True)


def test_two_processes_train_exactly_as_one_with_the_same_sample_order(ds, tmp_path, restore_process):
    """The force modality has no BatchNorm, so with the global batch divided over the ranks and DDP's mean of the
    ranks' gradients, 2 processes take the optimiser steps 1 process takes on the same batches: equal up to float32
    rounding (the all-reduce sums two half-batch means; 24 Adam steps leave 6e-8 on a probability, 1e-5 is the bound).
    The 1-process run is Lightning's DDP strategy on one device, whose DistributedSampler of one replica draws the
    permutation the two ranks share; the default one-device trainer shuffles by a RandomSampler, another order."""
    m2, ranks = _run(ds, tmp_path / "two", "modality=force", "trainer=ddp_cpu", "trainer.strategy=ddp_fork")
    m1, (one,) = _run(ds, tmp_path / "one", "modality=force", "trainer=ddp_cpu", "trainer.devices=1")
    val_ids = sorted(one["epochs"][0]["ids"])
    _check_ranks_agree(m2, ranks, val_ids)
    steps = 3 * -(-60 // GLOBAL_BATCH)  # the global batch honoured: 8 steps an epoch on 1 or 2 processes
    assert ranks[0]["steps"] == ranks[1]["steps"] == one["steps"] == steps
    np.testing.assert_allclose([e["val_loss"] for e in ranks[0]["epochs"]], [e["val_loss"] for e in one["epochs"]],
                               rtol=1e-5)
    assert m2["best_epoch"] == m1["best_epoch"]
    p2, p1 = _predictions(tmp_path / "two"), _predictions(tmp_path / "one")
    assert p2[["split", "sample_id", "label"]].equals(p1[["split", "sample_id", "label"]])
    np.testing.assert_allclose(p2["prob"], p1["prob"], atol=1e-5)
    assert m2["test"]["n"] == m1["test"]["n"] == 17 and m2["test"]["acc"] == m1["test"]["acc"]
    assert m2["unknown"]["acc"] == m1["unknown"]["acc"]


@pytest.mark.slow  # 25-50 s here (2 shared cores): 2 + 1 processes x 3 epochs of a ResNet-18 at 32 px
def test_two_processes_with_batchnorm_agree_on_every_rank_and_match_one_within_three_test_rows(ds, tmp_path,
                                                                                              restore_process):
    """The image path: a ResNet-18 trunk with BatchNorm, against the default one-device run a user moves from.
    torch's SyncBatchNorm runs on GPUs only (trainer=ddp syncs it there), so on CPU each rank normalises its own 4
    rows and the default run shuffles in another order: a different draw of the same training, not the same
    steps. Tolerance: 3 of the 17 test rows (17.6 pp), the spread of two one-device runs on this data (seeds 0-2:
    88.2 / 70.6 / 88.2 %; 2 processes: 88.2 % each). Exact on every rank: val/loss, the kept epoch, rows counted once
    (DDP broadcasts rank 0's BatchNorm buffers, so evaluation sees one model)."""
    m2, ranks = _run(ds, tmp_path / "two", "modality=depth", "trainer=ddp_cpu", "trainer.strategy=ddp_fork")
    m1, (one,) = _run(ds, tmp_path / "one", "modality=depth", "trainer=cpu")
    _check_ranks_agree(m2, ranks, sorted(one["epochs"][0]["ids"]))
    assert ranks[0]["steps"] == one["steps"] == 3 * -(-60 // GLOBAL_BATCH)
    assert m2["test"]["n"] == m1["test"]["n"] == 17
    assert abs(m2["test"]["acc"] - m1["test"]["acc"]) <= 3 / 17 + 1e-9
