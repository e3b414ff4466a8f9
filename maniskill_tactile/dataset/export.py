"""Export a v1 dataset for the wider ecosystem: ``python -m maniskill_tactile.dataset.export DIR --format hf OUT``.

- ``--format hf``: a Hugging Face `datasets` dataset written with ``Dataset.save_to_disk(OUT)`` (read it with
  ``datasets.load_from_disk(OUT)``): one row per ``index.csv`` row, in the index's order. The index columns come
  first (``label`` a ``ClassLabel`` failure/success), then every shard dataset the index does not already hold:
  uint8 ``[H, W, 3]`` images (side and tactile RGB) as ``Image`` features (PNG, lossless); float ``[H, W]`` maps
  (side depth, tactile deformation, metres) as ``Array2D`` float32, bit-exact (a 16-bit PNG would need a scale per
  key and round the sub-millimetre deformations the labels' filters are about); vectors (pad forces, grasp, pose)
  as fixed-length lists; scalars and strings as values. A dataset missing from old shards (HOLD_FORCE,
  GRASP_LEVER) is None in their rows.
- ``--format parquet``: one parquet file OUT, the index with the per-sample metadata (the same columns without
  images and maps), for pandas (``pd.read_parquet``).

The dataset is validated first (`index.read_index`); an existing non-empty OUT is refused unless ``--overwrite``.
``datasets`` / ``pyarrow`` are the optional extra ``export``.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from .index import read_index

log = logging.getLogger(__name__)

FORMATS = ("hf", "parquet")
INSTALL = 'pip install "maniskill-tactile[export]"'
LABEL_NAMES = ("failure", "success")  # keys.LABEL: 1 = the object rose >= 80 % of the lift


class ExportError(ValueError):
    """An export that cannot be written (OUT in the way, a shard dataset of a shape no feature holds)."""


def _shard_columns(root: Path, index: pd.DataFrame) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Per-row (shape, dtype) of every shard dataset the index does not hold, over all shards (old shards lack
    some); h5py strings as dtype object."""
    cols: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    for shard in index["shard"].astype(str).unique():
        with h5py.File(root / shard, "r") as f:
            for name, d in f.items():
                if name not in index.columns:  # label, seed, object_id, scale: the index's (validated equal)
                    kind = np.dtype(object) if h5py.check_string_dtype(d.dtype) else d.dtype
                    cols.setdefault(name, (tuple(d.shape[1:]), kind))
    return dict(sorted(cols.items()))


def _groups(index: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """The index's rows per shard, shards in order of first appearance: each shard is read once."""
    return [(str(s), g) for s, g in index.groupby(index["shard"].astype(str), sort=False)]


def _records(root: Path, index: pd.DataFrame, names: tuple[str, ...], progress: bool) -> Iterator[dict]:
    """One dict per index row (shard by shard, see `_groups`): the index's values (NaN -> None) and the shard's."""
    groups = _groups(index)
    for shard, g in tqdm(groups, desc="export", unit="shard", disable=not progress):
        with h5py.File(root / shard, "r") as f:
            data = {n: (f[n].asstr()[()] if h5py.check_string_dtype(f[n].dtype) else f[n][()]) for n in names
                    if n in f}  # fmt: skip
        rows = g["row"].astype(int).to_numpy()
        for rec, r in zip(g.astype(object).where(g.notna(), None).to_dict("records"), rows, strict=True):
            yield {**rec, **{n: (data[n][r] if n in data else None) for n in names}}


def _generate(root: str, index: pd.DataFrame, names: tuple[str, ...], progress: bool) -> Iterator[dict]:
    yield from _records(Path(root), index, names, progress)  # module level: datasets hashes the generator


def _kind(dtype) -> str:
    """A ``datasets.Value`` type: strings (pandas str or object, h5py UTF-8) "string", numbers their dtype name."""
    return "string" if pd.api.types.is_string_dtype(dtype) else str(dtype)


def _features(datasets, index: pd.DataFrame, cols: dict):
    """The ``datasets.Features`` of the export (see the module docstring)."""
    f = {}
    for name, dtype in index.dtypes.items():
        kind = _kind(dtype)
        f[name] = datasets.ClassLabel(names=list(LABEL_NAMES)) if name == "label" else datasets.Value(kind)
    for name, (shape, dtype) in cols.items():
        kind = _kind(dtype)
        if len(shape) == 3 and shape[2] == 3 and dtype == np.uint8:
            f[name] = datasets.Image()
        elif len(shape) == 2:
            f[name] = datasets.Array2D(shape=shape, dtype=kind)
        elif len(shape) == 1:
            f[name] = datasets.List(datasets.Value(kind), length=shape[0])
        elif not shape:
            f[name] = datasets.Value(kind)
        else:
            raise ExportError(f"shard dataset {name!r} has rows of shape {shape} ({dtype}): no feature type for it")
    return datasets.Features(f)


def _check_out(root: Path, out: Path, overwrite: bool) -> None:
    if root.resolve() == out.resolve() or out.resolve() in root.resolve().parents:
        raise ExportError(f"OUT {out} is (or holds) the dataset {root}: export to another path")
    if out.exists() and (out.is_file() or any(out.iterdir())) and not overwrite:
        raise ExportError(f"OUT {out} exists and is not empty: pass --overwrite (overwrite=True) to replace it")


def _replace(tmp: Path, out: Path) -> None:
    """Put a finished export in place: an old OUT goes only once the new one is complete."""
    if out.is_dir():
        shutil.rmtree(out)
    elif out.exists():
        out.unlink()
    tmp.rename(out)


def export(root: str | Path, out: str | Path, format: str = "hf", overwrite: bool = False,
           progress: bool = True) -> Path:  # fmt: skip
    """Export the dataset ``root`` to ``out`` as ``format`` ("hf" | "parquet", see the module docstring); returns
    ``out``. Raises `DatasetError` / FileNotFoundError for a folder that is not a valid dataset, `ExportError`
    when ``out`` is in the way, ImportError naming the ``export`` extra when ``datasets`` / ``pyarrow`` is missing."""
    root, out = Path(root), Path(out)
    if format not in FORMATS:
        raise ExportError(f"format={format!r}: expected one of {FORMATS}")
    _check_out(root, out, overwrite)
    index = read_index(root)
    cols = _shard_columns(root, index)
    out.parent.mkdir(parents=True, exist_ok=True)
    # written beside OUT, then renamed: a failed export leaves an old OUT as it was, and the rename stays on one disk
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.name}.") as tmp:
        new = Path(tmp) / "out"
        if format == "parquet":
            _parquet(root, index, {n: c for n, c in cols.items() if len(c[0]) <= 1}, new, progress)
        else:
            _hf(root, index, cols, Path(tmp), new, progress)
        _replace(new, out)
    log.info("exported %d samples of %s (%d shards) as %s to %s", len(index), root, index["shard"].nunique(), format,
             out)  # fmt: skip
    return out


def _order(index: pd.DataFrame) -> np.ndarray | None:
    """Positions that put shard-by-shard rows back in index order (None: they are in it already; an index written
    by the collection keeps each shard's rows together). ``index`` has a RangeIndex."""
    done = np.concatenate([g.index.to_numpy() for _, g in _groups(index)])
    return None if (np.diff(done) > 0).all() else np.argsort(done)


def _hf(root: Path, index: pd.DataFrame, cols: dict, tmp: Path, new: Path, progress: bool) -> None:
    try:
        import datasets
    except ImportError as e:
        raise ImportError(f"--format hf needs the Hugging Face `datasets` package: {INSTALL}") from e
    index = index.reset_index(drop=True)
    quiet = datasets.are_progress_bars_disabled()
    datasets.disable_progress_bars()  # one bar over shards while generating; datasets would add its own
    try:
        ds = datasets.Dataset.from_generator(
            _generate, features=_features(datasets, index, cols), cache_dir=str(tmp / "cache"),
            # a tuple: datasets splits list-valued gen_kwargs into shards, each generating the others' rows again
            gen_kwargs=dict(root=str(root), index=index, names=tuple(cols), progress=progress),
        )  # fmt: skip
        order = _order(index)
        if order is not None:
            ds = ds.select(order)
        if progress and not quiet:
            datasets.enable_progress_bars()  # save_to_disk's bar: the second long step, the write
        ds.save_to_disk(str(new))
    finally:
        (datasets.disable_progress_bars if quiet else datasets.enable_progress_bars)()


def _parquet(root: Path, index: pd.DataFrame, cols: dict, new: Path, progress: bool) -> None:
    try:
        import pyarrow  # noqa: F401  (pandas' parquet engine)
    except ImportError as e:
        raise ImportError(f"--format parquet needs pyarrow: {INSTALL}") from e
    index = index.reset_index(drop=True)
    df = pd.DataFrame(list(_records(root, index, tuple(cols), progress)), columns=[*index.columns, *cols])
    order = _order(index)
    df = df if order is None else df.iloc[order].reset_index(drop=True)
    df = df.astype(index.dtypes.to_dict())  # the records went through object: the index's own dtypes again
    df.to_parquet(new, index=False)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m maniskill_tactile.dataset.export", description=__doc__.split("\n")[0])
    p.add_argument("root", type=Path, help="dataset folder (v1 layout)")
    p.add_argument("out", type=Path, help="hf: a folder for save_to_disk; parquet: a file")
    p.add_argument("--format", choices=FORMATS, required=True, help="hf: a datasets dataset; parquet: the index "
                   "with per-sample metadata")  # fmt: skip
    p.add_argument("--overwrite", action="store_true", help="replace an existing OUT")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        export(args.root, args.out, args.format, args.overwrite, not args.no_progress)
    except (ValueError, FileNotFoundError, ImportError) as e:  # DatasetError and ExportError are ValueErrors
        log.error("error: %s", e)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
