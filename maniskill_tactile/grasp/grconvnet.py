"""GR-ConvNet (Kumra, Joshi, Sahin, IROS 2020) as a `GraspPlanner`: a 224 x 224 RGB-D crop in, per-pixel grasp
quality, cos 2θ, sin 2θ and width maps out (the generative family of GG-CNN, which the reference paper used).

The pretrained Cornell RGB-D model (16 base channels, dropout 0.1, public repository skumra/robotic-grasping,
BSD-3) ships as a plain state_dict in ``weights/`` (provenance in ``weights/README.md``); nothing is downloaded.
Pre- and post-processing follow the original pipeline: depth ``clip(d - mean, -1, 1)``, RGB ``rgb/255 - mean``,
channel order depth, R, G, B; angle ``atan2(sin, cos) / 2``; width ``150 * width`` px; Gaussian smoothing σ = 2 / 2 /
1 px (`ggcnn.post_process`, shared with GG-CNN). What is ours: where the crop goes (centred on what stands above the
table), its zoom (so a millimetre covers as many pixels as in Cornell's images), restricting the choice to pixels
above the table, centring the grasp on its closing line's run across the object, and breaking ties on the flat
quality map toward the object's centroid. docs/grconvnet.md has the measured effect of each choice.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from maniskill_tactile.grasp.ggcnn import crop_intrinsic, grasp_at_pixels, post_process
from maniskill_tactile.grasp.planner import MIN_TCP_Z, AnalyticPlanner, Grasp, GraspPlanner, deproject

log = logging.getLogger(__name__)

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "grconvnet3_cornell_rgbd_ch16_state_dict.pt"
INPUT_SIZE = 224
CORNELL_PIXEL_SIZE = 0.0012
"""m per pixel on the support surface in the Cornell images the weights were trained on: a Kinect-class camera
(fx ~ 550 px at 640 x 480) ~0.6-0.7 m above the table. Our overhead camera (45° over 300 px at 0.65 m) sees ~1.8 mm
per pixel, so an object covers only ~2/3 of the pixels the network learned to expect."""


class ResidualBlock(nn.Module):
    """conv-BN-ReLU-conv-BN plus the input (no activation after the sum, as in the original)."""

    def __init__(self, channels: int, kernel_size: int = 3):
        super().__init__()
        self.conv1 = nn.Conv2d(channels, channels, kernel_size, padding=kernel_size // 2)
        self.bn1 = nn.BatchNorm2d(channels)
        self.conv2 = nn.Conv2d(channels, channels, kernel_size, padding=kernel_size // 2)
        self.bn2 = nn.BatchNorm2d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        return self.bn2(self.conv2(y)) + x


class GRConvNet(nn.Module):
    """RGB-D [N,4,224,224] (depth, R, G, B) -> (quality, cos2θ, sin2θ, width) each [N,1,224,224].

    The defaults are those of the shipped Cornell weights; layer names match the original state_dict keys.
    """

    def __init__(self, input_channels: int = 4, output_channels: int = 1, channel_size: int = 16,
                 dropout: float = 0.1):
        super().__init__()
        c = channel_size
        self.conv1 = nn.Conv2d(input_channels, c, kernel_size=9, stride=1, padding=4)
        self.bn1 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, 2 * c, kernel_size=4, stride=2, padding=1)
        self.bn2 = nn.BatchNorm2d(2 * c)
        self.conv3 = nn.Conv2d(2 * c, 4 * c, kernel_size=4, stride=2, padding=1)
        self.bn3 = nn.BatchNorm2d(4 * c)
        self.res1, self.res2, self.res3, self.res4, self.res5 = (ResidualBlock(4 * c) for _ in range(5))
        self.conv4 = nn.ConvTranspose2d(4 * c, 2 * c, kernel_size=4, stride=2, padding=1, output_padding=1)
        self.bn4 = nn.BatchNorm2d(2 * c)
        self.conv5 = nn.ConvTranspose2d(2 * c, c, kernel_size=4, stride=2, padding=2, output_padding=1)
        self.bn5 = nn.BatchNorm2d(c)
        self.conv6 = nn.ConvTranspose2d(c, c, kernel_size=9, stride=1, padding=4)
        self.pos_output = nn.Conv2d(c, output_channels, kernel_size=2)
        self.cos_output = nn.Conv2d(c, output_channels, kernel_size=2)
        self.sin_output = nn.Conv2d(c, output_channels, kernel_size=2)
        self.width_output = nn.Conv2d(c, output_channels, kernel_size=2)
        # one dropout per head, as trained ("drop1"); inactive in eval mode, and without parameters
        self.dropout = nn.ModuleList(nn.Dropout(dropout) for _ in range(4))

    def forward(self, x: torch.Tensor):
        x = F.relu(self.bn1(self.conv1(x)))
        x = F.relu(self.bn2(self.conv2(x)))
        x = F.relu(self.bn3(self.conv3(x)))
        x = self.res5(self.res4(self.res3(self.res2(self.res1(x)))))
        x = F.relu(self.bn4(self.conv4(x)))
        x = F.relu(self.bn5(self.conv5(x)))
        x = self.conv6(x)
        heads = (self.pos_output, self.cos_output, self.sin_output, self.width_output)
        return tuple(head(drop(x)) for head, drop in zip(heads, self.dropout, strict=True))


def load_grconvnet(path: str | Path | None = None, device: str | torch.device = "cpu") -> GRConvNet:
    """A `GRConvNet` in eval mode with the state_dict at `path` (default: the packaged Cornell RGB-D weights).

    Raises FileNotFoundError (no file), ValueError (not loadable, not a state_dict, or not this architecture's:
    the message names the path and the mismatching keys or shapes).
    """
    path = Path(path) if path is not None else DEFAULT_WEIGHTS
    if not path.is_file():
        hint = " (the packaged weights are missing: reinstall the package)" if path == DEFAULT_WEIGHTS else ""
        raise FileNotFoundError(f"GR-ConvNet weights file not found: {path}{hint}; nothing is downloaded")
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except Exception as e:  # torch raises several types for a truncated / foreign / LFS-pointer file
        raise ValueError(f"{path}: cannot be read as a torch state_dict ({type(e).__name__}: {e})") from e
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{path}: expected a state_dict (a dict of tensors), got {type(state).__name__}")
    net = GRConvNet()
    own = net.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [f"{k}: {tuple(state[k].shape)} != {tuple(v.shape)}" for k, v in own.items()
              if k in state and state[k].shape != v.shape]
    if missing or unexpected or shapes:
        raise ValueError(
            f"{path}: not a GR-ConvNet (RGB-D, 16 channels) state_dict: {len(missing)} missing keys {missing[:4]}, "
            f"{len(unexpected)} unexpected {unexpected[:4]}, {len(shapes)} shape mismatches {shapes[:3]}"
        )
    net.load_state_dict(state, strict=True)
    return net.to(device).eval()


def normalise_depth(depth: torch.Tensor) -> torch.Tensor:
    """[B,H,W] metres -> clip(depth - mean(depth), -1, 1) per image (the original `DepthImage.normalise`)."""
    return (depth - depth.flatten(1).mean(1)[:, None, None]).clamp(-1.0, 1.0)


def normalise_rgb(rgb: torch.Tensor) -> torch.Tensor:
    """[B,H,W,3] 0..255 -> [B,3,H,W] rgb/255 minus one scalar mean per image (the original `Image.normalise`)."""
    x = rgb.float().permute(0, 3, 1, 2) / 255.0
    return x - x.flatten(1).mean(1)[:, None, None, None]


def fill_holes(depth: torch.Tensor) -> torch.Tensor:
    """[B,H,W] with 0 / non-finite pixels set to the image's farthest valid depth (the original inpaints holes;
    in our renders a hole is a ray that hit nothing, i.e. far)."""
    bad = ~torch.isfinite(depth) | (depth <= 0)
    far = torch.where(bad, torch.zeros_like(depth), depth).flatten(1).amax(1)
    return torch.where(bad, far[:, None, None].expand_as(depth), depth)


def closing_runs(mask: torch.Tensor, angle: torch.Tensor, points: torch.Tensor, max_steps: int = INPUT_SIZE // 2):
    """Where each pixel's closing line crosses the object: (centre [B,H,W,2] world xy, span [B,H,W] m, bounded
    [B,H,W] bool).

    From every pixel, step one pixel at a time along its closing direction `angle` (rad, image y up) both ways
    while `mask` [B,H,W] holds; the two last object pixels are where the pads meet the object. `centre` is their
    world midpoint (`points` [B,H,W,3]), `span` their distance plus one pixel. `bounded` is False where a run
    leaves the image or is longer than `max_steps`: that span is unknown. A pixel off the mask gets span 0 and
    its own xy.
    """
    b, h, w = mask.shape
    dev, dt = mask.device, angle.dtype
    steps = torch.arange(1, max_steps + 1, device=dev, dtype=dt)[None, :, None, None]  # [1,S,1,1]
    rows = torch.arange(h, device=dev, dtype=dt)[:, None].expand(h, w)
    cols = torch.arange(w, device=dev, dtype=dt)[None, :].expand(h, w)
    flat_mask = mask.flatten(1)
    xy = points[..., :2].flatten(1, 2)  # [B,HW,2]
    ends, bounded = [], mask.clone()
    for sign in (1.0, -1.0):
        # image y points down: the direction (cos, sin) with y up is (row -sin, col +cos)
        rr = torch.round(rows - sign * steps * torch.sin(angle)[:, None])  # [B,S,H,W]
        cc = torch.round(cols + sign * steps * torch.cos(angle)[:, None])
        inside_img = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        idx = (rr.clamp(0, h - 1) * w + cc.clamp(0, w - 1)).long()
        on = flat_mask.gather(1, idx.flatten(1)).view_as(idx) & inside_img
        n = on.long().cumprod(1).sum(1)  # [B,H,W] steps still on the object
        # the step that left the object: off the image (span unknown) or past max_steps (too long to tell)
        exit_step = n.clamp(max=max_steps - 1)[:, None]
        left_image = ~inside_img.gather(1, exit_step)[:, 0]
        bounded &= (n < max_steps) & ~left_image
        # the last object pixel: step n (0 = the pixel itself)
        last_r = torch.round(rows - sign * n * torch.sin(angle)).clamp(0, h - 1)
        last_c = torch.round(cols + sign * n * torch.cos(angle)).clamp(0, w - 1)
        end_idx = (last_r * w + last_c).long().flatten(1)
        ends.append(xy.gather(1, end_idx[..., None].expand(-1, -1, 2)).view(b, h, w, 2))
    own = points[..., :2]
    centre = torch.where(mask[..., None], (ends[0] + ends[1]) / 2, own)
    # one pixel's footprint on the table, from the neighbouring pixel's world distance
    px = (points[:, :, 1:, :2] - points[:, :, :-1, :2]).norm(dim=-1).median()
    span = torch.where(mask, (ends[0] - ends[1]).norm(dim=-1) + px, torch.zeros_like(angle))
    return centre, span, bounded


@dataclass
class GRConvNetMaps:
    """The post-processed maps of one call, in the crop's own pixel grid [B,224,224]."""

    quality: torch.Tensor  # smoothed, unmasked
    angle: torch.Tensor  # rad, closing direction in the image (y up)
    width_px: torch.Tensor  # opening in crop pixels
    mask: torch.Tensor  # bool, the pixels the grasp may be centred on: above the table, away from its edge
    object_mask: torch.Tensor  # bool, all pixels above the table (the silhouette, not eroded)
    depth: torch.Tensor  # m, the crop resampled from the input
    intrinsic: torch.Tensor  # [B,3,3] of the crop
    points: torch.Tensor  # [B,224,224,3] world points of the crop pixels
    origin: torch.Tensor  # [B,2] source (row, col) of the crop's top-left corner
    scale: torch.Tensor  # [B] source pixels per crop pixel


class GRConvNetPlanner(GraspPlanner):
    """GR-ConvNet on the overhead RGB-D image; the best pixel above the table gives centre, yaw and width.

    Args:
        weights_path: a GR-ConvNet state_dict; None = the packaged Cornell RGB-D weights.
        pixel_size: metres per network pixel on the table the crop is resampled to; None = the camera's own pixels
            (a plain 224 px crop). Default: Cornell's ~1.2 mm, so objects have the pixel size the net learned.
        centre_on_object: centre the crop on the centroid of what stands above the table (else on the image
            centre); the workspace puts objects up to 10 cm off centre, which a zoomed crop would cut off.
        sheet_rgb / object_rgb: paint the table (resp. the object) pixels this 0..255 colour before normalising:
            Cornell's objects lie on a white sheet and the reference paper rendered grey objects. None = keep the
            camera's colours (then `plan` needs `rgb`). Default: grey objects on white, which needs no RGB image —
            on 8 stand-ins x 8 seeds its argmax lifted 39/64 against 13/64 with the sim camera's colours and 28/64
            with only the table painted white (docs/grconvnet.md).
        min_height: crop pixels this far above the table are "object"; the argmax is restricted to them...
        mask_erosion: ...less this many crop pixels at the silhouette's edge: there the resampled depth blends
            object and table (a grasp centred on the edge at half height), and a closing centred on an edge misses.
        level_quantile: the TCP goes `grasp_depth` below the lower of the surface at the chosen pixel and this
            height quantile of all object pixels (the analytic planner's rule: a bottle is held by its body, not by
            its cap when the best pixel lies on the cap; on the sim's mustard bottle 3/8 lifts instead of 1/8).
            None = the pixel's surface only (the original pipeline).
        recentre: follow each pixel's closing line across the object's silhouette (`closing_runs`) and put the
            grasp on the middle of that run, with an opening of at least the run + `width_margin`; pixels whose run
            is longer than `max_opening` or leaves the crop cannot be chosen (unless no pixel fits). The net's
            peak is often 1-2 cm off the middle of what it closes on, and a pad that arrives first pushes the
            object (softball, sugar box), and its width is Cornell's rectangle length, not the object's.
        plateau: over a grey object the quality map is flat (≈ 1 almost everywhere on it), so its argmax is an
            arbitrary pixel; grasps whose quality is within `plateau` of the best are ties, won by the one whose
            (recentred) centre is nearest the silhouette's centroid (less torque in the lift, and a thin object's
            body rather than its blade). None = the plain argmax.
        grasp_depth / min_tcp_z / max_opening / table_z: as `GGCNNPlanner`.
    """

    def __init__(
        self,
        weights_path: str | Path | None = None,
        device: str = "cpu",
        pixel_size: float | None = CORNELL_PIXEL_SIZE,
        centre_on_object: bool = True,
        sheet_rgb: tuple[float, float, float] | None = (255.0, 255.0, 255.0),
        object_rgb: tuple[float, float, float] | None = (128.0, 128.0, 128.0),
        min_height: float = 0.004,
        mask_erosion: int = 3,
        level_quantile: float | None = 0.5,
        recentre: bool = True,
        plateau: float | None = 0.05,
        width_margin: float = 0.01,
        grasp_depth: float = 0.02,
        min_tcp_z: float = MIN_TCP_Z,
        max_opening: float = 0.08,
        table_z: float = 0.0,
    ):
        if pixel_size is not None and not pixel_size > 0:
            raise ValueError(f"GRConvNetPlanner: pixel_size must be > 0 m or None, got {pixel_size!r}")
        for name, col in (("sheet_rgb", sheet_rgb), ("object_rgb", object_rgb)):
            if col is not None and (len(col) != 3 or not all(0 <= float(v) <= 255 for v in col)):
                raise ValueError(f"GRConvNetPlanner: {name} must be three values in 0..255 or None, got {col!r}")
        self.device = torch.device(device)
        self.net = load_grconvnet(weights_path, self.device)
        self.pixel_size = pixel_size
        self.centre_on_object = centre_on_object
        self.sheet_rgb = None if sheet_rgb is None else tuple(float(v) for v in sheet_rgb)
        self.object_rgb = None if object_rgb is None else tuple(float(v) for v in object_rgb)
        if mask_erosion < 0:
            raise ValueError(f"GRConvNetPlanner: mask_erosion must be >= 0 px, got {mask_erosion}")
        self.min_height, self.mask_erosion = min_height, int(mask_erosion)
        if level_quantile is not None and not 0 <= level_quantile <= 1:
            raise ValueError(f"GRConvNetPlanner: level_quantile must be in [0, 1] or None, got {level_quantile}")
        self.level_quantile = level_quantile
        if plateau is not None and not 0 <= plateau <= 1:
            raise ValueError(f"GRConvNetPlanner: plateau must be in [0, 1] or None, got {plateau}")
        self.recentre, self.plateau, self.width_margin = bool(recentre), plateau, width_margin
        self.grasp_depth, self.min_tcp_z = grasp_depth, min_tcp_z
        self.max_opening, self.table_z = max_opening, table_z

    # ----------------------------------------------------------------------------------------------- crop
    def crop_window(self, depth: torch.Tensor, intrinsic: torch.Tensor, cam2world: torch.Tensor):
        """(origin [B,2] source row/col of the crop's corner, scale [B] source px per crop px) for [B,H,W] depth."""
        b, h, w = depth.shape
        pts = deproject(depth, intrinsic, cam2world)
        above = torch.isfinite(pts[..., 2]) & (depth > 0) & (pts[..., 2] > self.table_z + self.min_height)
        if self.pixel_size is None:
            scale = torch.ones(b, device=depth.device)
        else:
            # the table's distance along the optical axis: the median depth of what is not the object
            table = torch.where(above | (depth <= 0), torch.full_like(depth, float("nan")), depth)
            dist = torch.nan_to_num(torch.nanmedian(table.flatten(1), dim=1).values, nan=float(depth.max()))
            scale = self.pixel_size * intrinsic[:, 0, 0] / dist
        v, u = torch.meshgrid(
            torch.arange(h, device=depth.device) + 0.5, torch.arange(w, device=depth.device) + 0.5, indexing="ij"
        )
        wgt = above.float()
        n = wgt.flatten(1).sum(1)
        centre = torch.stack([torch.full((b,), h / 2.0), torch.full((b,), w / 2.0)], 1).to(depth.device)
        if self.centre_on_object:
            obj = torch.stack([(wgt * v).flatten(1).sum(1), (wgt * u).flatten(1).sum(1)], 1) / n.clamp(min=1)[:, None]
            centre = torch.where((n > 0)[:, None], obj, centre)
        return centre - scale[:, None] * INPUT_SIZE / 2, scale

    @staticmethod
    def _resample(img: torch.Tensor, origin: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """[B,C,H,W] -> [B,C,224,224] bilinear: crop pixel j's centre sits at source origin + scale * (j + 0.5)."""
        b, _, h, w = img.shape
        t = (torch.arange(INPUT_SIZE, device=img.device, dtype=img.dtype) + 0.5)[None] * scale[:, None]
        rows, cols = origin[:, :1] + t, origin[:, 1:] + t  # [B,224] source pixel coordinates
        gy = (2 * rows / h - 1)[:, :, None].expand(b, INPUT_SIZE, INPUT_SIZE)
        gx = (2 * cols / w - 1)[:, None, :].expand(b, INPUT_SIZE, INPUT_SIZE)
        # border padding: a crop reaching past the image edge repeats the edge (table), never invents zeros
        grid = torch.stack([gx, gy], -1)
        return F.grid_sample(img, grid, mode="bilinear", padding_mode="border", align_corners=False)

    # ----------------------------------------------------------------------------------------------- maps
    @torch.no_grad()
    def maps(self, depth, intrinsic, cam2world, rgb: torch.Tensor | None = None) -> GRConvNetMaps:
        """Run the network on the crop of [B,H,W] depth (m) and [B,H,W,3] rgb (0..255, optional, see class)."""
        dev = self.device
        depth, intrinsic, cam2world = depth.to(dev).float(), intrinsic.to(dev).float(), cam2world.to(dev).float()
        if depth.ndim != 3:
            raise ValueError(f"GRConvNetPlanner: depth must be [B,H,W] metres, got shape {tuple(depth.shape)}")
        if rgb is None and (self.sheet_rgb is None or self.object_rgb is None):
            raise ValueError(
                "GRConvNetPlanner: an RGB image is needed (rgb=[B,H,W,3]) unless both sheet_rgb and object_rgb "
                f"are set (got sheet_rgb={self.sheet_rgb}, object_rgb={self.object_rgb})"
            )
        if rgb is not None and tuple(rgb.shape) != (*depth.shape, 3):
            raise ValueError(
                f"GRConvNetPlanner: rgb must be [B,H,W,3] matching depth {tuple(depth.shape)}, got {tuple(rgb.shape)}"
            )
        depth = fill_holes(depth)
        origin, scale = self.crop_window(depth, intrinsic, cam2world)
        crop_d = self._resample(depth[:, None], origin, scale)[:, 0]
        k = crop_intrinsic(intrinsic, origin[:, 0], origin[:, 1], scale)
        pts = deproject(crop_d, k, cam2world)
        mask = pts[..., 2] > self.table_z + self.min_height
        if self.mask_erosion:
            e = self.mask_erosion
            eroded = -F.max_pool2d(-mask[:, None].float(), 2 * e + 1, stride=1, padding=e)[:, 0] > 0.5
            # a sliver thinner than the erosion keeps its raw mask rather than none
            mask_pick = torch.where(eroded.flatten(1).any(1)[:, None, None], eroded, mask)
        else:
            mask_pick = mask
        if rgb is None:
            colour = torch.zeros(*crop_d.shape, 3, device=dev)
        else:
            colour = self._resample(rgb.to(dev).float().permute(0, 3, 1, 2), origin, scale).permute(0, 2, 3, 1)
        if self.sheet_rgb is not None:
            colour = torch.where(mask[..., None], colour, torch.tensor(self.sheet_rgb, device=dev))
        if self.object_rgb is not None:
            colour = torch.where(mask[..., None], torch.tensor(self.object_rgb, device=dev), colour)
        x = torch.cat([normalise_depth(crop_d)[:, None], normalise_rgb(colour)], dim=1)
        q, angle, width_px = post_process(*self.net(x))
        return GRConvNetMaps(q, angle, width_px, mask_pick, mask, crop_d, k, pts, origin, scale)

    # ----------------------------------------------------------------------------------------------- grasps
    def plan(self, depth, intrinsic, cam2world, rgb: torch.Tensor | None = None) -> Grasp:
        """The best grasp above the table per sub-scene; `rgb` [B,H,W,3] 0..255 aligned with `depth`."""
        return self.top_k(depth, intrinsic, cam2world, k=1, rgb=rgb)[0]

    @torch.no_grad()
    def top_k(
        self,
        depth,
        intrinsic,
        cam2world,
        k: int,
        min_distance: float = 0.02,
        min_angle: float | None = None,
        rgb: torch.Tensor | None = None,
    ) -> list[Grasp]:
        """K distinct grasps per sub-scene, best first, by greedy non-maximum suppression of the quality map.

        After each peak, the pixels whose grasp centre (recentred, see the class) lies within `min_distance` m of
        its centre are suppressed — unless
        `min_angle` (rad) is given and their grasp angle differs from the peak's by at least that much, so one
        place can also yield a crossing grasp. Only pixels above the table compete (where none is, all pixels
        do). A sub-scene that runs out of peaks repeats its previous one with quality 0 (so callers always get K).
        """
        if k < 1:
            raise ValueError(f"GRConvNetPlanner.top_k: k must be >= 1, got {k}")
        if min_distance < 0:
            raise ValueError(f"GRConvNetPlanner.top_k: min_distance must be >= 0 m, got {min_distance}")
        m = self.maps(depth, intrinsic, cam2world, rgb)
        # the overhead footprint along its principal axis, for `GraspPerturbation(mode="along_axis")`
        footprint = AnalyticPlanner(
            max_opening=self.max_opening, table_z=self.table_z, min_height=self.min_height, grasp_depth=self.grasp_depth,
            min_tcp_z=self.min_tcp_z, width_margin=self.width_margin,
        ).plan(depth.to(self.device).float(), intrinsic.to(self.device).float(), cam2world.to(self.device).float()).footprint
        eligible = torch.where(m.mask.flatten(1).any(1)[:, None, None], m.mask, torch.ones_like(m.mask))
        xy, span = m.points[..., :2], None
        if self.recentre:
            xy, span, bounded = closing_runs(m.object_mask, m.angle, m.points)
            fits = eligible & bounded & (span <= self.max_opening)
            eligible = torch.where(fits.flatten(1).any(1)[:, None, None], fits, eligible)
        score = torch.where(eligible, m.quality, torch.full_like(m.quality, -math.inf))
        # distance of each pixel's grasp centre to the silhouette's centroid: the tie-break on a flat quality map
        obj = m.object_mask[..., None].float()
        centroid = (m.points[..., :2] * obj).sum((1, 2)) / obj.sum((1, 2)).clamp(min=1.0)
        to_centroid = (xy - centroid[:, None, None]).norm(dim=-1).flatten(1)
        b = torch.arange(score.shape[0], device=score.device)
        out, prev = [], None
        level = None
        if self.level_quantile is not None:
            z = torch.where(m.mask, m.points[..., 2], torch.full_like(m.quality, float("nan"))).flatten(1)
            level = torch.nan_to_num(torch.nanquantile(z, self.level_quantile, dim=1), nan=math.inf)
        for _ in range(k):
            flat = score.flatten(1)
            best = flat.argmax(1)
            exhausted = ~torch.isfinite(flat[b, best])
            if self.plateau is not None:
                tie = flat >= (flat[b, best] - self.plateau)[:, None]
                tied = torch.where(tie, to_centroid, torch.full_like(to_centroid, math.inf)).argmin(1)
                best = torch.where(exhausted, best, tied)
            r, c = best // score.shape[-1], best % score.shape[-1]
            if prev is not None:
                r, c = torch.where(exhausted, prev[0], r), torch.where(exhausted, prev[1], c)
            g = grasp_at_pixels(
                m.depth, m.intrinsic, cam2world.to(self.device).float(), m.quality, m.angle, m.width_px, r, c,
                self.grasp_depth, self.min_tcp_z, self.max_opening, self.table_z,
            )
            g.quality = torch.where(exhausted, torch.zeros_like(g.quality), g.quality)
            if span is not None:
                g.center[:, :2] = xy[b, r, c]
                g.width = torch.maximum(g.width, span[b, r, c] + self.width_margin).clamp(max=self.max_opening)
            if level is not None:
                z = torch.minimum(g.center[:, 2], level - self.grasp_depth)
                g.center[:, 2] = z.clamp(min=self.table_z + self.min_tcp_z)
            g.footprint = footprint
            out.append(g)
            near = (xy - xy[b, r, c][:, None, None]).norm(dim=-1) < min_distance
            if min_angle is not None:
                d = torch.remainder(m.angle - m.angle[b, r, c][:, None, None] + math.pi / 2, math.pi) - math.pi / 2
                near &= d.abs() < min_angle
            near[b, r, c] = True  # the peak itself never comes back, whatever min_distance is
            score = score.masked_fill(near, -math.inf)
            prev = (r, c)
        return out
