"""Top-down grasp planning from an overhead depth image: the `GraspPlanner` interface, the analytic default, and
seeded grasp perturbation.

Conventions (all batched over B sub-scenes, torch, metres / radians, world frame with the table top at z = 0):
- `depth` [B,H,W] distance along the camera's optical axis; 0 or non-finite = nothing seen.
- `intrinsic` [B,3,3] OpenCV K; `cam2world` [B,4,4] OpenCV camera (x right, y down, z forward) to world.
- A grasp's `yaw` is the world-frame angle of the *closing* direction (the line from one pad to the other),
  in (-pi/2, pi/2]; the gripper approaches straight down.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np
import torch

PAD_HALF_HEIGHT = 0.040 / 3
"""Half the height of ``panda_digit``'s gel pad (26.7 mm, all of it imaged), which is centred on the TCP, m
(tests/test_panda_digit.py checks it against the pad)."""
PAD_HALF_WIDTH = 0.010
"""Half the width of the gel pad across the fingers (20 mm), m (tied to ``digit_urdf.PAD_WIDTH`` by a test)."""
PAD_DEPTH = 0.0152
"""How far the pad reaches out behind its gel face (gel + housing, the stock rubber tip's depth), m (tied to
``digit_urdf.TIP_DEPTH`` by a test)."""
MIN_TCP_Z = 0.002 + PAD_HALF_HEIGHT
"""Lowest TCP height, m: the pad's lower edge stays 2 mm above the table (with the TCP 3 mm higher a spoon or scissors
lying flat touched only the gel's bottom 3 mm and mostly slipped under the pads)."""


SPREAD_COMPONENTS = ("aim", "uniform", "end", "step")
"""The along-axis mixture of `GraspPerturbation(mode="along_axis")`, in the order of its `shares`."""


@dataclass
class Footprint:
    """The object's footprint in the overhead depth image, cut into slices along its principal axis: at each slice,
    what a top-down grasp with its pads centred there would close on (batched over B, world frame, m).

    Slice j is centred ``offsets[j]`` along `major` from `centroid`; pads centred on it cover the slices within
    ``PAD_HALF_WIDTH`` (20 mm wide pads), and ``lo``/``hi`` are that window's envelope across (along `minor`, from
    the centroid), ``top`` its highest point, ``step`` the mean distance by which the window's sides lie inside
    the envelope (a change of cross-section under the pads: 0 on a box). ``opening``, ``tcp_z`` and ``height`` are
    the grasp the planner's own rules give there, so a position drawn along the axis is a whole, valid grasp."""

    centroid: torch.Tensor  # [B,2] world x, y of the object pixels' mean
    major: torch.Tensor  # [B,2] unit: the long (principal) axis
    minor: torch.Tensor  # [B,2] unit: the narrow axis, what the pads close along
    offsets: torch.Tensor  # [S] slice centres along major, from the centroid
    lo: torch.Tensor  # [B,S] envelope across under the pads (inf where the window is empty)
    hi: torch.Tensor  # [B,S]
    height: torch.Tensor  # [B,S] the highest object point under the pads, above the table (-inf where empty)
    opening: torch.Tensor  # [B,S] the planner's opening there: envelope + its width margin, capped at its maximum
    tcp_z: torch.Tensor  # [B,S] world z of the TCP there: grasp_depth below the lower of the level and that top
    step: torch.Tensor  # [B,S] mean step of the sides under the pads, per side
    occupied: torch.Tensor  # [B,S] bool: the slice itself holds object pixels
    fits: torch.Tensor  # [B,S] bool: occupied, and the envelope plus the planner's margin fits its opening
    extent: torch.Tensor  # [B,2] lowest, highest object pixel along major, from the centroid
    level: torch.Tensor  # [B] world z of the planner's grasp level (a height quantile of the object pixels)
    elongation: torch.Tensor  # [B] 1 - minor/major variance: 0 for a disc (no axis), -> 1 for a long bar
    pixel: torch.Tensor  # [B] the depth image's pixel size on the object (its quantisation of the sides)


def _slice_extents(mask, along, proj, bin_size: float):
    """The footprint cut into ``bin_size`` slices along `along` (slice ``half`` centred on 0): (offsets [S], per-point
    slice index [B,N] (S for unmasked points), lo [B,S], hi [B,S] of `proj` per slice (inf / -inf where empty))."""
    b = mask.shape[0]
    amax = float(torch.where(mask, along.abs(), torch.zeros_like(along)).amax()) if mask.any() else 0.0
    half = int(math.ceil(amax / bin_size)) + 1
    nb = 2 * half + 1
    idx = (torch.round(along / bin_size).long() + half).clamp(0, nb - 1)
    idx = torch.where(mask, idx, torch.full_like(idx, nb))  # unmasked points go to a dropped slice
    inf = torch.full((b, nb + 1), float("inf"), dtype=proj.dtype, device=proj.device)
    lo = inf.scatter_reduce(1, idx, proj, "amin")[:, :nb]
    hi = (-inf).scatter_reduce(1, idx, proj, "amax")[:, :nb]
    offsets = (torch.arange(nb, device=proj.device, dtype=proj.dtype) - half) * bin_size
    return offsets, idx, lo, hi


def _windows(lo, hi, k: int):
    """Over the 2k+1 slices around each slice: (envelope lo [B,S], envelope hi [B,S], mean step per side [B,S])."""
    occ = torch.isfinite(lo)
    lo_w = torch.nn.functional.pad(lo, (k, k), value=float("inf")).unfold(1, 2 * k + 1, 1)  # [B,S,2k+1]
    hi_w = torch.nn.functional.pad(hi, (k, k), value=-float("inf")).unfold(1, 2 * k + 1, 1)
    occ_w = torch.nn.functional.pad(occ, (k, k), value=False).unfold(1, 2 * k + 1, 1)
    env_lo, env_hi = lo_w.amin(-1), hi_w.amax(-1)
    step = torch.where(occ_w, (env_hi[..., None] - hi_w) + (lo_w - env_lo[..., None]), torch.zeros_like(lo_w))
    return env_lo, env_hi, step.sum(-1) / occ_w.sum(-1).clamp(min=1) / 2


@dataclass
class Grasp:
    """A batch of top-down grasps."""

    center: torch.Tensor  # [B,3] world position the TCP goes to (z = grasp depth)
    yaw: torch.Tensor  # [B] closing direction, radians
    height: torch.Tensor  # [B] top of the object under the grasp, metres above the table
    width: torch.Tensor  # [B] opening needed, metres
    quality: torch.Tensor  # [B] in [0, 1]
    object_xy: torch.Tensor | None = None
    """[B,2] world x, y of the object's visible centroid in the overhead depth image this grasp was planned on
    (`episode.plan_grasp` sets it; None where unknown). It is what a robot knows of the object's centre."""
    footprint: Footprint | None = None
    """The overhead footprint the grasp was planned on, sliced along its principal axis (`AnalyticPlanner` and
    `GRConvNetPlanner` set it); what `GraspPerturbation(mode="along_axis")` draws positions from."""
    spread: torch.Tensor | None = None
    """[B] long: the `SPREAD_COMPONENTS` index each attempt's along-axis position came from (-1: not drawn along
    the axis -- isotropic noise, none, or a footprint without a usable axis). None where no perturbation ran."""

    def as_array(self) -> torch.Tensor:
        """[B,6] x, y, z, yaw, width, quality (the dataset's `keys.GRASP` layout)."""
        return torch.cat([self.center, self.yaw[:, None], self.width[:, None], self.quality[:, None]], dim=1)

    def lever(self) -> torch.Tensor | None:
        """[B] m: the horizontal distance from `object_xy` to the closing axis (the line through `center` along
        `yaw`) -- roughly the arm with which the object's weight turns it about the axis the pads hold it by,
        which only the pads' torsional friction resists. None without `object_xy`."""
        if self.object_xy is None:
            return None
        d = self.object_xy.to(self.center.dtype) - self.center[:, :2]
        return (d[:, 0] * torch.sin(self.yaw) - d[:, 1] * torch.cos(self.yaw)).abs()

    def along_offset(self) -> torch.Tensor | None:
        """[B] m, signed: where `center` lies along the footprint's principal (long) axis, from the visible centroid
        (`object_xy`, else the footprint's own centroid). Unlike `lever` it ignores the yaw: it is where along the
        object the hand went. None without a footprint."""
        if self.footprint is None:
            return None
        f = self.footprint
        ref = f.centroid if self.object_xy is None else self.object_xy.to(self.center.dtype)
        return ((self.center[:, :2] - ref) * f.major.to(self.center.dtype)).sum(1)

    def half_length(self) -> torch.Tensor | None:
        """[B] m: half the footprint's extent along its principal axis (`along_offset` / it = the offset as a share
        of the half-length). None without a footprint."""
        return None if self.footprint is None else (self.footprint.extent[:, 1] - self.footprint.extent[:, 0]) / 2


def wrap_yaw(yaw: torch.Tensor) -> torch.Tensor:
    """A parallel grasp is symmetric under a half turn: map to (-pi/2, pi/2]."""
    return -((-yaw + math.pi / 2) % math.pi - math.pi / 2)


def deproject(depth: torch.Tensor, intrinsic: torch.Tensor, cam2world: torch.Tensor) -> torch.Tensor:
    """[B,H,W,3] world points of every pixel (pixel centres at +0.5)."""
    b, h, w = depth.shape
    v, u = torch.meshgrid(
        torch.arange(h, device=depth.device, dtype=depth.dtype) + 0.5,
        torch.arange(w, device=depth.device, dtype=depth.dtype) + 0.5,
        indexing="ij",
    )
    fx, fy = intrinsic[:, 0, 0, None, None], intrinsic[:, 1, 1, None, None]
    cx, cy = intrinsic[:, 0, 2, None, None], intrinsic[:, 1, 2, None, None]
    cam = torch.stack([(u - cx) * depth / fx, (v - cy) * depth / fy, depth], dim=-1)
    return torch.einsum("bij,bhwj->bhwi", cam2world[:, :3, :3], cam) + cam2world[:, None, None, :3, 3]


class GraspPlanner(abc.ABC):
    """Plans one top-down grasp per sub-scene from the overhead depth image."""

    @abc.abstractmethod
    def plan(self, depth: torch.Tensor, intrinsic: torch.Tensor, cam2world: torch.Tensor) -> Grasp:
        """depth [B,H,W] m, intrinsic [B,3,3], cam2world [B,4,4] (OpenCV) -> Grasp."""


@dataclass
class AnalyticPlanner(GraspPlanner):
    """Segment what stands above the table, grasp across its narrow horizontal direction at its centroid.

    The narrow direction is the minor principal axis of the segmented points' xy footprint; the width is the
    footprint's extent along it. Quality = the share of the opening left free (0 if it does not fit), times the
    footprint's elongation confidence (1 for a clear narrow axis, lower for round footprints where any yaw is as good).

    Two refinements for shapes the plain rule misses: the pads go ``grasp_depth`` below the *bulk* of the seen top
    (a height quantile), so a bottle is held by its body, not by its small neck; and an object too wide for the
    opening whose top is a thin wall or rim (a jug, a plate) is grasped across that wall at the footprint's edge.
    """

    max_opening: float = 0.08  # gripper opening between the pads, m
    table_z: float = 0.0
    min_height: float = 0.004  # points this far above the table are "object", m
    grasp_depth: float = 0.02  # TCP this far below the object's top...
    min_tcp_z: float = MIN_TCP_Z  # ...but never lower than this (fingertips clear the table), m
    width_margin: float = 0.01  # opening planned beyond the measured width, m
    stride: int = 2  # use every stride-th pixel: 2 mm-ish sampling is plenty for a footprint, and 4x cheaper
    level_quantile: float = 0.5  # the grasp level is this quantile of the object pixels' heights (1 = the very top)
    rim_band: float = 0.006  # a too-wide object's wall/rim = its pixels within this of its top, m
    rim_strip: float = 0.01  # half-width of the strip along the closing line in which the wall is measured, m
    flat_window: float = 0.015
    """half-length along the object's long axis over which the pads must meet its side, m: the pad's half-width
    (10 mm) plus half the perturbation's 1 cm sigma. Where the footprint's cross-section changes within it (a
    screwdriver's handle flaring, the scissors' blades meeting their loops) a flat pad rests on the widest end of
    it with its side edge, outside the imaged gel, so the grasp moves along the axis to a section that stays flat."""
    flat_bin: float = 0.003  # m: the cross-section is measured in slices of this length along the long axis
    flat_tolerance: float = 0.001
    """m: mean step of the cross-section's sides under the pads that is still "flat" (the gel images a surface
    1-3 mm in front of it when pressed, docs/tactile.md), so boxes, cans and bottles keep their centroid grasp"""
    flat_shift_cost: float = 0.02  # m of mean step that moving the grasp 1 m from the centroid costs (1 mm per 5 cm)

    def _flat_section(self, mask, along, proj, pixel) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Where along the long axis to grasp: ([B] position from the centroid, [B] lo, [B] hi of the footprint
        across the closing direction under the pads), m.

        The footprint is cut into ``flat_bin`` slices along the long axis, each with its extent [lo, hi] across.
        Pads centred on slice c span the slices within ``flat_window``; they close onto the widest of them (the
        window's envelope), and a slice whose side lies ``d`` inside the envelope stands ``d`` off the gel. The
        grasp takes the slice minimising ``max(mean d - flat_tolerance - pixel, 0) + flat_shift_cost * |offset|``
        (``pixel`` [B]: the depth image's pixel size on the object, its quantisation of the sides): the centroid
        whenever the section there is flat (a box: unchanged), else the nearest flat section."""
        k = max(1, int(round(self.flat_window / self.flat_bin)))
        offset, _, lo, hi = _slice_extents(mask, along, proj, self.flat_bin)
        occ = torch.isfinite(lo)
        env_lo, env_hi, mean_step = _windows(lo, hi, k)
        cost = (mean_step - self.flat_tolerance - pixel[:, None]).clamp(min=0.0) + self.flat_shift_cost * offset.abs()
        cost = torch.where(occ, cost, torch.full_like(cost, float("inf")))
        best = cost.argmin(1, keepdim=True)
        found = occ.any(1)
        s = torch.where(found, offset[best[:, 0]], torch.zeros_like(offset[best[:, 0]]))
        f_lo = torch.where(found, env_lo.gather(1, best)[:, 0], torch.zeros_like(s))
        f_hi = torch.where(found, env_hi.gather(1, best)[:, 0], torch.zeros_like(s))
        return s, f_lo, f_hi

    def _footprint(self, mask, along, proj, z, mean, major, minor, evals, pixel, level) -> Footprint:
        """The `Footprint` of the segmented points: ``flat_bin`` slices, windows of the pads' width."""
        offsets, idx, lo, hi = _slice_extents(mask, along, proj, self.flat_bin)
        k = max(1, int(round(PAD_HALF_WIDTH / self.flat_bin)))
        env_lo, env_hi, step = _windows(lo, hi, k)
        b, nb = lo.shape
        top = torch.full((b, nb + 1), -float("inf"), dtype=z.dtype, device=z.device).scatter_reduce(1, idx, z, "amax")
        top = torch.nn.functional.pad(top[:, :nb], (k, k), value=-float("inf")).unfold(1, 2 * k + 1, 1).amax(-1)
        occ = torch.isfinite(lo)
        fits = occ & (env_hi - env_lo + self.width_margin <= self.max_opening)
        opening = (env_hi - env_lo + self.width_margin).clamp(min=0.0, max=self.max_opening).nan_to_num(0.0)
        tcp_z = (torch.minimum(level[:, None], top) - self.grasp_depth).clamp(min=self.table_z + self.min_tcp_z)
        ext_lo = torch.where(mask, along, torch.full_like(along, float("inf"))).amin(1)
        ext_hi = torch.where(mask, along, torch.full_like(along, -float("inf"))).amax(1)
        found = mask.any(1)
        extent = torch.where(found[:, None], torch.stack([ext_lo, ext_hi], 1), torch.zeros(b, 2, dtype=z.dtype))
        elongation = 1.0 - (evals[:, 0] / evals[:, 1].clamp(min=1e-12)).clamp(0.0, 1.0)
        return Footprint(mean, major, minor, offsets, env_lo, env_hi, top - self.table_z, opening, tcp_z, step, occ,
                         fits, extent, level,
                         torch.where(found, elongation, torch.zeros_like(elongation)), pixel)

    def plan(self, depth, intrinsic, cam2world) -> Grasp:
        if self.stride > 1:
            k = self.stride
            depth = depth[:, ::k, ::k]
            intrinsic = intrinsic.clone()
            intrinsic[:, :2, :2] /= k
            intrinsic[:, :2, 2] = (
                intrinsic[:, :2, 2] + (k - 1) / 2
            ) / k  # kept pixel i*k sits at i in the strided image
        pts = deproject(depth, intrinsic, cam2world).flatten(1, 2)  # [B,N,3]
        d = depth.flatten(1)
        mask = torch.isfinite(d) & (d > 0) & (pts[..., 2] > self.table_z + self.min_height)
        wgt = mask.to(pts.dtype)
        n = wgt.sum(1).clamp(min=1.0)
        xy = torch.nan_to_num(pts[..., :2])
        mean = (xy * wgt[..., None]).sum(1) / n[:, None]
        centred = (xy - mean[:, None]) * wgt[..., None]
        cov = centred.transpose(1, 2) @ centred / n[:, None, None]
        evals, evecs = torch.linalg.eigh(cov + 1e-12 * torch.eye(2, device=cov.device))  # ascending
        minor = evecs[..., 0]  # [B,2] narrow direction
        proj = ((xy - mean[:, None]) * minor[:, None]).sum(-1)
        lo = torch.where(mask, proj, torch.full_like(proj, float("inf"))).amin(1)
        hi = torch.where(mask, proj, torch.full_like(proj, -float("inf"))).amax(1)
        # along the long axis: at the centroid unless the cross-section changes under the pads there
        # (`_flat_section`); across it: on the middle of that section, not the (view-biased) centroid
        major = evecs[..., 1]
        along = ((xy - mean[:, None]) * major[:, None]).sum(-1)
        pixel = torch.where(mask, d, torch.full_like(d, float("nan"))).nanmedian(1).values / intrinsic[:, 0, 0]
        flat_s, flat_lo, flat_hi = self._flat_section(mask, along, proj, torch.nan_to_num(pixel, nan=0.0))
        centre_xy = mean + major * flat_s[:, None] + minor * ((flat_lo + flat_hi) / 2)[:, None]
        width = (flat_hi - flat_lo).clamp(min=0.0)
        # the object's top is the one under the pads (a blade beside a taller pivot: the blade's), which the
        # perturbation's overlap cap follows
        under = mask & ((along - flat_s[:, None]).abs() <= self.flat_window)
        under = torch.where(under.any(1, keepdim=True), under, mask)
        z = torch.nan_to_num(pts[..., 2], nan=-1.0)
        top = torch.where(under, z, torch.full_like(z, -1.0)).amax(1).clamp(min=self.table_z)
        # the level the pads grip: a thin neck or cap sticking up from a bottle's body covers little of the
        # footprint, so a height quantile of all the object pixels finds the body's top (a box: its top, unchanged;
        # the pixels under the pads alone over-weight a bottle's neck: 2 of 16 windex stand-in attempts printed
        # nothing)
        level = torch.nanquantile(torch.where(mask, z, torch.full_like(z, float("nan"))), self.level_quantile, dim=1)
        level = torch.nan_to_num(level, nan=0.0).clamp(min=self.table_z)
        rim_top = torch.where(mask, z, torch.full_like(z, -1.0)).amax(1).clamp(min=self.table_z)
        # too wide to close around: grasp across the wall / rim at the footprint's +minor edge instead (jugs,
        # plates); the wall is what lies within rim_band of the top, in a strip along the closing line, on the
        # outer half of the footprint
        too_wide = width > self.max_opening
        wall = mask & (z > (rim_top - self.rim_band)[:, None]) & (along.abs() < self.rim_strip)
        wall &= proj > ((lo + hi) / 2)[:, None]
        w_lo = torch.where(wall, proj, torch.full_like(proj, float("inf"))).amin(1)
        w_hi = torch.where(wall, proj, torch.full_like(proj, -float("inf"))).amax(1)
        # a wall, not a flat top: much thinner than the footprint, and open enough to close on
        thin = (w_hi - w_lo) < 0.25 * width
        rim = too_wide & wall.any(1) & thin & (w_hi - w_lo + self.width_margin < self.max_opening)
        centre_xy = torch.where(rim[:, None], mean + minor * ((w_lo + w_hi) / 2)[:, None], centre_xy)
        width = torch.where(rim, (w_hi - w_lo).clamp(min=0.0), width)
        level = torch.where(rim, rim_top, level)
        top = torch.where(rim, rim_top, top)
        tcp_z = torch.maximum(level - self.grasp_depth, torch.full_like(top, self.table_z + self.min_tcp_z))
        found = mask.any(1)
        fit = ((self.max_opening - width) / self.max_opening).clamp(0.0, 1.0)
        elongation = 1.0 - (evals[:, 0] / evals[:, 1].clamp(min=1e-12)).clamp(0.0, 1.0)
        quality = torch.where(found, fit * (0.5 + 0.5 * elongation), torch.zeros_like(fit))
        yaw = wrap_yaw(torch.atan2(minor[:, 1], minor[:, 0]))
        opening = (width + self.width_margin).clamp(max=self.max_opening)
        footprint = self._footprint(mask, along, proj, z, mean, major, minor, evals, torch.nan_to_num(pixel, nan=0.0),
                                    level)
        return Grasp(
            center=torch.cat([centre_xy, tcp_z[:, None]], dim=1),
            yaw=yaw,
            height=top - self.table_z,
            width=opening,
            quality=quality,
            footprint=footprint,
        )


PERTURBATION_MODES = ("isotropic", "along_axis")
_SPREAD_STREAM = 32  # fourth seed word of the along_axis mode's draws (isotropic: [seed, attempt] or [.., redraw])


@dataclass
class GraspPerturbation:
    """Seeded noise on a planned grasp, so a dataset holds successes and failures.

    The draw for an attempt depends only on (`seed`, the attempt's seed): re-running a seed re-runs the attempt.

    ``mode="isotropic"`` (the default, every dataset before issue 32): Gaussian noise on x, y around the planned
    grasp, ``position_std`` on each. Along a handle its offset's median is 6.7 mm and 0.3 % land beyond 30 mm, so
    where a grasp lands barely varies.

    ``mode="along_axis"``: the position along the overhead footprint's principal axis (`Grasp.footprint`) is drawn
    from a mixture that models where real planners put grasps (docs/grasps.md), in the order of
    `SPREAD_COMPONENTS`, with probabilities ``shares``:

    - ``aim``: the planned position plus N(0, ``aim_std``) along the axis -- a planner aiming at the centroid of a
      partial view, whose centroid is off by about a centimetre;
    - ``uniform``: uniform over the positions where the pads fit -- a detector's other peaks (GR-ConvNet's top-K
      spread over the whole object);
    - ``end``: within ``end_band`` of either end of that range -- grasps at an object's ends;
    - ``step``: a slice where the cross-section changes under the pads (`Footprint.step` above the planner's flat
      tolerance plus a pixel; ``uniform`` where there is none) -- what the analytic planner's flat-section rule
      moves away from.

    The drawn position is snapped to the nearest slice where the pads fit (both pads on the object: the envelope
    plus the margin fits the opening, the pads' centre at least ``end_inset`` inside the footprint's ends), and the
    grasp is the one the planner's rules give there (`Footprint`: centred across that section, its opening, its
    top, `MIN_TCP_Z`), plus N(0, ``across_std``) across the axis and the usual yaw and height noise. A footprint
    without an axis (elongation below ``min_elongation``: a can, a ball) or without a slice that fits (a plate's
    rim grasp) gets isotropic N(0, ``aim_std``) around the planned grasp.
    """

    position_std: float = 0.01  # m, on x and y
    yaw_std: float = 0.25  # rad
    height_std: float = 0.005  # m, on the TCP z
    seed: int = 0
    min_tcp_z: float = MIN_TCP_Z
    min_overlap: float = 0.004
    """m: the perturbed pads still reach this far below the object's top (``Grasp.height``). Without it a 10 mm high
    object lying flat (scissors at scale 0.7) had 4 of 16 attempts raised above it by the height noise: the fingers
    closed over the object and the attempt was only a rejected `missed`. It binds for objects lower than ~2.5 cm
    (planned TCP z = top - 2 cm elsewhere, so the noise would need +5 sigma)."""

    redraws: int = 8
    """How often `apply_clear` draws an attempt's noise again when the open pads would come down on the object as
    the overhead depth image shows it (0 = never, the draw is always used). On the scissors scan 12 of the 15
    rejected of 48 attempts were pads that landed on the object (a loop or a blade beside the one planned) and
    stopped on top of it, at most of them on the perturbation's shift of 1-3 cm: the close then squeezed the object's
    top edge with the pads' fingertip end (`no_tactile_signal`), or nothing (`missed`, `one_finger`). A robot checks
    its pre-grasp against the point cloud it planned from; so does the collection."""

    mode: str = "isotropic"  # one of PERTURBATION_MODES (see the class)
    shares: tuple[float, ...] = (0.4, 0.3, 0.2, 0.1)  # along_axis: probabilities of aim, uniform, end, step
    aim_std: float = 0.01  # m, along_axis: the aim component's spread along the axis (a partial view's centroid error)
    across_std: float = 0.003  # m, along_axis: noise across the axis (off-centre only makes one pad arrive first)
    end_band: float = 0.015  # m, along_axis: the end component's band at each end of the range where the pads fit
    end_inset: float = 0.005  # m: the pads' centre this far inside the footprint's ends (>= 3/4 of the pad on it)
    min_elongation: float = 0.3  # along_axis: below it (aspect < 1.2) the footprint has no axis to spread along
    step_tolerance: float = 0.001  # m, along_axis: a cross-section change is a step above this plus a pixel

    def __post_init__(self):
        if self.mode not in PERTURBATION_MODES:
            raise ValueError(f"GraspPerturbation.mode must be one of {PERTURBATION_MODES}, got {self.mode!r}")
        shares = tuple(float(x) for x in self.shares)
        if len(shares) != len(SPREAD_COMPONENTS) or min(shares) < 0 or not sum(shares) > 0:
            raise ValueError(f"GraspPerturbation.shares must be {len(SPREAD_COMPONENTS)} non-negative weights "
                             f"({', '.join(SPREAD_COMPONENTS)}) with a positive sum, got {self.shares!r}")
        self.shares = shares
        for name in ("aim_std", "across_std", "end_band", "end_inset"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"GraspPerturbation.{name} must be >= 0 m, got {getattr(self, name)!r}")

    def apply(self, grasp: Grasp, attempt_seeds: list[int], draws: list[int] | None = None) -> Grasp:
        """The perturbed grasps; attempt i uses its `draws[i]`-th draw (default 0: the one a re-run repeats)."""
        draws = [0] * len(attempt_seeds) if draws is None else draws
        if self.mode == "along_axis":
            return self._apply_along_axis(grasp, attempt_seeds, draws)
        noise = np.stack(
            [
                np.random.default_rng([self.seed, int(s)] + ([int(r)] if r else [])).standard_normal(4)
                for s, r in zip(attempt_seeds, draws, strict=True)
            ]
        )
        noise = torch.as_tensor(noise, dtype=grasp.center.dtype, device=grasp.center.device)
        center = grasp.center.clone()
        center[:, :2] += self.position_std * noise[:, :2]
        highest = grasp.height.to(center.dtype) + PAD_HALF_HEIGHT - self.min_overlap
        z = torch.minimum(center[:, 2] + self.height_std * noise[:, 3], torch.maximum(highest, center[:, 2]))
        center[:, 2] = z.clamp(min=self.min_tcp_z)
        return Grasp(
            center, wrap_yaw(grasp.yaw + self.yaw_std * noise[:, 2]), grasp.height, grasp.width, grasp.quality,
            grasp.object_xy, grasp.footprint, torch.full((len(attempt_seeds),), -1, dtype=torch.long),
        )

    def _draw_along_axis(self, attempt_seeds, draws) -> tuple[np.ndarray, np.ndarray]:
        """([B,2] U(0,1): component, position; [B,4] N(0,1): aim, across, yaw, height) from the attempt's own
        stream (`_SPREAD_STREAM`: not the isotropic mode's, so neither mode's draws shift the other's)."""
        rngs = [np.random.default_rng([self.seed, int(s), int(r), _SPREAD_STREAM]) for s, r in zip(attempt_seeds, draws, strict=True)]
        return np.stack([g.random(2) for g in rngs]), np.stack([g.standard_normal(4) for g in rngs])

    def _apply_along_axis(self, grasp: Grasp, attempt_seeds, draws) -> Grasp:
        f = grasp.footprint
        if f is None:
            raise ValueError("GraspPerturbation(mode='along_axis') needs the grasp's footprint (Grasp.footprint, set by "
                             "AnalyticPlanner and GRConvNetPlanner); this grasp has none")
        dev, dt = grasp.center.device, grasp.center.dtype
        u, n = (torch.as_tensor(x, dtype=dt, device=dev) for x in self._draw_along_axis(attempt_seeds, draws))
        b = len(attempt_seeds)
        rows = torch.arange(b, device=dev)
        off = f.offsets.to(dt)[None]  # [1,S]
        reach = f.fits & (off >= f.extent[:, :1] + self.end_inset) & (off <= f.extent[:, 1:] - self.end_inset)
        has_axis = reach.any(1) & (f.elongation >= self.min_elongation)
        inf = torch.full_like(reach, float("inf"), dtype=dt)
        r_lo = torch.where(reach, off, inf).amin(1)
        r_hi = torch.where(reach, off, -inf).amax(1)
        span = (r_hi - r_lo).nan_to_num(0.0).clamp(min=0.0)
        s0 = ((grasp.center[:, :2] - f.centroid) * f.major).sum(1)  # the planned position along the axis
        cum = torch.as_tensor(np.cumsum(self.shares) / sum(self.shares), dtype=dt, device=dev)
        comp = torch.searchsorted(cum, u[:, :1].contiguous(), right=True)[:, 0].clamp(max=len(cum) - 1)
        band = torch.clamp(span, max=self.end_band)
        half = u[:, 1] < 0.5  # end: the lower end for the first half of the draw, the upper for the second
        end = torch.where(half, r_lo + band * (2 * u[:, 1]), r_hi - band * (2 * u[:, 1] - 1))
        stepped = reach & (f.step > self.step_tolerance + f.pixel[:, None])
        count = stepped.sum(1)
        pick = (u[:, 1] * count).long().clamp(max=(count - 1).clamp(min=0))  # the pick-th stepped slice
        rank = stepped.long().cumsum(1) - 1
        j_step = torch.where(stepped & (rank == pick[:, None]), 1, 0).argmax(1)
        comp = torch.where((comp == 3) & (count == 0), torch.ones_like(comp), comp)  # no step: uniform
        target = torch.stack([s0 + self.aim_std * n[:, 0], r_lo + span * u[:, 1], end, off[0, j_step]], 1)
        target = target[rows, comp]
        j = torch.where(reach, (off - target[:, None]).abs(), inf).argmin(1)
        centre_axis = f.centroid + f.major * off[0, j, None] + f.minor * (
            ((f.lo[rows, j] + f.hi[rows, j]) / 2) + self.across_std * n[:, 1])[:, None]
        centre_iso = grasp.center[:, :2] + self.aim_std * (f.major * n[:, :1] + f.minor * n[:, 1:2])
        xy = torch.where(has_axis[:, None], centre_axis, centre_iso)
        z0 = torch.where(has_axis, f.tcp_z[rows, j], grasp.center[:, 2])
        height = torch.where(has_axis, f.height[rows, j], grasp.height.to(dt))
        width = torch.where(has_axis, f.opening[rows, j].to(grasp.width.dtype), grasp.width)
        highest = height + PAD_HALF_HEIGHT - self.min_overlap
        z = torch.minimum(z0 + self.height_std * n[:, 3], torch.maximum(highest, z0)).clamp(min=self.min_tcp_z)
        axis_yaw = wrap_yaw(torch.atan2(f.minor[:, 1], f.minor[:, 0]))
        yaw = wrap_yaw(torch.where(has_axis, axis_yaw, grasp.yaw) + self.yaw_std * n[:, 2])
        return Grasp(
            torch.cat([xy, z[:, None]], 1), yaw, height, width, grasp.quality, grasp.object_xy, f,
            torch.where(has_axis, comp, torch.full_like(comp, -1)).cpu(),
        )

    def apply_clear(
        self, grasp: Grasp, attempt_seeds: list[int], points: torch.Tensor, open_width
    ) -> tuple[Grasp, torch.Tensor]:
        """`apply`, with each attempt whose open pads land on the object (`open_pads_clear` on `points` [B,N,3], the
        world points of the depth image the grasp was planned from, NaN = nothing seen) drawn again, up to
        `redraws` times. An attempt whose pads are clear at draw 0 keeps it (the same grasp as `apply`); one never
        clear keeps draw 0. Returns (grasps, [B] long: the draw each attempt uses).

        `open_width`: [B] m, the hand's opening for the planned grasp, or a function of a grasp giving it. In
        ``along_axis`` mode each draw has its own width: a tensor is then shifted by the draw's width change."""
        b = len(attempt_seeds)

        def opening(g: Grasp) -> torch.Tensor:
            if callable(open_width):
                return open_width(g)
            return open_width if self.mode == "isotropic" else open_width + (g.width - grasp.width).to(open_width.dtype)

        out = self.apply(grasp, attempt_seeds)
        clear = open_pads_clear(out, points, opening(out)).cpu()
        used = torch.zeros(b, dtype=torch.long)
        for r in range(1, self.redraws + 1):
            if clear.all():
                break
            trial = self.apply(grasp, attempt_seeds, [r] * b)
            ok = ~clear & open_pads_clear(trial, points, opening(trial)).cpu()  # only landings take their r-th draw
            take = ok.to(out.center.device)
            out = Grasp(
                torch.where(take[:, None], trial.center, out.center), torch.where(take, trial.yaw, out.yaw),
                torch.where(take, trial.height, out.height), torch.where(take, trial.width, out.width), out.quality,
                out.object_xy, out.footprint, torch.where(ok, trial.spread, out.spread),
            )
            used[ok] = r
            clear |= ok
        # an attempt never clear keeps draw 0 (out still holds it: only clear trials were taken)
        return out, used


def open_pads_clear(
    grasp: Grasp, points: torch.Tensor, open_width: torch.Tensor, clearance: float = 0.001
) -> torch.Tensor:
    """[B] bool: the open hand can descend onto `grasp` without its pads coming down on what the depth image shows.

    Each pad's footprint, seen from above, is the rectangle from its gel face at ``open_width / 2`` from the TCP
    out to ``PAD_DEPTH`` behind it, ``PAD_HALF_WIDTH`` to each side of the closing line; the descent ends with the
    pad's lower edge at the TCP's z minus ``PAD_HALF_HEIGHT``. A point of `points` [B,N,3] (world, NaN = nothing
    seen) inside a footprint and more than `clearance` above that edge is what the pad would land on.
    `open_width` [B] m: the hand's opening during the descent (the planned width plus the pre-shape margin)."""
    c, s = torch.cos(grasp.yaw), torch.sin(grasp.yaw)
    rel = points[..., :2] - grasp.center[:, None, :2]
    across = (rel[..., 0] * c[:, None] + rel[..., 1] * s[:, None]).abs()  # along the closing line
    along = (-rel[..., 0] * s[:, None] + rel[..., 1] * c[:, None]).abs()
    half = open_width.to(points.dtype)[:, None] / 2
    edge = (grasp.center[:, 2] - PAD_HALF_HEIGHT)[:, None]
    hit = (across >= half) & (across <= half + PAD_DEPTH) & (along <= PAD_HALF_WIDTH)
    hit &= torch.nan_to_num(points[..., 2], nan=-1.0) > edge + clearance
    return ~hit.any(1)
