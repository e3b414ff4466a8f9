"""The DIGIT-style sensor model: pure, batched, device-agnostic torch (no simulator import).

Conventions: maps are ``[N, H, W]`` float tensors in metres, row 0 at the fingertip end of the gel, columns along
its width. ``distance`` is how far the object's surface lies in front of the undeformed gel surface along the pad
normal (``inf`` where the sensor sees nothing of it). The image frame used for normals and lights is x = column
direction, y = up the image (towards row 0), z = out of the gel towards the object.
"""

from __future__ import annotations

import logging
import math

import torch

from maniskill_tactile.tactile.config import TactileSensorConfig

# the paper's validity rule: a pad "sees" the grasp if >= 100 px are pressed in by more than 0.1 mm
VALID_DEPTH_THRESHOLD = 1e-4
VALID_MIN_PIXELS = 100
# Newton steps of approach_from_force: it converges in ~5-15 on real prints; this only guards against a bug
_MAX_NEWTON_STEPS = 200

log = logging.getLogger(__name__)


def deformation_from_distance(
    distance: torch.Tensor, force: torch.Tensor, cfg: TactileSensorConfig, groups: int = 1
) -> torch.Tensor:
    """How far the gel is pushed in, ``[N, H, W]`` metres, by the gel model ``cfg.gel_model``.

    Both models move the object rigidly towards the sensor by an approach ``delta`` and let the gel take the shape
    of whatever then lies behind its surface: ``deformation = max(delta - distance, 0)``. They differ in ``delta``:

    - ``"pressure"`` (default): the gel is an elastic (Winkler) foundation, local pressure = ``cfg.gel_stiffness``
      x local penetration, and ``delta`` is the approach at which that pressure integrates to the pad's normal
      force (``approach_from_force``). Depth *and* area of the print follow force and contact shape.
    - ``"tacto"``: TACTO's calibration, ``delta = cfg.indentation(F)`` whatever the contact's area.

    Either way ``delta`` is capped at ``cfg.max_indentation``. The rigid solver lets objects sink a little into the
    gel; that penetration is counted as part of the approach (each map is re-zeroed at its deepest point when that
    lies behind the surface), so the print keeps the object's shape instead of a flat plateau. Likewise a pad that
    feels a force touches the object, so a nearest point up to ``cfg.contact_gap`` in front of the gel (the seen
    mesh lying inside the collision geometry) is moved onto the gel surface; anything farther is not what presses
    the pad and is left where it is (the approach has to cross that gap first).

    Args:
        distance: ``[N, H, W]`` metres from the undeformed gel surface (``inf`` = nothing there).
        force: ``[N]`` normal force on the pad, newtons.
        groups: the maps are that many equal consecutive batches, each solved as its own call would solve it
            (``approach_from_force``; the sensor passes all its pads at once, one batch per pad).
    """
    if distance.dim() != 3:
        raise ValueError(f"distance must be [N, H, W], got shape {tuple(distance.shape)}")
    force = torch.as_tensor(force, dtype=distance.dtype, device=distance.device).reshape(-1)
    if force.shape[0] != distance.shape[0]:
        raise ValueError(f"force has {force.shape[0]} entries for {distance.shape[0]} distance maps")
    distance = torch.nan_to_num(distance, nan=math.inf)
    nearest = distance.flatten(1).amin(dim=1)  # [N]: < 0 where the solver let it penetrate, inf = nothing seen
    # re-zero at the nearest point when it is sunk in (< 0) or within the contact gap; else leave it
    shift = torch.where(nearest <= cfg.contact_gap, nearest, torch.zeros_like(nearest))
    distance = distance - shift[:, None, None]
    if cfg.gel_model == "tacto":
        delta = cfg.indentation(force)
    else:
        delta = approach_from_force(distance, force, cfg.gel_stiffness, cfg.pixel_size**2, cfg.max_indentation,
                                    groups)
        delta = delta * (force >= max(cfg.min_force, 1e-12))
    return (delta.to(distance.dtype)[:, None, None] - distance).clamp(min=0.0)


def approach_from_force(
    distance: torch.Tensor, force: torch.Tensor, stiffness: float, pixel_area: float, max_approach: float,
    groups: int = 1,
) -> torch.Tensor:
    """``[N]`` rigid approach ``delta`` (m) of an elastic-foundation gel carrying ``force``, exact per row.

    Solves ``stiffness * pixel_area * sum(max(delta - distance, 0)) = force`` for each row of ``distance``
    ``[N, H, W]`` (m, ``inf`` = nothing), capped at ``max_approach`` (then the print carries less than ``force``).
    Rows with no force get 0; rows with nothing nearer than the cap get the cap (which presses nothing).

    The left side ``g(delta)`` is piecewise linear, convex and increasing, so Newton's method started at the cap
    (right of the root) descends monotonically onto the root and stops *exactly* once the set of pixels in contact
    no longer changes: each step is ``delta = (V + S) / m`` with ``m`` the pixels nearer than the current delta,
    ``S`` their summed distance and ``V = force / (stiffness * pixel_area)``. It needs a handful of passes over
    the maps (a sort of the candidate pixels would be exact too, but torch's CPU sort is several times slower).
    A batch stops when no row's active set changes; ``groups`` equal consecutive batches of rows stop each on
    their own, so each gets exactly the numbers of a call of its own.
    """
    force = torch.as_tensor(force, device=distance.device).reshape(-1).to(torch.float64)
    target = force / (stiffness * pixel_area)  # [N] m: the summed penetration that carries the force
    d = distance.flatten(1)
    if d.shape[0] % groups:
        raise ValueError(f"groups={groups} does not divide the batch of {d.shape[0]} maps")
    delta = torch.full_like(target, max_approach)
    count = torch.full(target.shape, -1, dtype=torch.int64, device=target.device)
    running = torch.ones(groups, dtype=torch.bool, device=target.device)  # per group: still stepping
    for _ in range(_MAX_NEWTON_STEPS):
        # (delta - d)^+ in the maps' dtype (inf = nothing gives 0); the sums in float64
        pen = (delta.to(d.dtype)[:, None] - d).clamp_(min=0.0)
        pressed = pen.sum(dim=1, dtype=torch.float64)
        new_count = torch.count_nonzero(pen, dim=1)
        # g(delta) <= target: the root lies at or beyond delta (only possible at the cap: clipped); m = 0: no contact
        right = (new_count > 0) & (pressed > target)
        step = torch.where(right, delta - (pressed - target) / new_count.clamp(min=1), delta)
        done = (new_count == count).reshape(groups, -1).all(dim=1)
        if groups == 1:
            delta, count = step, new_count
        else:  # a group that stopped keeps its numbers
            rows = running.repeat_interleave(d.shape[0] // groups)
            delta, count = torch.where(rows, step, delta), torch.where(rows, new_count, count)
        running = running & ~done
        if not running.any():
            break
    else:  # the active set shrinks every step, so this needs more steps than any map has distinct distances
        log.warning("approach_from_force: no exact root after %d Newton steps", _MAX_NEWTON_STEPS)
    delta = torch.where(force > 0, delta, torch.zeros_like(delta))
    return delta.clamp(max=max_approach)


def max_approach(force: torch.Tensor, cfg: TactileSensorConfig) -> torch.Tensor:
    """``[N]`` upper bound (m) of the approach ``deformation_from_distance`` can solve for these forces, before the
    distance map is known: what a depth source must look at least this far for (plus ``cfg.contact_gap``)."""
    force = torch.as_tensor(force).reshape(-1)
    if cfg.gel_model == "tacto":
        return cfg.indentation(force)
    # the pressure model's approach depends on the contact's shape: only the cap bounds it
    return (force >= max(cfg.min_force, 1e-12)).to(force.dtype) * cfg.max_indentation


def deformed_pixel_count(deformation: torch.Tensor, threshold: float = VALID_DEPTH_THRESHOLD) -> torch.Tensor:
    """``[N]`` int64: pixels pressed in by more than ``threshold`` metres (the paper's validity count)."""
    return (deformation > threshold).flatten(1).sum(dim=1)


def pixel_centers(cfg: TactileSensorConfig, device=None, dtype=torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """Pixel centres in the gel plane (m): ``x [W]`` along the columns, ``y [H]`` up the image (row 0 on top)."""
    p = cfg.pixel_size
    x = (torch.arange(cfg.width, device=device, dtype=dtype) + 0.5) * p - cfg.width * p / 2
    y = cfg.height * p / 2 - (torch.arange(cfg.height, device=device, dtype=dtype) + 0.5) * p
    return x, y


def _blur_radius(sigma_px: float) -> int:
    return max(1, int(math.ceil(3 * sigma_px))) if sigma_px > 0 else 0


def _print_window(maps: torch.Tensor, margin: int) -> tuple[int, int, int, int]:
    """Rows ``r0:r1`` and columns ``c0:c1`` holding every nonzero pixel of ``[N, H, W]`` maps plus ``margin``."""
    _, h, w = maps.shape
    nz = maps != 0
    rows = nz.any(dim=2).any(dim=0).nonzero()
    cols = nz.any(dim=1).any(dim=0).nonzero()
    if len(rows) == 0:
        return 0, 0, 0, 0
    r0, r1 = max(0, int(rows[0]) - margin), min(h, int(rows[-1]) + 1 + margin)
    c0, c1 = max(0, int(cols[0]) - margin), min(w, int(cols[-1]) + 1 + margin)
    return r0, r1, c0, c1


def gaussian_blur(maps: torch.Tensor, sigma_px: float) -> torch.Tensor:
    """Separable gaussian blur of ``[N, H, W]`` maps (replicate border); identity for sigma 0.

    Written as a weighted sum of shifted slices rather than ``conv2d``: on small maps it is faster on a CPU, and
    every output pixel is the same sequence of float operations whatever the map's size, so blurring a window
    around a print gives bit-for-bit the pixels of blurring the whole image.
    """
    if sigma_px <= 0:
        return maps
    radius = _blur_radius(sigma_px)
    t = torch.arange(-radius, radius + 1, dtype=torch.float64)
    k = torch.exp(-0.5 * (t / sigma_px) ** 2)
    weights = (k / k.sum()).tolist()
    n, h, w = maps.shape
    x = torch.nn.functional.pad(maps[:, None], (radius, radius, 0, 0), mode="replicate")[:, 0]
    out = x[:, :, 0:w] * weights[0]
    for i in range(1, 2 * radius + 1):
        out.add_(x[:, :, i : i + w], alpha=weights[i])
    x = torch.nn.functional.pad(out[:, None], (0, 0, radius, radius), mode="replicate")[:, 0]
    out = x[:, 0:h] * weights[0]
    for i in range(1, 2 * radius + 1):
        out.add_(x[:, i : i + h], alpha=weights[i])
    return out


def normals_from_height(height: torch.Tensor, pixel_size: float) -> torch.Tensor:
    """Unit surface normals ``[N, H, W, 3]`` of a height map ``[N, H, W]`` (m), by central differences."""
    h = torch.nn.functional.pad(height[:, None], (1, 1, 1, 1), mode="replicate")[:, 0]
    dhdx = (h[:, 1:-1, 2:] - h[:, 1:-1, :-2]) / (2 * pixel_size)
    dhdy = (h[:, :-2, 1:-1] - h[:, 2:, 1:-1]) / (2 * pixel_size)  # rows grow downwards, y grows up
    n = torch.stack((-dhdx, -dhdy, torch.ones_like(dhdx)), dim=-1)
    return n / n.norm(dim=-1, keepdim=True)


def _lights(cfg: TactileSensorConfig, device, dtype) -> tuple[torch.Tensor, torch.Tensor]:
    dirs = torch.tensor(cfg.light_directions, device=device, dtype=dtype)  # [K, 3]
    colors = torch.tensor(cfg.light_colors, device=device, dtype=dtype)  # [K, 3]
    return dirs, colors


def _one_hot_channels(colors) -> list[int] | None:
    """For lights of pure R, G and B (one light per channel, colour 1 there, 0 elsewhere): the light of each
    channel; else None."""
    picks = [[k for k, col in enumerate(colors) if col[c] != 0.0] for c in range(3)]
    one_hot = all(sorted(col) in ([0.0, 0.0, 1.0],) for col in colors) and len(colors) == 3
    if one_hot and all(len(p) == 1 for p in picks):
        return [p[0] for p in picks]
    return None


def shade(normals: torch.Tensor, cfg: TactileSensorConfig) -> torch.Tensor:
    """Lambertian shading ``[N, H, W, 3]`` (float, ~0..1) of normals ``[N, H, W, 3]`` by the coloured lights."""
    dirs, colors = _lights(cfg, normals.device, normals.dtype)
    lambert = (normals @ dirs.T).clamp(min=0.0)  # [N, H, W, K]
    channels = _one_hot_channels(cfg.light_colors)
    if channels is not None:
        # R, G, B lights: each channel is its light's term exactly (x * 1 + 0 + 0 is x), without the product
        return lambert if channels == [0, 1, 2] else lambert[..., channels]
    return lambert @ colors


def background(cfg: TactileSensorConfig, device=None, dtype=torch.float32) -> torch.Tensor:
    """The untouched gel ``[H, W, 3]`` in 0..255: grey elastomer lit by the three point lights (cos / r^2).

    A procedural stand-in for TACTO's recorded DIGIT background frame (no images are downloaded).
    """
    x, y = pixel_centers(cfg, device, dtype)
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    img = torch.full((cfg.height, cfg.width, 3), cfg.ambient, device=device, dtype=dtype)
    lift = cfg.light_radius * math.tan(math.radians(cfg.light_elevation))
    for angle, color in zip(cfg.light_angles, cfg.light_colors, strict=True):
        lx = cfg.light_radius * math.cos(math.radians(angle))
        ly = cfg.light_radius * math.sin(math.radians(angle))
        r2 = (xx - lx) ** 2 + (yy - ly) ** 2 + lift**2
        irradiance = lift / r2**1.5
        irradiance = irradiance / irradiance.max()
        img = img + 0.35 * irradiance[..., None] * torch.tensor(color, device=device, dtype=dtype)
    return (img.clamp(0.0, 1.0) * 255.0)


def load_background(path, cfg: TactileSensorConfig, device=None, dtype=torch.float32) -> torch.Tensor:
    """A real sensor's untouched frame ``[H, W, 3]`` in 0..255 from a PNG or NPY file (``cfg.background``).

    The frame must be RGB (not OpenCV's BGR), ``[cfg.height, cfg.width, 3]`` (a PNG may carry an alpha channel,
    which is dropped), uint8 or float in 0..255; anything else raises a ``ValueError`` naming the file.
    """
    import numpy as np

    path = str(path)
    if path.lower().endswith(".npy"):
        frame = np.load(path, allow_pickle=False)
    else:
        from PIL import Image

        with Image.open(path) as im:
            frame = np.asarray(im)
    if frame.ndim == 3 and frame.shape[2] == 4 and not path.lower().endswith(".npy"):
        frame = frame[..., :3]
    if frame.shape != (cfg.height, cfg.width, 3):
        raise ValueError(f"background {path}: shape {frame.shape}, expected ({cfg.height}, {cfg.width}, 3) "
                         "(TactileSensorConfig height x width, RGB)")
    if frame.dtype == np.uint8:
        pass
    elif np.issubdtype(frame.dtype, np.floating):
        if not np.isfinite(frame).all() or frame.min() < 0 or frame.max() > 255:
            raise ValueError(f"background {path}: float values must be finite and within 0..255, got "
                             f"{frame.min()}..{frame.max()}")
    else:
        raise ValueError(f"background {path}: dtype {frame.dtype}, expected uint8 or float in 0..255")
    return torch.as_tensor(np.array(frame, copy=True), device=device).to(dtype)


def render_rgb(
    deformation: torch.Tensor,
    cfg: TactileSensorConfig,
    generator: torch.Generator | None = None,
    bg: torch.Tensor | None = None,
    noise_draws: int = 1,
) -> torch.Tensor:
    """DIGIT-like image ``[N, H, W, 3]`` uint8 of deformation maps ``[N, H, W]`` (m).

    background + gain * (shading of the pressed-in gel - shading of the flat gel) + N(0, noise_sigma) noise drawn
    from ``generator`` (on any device; the global RNG is never used). Without a generator no noise is added.
    ``noise_draws``: the noise is drawn in that many equal consecutive parts of the batch, as that many calls on
    the parts would draw it (the sensor renders all its pads in one call, each pad's sub-scenes being one part).
    """
    n, h, w = deformation.shape
    if (h, w) != (cfg.height, cfg.width):
        raise ValueError(f"deformation is {h}x{w}, config expects {cfg.height}x{cfg.width}")
    dtype = torch.float32
    if bg is None:
        bg = background(cfg, deformation.device, dtype)
    img = bg.expand(n, h, w, 3).clone()
    touched = deformation.flatten(1).amax(dim=1) > 0
    n_touched = int(touched.sum())
    if n_touched:
        # shade only the pressed sensors: untouched ones are exactly the background (the common case when open)
        every = n_touched == n  # then slices, not a gather and a scatter
        idx = slice(None) if every else touched.nonzero().squeeze(1)
        pressed = (deformation if every else deformation[idx]).to(dtype)
        # ... and only the window around the print: beyond the blur's reach plus the 1-px normal stencil the gel
        # is flat and its shading difference is zero (a typical print covers a few % of the 160 x 120 image)
        r0, r1, c0, c1 = _print_window(pressed, _blur_radius(cfg.shading_blur_px) + 2)
        height = -gaussian_blur(pressed[:, r0:r1, c0:c1], cfg.shading_blur_px)
        dirs, colors = _lights(cfg, deformation.device, dtype)
        flat = dirs[:, 2].clamp(min=0.0) @ colors  # shading of the flat gel, [3]
        normals = normals_from_height(height, cfg.pixel_size)
        diff = shade(normals, cfg) - flat
        # flat gel adds exactly nothing (not a rounding residue), so the window size cannot change the image
        diff.masked_fill_((normals[..., 2] == 1.0)[..., None], 0.0)
        img[idx, r0:r1, c0:c1] += 255.0 * cfg.shading_gain * diff
    if generator is not None and cfg.noise_sigma > 0:
        if n % noise_draws:
            raise ValueError(f"noise_draws={noise_draws} does not divide the batch of {n} maps")
        part = n // noise_draws
        for k in range(noise_draws):
            noise = torch.randn((part, h, w, 3), generator=generator, device=generator.device, dtype=dtype)
            img[k * part : (k + 1) * part] += cfg.noise_sigma * noise.to(img.device)
    return img.round_().clamp_(0, 255).to(torch.uint8)


def shear_field(deformation: torch.Tensor, tangential_force: torch.Tensor, cfg: TactileSensorConfig,
                torsion: torch.Tensor | None = None) -> torch.Tensor:
    """In-plane displacement ``[N, H, W, 2]`` float32 (m) of the gel surface under the contact's tangential force:
    what a GelSight's markers (or TacSL's shear field) show.

    Channels are the gel frame's in-plane axes (``sensor.py``'s convention): 0 = +x along the columns, 1 = +y down
    the rows; ``tangential_force`` ``[N, 2]`` (N) is the force the object applies to the gel in the same axes, and
    the surface moves along it. The force is shared over the contact in proportion to the local pressure, which
    both gel models take as proportional to the deformation, so the traction is
    ``tau = F_t * d / sum(d * A_px)`` (Pa, ``A_px`` the pixel area), and a thin elastic layer of thickness
    ``t = cfg.gel_thickness`` in simple shear moves its surface ``u = tau * t / G`` (``G = cfg.shear_modulus``).
    A flat face pressed evenly over an area ``A`` therefore gives the uniform ``F_t * t / (G * A)`` over the
    contact, and the field always integrates to ``F_t * t / G``. The layer model is local: nothing moves where the
    gel is not pressed (no blur; a real gel drags its surroundings a little, which this leaves out), and it is
    linear (no cap: a large load on a tiny contact gives a displacement a real gel would not reach before it slips).

    ``torsion`` ``[N]`` (N m) adds the field of a moment the object applies about the gel's normal (+z = x cross y,
    so a positive moment turns +x towards +y): a rigid turn of the surface about the pressure centroid ``c``, the
    traction again shared in proportion to the pressure, ``tau = M d (z x (r - c)) / sum(d |r - c|^2 A_px)``, so
    it carries exactly ``M`` about ``c`` and no net force (the field integrates to zero); a GelSight's markers show
    such a load as a swirl.

    Args:
        deformation: ``[N, H, W]`` m, as from ``deformation_from_distance``.
        tangential_force: ``[N, 2]`` N in the gel plane (gel-frame x, y).
        torsion: ``[N]`` N m about the gel's normal, or None (none).
    """
    if deformation.dim() != 3:
        raise ValueError(f"deformation must be [N, H, W], got shape {tuple(deformation.shape)}")
    n = deformation.shape[0]
    force = torch.as_tensor(tangential_force, device=deformation.device).to(torch.float64).reshape(-1, 2)
    if force.shape[0] != n:
        raise ValueError(f"tangential_force has {force.shape[0]} rows for {n} deformation maps")
    d = deformation.to(torch.float64).clamp(min=0.0)
    area = cfg.pixel_size**2
    total = d.flatten(1).sum(dim=1) * area  # [N] m^3: the pressure's integral / stiffness
    safe = torch.where(total > 0, total, torch.ones_like(total))
    # u = tau * t / G with tau = F_t * d / sum(d * A_px)
    scale = torch.where(total > 0, cfg.gel_thickness / (cfg.shear_modulus * safe), torch.zeros_like(total))
    field = d[..., None] * (scale[:, None] * force)[:, None, None, :]
    if torsion is not None:
        moment = torch.as_tensor(torsion, device=deformation.device).to(torch.float64).reshape(-1)
        if moment.shape[0] != n:
            raise ValueError(f"torsion has {moment.shape[0]} rows for {n} deformation maps")
        x, y_up = pixel_centers(cfg, dtype=torch.float64, device=deformation.device)
        y = -y_up  # the field's y runs down the rows
        w = d.flatten(1).sum(dim=1)
        safe_w = torch.where(w > 0, w, torch.ones_like(w))
        cx = (d.sum(dim=1) * x).sum(dim=1) / safe_w  # [N] the pressure centroid
        cy = (d.sum(dim=2) * y).sum(dim=1) / safe_w
        rx, ry = x[None, None, :] - cx[:, None, None], y[None, :, None] - cy[:, None, None]
        polar = (d * (rx**2 + ry**2)).flatten(1).sum(dim=1) * area  # [N] m^3 * m^2
        k = torch.where(polar > 0, moment / torch.where(polar > 0, polar, torch.ones_like(polar)),
                        torch.zeros_like(polar)) * cfg.gel_thickness / cfg.shear_modulus
        field = field + torch.stack([-ry.expand_as(d), rx.expand_as(d)], dim=-1) * (d * k[:, None, None])[..., None]
    return field.to(torch.float32)
