"""Check a whole v1 dataset before anything trusts it: ``python -m maniskill_tactile.dataset.validate DIR``.

Training (`lightning_module.data`), the merge and repair read the index through
`maniskill_tactile.dataset.index.read_index`, which runs :func:`validate_dataset`. It checks

- ``index.csv``: columns, ``sample_id`` unique integers, ``label`` in {0, 1}, ``row`` a non-empty integer >= 0,
  ``shard`` non-empty, ``split`` known/unknown, no (shard, row) pair named twice (a duplicate would put one sample
  in the training and the test split of every fold), ``object_id`` listed in ``selection/scales.yaml`` (with the
  same scale) where the dataset has one;
- every shard the index names (not only the first): readable, complete, this format version, the row in range,
  the shard's own ``label`` / ``seed`` (not in a candidate index, whose seed is the episode) / ``object_id`` at that
  row equal to the index's, and the same datasets
  with the same per-row shape and dtype as the other shards (`OPTIONAL_KEYS` may be missing from old shards);
  ``required`` datasets (e.g. those a model reads) present; ``deep`` reads every dataset fully (damaged chunks).

Problems are collected (each naming the file and, where there is one, the row) and raised together as
:class:`DatasetError`.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import yaml

from maniskill_tactile import keys

from .layout import ATTEMPT, FORMAT_VERSION, index_path, object_selection_dir

log = logging.getLogger(__name__)

# shards written before these existed lack them (docs/dataset_format.md)
OPTIONAL_KEYS = frozenset({keys.HOLD_FORCE, keys.GRASP_LEVER, keys.HOLD_ROTATION_DEG, keys.HOLD_SLIP_MM,
                           keys.LABEL_STABLE, keys.NEED_FORCE, keys.GRASP_ALONG, keys.GRASP_HALF_LENGTH,
                           keys.GRASP_SPREAD, keys.PROBE_PAD_FORCE, keys.PROBE_TACTILE_LEFT_RGB,
                           keys.PROBE_TACTILE_RIGHT_RGB, keys.PROBE_TACTILE_LEFT_DEFORMATION,
                           keys.PROBE_TACTILE_RIGHT_DEFORMATION, keys.PROBE_TACTILE_LEFT_SHEAR,
                           keys.PROBE_TACTILE_RIGHT_SHEAR})
MAX_LISTED = 20  # problems spelled out in the error message; the count covers all


class DatasetError(ValueError):
    """A dataset that fails validation; ``problems`` lists every finding (file, row, what is wrong)."""

    def __init__(self, root: Path, problems: list[str]):
        shown = "\n  ".join(problems[:MAX_LISTED])
        more = f"\n  ... and {len(problems) - MAX_LISTED} more" if len(problems) > MAX_LISTED else ""
        super().__init__(f"dataset {root} failed validation ({len(problems)} problems):\n  {shown}{more}")
        self.root, self.problems = Path(root), problems

    def __reduce__(self):  # a launcher (joblib, submitit, Ray) pickles a job's error back to the sweep
        return type(self), (self.root, self.problems)


@dataclass
class ShardSummary:
    """What validation learnt of one shard: its rows and per-dataset (row shape, dtype)."""

    rows: int
    datasets: dict[str, tuple[tuple[int, ...], str]] = field(default_factory=dict)


def shard_signature(path: Path, deep: bool = False) -> tuple[ShardSummary | None, list[str], dict]:
    """(summary, problems, small per-row datasets label/seed/object_id) of one shard; never raises for damage."""
    small: dict[str, np.ndarray] = {}
    try:
        with h5py.File(path, "r") as f:
            a = f.attrs
            if int(a.get("format_version", -1)) != FORMAT_VERSION or not bool(a.get("complete", False)):
                return None, [f"{path}: expected attrs format_version={FORMAT_VERSION} and complete=True, got "
                              f"format_version={a.get('format_version')} complete={a.get('complete')}"], small
            n = int(a["rows"])
            out = ShardSummary(n)
            problems = []
            for name, d in f.items():
                if not isinstance(d, h5py.Dataset):
                    continue
                out.datasets[name] = (tuple(d.shape[1:]), str(d.dtype))
                if d.shape[0] != n:
                    problems.append(f"{path}: dataset {name!r} has {d.shape[0]} rows, attr rows = {n}")
                if deep:
                    for i in range(0, d.shape[0], 64):
                        d[i : i + 64]
            for name in (keys.LABEL, keys.SEED, keys.OBJECT_ID):
                if name in f:
                    v = f[name][:]
                    small[name] = np.asarray([x.decode() if isinstance(x, bytes) else x for x in v]) \
                        if v.dtype == object else v  # fmt: skip
            return out, problems, small
    except (OSError, KeyError, ValueError, RuntimeError) as e:
        return None, [f"{path}: unreadable HDF5 shard ({type(e).__name__}: {e})"], small


def _index_problems(path: Path, index: pd.DataFrame) -> list[str]:
    problems = []
    missing = [c for c in keys.INDEX_COLUMNS if c not in index.columns]
    if missing:
        return [f"{path}: missing columns {missing}; expected {list(keys.INDEX_COLUMNS)}"]

    def bad_rows(mask: pd.Series, what: str, column: str) -> None:
        for i in np.flatnonzero(mask.to_numpy())[:MAX_LISTED]:
            v = index[column].iloc[i]
            v = v.item() if isinstance(v, np.generic) else v  # 2, not np.int64(2)
            problems.append(f"{path} line {i + 2}: {column}={v!r}, expected {what}")
        if mask.sum() > MAX_LISTED:
            problems.append(f"{path}: {int(mask.sum())} rows in all with a bad {column}")

    def as_int_column(column: str) -> pd.Series:
        num = pd.to_numeric(index[column], errors="coerce")
        return num.where(num.notna() & (num == num.round()))

    label = as_int_column("label")
    bad_rows(label.isna() | ~label.isin([0, 1]), "0 or 1", "label")
    row = as_int_column("row")
    bad_rows(row.isna() | (row < 0), "an integer >= 0 (a row of its shard)", "row")
    sid = as_int_column("sample_id")
    bad_rows(sid.isna(), "an integer", "sample_id")
    dup = sid.notna() & sid.duplicated(keep=False)
    bad_rows(dup, "a sample_id no other row has", "sample_id")
    bad_rows(index["shard"].isna() | (index["shard"].astype(str).str.strip() == ""), "a shard path", "shard")
    bad_rows(index["object_id"].isna() | (index["object_id"].astype(str).str.strip() == ""), "an object id",
             "object_id")  # fmt: skip
    bad_rows(~index["split"].isin(["known", "unknown"]), "'known' or 'unknown'", "split")
    pair = index["shard"].astype(str) + "#" + row.astype(str)
    twice = row.notna() & pair.duplicated(keep=False)
    for (shard, r), lines in index[twice].groupby([index["shard"], row]).groups.items():
        at = ", ".join(str(int(i) + 2) for i in list(lines)[:5])
        problems.append(f"{path} lines {at}: shard {shard} row {int(r)} is named {len(lines)} times (one sample "
                        "would be in the training and the test split)")  # fmt: skip
    return problems


def _object_problems(root: Path, index: pd.DataFrame) -> list[str]:
    """Object ids (and scales) against the dataset's ``selection/scales.yaml`` where it has one."""
    scales_file = object_selection_dir(root) / "scales.yaml"
    if not scales_file.is_file():
        return []
    try:
        scales = yaml.safe_load(scales_file.read_text()) or {}
    except yaml.YAMLError as e:
        return [f"{scales_file}: unreadable YAML ({e})"]
    problems = []
    for obj, rows in index.groupby(index["object_id"].astype(str)):
        if obj not in scales:
            problems.append(f"{index_path(root)}: object_id {obj!r} ({len(rows)} rows, first at line "
                            f"{rows.index[0] + 2}) is not an object of {scales_file} {sorted(scales)}")  # fmt: skip
            continue
        off = rows[(pd.to_numeric(rows["scale"], errors="coerce") - float(scales[obj])).abs() > 1e-4]
        if len(off):
            problems.append(f"{index_path(root)} line {off.index[0] + 2}: {obj} has scale {off['scale'].iloc[0]}, "
                            f"{scales_file} says {scales[obj]}")  # fmt: skip
    return problems


def validate_shards(root: Path, shards: Sequence[str], required: Sequence[str] = (), deep: bool = False,
                    rows: dict[str, pd.DataFrame] | None = None) -> tuple[list[str], dict[str, ShardSummary]]:
    """(problems, summaries) of ``shards`` (paths relative to ``root``): each readable and complete, the same
    datasets with the same row shapes as the others, ``required`` present, and (``rows``: index rows per shard)
    the rows in range and agreeing with the shard's label / seed / object_id."""
    problems: list[str] = []
    sums: dict[str, ShardSummary] = {}
    for shard in shards:
        path = root / shard
        if not path.is_file():
            problems.append(f"{path}: named by {index_path(root).name} but does not exist")
            continue
        summary, found, small = shard_signature(path, deep)
        problems += found
        if summary is None:
            continue
        sums[shard] = summary
        if rows is None or shard not in rows:
            continue
        mine = rows[shard]
        r = pd.to_numeric(mine["row"], errors="coerce")
        out_of_range = mine[(r < 0) | (r >= summary.rows)]
        for i, rr in zip(out_of_range.index[:MAX_LISTED], out_of_range["row"][:MAX_LISTED], strict=True):
            problems.append(f"{index_path(root)} line {i + 2}: row {rr} of {path}, which has rows "
                            f"0..{summary.rows - 1}")  # fmt: skip
        ok = mine[(r >= 0) & (r < summary.rows) & r.notna() & (r == r.round())]
        for col, name in (("label", keys.LABEL), ("seed", keys.SEED), ("object_id", keys.OBJECT_ID)):
            # a grasp-selection candidate index (column "candidate") uses seed as the episode's group id
            if name not in small or ok.empty or (col == "seed" and "candidate" in mine.columns):
                continue
            theirs = small[name][ok["row"].astype(int).to_numpy()]
            want = ok[col].astype(str).to_numpy() if col == "object_id" else \
                pd.to_numeric(ok[col], errors="coerce").to_numpy()  # fmt: skip
            have = theirs.astype(str) if col == "object_id" else theirs.astype(np.float64)
            for i in np.flatnonzero(have != want)[:5]:
                problems.append(f"{index_path(root)} line {ok.index[i] + 2}: {col}={want[i]} but {path} row "
                                f"{int(ok['row'].iloc[i])} has {name}={have[i]}")  # fmt: skip
    problems += signature_problems(root, sums, required)
    return problems, sums


def deviant_shards(sums: dict[str, ShardSummary], required: Sequence[str] = ()) -> dict[str, list[str]]:
    """{shard: why} for shards whose datasets differ from the rest: a missing dataset others have
    (`OPTIONAL_KEYS` aside), a ``required`` one missing, a per-row shape or dtype other than the most common."""
    out: dict[str, list[str]] = {}
    count = Counter(k for s in sums.values() for k in s.datasets)
    common = {k: Counter(s.datasets[k] for s in sums.values() if k in s.datasets).most_common(1)[0][0]
              for k in count}  # fmt: skip
    for shard, s in sums.items():
        why = [f"dataset {k!r} is missing (needed: {sorted(required)})" for k in sorted(set(required) - set(s.datasets))]
        why += [f"dataset {k!r} is missing ({count[k]} of {len(sums)} shards have it)"
                for k in sorted(set(count) - set(s.datasets) - set(required) - OPTIONAL_KEYS - {ATTEMPT})]
        why += [f"dataset {k!r} rows are {sig[0]} {sig[1]}, the other shards' {common[k][0]} {common[k][1]}"
                for k, sig in s.datasets.items() if sig != common[k]]  # fmt: skip
        if why:
            out[shard] = why
    return out


def signature_problems(root: Path, sums: dict[str, ShardSummary], required: Sequence[str] = ()) -> list[str]:
    """`deviant_shards` as problem lines naming each file."""
    return [f"{root / shard}: {w}" for shard, why in deviant_shards(sums, required).items() for w in why]


def load_index(root: str | Path) -> tuple[pd.DataFrame, list[str]]:
    """``index.csv`` of ``root`` read as a DataFrame, with the problems of the index alone (columns, labels, rows,
    ids, splits, duplicated pairs); FileNotFoundError / `DatasetError` when it cannot be read at all."""
    root = Path(root)
    path = index_path(root)
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: expected a dataset folder in the v1 layout "
                                "(docs/dataset_format.md); run the collection (or stage=merge) first")  # fmt: skip
    try:
        index = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as e:
        raise DatasetError(root, [f"{path}: not a readable CSV ({e})"]) from e
    return index, _index_problems(path, index)


def validate_dataset(root: str | Path, required: Sequence[str] = (), deep: bool = False) -> pd.DataFrame:
    """The validated ``index.csv`` of ``root`` (see the module docstring); `DatasetError` lists every problem.
    `maniskill_tactile.dataset.index.read_index` is the entry point (this with ``check_shards=True``)."""
    root = Path(root)
    path = index_path(root)
    index, problems = load_index(root)
    if problems and any("missing columns" in p for p in problems):
        raise DatasetError(root, problems)
    if index.empty:
        problems.append(f"{path}: no samples")
    problems += _object_problems(root, index)
    by_shard = {str(s): g for s, g in index.groupby(index["shard"].astype(str))}
    found, _ = validate_shards(root, sorted(by_shard), required, deep, by_shard)
    problems += found
    if problems:
        raise DatasetError(root, problems)
    return index


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m maniskill_tactile.dataset.validate", description=__doc__.split("\n")[0])
    p.add_argument("root", type=Path, help="dataset folder (v1 layout)")
    p.add_argument("--deep", action="store_true", help="read every dataset of every shard fully")
    p.add_argument("--require", nargs="*", default=[], help="datasets every shard must hold, e.g. side_rgb")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        index = validate_dataset(args.root, args.require, args.deep)
    except (DatasetError, FileNotFoundError) as e:
        log.error("%s", e)
        return 1
    log.info("%s: OK - %d samples in %d shards, %d objects, labels %s", args.root, len(index),
             index["shard"].nunique(), index["object_id"].nunique(),
             dict(sorted(Counter(index["label"].astype(int)).items())))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
