"""The fusion network: per-modality preprocessing, one ResNet-18 trunk per image modality, concat, MLP head -> 1 logit.

Follows TACTO's grasp-stability recipe (one trunk per image, 512 features each, 512*k -> 256 -> 1) and robomimic's
ObservationEncoder layout (an ``nn.ModuleDict`` keyed by modality, concatenated in sorted order). A vector modality
(``force``: the two measured pad forces) gets a small MLP encoder instead of a trunk (the paper's closing
suggestion: one tactile sensor plus a force reading).
"""

from __future__ import annotations

import logging
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models import resnet18

from maniskill_tactile import keys

log = logging.getLogger(__name__)
FEATURES = 512  # ResNet-18 penultimate width
VECTOR_FEATURES = 64  # width of a vector modality's encoder


class Preprocess(nn.Module):
    """Raw batch tensor -> normalised float image of ``image_size``.

    uint8 [B,3,H,W] is scaled to [0, 1]; float [B,1,H,W] metres stays in metres (NaN/inf -> 0, as missing depth).
    Then bilinear resize (antialiased) and (x - mean) / std with the training statistics kept as buffers, so a
    checkpoint reproduces exactly what the model saw. ``replicate`` repeats one channel to ``replicate`` channels
    (depth fed to an RGB-shaped trunk)."""

    def __init__(self, in_channels: int, image_size: int, mean: list[float], std: list[float], replicate: int = 0):
        super().__init__()
        if len(mean) != in_channels or len(std) != in_channels:
            raise ValueError(f"normalisation stats have {len(mean)}/{len(std)} channels, expected {in_channels}")
        self.in_channels, self.image_size, self.replicate = in_channels, image_size, replicate
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32).view(1, -1, 1, 1))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, -1, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"expected a [B,{self.in_channels},H,W] tensor, got shape {tuple(x.shape)}")
        x = x.float() / 255.0 if x.dtype == torch.uint8 else torch.nan_to_num(x.float(), 0.0, 0.0, 0.0)
        if x.shape[-2:] != (self.image_size, self.image_size):
            x = F.interpolate(x, size=(self.image_size, self.image_size), mode="bilinear", antialias=True,
                              align_corners=False)
        x = (x - self.mean) / self.std
        return x.expand(-1, self.replicate, -1, -1) if self.replicate else x


FORCE_FLOOR = 0.01  # N: forces below (a pad that lost the object) read as this before the log


def log_force(x: torch.Tensor) -> torch.Tensor:
    """Newtons -> ln(max(x, FORCE_FLOOR)): friction holds an object when force / weight passes a threshold, a
    ratio, so in log units one offset per object (which vision can supply) places every object's threshold."""
    return torch.log(torch.nan_to_num(x.float(), 0.0, 0.0, 0.0).clamp_min(FORCE_FLOOR))


VECTOR_SCALES = ("linear", "log")


class VectorPreprocess(nn.Module):
    """Raw [B,C] float vector -> (x - mean) / std with the training statistics kept as buffers; ``scale="log"``
    reads newtons as `log_force` first (then mean/std are those of the log)."""

    def __init__(self, in_channels: int, mean: list[float], std: list[float], scale: str = "linear"):
        super().__init__()
        if scale not in VECTOR_SCALES:
            raise ValueError(f"vector scale must be one of {VECTOR_SCALES}, got {scale!r}")
        self.scale = scale
        if len(mean) != in_channels or len(std) != in_channels:
            raise ValueError(f"normalisation stats have {len(mean)}/{len(std)} entries, expected {in_channels}")
        self.in_channels = in_channels
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32).view(1, -1))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, -1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 2 or x.shape[1] != self.in_channels:
            raise ValueError(f"expected a [B,{self.in_channels}] tensor, got shape {tuple(x.shape)}")
        x = log_force(x) if self.scale == "log" else torch.nan_to_num(x.float(), 0.0, 0.0, 0.0)
        return (x - self.mean) / self.std


def make_vector_encoder(in_channels: int) -> nn.Module:
    """[B,C] -> [B,VECTOR_FEATURES]: two layers are plenty for two forces."""
    return nn.Sequential(nn.Linear(in_channels, VECTOR_FEATURES), nn.ReLU(inplace=True),
                         nn.Linear(VECTOR_FEATURES, VECTOR_FEATURES), nn.ReLU(inplace=True))  # fmt: skip


def make_trunk(in_channels: int, pretrained: str | None = None) -> nn.Module:
    """torchvision ResNet-18 without its classifier (-> [B,512]); random init unless ``pretrained`` names a local
    torchvision-format state dict (nothing is downloaded). A 1-channel trunk gets a 1-channel first conv
    (initialised from the RGB filters' mean when weights are loaded)."""
    net = resnet18(weights=None)
    if pretrained:
        path = Path(pretrained).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"pretrained weights file {path} not found (expected a torchvision "
                                    "resnet18 state_dict; nothing is downloaded)")
        state = torch.load(path, map_location="cpu", weights_only=True)
        state = {k: v for k, v in state.items() if not k.startswith("fc.")}
        net.load_state_dict(state, strict=False)
    if in_channels != 3:
        w = net.conv1.weight.data
        net.conv1 = nn.Conv2d(in_channels, 64, kernel_size=7, stride=2, padding=3, bias=False)
        if pretrained:
            net.conv1.weight.data = w.mean(1, keepdim=True).repeat(1, in_channels, 1, 1)
    net.fc = nn.Identity()
    return net


class FusionNet(nn.Module):
    """[B,*] raw tensors per modality -> [B] logits.

    Args:
        modalities: names (sorted internally; the concat order is fixed by the sort).
        in_channels: raw channels per modality (3 for RGB, 1 for depth/deformation, the length of a vector).
        image_size: square side the trunks see (224 in the paper; 64/112 for CPU runs).
        norm: {modality: {"mean": [...], "std": [...]}} from the training split.
        replicate_1ch: feed 1-channel inputs as 3 replicated channels to a standard RGB trunk (else the first conv
            takes 1 channel).
        hidden_dim, dropout: the MLP head 512*k -> hidden_dim -> 1.
        pretrained: optional local ResNet-18 weights for every trunk.
        force_scale: "linear" (newtons, standardised) or "log" (`log_force`, standardised with the log's
            statistics, ``norm[m]["log_mean"]`` / ``["log_std"]``).
    """

    def __init__(self, modalities, in_channels: dict[str, int], image_size: int, norm: dict,
                 replicate_1ch: bool = False, hidden_dim: int = 256, dropout: float = 0.0,
                 pretrained: str | None = None, force_scale: str = "linear"):
        super().__init__()
        self.modalities = sorted(modalities)
        missing = [m for m in self.modalities if m not in in_channels or m not in norm]
        if missing:
            raise ValueError(f"in_channels/norm lack modalities {missing}")
        self.pre = nn.ModuleDict()
        self.trunks = nn.ModuleDict()
        width = 0
        for m in self.modalities:
            c = in_channels[m]
            if m in keys.VECTOR_MODALITIES:
                if force_scale == "log" and "log_mean" not in norm[m]:
                    raise ValueError(f"force_scale='log' needs norm[{m!r}]['log_mean'/'log_std'] (the statistics of "
                                     "log_force over the training rows; GraspDataModule.norm_stats has them)")
                stat = "log_" if force_scale == "log" else ""
                self.pre[m] = VectorPreprocess(c, norm[m][stat + "mean"], norm[m][stat + "std"], scale=force_scale)
                self.trunks[m] = make_vector_encoder(c)
                width += VECTOR_FEATURES
                continue
            rep = 3 if (replicate_1ch and c == 1) else 0
            self.pre[m] = Preprocess(c, image_size, norm[m]["mean"], norm[m]["std"], replicate=rep)
            self.trunks[m] = make_trunk(rep or c, pretrained)
            width += FEATURES
        self.head = nn.Sequential(
            nn.Linear(width, hidden_dim), nn.ReLU(inplace=True), nn.Dropout(dropout),
            nn.Linear(hidden_dim, 1),
        )

    def preprocess(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        missing = [m for m in self.modalities if m not in batch]
        if missing:
            raise KeyError(f"batch lacks modalities {missing}; this model needs {self.modalities}")
        return {m: self.pre[m](batch[m]) for m in self.modalities}

    def forward_features(self, images: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat([self.trunks[m](images[m]) for m in self.modalities], dim=1)

    def forward(self, batch: dict[str, torch.Tensor], augment: nn.Module | None = None) -> torch.Tensor:
        images = self.preprocess(batch)
        if augment is not None:  # image augmentations; vectors pass unchanged, a vector field mirrors its x too
            images = {m: augment(x, field=m in keys.FIELD_MODALITIES) if x.ndim == 4 else x
                      for m, x in images.items()}
        return self.head(self.forward_features(images)).squeeze(-1)


class BatchAugment(nn.Module):
    """Per-sample random augmentation of a normalised [B,C,H,W] batch, on its device; all off by default.

    hflip: probability of a horizontal flip; shift: max translation as a fraction of the side;
    brightness / contrast: max additive offset (in std units) / max relative scale change."""

    def __init__(self, hflip: float = 0.0, shift: float = 0.0, brightness: float = 0.0, contrast: float = 0.0):
        super().__init__()
        self.hflip, self.shift, self.brightness, self.contrast = hflip, shift, brightness, contrast

    @property
    def active(self) -> bool:
        return any(v > 0 for v in (self.hflip, self.shift, self.brightness, self.contrast))

    def forward(self, x: torch.Tensor, field: bool = False) -> torch.Tensor:
        """``field``: x's channels are an in-plane vector (x, y) per pixel (a shear field, normalised about 0, see
        ``GraspDataModule.norm_stats``), so a mirrored image also negates channel 0, as the mirrored load would, and
        no brightness is added."""
        b = x.shape[0]
        u = lambda: torch.rand(b, 1, 1, 1, device=x.device) * 2 - 1  # noqa: E731  uniform in [-1, 1]
        if self.hflip > 0:
            flip = torch.rand(b, 1, 1, 1, device=x.device) < self.hflip
            mirrored = x.flip(-1)
            if field:
                mirrored = mirrored * torch.tensor([-1.0] + [1.0] * (x.shape[1] - 1), device=x.device)[:, None, None]
            x = torch.where(flip, mirrored, x)
        if self.shift > 0:
            theta = torch.zeros(b, 2, 3, device=x.device)
            theta[:, 0, 0] = theta[:, 1, 1] = 1
            theta[:, :, 2] = (torch.rand(b, 2, device=x.device) * 2 - 1) * 2 * self.shift
            grid = F.affine_grid(theta, list(x.shape), align_corners=False)
            x = F.grid_sample(x, grid, padding_mode="border", align_corners=False)
        if self.contrast > 0:
            mean = x.mean(dim=(1, 2, 3), keepdim=True)
            x = (x - mean) * (1 + self.contrast * u()) + mean
        if self.brightness > 0 and not field:  # a field has no brightness: an offset would be a load
            x = x + self.brightness * u()
        return x
