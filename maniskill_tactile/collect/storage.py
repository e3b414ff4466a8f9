"""HDF5 shards (one per work unit), attempt-metadata CSVs, and their integrity checks.

Layout and attributes follow ``docs/dataset_format.md``. Every file is written under a temporary name and moved
into place with ``os.replace``, so a file with its final name is always whole: a killed worker leaves at most a
``*.tmp`` that the next run overwrites.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from maniskill_tactile import keys

FORMAT_VERSION = 1
ATTEMPT = "attempt"  # [N] int64 shard dataset: the attempt's index within its (object, scale) sequence

# metadata columns of an attempt (selection CSVs, rejected sidecars, rejected.csv)
ATTEMPT_COLUMNS = (
    "object_id", "scale", "attempt", "seed", "reason", "label", "pad_force_left", "pad_force_right",
    "grasp_x", "grasp_y", "grasp_z", "grasp_yaw", "grasp_width", "grasp_quality", "gripper_width",
)  # fmt: skip


class CorruptShardError(ValueError):
    """A shard (or its metadata) with its final name that cannot be read back as a complete shard."""

    def __init__(self, path: Path, why: str):
        super().__init__(
            f"corrupt or incomplete shard {path}: {why}. Re-run with repair=true (or --repair) to set it aside "
            "and rebuild the index from the intact shards; re-running the collect command then re-collects it."
        )
        self.path = Path(path)


def atomic_write_text(path: Path, text: str) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def attempt_rows(
    result,
    object_id: str,
    scale: float,
    attempts: Sequence[int],
    seeds: Sequence[int],
    which: np.ndarray | None = None,
) -> list[dict]:
    """Metadata rows (no images) of the attempts of an episode result; ``which`` selects positions."""
    s = result.sample
    idx = range(len(seeds)) if which is None else np.flatnonzero(which)
    force = s.get(keys.PAD_FORCE)
    grasp = s.get(keys.GRASP)
    width = s.get(keys.GRIPPER_WIDTH)
    rows = []
    for i in idx:
        r = dict.fromkeys(ATTEMPT_COLUMNS, "")
        r.update(object_id=object_id, scale=f"{scale:.4f}", attempt=int(attempts[i]), seed=int(seeds[i]))
        r.update(reason=result.reject_reason[i] or "", label=int(bool(result.label[i])))
        if force is not None:
            r.update(pad_force_left=f"{float(force[i][0]):.5g}", pad_force_right=f"{float(force[i][1]):.5g}")
        if grasp is not None:
            for name, v in zip(("x", "y", "z", "yaw", "width", "quality"), grasp[i], strict=False):
                r[f"grasp_{name}"] = f"{float(v):.6g}"
        if width is not None:
            r["gripper_width"] = f"{float(width[i]):.6g}"
        rows.append(r)
    return rows


def write_csv(path: Path, rows: Iterable[dict], columns: Sequence[str] = ATTEMPT_COLUMNS) -> None:
    """Write a CSV atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _as_h5_array(name: str, v) -> np.ndarray:
    a = np.asarray(v)
    if a.dtype.kind in "UOS":
        return np.asarray(
            [x.decode() if isinstance(x, bytes) else str(x) for x in a.reshape(-1)], dtype=object
        )
    return a


def write_shard(
    path: Path,
    sample: dict[str, np.ndarray],
    rows: np.ndarray,
    attempts: Sequence[int],
    attrs: dict,
    compression: str = "lzf",
) -> int:
    """Write the attempts at positions ``rows`` of a batched ``sample`` as one shard; returns the row count.

    Images are chunked one row per chunk (a DataLoader reads single rows) and compressed; strings are UTF-8
    variable-length. The file is renamed into place only after it is fully written and flagged complete.
    """
    path = Path(path)
    rows = np.asarray(rows, dtype=np.int64)
    tmp = path.with_name(path.name + ".tmp")
    comp = {"gzip": dict(compression="gzip", compression_opts=4), "lzf": dict(compression="lzf"), "none": {}}
    if compression not in comp:
        raise ValueError(f"shard compression must be one of {sorted(comp)}, got {compression!r}")
    with h5py.File(tmp, "w") as f:
        for name, value in sorted(sample.items()):
            a = _as_h5_array(name, value)[rows]
            if a.dtype == object:
                f.create_dataset(name, data=a, dtype=h5py.string_dtype("utf-8"), maxshape=(None,))
            elif name in keys.IMAGE_KEYS or a.ndim >= 3:
                f.create_dataset(
                    name, data=a, maxshape=(None, *a.shape[1:]), chunks=(1, *a.shape[1:]), **comp[compression]
                )
            else:
                f.create_dataset(name, data=a, maxshape=(None, *a.shape[1:]))
        f.create_dataset(ATTEMPT, data=np.asarray(attempts, dtype=np.int64)[rows], maxshape=(None,))
        f.attrs.update({k: v for k, v in attrs.items() if v is not None})
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["rows"] = len(rows)
        f.attrs["complete"] = True
    os.replace(tmp, path)
    return len(rows)


@dataclass
class ShardInfo:
    """What the index needs from a shard: its attributes and the small per-row datasets (no images)."""

    path: Path
    object_id: str
    scale: float
    chunk: int
    first_attempt: int
    attempts: int  # attempts run in this work unit (kept + rejected)
    rows: int
    seed_base: int
    label: np.ndarray
    seed: np.ndarray
    attempt: np.ndarray


def read_shard_info(path: Path, deep: bool = False) -> ShardInfo:
    """Open a shard and check it is complete; ``deep`` also reads every dataset (finds damaged chunks).

    Raises :class:`CorruptShardError` naming the file when it cannot be read or is incomplete.
    """
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            a = f.attrs
            if not bool(a.get("complete", False)):
                raise CorruptShardError(path, 'attr "complete" is missing or false')
            if int(a.get("format_version", -1)) != FORMAT_VERSION:
                raise CorruptShardError(path, f"format_version {a.get('format_version')} != {FORMAT_VERSION}")
            n = int(a["rows"])
            for name, d in f.items():
                if d.shape[0] != n:
                    raise CorruptShardError(path, f"dataset {name!r} has {d.shape[0]} rows, attr rows = {n}")
                if deep:
                    for i in range(0, n, 64):
                        d[i : i + 64]
            for name in (keys.LABEL, keys.SEED, ATTEMPT):
                if name not in f:
                    raise CorruptShardError(path, f"dataset {name!r} is missing")
            return ShardInfo(
                path=path,
                object_id=str(a["object_id"]),
                scale=float(a["scale"]),
                chunk=int(a["chunk"]),
                first_attempt=int(a["first_attempt"]),
                attempts=int(a["attempts"]),
                rows=n,
                seed_base=int(a.get("seed_base", 0)),
                label=f[keys.LABEL][:].astype(np.int64),
                seed=f[keys.SEED][:].astype(np.int64),
                attempt=f[ATTEMPT][:].astype(np.int64),
            )
    except CorruptShardError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError) as e:
        raise CorruptShardError(path, f"{type(e).__name__}: {e}") from e


def rejected_path(shard: Path) -> Path:
    """The rejected-attempts metadata sidecar of a shard."""
    return shard.with_name(shard.name.removesuffix(".h5") + ".rejected.csv")


def shard_done(path: Path) -> ShardInfo | None:
    """The shard's info when it and its rejected sidecar exist and are complete, None when not yet written."""
    path = Path(path)
    if not path.exists():
        return None
    info = read_shard_info(path)
    if not rejected_path(path).exists():
        # the sidecar is written before the shard, so this is damage, not an interruption
        raise CorruptShardError(path, f"its rejected-attempts file {rejected_path(path).name} is missing")
    return info


def set_aside(path: Path) -> Path:
    """Rename a damaged shard to ``*.corrupt`` (kept for inspection; a re-run of collect re-collects it)."""
    path = Path(path)
    dest = path.with_name(path.name + ".corrupt")
    os.replace(path, dest)
    side = rejected_path(path)
    if side.exists():
        os.replace(side, side.with_name(side.name + ".corrupt"))
    return dest
