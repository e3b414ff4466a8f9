"""Train and evaluate one grasp-stability model: ``train(cfg) -> metrics``; Hydra entry point below.

    python -m lightning_module.train data.root=DATASET modality=vision_touch_both
    python -m lightning_module.train -m experiment=paper_ablation data.root=DATASET   # 9 x 4 x 3 runs

Each run writes into its Hydra output dir: ``metrics.json`` / ``metrics.csv`` (schema in docs/training.md),
``predictions.csv``, ``checkpoints/model.ckpt`` (the evaluated model: the last epoch, or with
``checkpoint.select=best`` the epoch of lowest validation loss), ``checkpoints/last.ckpt`` (the full training
state, what ``ckpt_path=last`` resumes from) and the loggers' files (``csv/`` by default). Callbacks and loggers
come from the ``callbacks/`` and ``logger/`` config groups.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import pandas as pd
import pytorch_lightning as pl
import torch
from hydra.experimental.callback import Callback
from hydra.utils import instantiate
from lightning_fabric.utilities.seed import _collect_rng_states, _set_rng_states
from omegaconf import DictConfig, OmegaConf
from pytorch_lightning.callbacks import EarlyStopping, ModelCheckpoint
from pytorch_lightning.strategies import SingleDeviceStrategy
from pytorch_lightning.utilities import rank_zero_only

from maniskill_tactile import CONFIG_DIR
from maniskill_tactile.dataset.layout import index_path

from .data import GraspDataModule
from .metrics import binary_metrics, flatten, held_out_selection, per_object
from .module import GraspStabilityModule

log = logging.getLogger(__name__)

# the packages of the optional logger / callback classes, by class name, so a missing one is named before the run
# folder is made (Lightning would raise only once the Trainer is built); a tuple: any one of them will do
OPTIONAL_PACKAGES = {"TensorBoardLogger": ("tensorboard", "tensorboardX"), "WandbLogger": ("wandb",),
                     "MLFlowLogger": ("mlflow",), "RichProgressBar": ("rich",)}


class ResumeCheckpoint(ModelCheckpoint):
    """``callbacks.last_checkpoint``: a ModelCheckpoint for the full training state (``checkpoints/last.ckpt``) that
    also carries the global RNG states (torch, numpy, Python), which Lightning does not save. Restored on resume,
    they make the shuffles, dropout and augmentation after an epoch-end checkpoint those of an uninterrupted run.
    Its own class also gives it a state key apart from ``model_checkpoint``'s: Lightning keys a ModelCheckpoint's
    state by monitor, mode and save triggers, which are the same for both with ``checkpoint.select=last``."""

    def state_dict(self) -> dict[str, Any]:
        rng = _collect_rng_states(include_cuda=torch.cuda.is_available())
        if "numpy" in rng:  # a list, not an ndarray: the checkpoint stays loadable with torch.load(weights_only=True)
            rng["numpy"] = tuple(x.tolist() if isinstance(x, np.ndarray) else x for x in rng["numpy"])
        return {**super().state_dict(), "rng_states": rng}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        state_dict = dict(state_dict)
        rng = state_dict.pop("rng_states", None)
        if rng is not None:
            if "numpy" in rng:
                rng = {**rng, "numpy": tuple(np.asarray(x, dtype=np.uint32) if isinstance(x, list) else x
                                             for x in rng["numpy"])}
            _set_rng_states(rng)
        super().load_state_dict(state_dict)


def predict(trainer: pl.Trainer, module: GraspStabilityModule, loader) -> pd.DataFrame:
    """sample_id, object_id, label, prob for every sample of ``loader``."""
    out = trainer.predict(module, dataloaders=loader)
    return pd.DataFrame({
        "sample_id": torch.cat([o["sample_id"] for o in out]).numpy(),
        "object_id": [oid for o in out for oid in o["object_id"]],
        "label": torch.cat([o["label"] for o in out]).numpy().astype(int),
        "prob": torch.cat([o["prob"] for o in out]).float().numpy(),
    })


def evaluate(pred: pd.DataFrame) -> tuple[dict, dict, dict]:
    """(summary {acc, balanced_acc, auroc, n}, confusion, per_object) of one prediction table."""
    m = binary_metrics(pred["prob"], pred["label"])
    confusion = m.pop("confusion")
    return m, confusion, per_object(pred["prob"], pred["label"], pred["object_id"])


def train_counts(index: pd.DataFrame) -> dict[str, list[int]]:
    """{object_id: [n_failure, n_success]} of a split's index rows: what the report's baselines learn from
    (per-object majority, the mass rule, always-majority), so it needs neither the dataset nor the split code."""
    lab = index["label"].astype(int)
    return {str(o): [int((g == 0).sum()), int((g == 1).sum())] for o, g in lab.groupby(index["object_id"].astype(str))}


def check_config(cfg: DictConfig) -> None:
    """The values a run needs before it starts, checked without writing anything: the dataset folder
    (``data.root`` holds an index.csv), the DataModule's arguments, the modality lists, ``checkpoint.select``,
    ``callbacks.model_checkpoint``, ``ckpt_path`` and the packages of the chosen loggers and callbacks.
    Raises ValueError (FileNotFoundError for a missing file, ModuleNotFoundError for a package) naming the key."""
    root = Path(cfg.data.root)
    if not index_path(root).is_file():
        raise FileNotFoundError(
            f"data.root={cfg.data.root}: no dataset there ({index_path(root)} not found); set data.root=<a dataset "
            "folder> (or $MST_DATASET): one written by python -m maniskill_tactile.collect out=FOLDER, or a fake one "
            "by python -m lightning_module.fake_data FOLDER")
    if sorted(cfg.data.modalities) != sorted(cfg.model.modalities):
        raise ValueError(f"data.modalities {list(cfg.data.modalities)} != model.modalities "
                         f"{list(cfg.model.modalities)}: both should interpolate ${{modality.modalities}}")
    if cfg.checkpoint.get("select", "last") not in ("last", "best"):
        raise ValueError(f"checkpoint.select={cfg.checkpoint.select!r} is invalid; expected 'last' or 'best'")
    if "model_checkpoint" not in (cfg.get("callbacks") or {}):
        raise ValueError("callbacks.model_checkpoint is missing: it writes the evaluated checkpoints/model.ckpt; keep "
                         "default in the list, e.g. callbacks=[default,early_stopping]")
    ckpt_path = cfg.get("ckpt_path")
    if ckpt_path not in (None, "last") and not Path(ckpt_path).is_file():
        raise FileNotFoundError(f"ckpt_path={ckpt_path}: no such file; give a full-state checkpoint (a run's "
                                "checkpoints/last.ckpt) or ckpt_path=last with the run's hydra.run.dir")
    for group in ("logger", "callbacks"):
        for name, c in (cfg.get(group) or {}).items():
            packages = OPTIONAL_PACKAGES.get(str((c or {}).get("_target_", "")).rsplit(".", 1)[-1], ())
            if packages and not any(importlib.util.find_spec(p) for p in packages):
                raise ModuleNotFoundError(f"{group}.{name} ({c._target_}) needs the {packages[0]} package, which is "
                                          f"not installed: pip install {packages[0]} (or leave {name} out of {group}=)")
    instantiate(cfg.data, _convert_="all")  # its __init__ checks every data.* value; it reads nothing yet


def train(cfg: DictConfig) -> dict:
    """Fit on the fold's training split, evaluate the kept model (``checkpoint.select``: the last epoch, or the
    best on the validation split) on its test split and the unknown objects.

    Returns the metrics dict (also written to ``metrics.json``); ``{}`` on the non-zero ranks of a DDP run."""
    t0 = time.time()
    check_config(cfg)
    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.get("torch_threads"):
        torch.set_num_threads(int(cfg.torch_threads))
    pl.seed_everything(cfg.seed, workers=True)
    dm: GraspDataModule = instantiate(cfg.data, _convert_="all")
    dm.setup("fit")  # the model needs the training split's normalisation statistics
    module: GraspStabilityModule = instantiate(cfg.model, in_channels=dm.in_channels, norm=dm.norm_stats,
                                               _convert_="all")
    select = cfg.checkpoint.get("select", "last")
    # the evaluated checkpoint's monitor follows checkpoint.select: none keeps the last epoch, val/loss the best
    callbacks = {name: instantiate(c, **({"monitor": "val/loss" if select == "best" else None}
                                         if name == "model_checkpoint" else {}))
                 for name, c in (cfg.get("callbacks") or {}).items() if c is not None}
    ckpt = callbacks["model_checkpoint"]
    choosers = ["checkpoint.select=best"] * (select == "best") + [
        f"callbacks.{name}" for name, c in callbacks.items() if isinstance(c, EarlyStopping)]
    if choosers and dm.val_set is None:
        raise ValueError(f"{choosers[0]} needs a validation split (data.val_fraction > 0, e.g. 0.125): without one "
                         "the validation loop runs on the test part, and choosing on it would leak")
    resume = cfg.get("ckpt_path")
    log_file = out / "csv" / "metrics.csv"
    # a CSVLogger in a used folder deletes its metrics.csv: keep the interrupted run's (once, on rank 0)
    if resume and rank_zero_only.rank == 0 and log_file.is_file():
        log_file.rename(log_file.with_name(f"metrics.before_resume_{time.strftime('%Y-%m-%d_%H-%M-%S')}.csv"))
    loggers = [instantiate(c) for c in (cfg.get("logger") or {}).values() if c is not None]
    trainer: pl.Trainer = instantiate(cfg.trainer, logger=loggers or False, callbacks=list(callbacks.values()))
    if dm.group_batches and trainer.world_size > 1:
        raise ValueError("data.group_batches=true batches whole episodes on one device; it has no distributed "
                         f"sampler yet (trainer has {trainer.world_size} processes): use one device")
    trainer.fit(module, datamodule=dm, ckpt_path=resume)  # "last": the newest last*.ckpt in a ModelCheckpoint dir
    epochs = trainer.current_epoch
    distributed = not isinstance(trainer.strategy, SingleDeviceStrategy)  # DDP, on any number of devices
    last = Path(cfg.callbacks.get("last_checkpoint", {}).get("dirpath", "")) / "last.ckpt"
    if distributed and not epochs and last.is_file():  # ddp_spawn / ddp_fork ran the loops in child processes,
        epochs = int(torch.load(last, map_location="cpu", weights_only=False)["epoch"]) + 1  # which keep the epoch
    mc = cfg.callbacks.model_checkpoint  # its configured path, as metrics.json has always named it
    ckpt_path = Path(mc.dirpath) / f"{mc.filename}.ckpt"
    if not ckpt_path.is_file():  # fast_dev_run disables checkpoint callbacks; keep the artefact anyway
        trainer.save_checkpoint(ckpt_path, weights_only=cfg.checkpoint.weights_only)
    best_epoch = None
    if select == "best" and ckpt.best_model_path:  # evaluate the kept epoch, not the last one
        state = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        module.load_state_dict(state["state_dict"])
        best_epoch = int(state["epoch"])

    if distributed:  # evaluate once, on one device in this process, so every sample is counted exactly once
        # (ddp_spawn / ddp_fork return no predictions to this process, even on one device)
        if trainer.global_rank != 0:
            return {}
        trainer = pl.Trainer(accelerator=cfg.trainer.accelerator, devices=1, precision=cfg.trainer.precision,
                             logger=False, enable_checkpointing=False)
    test_pred = predict(trainer, module, dm.test_dataloader()).assign(split="known")
    test, confusion, test_objects = evaluate(test_pred)
    rows = dm.test_set.index.set_index("sample_id").loc[test_pred["sample_id"]].reset_index()
    held_out = held_out_selection(test_pred["prob"], rows)  # None unless a candidate dataset
    val = None  # the kept model on the validation split: what a sweep may choose hyper-parameters by
    if dm.val_set is not None:
        vp = predict(trainer, module, dm.val_dataloader())
        p_val = vp["prob"].clip(1e-7, 1 - 1e-7)
        bce = -(vp["label"] * np.log(p_val) + (1 - vp["label"]) * np.log(1 - p_val)).mean()
        val = {**evaluate(vp)[0], "loss": float(bce)}
    unknown, preds = None, [test_pred]
    if dm.unknown_set is not None:
        unk_pred = predict(trainer, module, dm.unknown_dataloader()).assign(split="unknown")
        u, u_conf, u_objects = evaluate(unk_pred)
        unknown = {**u, "per_object": u_objects, "confusion": u_conf}
        preds.append(unk_pred)
    fit_rows = pd.concat([dm.train_set.index] + ([dm.val_set.index] if dm.val_set else []))
    metrics = {
        "modality": cfg.modality.name, "modalities": module.modalities, "touch_source": dm.touch_source,
        "n_samples": len(dm.train_set) + len(dm.test_set) + len(dm.val_set or ()), "fold": dm.fold,
        "n_folds": dm.n_folds, "seed": int(cfg.seed), "split_seed": dm.split_seed,
        "image_size": module.hparams.image_size, "epochs": epochs, "n_train": len(dm.train_set),
        "n_val": len(dm.val_set or ()), "checkpoint_select": select, "best_epoch": best_epoch, "label": dm.label,
        # the baselines learn from every non-test row (training + validation)
        "train_counts": train_counts(fit_rows), "train_sample_ids": [int(i) for i in fit_rows["sample_id"]],
        "val": val, "test": test, "per_object": test_objects, "unknown": unknown, "confusion": confusion,
        **({"held_out_selection": held_out} if held_out is not None else {}),
        "checkpoint": str(ckpt_path), "dataset": str(dm.root), "wall_s": round(time.time() - t0, 1),
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    pd.DataFrame([flatten(metrics)]).to_csv(out / "metrics.csv", index=False)
    pd.concat(preds).to_csv(out / "predictions.csv", index=False)
    _summary(metrics)
    return metrics


def _fmt(v) -> str:
    return "n/a" if v is None else f"{100 * v:.1f}%"


def _summary(m: dict) -> None:
    t, u = m["test"], m["unknown"]
    log.info("%s | N=%d fold=%d | test acc %s bal %s auroc %s (n=%d) | unknown acc %s | %.0fs -> %s",
             m["modality"], m["n_samples"], m["fold"], _fmt(t["acc"]), _fmt(t["balanced_acc"]), _fmt(t["auroc"]),
             t["n"], _fmt(u["acc"]) if u else "n/a", m["wall_s"], Path(m["checkpoint"]).parent.parent)


class CheckFirst(Callback):
    """``hydra.callbacks.check_first`` of train.yaml: `check_config` before Hydra makes the run folder, so a
    missing dataset or a bad value leaves no ``outputs/train/...`` folder behind and ends in one line. A multirun
    is checked per job, by `train` (the sweep's own values are not known before its jobs)."""

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        try:
            check_config(config)
        except (ValueError, FileNotFoundError, ModuleNotFoundError) as e:
            sys.exit(f"error: {e}")


@hydra.main(version_base="1.3", config_path=str(CONFIG_DIR), config_name="train")
def main(cfg: DictConfig) -> float:
    log.debug("config:\n%s", OmegaConf.to_yaml(cfg))
    metrics = train(cfg)
    return (metrics.get("test") or {}).get("acc")  # the sweep objective; None on non-zero DDP ranks


if __name__ == "__main__":
    main()
