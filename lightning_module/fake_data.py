"""A small generated dataset in exactly the v1 layout of docs/dataset_format.md, with a learnable signal.

Tests, the CPU demo and the benchmark use it; the real collector writes the same layout. The signal (when
``signal=True``): a successful grasp has a larger, deeper tactile contact patch, a brighter side image and a
nearer object in the side depth image, so every modality carries information about the label. With
``signal=False`` the images are independent of the label (chance-level sanity checks). The pad forces of a
held grasp are 3 N higher (with signal), for the ``force`` modality.

CLI: ``python -m lightning_module.fake_data OUT_DIR --n-samples 400``: exactly 400 rows, one in six
(``--n-unknown``, default N // 6) of the held-out unknown object.
"""

from __future__ import annotations

import argparse
import logging
import numbers
from pathlib import Path

import numpy as np
import pandas as pd

from maniskill_tactile import keys
from maniskill_tactile.dataset.files import atomic_write_text, write_csv
from maniskill_tactile.dataset.index import write_index
from maniskill_tactile.dataset.layout import CARD, FORMAT_VERSION, REJECTED, object_selection_dir, shards_dir
from maniskill_tactile.dataset.shards import write_shard

log = logging.getLogger(__name__)
DEFAULT_KNOWN = ("002_master_chef_can", "005_tomato_soup_can", "008_pudding_box", "037_scissors")
DEFAULT_UNKNOWN = ("009_gelatin_box",)


def _disc(h: int, w: int, cy: float, cx: float, r: float) -> np.ndarray:
    """Indentation profile of a spherical-cap contact patch: 1 at the centre, 0 outside radius ``r`` (pixels)."""
    yy, xx = np.mgrid[0:h, 0:w]
    d2 = ((yy - cy) ** 2 + (xx - cx) ** 2) / max(r, 1e-6) ** 2
    return np.clip(1.0 - d2, 0.0, None).astype(np.float32)


def _sample(rng: np.random.Generator, label: int, obj_idx: int, side_size, tactile_size, signal: bool,
            flip: float) -> dict:
    s = float(label) if signal else float(rng.integers(0, 2))  # the feature the images encode
    if rng.random() < flip:  # images that show the other outcome: no model can be perfect
        s = 1.0 - s
    sh, sw = side_size
    th, tw = tactile_size
    # side camera: noisy table, an object blob whose colour depends on the object, brightness on the label
    base = 70 + 60 * s + rng.normal(0, 10)
    rgb = np.clip(rng.normal(base, 12, size=(sh, sw, 3)), 0, 255)
    blob = _disc(sh, sw, sh * rng.uniform(0.35, 0.65), sw * rng.uniform(0.35, 0.65), sh * rng.uniform(0.15, 0.25))
    colour = np.array([(obj_idx * 67) % 256, (obj_idx * 131 + 80) % 256, (obj_idx * 29 + 160) % 256], np.float32)
    rgb = np.where(blob[..., None] > 0, colour, rgb)
    depth = np.full((sh, sw), 0.55, np.float32) + rng.normal(0, 0.002, (sh, sw)).astype(np.float32)
    depth -= blob * (0.04 + 0.04 * s)
    out = {keys.SIDE_RGB: rgb.astype(np.uint8), keys.SIDE_DEPTH: depth.astype(np.float32)}
    for rgb_key, def_key in (
        (keys.TACTILE_LEFT_RGB, keys.TACTILE_LEFT_DEFORMATION),
        (keys.TACTILE_RIGHT_RGB, keys.TACTILE_RIGHT_DEFORMATION),
    ):
        r = th * (0.12 + 0.14 * s + rng.uniform(-0.03, 0.03))
        prof = _disc(th, tw, th * rng.uniform(0.35, 0.65), tw * rng.uniform(0.35, 0.65), r)
        deform = prof * (0.0004 + 0.0004 * s)  # metres; > 1e-4 m inside the patch, like a real >= 2 N contact
        gy, gx = np.gradient(prof)
        trgb = np.stack([120 + 300 * gx, 120 + 300 * gy, 120 + 150 * prof], -1) + rng.normal(0, 7, (th, tw, 3))
        out[rgb_key] = np.clip(trgb, 0, 255).astype(np.uint8)
        out[def_key] = deform.astype(np.float32)
    return out


def _write_shard(path: Path, rows: list[dict], meta: pd.DataFrame) -> None:
    """One shard of generated images and ``meta`` rows, through the format's own writer."""
    n = len(rows)
    sample = {key: np.stack([r[key] for r in rows]) for key in keys.IMAGE_KEYS}
    sample.update({
        keys.PAD_FORCE: np.asarray(meta["pad_force"].tolist(), np.float32),
        keys.HOLD_FORCE: meta["hold_force"].to_numpy(np.float32),
        keys.GRIPPER_WIDTH: meta["gripper_width"].to_numpy(np.float32),
        keys.GRASP: np.asarray(meta["grasp"].tolist(), np.float32),
        keys.GRASP_LEVER: meta["grasp_lever"].to_numpy(np.float32),
        keys.OBJECT_POSE: np.asarray(meta["object_pose"].tolist(), np.float32),
        keys.OBJECT_ID: np.asarray(meta["object_id"].tolist(), dtype=object),
        keys.MESH_SOURCE: np.asarray(["proxy"] * n, dtype=object),
        keys.SCALE: meta["scale"].to_numpy(np.float32),
        keys.SEED: meta["seed"].to_numpy(np.int64),
        keys.LABEL: meta["label"].to_numpy(np.uint8),
    })  # fmt: skip
    write_shard(path, sample, np.arange(n), np.arange(n), {"source": "lightning_module.fake_data"}, "gzip")


def make_fake_dataset(
    root: str | Path,
    n_samples: int = 120,
    object_ids: tuple[str, ...] = DEFAULT_KNOWN,
    unknown_ids: tuple[str, ...] = DEFAULT_UNKNOWN,
    n_unknown: int | None = None,
    side_size: tuple[int, int] = (64, 64),
    tactile_size: tuple[int, int] = (160, 120),
    rows_per_shard: int = 50,
    seed: int = 0,
    signal: bool = True,
    flip: float = 0.1,
) -> Path:
    """Write ``n_samples`` known-object samples (+ ``n_unknown``, default n_samples // 5, of ``unknown_ids``) to
    ``root`` in the v1 layout: ``shards/w00-XXXXX.h5``, ``index.csv``, ``rejected.csv``, ``README.md``,
    ``selection/``. Each object gets its own success rate (0.3-0.8) so stratification by object+label matters;
    a fraction ``flip`` of the samples show the other label's features (the best accuracy is ~1 - flip).
    Returns ``root``."""
    n_unknown = n_samples // 5 if n_unknown is None else n_unknown
    if isinstance(n_samples, bool) or not isinstance(n_samples, numbers.Integral) or n_samples < 1:
        raise ValueError(f"n_samples={n_samples!r}: expected an integer >= 1 (the known-object rows)")
    if isinstance(n_unknown, bool) or not isinstance(n_unknown, numbers.Integral) or n_unknown < 0:
        raise ValueError(f"n_unknown={n_unknown!r}: expected an integer >= 0")
    root = Path(root)
    shards_dir(root).mkdir(parents=True, exist_ok=True)
    object_selection_dir(root).mkdir(exist_ok=True)
    rng = np.random.default_rng(seed)
    all_ids = list(object_ids) + list(unknown_ids)
    rates = {o: 0.3 + 0.5 * (i % 5) / 4 for i, o in enumerate(all_ids)}
    objs = [object_ids[i % len(object_ids)] for i in range(n_samples)]
    if unknown_ids:
        objs += [unknown_ids[i % len(unknown_ids)] for i in range(n_unknown)]
    meta = pd.DataFrame({"object_id": objs})
    meta["split"] = ["known" if o in object_ids else "unknown" for o in objs]
    meta["label"] = [int(rng.random() < rates[o]) for o in objs]
    meta["scale"] = 0.8
    meta["seed"] = seed * 1_000_003 + np.arange(len(meta))
    # a held grasp is squeezed 3 N harder (with signal): the force modality has something to learn
    meta["pad_force"] = [list(rng.uniform(2.0, 6.0, 2) + 3.0 * y * signal) for y in meta["label"]]
    meta["hold_force"] = [float(np.mean(f)) for f in meta["pad_force"]]  # the command the pads settled at
    meta["gripper_width"] = rng.uniform(0.02, 0.07, len(meta)).astype(np.float32)
    meta["grasp"] = [[*rng.uniform(-0.1, 0.1, 2), 0.03, rng.uniform(-np.pi, np.pi), 0.05, 1.0] for _ in objs]
    meta["object_pose"] = [[*rng.uniform(-0.1, 0.1, 2), 0.03, 1.0, 0.0, 0.0, 0.0] for _ in objs]
    # the object's distance from the closing axis (`Grasp.lever`), with the pose standing in for its visible centroid
    meta["grasp_lever"] = [abs((o[0] - g[0]) * np.sin(g[3]) - (o[1] - g[1]) * np.cos(g[3]))
                           for g, o in zip(meta["grasp"], meta["object_pose"], strict=True)]
    meta = meta.sample(frac=1.0, random_state=seed).reset_index(drop=True)  # interleave objects across shards
    index_rows = []
    for start in range(0, len(meta), rows_per_shard):
        part = meta.iloc[start : start + rows_per_shard]
        shard = f"shards/w00-{start // rows_per_shard:05d}.h5"
        rows = [
            _sample(rng, int(r.label), all_ids.index(r.object_id), side_size, tactile_size, signal, flip)
            for r in part.itertuples()
        ]
        _write_shard(root / shard, rows, part)
        for j, r in enumerate(part.itertuples()):
            index_rows.append(dict(sample_id=start + j, object_id=r.object_id, scale=r.scale, label=r.label,
                                   shard=shard, row=j, seed=r.seed, split=r.split))
    write_index(root, index_rows)
    rejected = [dict(object_id=o, scale=0.8, seed=-1 - i, reason=keys.REJECT_REASONS[i % len(keys.REJECT_REASONS)])
                for i, o in enumerate(all_ids)]  # fmt: skip
    write_csv(root / REJECTED, rejected, ("object_id", "scale", "seed", "reason"))
    atomic_write_text(object_selection_dir(root) / "scales.yaml", "".join(f"{o}: 0.8\n" for o in all_ids))
    atomic_write_text(root / CARD,
        f"# Fake grasp-stability dataset (format v{FORMAT_VERSION})\n\nGenerated by "
        f"`lightning_module.fake_data.make_fake_dataset` (seed={seed}, signal={signal}, flip={flip}); "
        f"{n_samples} known + "
        f"{n_unknown} unknown samples; side {side_size}, tactile {tactile_size}. Not simulated data.\n"
    )
    log.info("fake dataset: %d samples in %s", len(meta), root)
    return root


def split_rows(n_rows: int, n_unknown: int | None = None) -> tuple[int, int]:
    """(known, unknown) rows of a dataset of exactly ``n_rows``: ``n_unknown`` of the unknown objects (default
    ``n_rows // 6``, the library's one unknown row per five known), the rest known. ValueError when impossible:
    training needs at least one known-object row."""
    if n_rows < 1:
        raise ValueError(f"--n-samples {n_rows}: a dataset needs at least 1 row")
    n_unknown = n_rows // 6 if n_unknown is None else n_unknown
    if not 0 <= n_unknown < n_rows:
        raise ValueError(f"--n-unknown {n_unknown} with --n-samples {n_rows}: expected 0 <= n-unknown < n-samples "
                         "(at least one known-object row: training and its folds draw from those)")
    return n_rows - n_unknown, n_unknown


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m lightning_module.fake_data", description=__doc__.splitlines()[0])
    p.add_argument("root", type=Path)
    p.add_argument("--n-samples", type=int, default=400, help="rows in all, known and unknown objects (default 400)")
    p.add_argument("--n-unknown", type=int, default=None,
                   help="of those, rows of the held-out unknown object (default n-samples // 6)")
    p.add_argument("--side-size", type=int, nargs=2, default=(64, 64), metavar=("H", "W"))
    p.add_argument("--tactile-size", type=int, nargs=2, default=(160, 120), metavar=("H", "W"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-signal", action="store_true")
    a = p.parse_args(argv)
    try:
        known, unknown = split_rows(a.n_samples, a.n_unknown)
    except ValueError as e:
        p.error(str(e))
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    make_fake_dataset(a.root, known, n_unknown=unknown, side_size=tuple(a.side_size),
                      tactile_size=tuple(a.tactile_size), seed=a.seed, signal=not a.no_signal)


if __name__ == "__main__":
    main()
