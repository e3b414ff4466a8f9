"""``index.csv``: the one reader (validated against its shards) and writer of a dataset's sample index."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from maniskill_tactile import keys

from .files import write_csv
from .layout import index_path
from .validate import DatasetError, load_index, validate_dataset


def read_index(
    root: str | Path, check_shards: bool = True, required: Sequence[str] = (), deep: bool = False
) -> pd.DataFrame:
    """The one reader of a dataset's ``index.csv``: a DataFrame (columns keys.INDEX_COLUMNS, plus e.g.
    ``candidate``/``reason`` of a candidate dataset), validated -- the index alone (columns, labels, rows, ids,
    splits, duplicated (shard, row) pairs) and, with ``check_shards``, every shard it names against it
    (`validate.validate_dataset`: ``required`` datasets present, ``deep`` reads every chunk). `DatasetError`
    lists every problem, each naming its file and line."""
    if check_shards:
        return validate_dataset(root, required, deep)
    index, problems = load_index(root)
    if problems:
        raise DatasetError(Path(root), problems)
    return index


def write_index(root: str | Path, rows: Iterable[dict], columns: Sequence[str] = keys.INDEX_COLUMNS) -> Path:
    """Write ``index.csv`` atomically (the last file a collection writes); returns its path."""
    path = index_path(root)
    write_csv(path, rows, columns)
    return path


def with_label(root: str | Path, index: pd.DataFrame, label: str = "lift") -> pd.DataFrame:
    """``index`` (from `read_index`) with its ``label`` column the one a run trains on: ``"lift"`` keeps index.csv's
    (keys.LABEL, the paper's); ``"stable"`` puts in each row's pose-stable label, keys.LABEL_STABLE of its shard
    (the index's ``label_lift`` column keeps the lift label). A shard without it (collected before the pose-stable
    label existed) is a ValueError naming the shards."""
    if label not in keys.LABELS:
        raise ValueError(f"label must be one of {keys.LABELS}, got {label!r}")
    if label == "lift":
        return index
    root, name = Path(root), keys.LABEL_KEYS[label]
    out = index.copy()
    values = np.zeros(len(out), dtype=np.int64)
    lacking = []
    for shard, rows in out.groupby(out["shard"].astype(str)).indices.items():
        with h5py.File(root / shard, "r") as f:
            if name not in f:
                lacking.append(shard)
                continue
            values[rows] = f[name][:][out["row"].iloc[rows].astype(int).to_numpy()]
    if lacking:
        raise ValueError(f"label={label!r} reads dataset {name!r} of every shard, but {len(lacking)} of "
                         f"{out['shard'].nunique()} shards of {root} lack it (collected before the pose-stable label "
                         f"existed), e.g. {lacking[:3]}: use label=lift, or collect the dataset again")
    out["label_lift"] = out["label"]
    out["label"] = values
    return out


def objects_by_split(index: pd.DataFrame) -> tuple[dict[str, list[str]], dict[str, float]]:
    """({split: [object ids, sorted]}, {object id: scale}) of an index."""
    rows = index[["object_id", "scale", "split"]].drop_duplicates("object_id").sort_values("object_id")
    splits: dict[str, list[str]] = {}
    for r in rows.itertuples():
        splits.setdefault(str(r.split), []).append(str(r.object_id))
    return splits, {str(r.object_id): float(r.scale) for r in rows.itertuples()}
