"""The LightningModule: FusionNet + BCEWithLogitsLoss + Adam; `/`-namespaced torchmetrics; predictions for eval.

Every epoch-level value is a torchmetrics state (sums and counts, or the gathered scores for AUROC) reduced over
all processes when it is computed, so under DDP each rank logs the same ``val/loss`` (which
``checkpoint.select=best`` monitors) and keeps the same epoch; step-level values are the rank's own batch."""

from __future__ import annotations

import pytorch_lightning as pl
import torch
from torch import nn
from torchmetrics import MeanMetric
from torchmetrics.classification import BinaryAccuracy, BinaryAUROC

from .data import check_modalities
from .model import BatchAugment, FusionNet


class GraspStabilityModule(pl.LightningModule):
    """Grasp success from the modalities of one modality set.

    Everything needed to rebuild the network at inference (modalities, channels, image size, normalisation,
    touch source) is a hyper-parameter, so it is stored in every checkpoint.

    Args:
        modalities: list from the ``modality`` config group (the DataModule gets the same list).
        in_channels: {modality: channels} of the raw inputs (``GraspDataModule.in_channels``).
        norm: {modality: {"mean": [...], "std": [...]}} (``GraspDataModule.norm_stats``).
        image_size: square side fed to the trunks.
        touch_source: "rgb" | "deformation", recorded so the predictor asks for the right dataset keys.
        depth_replicate: feed 1-channel inputs as 3 replicated channels instead of a 1-channel first conv.
        lr, weight_decay: Adam.
        lr_schedule: None (constant lr) or "cosine" (per-step cosine decay to 0 over the whole fit).
        hidden_dim, dropout: the MLP head.
        pretrained: optional local ResNet-18 state dict for every trunk (never downloaded).
        force_scale: how the force modality reads newtons, "log" (`model.log_force`) or "linear"; checkpoints
            written before it existed are "linear".
        augment: BatchAugment kwargs (hflip, shift, brightness, contrast); all 0 = off, as in the paper.
        rank_weight: weight of a pairwise ranking term added to the BCE: within each group of a batch (the
            candidates of one grasp-selection episode, ``data.group_batches=true``), softplus(-(z_held - z_failed))
            over every (held, failed) pair; 0 = BCE only, as in the paper.
    """

    def __init__(self, modalities, in_channels: dict, norm: dict, image_size: int = 224, touch_source: str = "rgb",
                 depth_replicate: bool = False, lr: float = 5e-4, weight_decay: float = 0.0, hidden_dim: int = 256,
                 dropout: float = 0.0, pretrained: str | None = None, augment: dict | None = None,
                 rank_weight: float = 0.0, force_scale: str = "linear", lr_schedule: str | None = None):
        super().__init__()
        if lr_schedule not in (None, "cosine"):
            raise ValueError(f"model.lr_schedule={lr_schedule!r} is invalid; expected null or 'cosine'")
        modalities = check_modalities(modalities)
        self.save_hyperparameters({
            "modalities": modalities, "in_channels": dict(in_channels), "norm": {m: dict(v) for m, v in norm.items()},
            "image_size": int(image_size), "touch_source": touch_source, "depth_replicate": bool(depth_replicate),
            "lr": lr, "weight_decay": weight_decay, "hidden_dim": hidden_dim, "dropout": dropout,
            "pretrained": pretrained, "augment": dict(augment or {}), "rank_weight": float(rank_weight),
            "force_scale": force_scale, "lr_schedule": lr_schedule,
        })
        self.net = FusionNet(modalities, in_channels, image_size, norm, replicate_1ch=depth_replicate,
                             hidden_dim=hidden_dim, dropout=dropout, pretrained=pretrained,
                             force_scale=force_scale)
        self.augment = BatchAugment(**(augment or {}))
        self.loss_fn = nn.BCEWithLogitsLoss()
        # losses as sample-weighted means: a rank's (or the last) smaller batch counts for its samples only
        self.train_loss, self.val_loss, self.train_rank_loss = MeanMetric(), MeanMetric(), MeanMetric()
        self.train_acc = BinaryAccuracy()
        self.val_acc = BinaryAccuracy()
        self.val_auroc = BinaryAUROC()

    @property
    def modalities(self) -> list[str]:
        return self.net.modalities

    def forward(self, batch: dict) -> torch.Tensor:
        return self.net(batch)

    def model_step(self, batch: dict, train: bool = False) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        aug = self.augment if (train and self.augment.active) else None
        logits = self.net(batch, augment=aug)
        y = batch["label"].float()
        return self.loss_fn(logits, y), logits, y

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        loss, logits, y = self.model_step(batch, train=True)
        if self.hparams.rank_weight > 0:
            rank = pairwise_rank_loss(logits, y, batch["group"])
            self.train_rank_loss.update(rank.detach(), len(y))
            self.log("train/rank_loss", self.train_rank_loss, on_step=False, on_epoch=True)
            loss = loss + self.hparams.rank_weight * rank
        self.train_acc(logits, y.int())
        self.train_loss(loss.detach(), len(y))
        self.log("train/loss", self.train_loss, on_step=True, on_epoch=True, prog_bar=True)
        self.log("train/acc", self.train_acc, on_step=False, on_epoch=True, prog_bar=True)
        return loss

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        loss, logits, y = self.model_step(batch)
        self.val_loss.update(loss, len(y))
        self.val_acc.update(logits, y.int())
        self.val_auroc.update(logits, y.int())
        self.log("val/loss", self.val_loss, prog_bar=True)
        self.log("val/acc", self.val_acc, prog_bar=True)
        self.log("val/auroc", self.val_auroc)

    def predict_step(self, batch: dict, batch_idx: int, dataloader_idx: int = 0) -> dict:
        prob = torch.sigmoid(self.net(batch))
        return {"prob": prob.cpu(), "label": batch["label"].cpu(), "object_id": list(batch["object_id"]),
                "sample_id": batch["sample_id"].cpu()}

    def configure_optimizers(self):
        opt = torch.optim.Adam(self.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)
        if self.hparams.get("lr_schedule") != "cosine":
            return opt
        steps = max(1, int(self.trainer.estimated_stepping_batches))
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}


def pairwise_rank_loss(logits: torch.Tensor, label: torch.Tensor, group: torch.Tensor) -> torch.Tensor:
    """Mean softplus(-(z_i - z_j)) over pairs of one group with label_i > label_j (0 when a batch has none)."""
    better = (group[:, None] == group[None, :]) & (label[:, None] > label[None, :])
    if not better.any():
        return logits.sum() * 0.0  # keeps the graph (and DDP's unused-parameter check) intact
    return nn.functional.softplus(-(logits[:, None] - logits[None, :])[better]).mean()
