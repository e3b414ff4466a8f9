"""The grasp-stability DataModule: index.csv + HDF5 shards (docs/dataset_format.md) -> batches of raw tensors.

Batches hold the *raw* images (uint8 RGB as [B,3,H,W], float32 metres as [B,1,H,W]) keyed by modality, plus
``label`` [B] float, ``object_id`` (list of str) and ``sample_id`` [B]. Resizing and normalisation happen in the
model (``model.Preprocess``) so training, evaluation and ``GraspStabilityPredictor`` share one code path and the
checkpoint carries the statistics. HDF5 files are opened lazily in each DataLoader worker, never loaded whole.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytorch_lightning as pl
import torch
from pytorch_lightning.overrides.distributed import UnrepeatedDistributedSampler
from torch.utils.data import DataLoader, Dataset, Sampler

from maniskill_tactile import keys
from maniskill_tactile.dataset.index import read_index, with_label
from maniskill_tactile.dataset.layout import index_path
from maniskill_tactile.dataset.shards import ShardReader

from .folds import budget_indices, fold_splits
from .model import log_force

log = logging.getLogger(__name__)

TOUCH_SOURCES = ("rgb", "deformation")


def dataset_keys(modalities, touch_source: str = "rgb") -> dict[str, str]:
    """The HDF5 dataset each modality reads, e.g. {"touch_left": "tactile_left_rgb"}."""
    if touch_source not in TOUCH_SOURCES:
        raise ValueError(f"touch_source must be one of {TOUCH_SOURCES}, got {touch_source!r}")
    table = {
        keys.VISION: keys.SIDE_RGB,
        keys.DEPTH_MODALITY: keys.SIDE_DEPTH,
        keys.FORCE_MODALITY: keys.PAD_FORCE,
        keys.HOLD_MODALITY: keys.HOLD_FORCE,
        keys.TOUCH_LEFT: keys.TACTILE_LEFT_RGB if touch_source == "rgb" else keys.TACTILE_LEFT_DEFORMATION,
        keys.TOUCH_RIGHT: keys.TACTILE_RIGHT_RGB if touch_source == "rgb" else keys.TACTILE_RIGHT_DEFORMATION,
        keys.PROBE_TOUCH_LEFT: keys.PROBE_TACTILE_LEFT_RGB if touch_source == "rgb"
        else keys.PROBE_TACTILE_LEFT_DEFORMATION,
        keys.PROBE_SHEAR_LEFT: keys.PROBE_TACTILE_LEFT_SHEAR,
        keys.PROBE_FORCE_MODALITY: keys.PROBE_PAD_FORCE,
    }
    return {m: table[m] for m in check_modalities(modalities)}


def check_modalities(modalities) -> list[str]:
    """Validated modality list in the fixed (sorted) order every component uses."""
    mods = list(modalities)
    bad = [m for m in mods if m not in keys.MODALITIES]
    if bad or not mods or len(set(mods)) != len(mods):
        raise ValueError(f"modalities must be a non-empty list of distinct names from {keys.MODALITIES}, got {mods}")
    return sorted(mods)


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one, as torch's DataLoader counts)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def _check_int(key: str, value, low: int, high: int | None = None) -> None:
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= low and (high is None or value <= high)
    if not ok:
        raise ValueError(f"{key}={value!r} is invalid; expected an integer >= {low}"
                         + ("" if high is None else f" and <= {high}"))


def to_chw(arr: np.ndarray) -> torch.Tensor:
    """HWC uint8 -> CHW uint8; HW float metres -> 1HW float32 (batched inputs keep their leading dim)."""
    t = torch.as_tensor(arr)
    if t.dtype == torch.uint8:
        return t.movedim(-1, -3).contiguous()
    return t.to(torch.float32).unsqueeze(-3)


def to_tensor(modality: str, arr: np.ndarray) -> torch.Tensor:
    """One sample's array as the model reads it: images via `to_chw`, vectors as [C] float32 (a scalar, the
    commanded hold force, as [1]), fields of in-plane vectors (HWC float32) as [C,H,W]."""
    if modality in keys.VECTOR_MODALITIES:
        return torch.as_tensor(arr, dtype=torch.float32).reshape(-1)
    if modality in keys.FIELD_MODALITIES:
        return torch.as_tensor(arr, dtype=torch.float32).movedim(-1, -3).contiguous()
    return to_chw(arr)


class GraspDataset(Dataset):
    """Rows of ``index`` (a DataFrame with keys.INDEX_COLUMNS) read from the shards under ``root``."""

    def __init__(self, root: str | Path, index: pd.DataFrame, keys_by_modality: dict[str, str]):
        self.root = Path(root)
        self.index = index.reset_index(drop=True)
        self.keys = keys_by_modality
        self.reader = ShardReader(self.root)

    def __len__(self) -> int:
        return len(self.index)

    def raw(self, i: int) -> dict[str, np.ndarray]:
        r = self.index.iloc[i]
        return dict(zip(self.keys, self.reader.read(r["shard"], r["row"], list(self.keys.values())), strict=True))

    def __getitem__(self, i: int) -> dict:
        r = self.index.iloc[i]
        item = {m: to_tensor(m, a) for m, a in self.raw(i).items()}
        item.update(label=torch.tensor(float(r["label"])), object_id=str(r["object_id"]),
                    sample_id=int(r["sample_id"]), group=int(r["seed"]))
        return item


class GroupBatchSampler(Sampler):
    """Training batches of whole groups (rows sharing an index ``seed``: the K candidates of one grasp-selection
    episode), groups shuffled every epoch, so a ranking loss finds its pairs inside a batch. A batch is closed
    before the group that would take it past ``batch_size``."""

    def __init__(self, groups, batch_size: int, seed: int = 0):
        _, inv = np.unique(np.asarray(groups), return_inverse=True)
        self.members = [np.flatnonzero(inv == g) for g in range(inv.max() + 1)] if len(inv) else []
        self.batch_size, self.seed, self.epoch = int(batch_size), int(seed), 0

    def _batches(self, epoch: int) -> list[list[int]]:
        out, batch = [], []
        for g in np.random.default_rng([self.seed, epoch]).permutation(len(self.members)):
            if batch and len(batch) + len(self.members[g]) > self.batch_size:
                out.append(batch)
                batch = []
            batch += self.members[g].tolist()
        return out + ([batch] if batch else [])

    def __iter__(self):
        batches = self._batches(self.epoch)
        self.epoch += 1
        return iter(batches)

    def __len__(self) -> int:
        return len(self._batches(self.epoch))


class GraspDataModule(pl.LightningDataModule):
    """Known-object budget + fold split (``folds``), the unknown-object set, normalisation statistics.

    Args:
        root: dataset folder (v1 layout).
        modalities: subset of keys.MODALITIES; the same list configures the model.
        touch_source: "rgb" (tactile image) or "deformation" (metres) for the touch modalities.
        n_samples: known-object sample budget N (None = all).
        fold, n_folds, test_fraction: which fold of the protocol in ``folds.fold_splits``.
        val_fraction: share of the fold's training rows held out (stratified, by the same dealing) as a validation
            split for checkpoint selection; 0 = none, and the validation loop only watches the test part.
        split_seed: seeds budget and folds; keep it fixed across modality sets so they share splits.
        batch_size: the **global** batch, all processes together: under DDP each of the trainer's W processes
            (``trainer.devices`` x ``trainer.num_nodes``) loads ``batch_size / W`` samples per step, so the
            optimiser steps on the same number of samples on 1 or N devices (the paper's 32 is one such batch).
            A batch_size not divisible by W is an error.
        num_workers: DataLoader processes, capped at the cores this process may use (`usable_cores`).
        norm_samples: training samples used to estimate per-modality, per-channel mean/std.
        label: what the run trains and is scored on: ``lift`` (keys.LABEL, the paper's: the object rose with the
            hand) or ``stable`` (keys.LABEL_STABLE: lifted, and it neither turned nor slid in the hand beyond the
            collection's thresholds during the hold at the top); budget and folds are stratified by it.
    """

    def __init__(self, root: str, modalities, touch_source: str = "rgb", n_samples: int | None = None,
                 fold: int = 0, n_folds: int = 3, test_fraction: float = 0.2, split_seed: int = 0,
                 batch_size: int = 32, num_workers: int = 0, norm_samples: int = 256, pin_memory: bool = False,
                 group_batches: bool = False, val_fraction: float = 0.0, label: str = "lift"):
        super().__init__()
        if label not in keys.LABELS:
            raise ValueError(f"data.label={label!r} is invalid; expected one of {list(keys.LABELS)} (lift: the "
                             "paper's label; stable: the pose-stable label)")
        self.label = label
        self.root = Path(root)
        self.modalities = check_modalities(modalities)
        self.keys = dataset_keys(self.modalities, touch_source)
        self.touch_source = touch_source
        self.n_samples, self.fold, self.n_folds = n_samples, fold, n_folds
        self.test_fraction, self.split_seed, self.val_fraction = test_fraction, split_seed, val_fraction
        self.batch_size, self.num_workers, self.pin_memory = batch_size, num_workers, pin_memory
        self.norm_samples = norm_samples
        self.group_batches = bool(group_batches)
        self.train_set = self.val_set = self.test_set = self.unknown_set = None
        self.world_size, self.rank = 1, 0  # of the fit these loaders feed: set by setup, reset by teardown
        _check_int("data.n_folds", n_folds, 1)
        _check_int("data.fold", fold, 0, n_folds - 1)
        _check_int("data.batch_size", batch_size, 1)
        _check_int("data.num_workers", num_workers, 0)
        cores = usable_cores()
        if num_workers > cores:  # more loader processes than cores only contend (and torch warns about it)
            log.info("data.num_workers=%d > %d usable cores: using %d", num_workers, cores, cores)
            self.num_workers = cores
        _check_int("data.norm_samples", norm_samples, 1)
        if n_samples is not None:
            _check_int("data.n_samples", n_samples, 1)
        if isinstance(test_fraction, bool) or not isinstance(test_fraction, int | float) or not 0 < test_fraction < 1:
            raise ValueError(f"data.test_fraction={test_fraction!r} is invalid; expected a number in (0, 1)")
        if (isinstance(val_fraction, bool) or not isinstance(val_fraction, int | float) or not 0 <= val_fraction < 1
                or (val_fraction and abs(1 / val_fraction - round(1 / val_fraction)) > 1e-6)):
            raise ValueError(f"data.val_fraction={val_fraction!r} is invalid; expected 0 (no validation split) or "
                             "1/P for an integer P >= 2, e.g. 0.125")

    def setup(self, stage: str | None = None) -> None:
        if self.trainer is not None:  # the Trainer calls setup in each of its processes
            self.world_size, self.rank = self.trainer.world_size, self.trainer.global_rank
            if self.batch_size % self.world_size:
                raise ValueError(f"data.batch_size={self.batch_size} is the global batch (all processes together); "
                                 f"it must be divisible by the trainer's {self.world_size} processes "
                                 "(trainer.devices x trainer.num_nodes)")
        if self.train_set is not None:
            return  # idempotent: train() calls it before the Trainer does
        # the whole dataset, every shard (labels, rows, duplicates, keys and shapes), before a batch is drawn
        index = read_index(self.root, required=list(self.keys.values()))
        index = with_label(self.root, index, self.label)
        known = index[index["split"] == "known"].reset_index(drop=True)
        unknown = index[index["split"] == "unknown"].reset_index(drop=True)
        if known.empty:
            raise ValueError(f"{index_path(self.root)} has no known-object samples")
        budget = known.iloc[budget_indices(known["object_id"], known["label"], self.n_samples, self.split_seed)]
        budget = budget.reset_index(drop=True)
        # grasp-selection candidates (index column "candidate") of one episode share a saved state: keep them together
        groups = budget["seed"] if "candidate" in budget.columns else None
        train_idx, test_idx = fold_splits(budget["object_id"], budget["label"], self.n_folds, self.test_fraction,
                                          self.split_seed, groups)[self.fold]
        train = budget.iloc[train_idx].reset_index(drop=True)
        if self.val_fraction:  # dealt like the test part, from the training rows only: the test part stays unseen
            tgroups = train["seed"] if groups is not None else None
            fit_idx, val_idx = fold_splits(train["object_id"], train["label"], 1, self.val_fraction,
                                           self.split_seed, tgroups)[0]
            self.val_set = GraspDataset(self.root, train.iloc[val_idx], self.keys)
            train = train.iloc[fit_idx]
        self.train_set = GraspDataset(self.root, train, self.keys)
        self.test_set = GraspDataset(self.root, budget.iloc[test_idx], self.keys)
        self.unknown_set = GraspDataset(self.root, unknown, self.keys) if len(unknown) else None
        self.norm_stats = self._norm_stats()
        log.info("data: %d known (budget %d: train %d / val %d / test %d, fold %d/%d), %d unknown samples",
                 len(known), len(budget), len(self.train_set), len(self.val_set or ()), len(self.test_set),
                 self.fold, self.n_folds, len(unknown))

    @property
    def in_channels(self) -> dict[str, int]:
        """Channels per modality (3 for RGB, 1 for depth / deformation, 2 for a shear field, the vector's length for
        force and hold)."""
        two = (keys.FORCE_MODALITY, keys.PROBE_FORCE_MODALITY, *keys.FIELD_MODALITIES)
        return {m: 3 if k.endswith("_rgb") else 2 if m in two else 1 for m, k in self.keys.items()}

    def _norm_stats(self) -> dict[str, dict[str, list[float]]]:
        """Per-channel mean/std of each modality over up to ``norm_samples`` training rows (seeded), in the units
        the model sees after ``Preprocess`` scales uint8 to [0, 1]."""
        rng = np.random.default_rng(self.split_seed)
        pick = rng.permutation(len(self.train_set))[: self.norm_samples]
        acc = {m: [] for m in self.modalities}
        for i in pick:
            for m, a in self.train_set.raw(int(i)).items():
                x = to_tensor(m, a).float()
                acc[m].append(x / 255.0 if a.dtype == np.uint8 else x)
        stats = {}
        for m, xs in acc.items():
            x = torch.stack(xs).transpose(0, 1).reshape(xs[0].shape[0], -1)
            if m in keys.FIELD_MODALITIES:  # a vector field scaled about 0 (no load), so a mirror stays one
                stats[m] = {"mean": [0.0] * x.shape[0], "std": x.pow(2).mean(1).sqrt().clamp_min(1e-12).tolist()}
                continue
            stats[m] = {"mean": x.mean(1).tolist(), "std": x.std(1).clamp_min(1e-6).tolist()}
            if m in keys.VECTOR_MODALITIES:  # and of the log, for a model that reads forces in log units
                lx = log_force(x)
                stats[m].update(log_mean=lx.mean(1).tolist(), log_std=lx.std(1).clamp_min(1e-6).tolist())
        return stats

    def teardown(self, stage: str | None = None) -> None:
        # loaders asked for after the fit (train.py's one-device evaluation) cover their whole split again
        self.world_size, self.rank = 1, 0

    def _loader(self, ds, shuffle: bool, sampler: Sampler | None = None) -> DataLoader:
        return DataLoader(ds, batch_size=self.batch_size // self.world_size, shuffle=shuffle, sampler=sampler,
                          num_workers=self.num_workers, pin_memory=self.pin_memory,
                          persistent_workers=self.num_workers > 0)

    def train_dataloader(self) -> DataLoader:
        if self.group_batches:
            sampler = GroupBatchSampler(self.train_set.index["seed"], self.batch_size, self.split_seed)
            return DataLoader(self.train_set, batch_sampler=sampler, num_workers=self.num_workers,
                              pin_memory=self.pin_memory, persistent_workers=self.num_workers > 0)
        return self._loader(self.train_set, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        # the validation split when there is one (checkpoint selection may use it); without one, the test part,
        # watched only: nothing is selected on it (train.py refuses checkpoint.select=best then; docs/training.md)
        ds = self.val_set if self.val_set is not None else self.test_set
        sampler = None
        if self.world_size > 1:  # Lightning's DistributedSampler would pad with repeats, counting them twice
            if len(ds) < self.world_size:
                raise ValueError(f"the validation loop's {len(ds)} rows cannot give each of the trainer's "
                                 f"{self.world_size} processes one: raise data.val_fraction or use fewer devices")
            sampler = UnrepeatedDistributedSampler(ds, num_replicas=self.world_size, rank=self.rank, shuffle=False)
        return self._loader(ds, shuffle=False, sampler=sampler)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self.test_set, shuffle=False)

    def unknown_dataloader(self) -> DataLoader | None:
        return None if self.unknown_set is None else self._loader(self.unknown_set, shuffle=False)
