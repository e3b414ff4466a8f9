"""HDF5 shards: the one writer, the header check, the integrity reader and the row reader of the v1 format.

A shard holds batched datasets (one row per sample; images chunked one row per chunk), the ``attempt`` dataset and
attributes ``format_version``, ``rows`` and ``complete`` (plus, for collection shards, ``object_id``, ``scale``,
``chunk``, ``first_attempt``, ``attempts``, ``seed_base``). It is renamed into place only when fully written.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from maniskill_tactile import keys

from .files import tmp_path
from .layout import ATTEMPT, FORMAT_VERSION, rejected_path

COMPRESSION = {"gzip": dict(compression="gzip", compression_opts=4), "lzf": dict(compression="lzf"), "none": {}}


class CorruptShardError(ValueError):
    """A shard (or its metadata) with its final name that cannot be read back as a complete shard."""

    def __init__(self, path: Path, why: str):
        super().__init__(
            f"corrupt or incomplete shard {path}: {why}. Re-run with repair=true (or --repair) to set it aside "
            "and rebuild the index from the intact shards; re-running the collect command then re-collects it."
        )
        self.path, self.why = Path(path), why

    def __reduce__(self):  # a launcher (joblib, submitit, Ray) pickles a job's error back to the sweep
        return type(self), (self.path, self.why)


def _as_h5_array(v) -> np.ndarray:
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
    if compression not in COMPRESSION:
        raise ValueError(f"shard compression must be one of {sorted(COMPRESSION)}, got {compression!r}")
    tmp = tmp_path(path)
    # track_times=False, said out loud: with True, HDF5 stamps every dataset's object header with its creation
    # time and the same attempts written twice (a resumed run) give files that differ in those bytes (checked:
    # h5py 3.16 defaults to False, HDF5 itself to True)
    stamp = dict(track_times=False)
    with h5py.File(tmp, "w") as f:
        for name, value in sorted(sample.items()):
            a = _as_h5_array(value)[rows]
            if a.dtype == object:
                f.create_dataset(name, data=a, dtype=h5py.string_dtype("utf-8"), maxshape=(None,), **stamp)
            elif name in keys.IMAGE_KEYS or a.ndim >= 3:
                f.create_dataset(name, data=a, maxshape=(None, *a.shape[1:]), chunks=(1, *a.shape[1:]),
                                 **COMPRESSION[compression], **stamp)  # fmt: skip
            else:
                f.create_dataset(name, data=a, maxshape=(None, *a.shape[1:]), **stamp)
        f.create_dataset(ATTEMPT, data=np.asarray(attempts, dtype=np.int64)[rows], maxshape=(None,), **stamp)
        f.attrs.update({k: v for k, v in attrs.items() if v is not None})
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["rows"] = len(rows)
        f.attrs["complete"] = True
    os.replace(tmp, path)
    return len(rows)


def shard_datasets(path: Path) -> list[str]:
    """The names of a shard's datasets."""
    with h5py.File(path, "r") as f:
        return list(f.keys())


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
    """Open a collection shard and check it is complete; ``deep`` also reads every dataset (finds damaged chunks).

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


class ShardReader:
    """Single rows of a dataset's shards (paths relative to ``root``, as ``index.csv`` names them).

    Files are opened lazily and kept open, once per process: a forked DataLoader worker must not share its
    parent's HDF5 handles, and a pickled reader (spawned workers) arrives with none.
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self._files: dict[str, h5py.File] = {}
        self._pid: int | None = None

    def _file(self, shard: str) -> h5py.File:
        if self._pid != os.getpid():
            self._files, self._pid = {}, os.getpid()
        if shard not in self._files:
            try:
                self._files[shard] = h5py.File(self.root / shard, "r")
            except OSError as e:  # h5py does not say which file
                raise CorruptShardError(self.root / shard, f"cannot open it ({type(e).__name__}: {e})") from e
        return self._files[shard]

    def read(self, shard: str, row: int, names: Sequence[str]) -> list[np.ndarray]:
        """Datasets ``names`` at ``row`` of ``shard``; errors name the file, the row and the dataset."""
        f = self._file(shard)
        out = []
        for k in names:
            if k not in f:
                raise KeyError(f"{self.root / shard}: no dataset {k!r} (it has {sorted(f.keys())})")
            try:
                out.append(f[k][int(row)])
            except (OSError, ValueError, IndexError) as e:
                raise CorruptShardError(self.root / shard, f"row {row} of dataset {k!r}: {type(e).__name__}: {e}") \
                    from e  # fmt: skip
        return out

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files = {}

    def __getstate__(self):
        return {**self.__dict__, "_files": {}, "_pid": None}
