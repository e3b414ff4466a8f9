"""``python -m lightning_module.report <runs>``: the paper's tables and figure from an ablation run.

Reads every ``metrics.json`` under the given folders (one per training run, schema in docs/training.md) and writes
into ``--out`` (default ``<first runs folder>/report``):

- ``report.md``: Table I (accuracy mean ± std per modality set at the largest N), Table II (per-object accuracy of
  the three best sets), Table III (unknown objects per modality set), a confusion summary and, when present, the
  grasp-selection table — each beside the paper's numbers, marked as the paper's, and Tables I–III beside their
  baselines (per-object majority, mass rule, always-majority; ``lightning_module.baselines``) with intervals that
  resample whole objects, a within-object AUROC and the distinct samples beside the model evaluations; where the
  runs' dataset is at hand, also the force rules (Coulomb rule, per-object force threshold, lever rule), fitted per
  fold on the rows the model trained on and scored on its label, each set's gain over the best rule with the same
  information, and a within-(object, force-bin) AUROC;
- ``table1.csv``, ``table2.csv``, ``table3.csv``, ``baselines.csv``, ``confusion.csv``;
- ``accuracy_vs_n.png``: accuracy against training-set size, mean ± std bands over folds;
- ``samples.png``: a Fig. 1-style sample grid when ``--dataset`` is given.
"""

from __future__ import annotations

import argparse
import functools
import json
import logging
import math
from collections import defaultdict
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import yaml
from matplotlib.figure import Figure

from maniskill_tactile import keys
from maniskill_tactile.dataset.card import collection_config
from maniskill_tactile.dataset.index import read_index
from maniskill_tactile.dataset.layout import index_path
from maniskill_tactile.dataset.viewer import render_grid
from maniskill_tactile.grasp_selection.results import (
    episode_details,
    gain_interval,
    gentle_summary,
    margin_sweep,
    pool,
    replay,
    replayable,
    rule_of,
)
from maniskill_tactile.grasp_selection.rule import also_chooses
from maniskill_tactile.objects.catalog import CATALOG
from maniskill_tactile.objects.user import parse_user_object

from .baselines import (
    FORCE_RULES,
    USES,
    USES_UNSEEN,
    best_rule,
    check_counts,
    fit_mass_rule,
    force_bins,
    force_rule_correctness,
    object_names,
    rule_correctness,
    summarize,
)
from .folds import budget_indices

log = logging.getLogger(__name__)

BASELINE_LABELS = {
    "object_majority": "per-object majority",
    "always_majority": "always-majority",
    "mass_rule": "mass rule",
    "coulomb": "Coulomb rule",
    "force_threshold": "per-object force threshold",
    "lever_rule": "lever rule",
}
LABEL_KEYS = keys.LABEL_KEYS
"""The train config's ``data.label`` -> the dataset key of the label a run trained on."""
N_BOOT = 2000  # bootstrap replicates of every interval; seeded (BOOT_SEED), so a report is reproducible
BOOT_SEED = 0

# Chumbley et al., CRV 2022 — Table I (known objects, 10,000 samples) and Table III (unknown objects, average).
PAPER_LABELS = {
    "vision": "V",
    "depth": "D",
    "touch_left": "T(L)",
    "touch_both": "T(B)",
    "vision_depth": "V+D",
    "vision_touch_left": "V+T(L)",
    "vision_touch_both": "V+T(B)",
    "depth_touch_both": "D+T(B)",
    "vision_depth_touch_both": "V+D+T(B)",
    "touch_left_force": "T(L)+F",  # not in the paper: one sensor plus the pad forces (its closing suggestion)
    "force": "F",
    "vision_force": "V+F",  # not in the paper: what the friction law needs, which object and how hard it is held
    "vision_hold": "V+H",  # not in the paper: as V+F with the commanded hold force instead of the measured pad forces
    "vision_touch_left_force": "V+T(L)+F",  # not in the paper: what touch adds to V+F
    # not in the paper: the lift probe's readings (after a ~1 cm lift; EpisodeConfig.probe_height), S = shear field
    "probe_force": "F@probe",
    "probe_touch_left_force": "T(L)+F@probe",
    "probe_touch_left_shear_force": "T(L)+S+F@probe",
    "vision_probe_force": "V+F@probe",
    "vision_probe_touch_left_shear_force": "V+T(L)+S+F@probe",
}
PAPER_TABLE1 = {  # accuracy % mean, std
    "vision_depth_touch_both": (82.7, 0.6),
    "vision_touch_left": (81.9, 1.5),
    "vision_touch_both": (81.6, 0.1),
    "vision": (81.5, 0.8),
    "vision_depth": (80.8, 0.4),
    "depth_touch_both": (80.8, 1.2),
    "depth": (80.0, 2.1),
    "touch_both": (78.9, 1.2),
    "touch_left": (76.0, 1.5),
}
PAPER_TABLE3 = {
    "vision_depth_touch_both": 58.0,
    "vision_touch_left": 53.9,
    "vision_touch_both": 58.5,
    "vision": 51.1,
    "vision_depth": 48.5,
    "depth_touch_both": 61.3,
    "depth": 51.6,
    "touch_both": 60.9,
    "touch_left": 60.3,
}


def load_runs(folders: list[Path]) -> list[dict]:
    """All metrics.json under ``folders``; a file that does not parse or lacks a field is an error naming it."""
    runs = []
    for folder in folders:
        if not folder.exists():
            raise FileNotFoundError(f"runs folder not found: {folder}")
        for path in sorted(folder.rglob("metrics.json")):
            try:
                m = json.loads(path.read_text())
            except json.JSONDecodeError as e:
                raise ValueError(f"{path}: not valid JSON ({e})") from e
            for field in ("modality", "n_samples", "fold", "test"):
                if field not in m:
                    raise ValueError(f"{path}: missing field '{field}' (expected the schema of docs/training.md)")
            m["_path"] = str(path)
            runs.append(m)
    if not runs:
        raise FileNotFoundError(f"no metrics.json found under {', '.join(map(str, folders))}")
    return runs


def _mean_std(values: list[float]) -> tuple[float, float]:
    vals = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not vals:
        return float("nan"), float("nan")
    mean = sum(vals) / len(vals)
    std = (sum((v - mean) ** 2 for v in vals) / (len(vals) - 1)) ** 0.5 if len(vals) > 1 else 0.0
    return mean, std


def missing(v) -> bool:
    """No value: None or NaN (a CSV's empty cell)."""
    return v is None or (isinstance(v, float) and math.isnan(v))


def fmt_pct(mean: float | None, std: float | None = None) -> str:
    """A share as a percentage with one decimal ("84.2", or "84.2 ± 2.8" with a std); "–" when there is none."""
    if missing(mean):
        return "–"
    return f"{100 * mean:.1f}" if missing(std) else f"{100 * mean:.1f} ± {100 * std:.1f}"


def _at_largest_n(runs: list[dict]) -> dict[str, list[dict]]:
    """{modality: the runs at the largest N that modality set was run with}."""
    by_mod = defaultdict(list)
    for r in runs:
        by_mod[r["modality"]].append(r)
    out = {}
    for mod, rs in by_mod.items():
        n_max = max(r["n_samples"] for r in rs)
        out[mod] = [r for r in rs if r["n_samples"] == n_max]
    return out


def _predictions(run: dict) -> pd.DataFrame | None:
    """The run's ``predictions.csv`` (beside its metrics.json), read once; None when the run has none."""
    if "_pred" not in run:
        path = Path(run["_path"]).parent / "predictions.csv"
        pred = None
        if path.is_file():
            pred = pd.read_csv(path)
            missing = sorted({"sample_id", "object_id", "label", "prob", "split"} - set(pred.columns))
            if missing:
                raise ValueError(f"{path}: missing columns {missing} (expected the schema of docs/training.md)")
        run["_pred"] = pred
    return run["_pred"]


def declared_label(run: dict) -> str | None:
    """The dataset key of the label the run trained on, as its metrics.json (``label``) or its Hydra config
    (``.hydra/config.yaml``: ``data.label``, "lift" | "stable") names it; None when neither does (older runs)."""
    value = run.get("label")
    config = Path(run["_path"]).parent / ".hydra" / "config.yaml"
    if value is None and config.is_file():
        try:
            value = ((yaml.safe_load(config.read_text()) or {}).get("data") or {}).get("label")
        except yaml.YAMLError as e:
            log.warning("%s: not read (%s)", config, e)
    if value is None or "${" in str(value):  # an interpolation this reader cannot resolve
        return None
    return LABEL_KEYS.get(str(value), str(value))


def _shard_column(f: h5py.File, key: str, rows: np.ndarray) -> np.ndarray | None:
    return f[key][:][rows] if key in f else None


@functools.lru_cache(maxsize=8)
def _dataset_rows(root: str, label_key: str, stamp: float) -> pd.DataFrame:
    index = read_index(root, check_shards=False)
    n = len(index)
    cols = {c: np.full(n, np.nan) for c in ("label", "pad_force", "hold_force", "lever", "need_force")}
    for shard, pos in index.groupby("shard").indices.items():
        rows = index["row"].to_numpy()[pos]
        with h5py.File(Path(root) / shard, "r") as f:
            for col, key in (("hold_force", keys.HOLD_FORCE), ("lever", keys.GRASP_LEVER),
                             ("need_force", keys.NEED_FORCE), ("label", label_key)):
                v = _shard_column(f, key, rows) if col != "label" or label_key not in index.columns else None
                if v is not None:
                    cols[col][pos] = v
            pad = _shard_column(f, keys.PAD_FORCE, rows)
            if pad is not None:
                cols["pad_force"][pos] = np.min(pad, axis=1)
    if label_key in index.columns:
        cols["label"] = index[label_key].to_numpy(dtype=np.float64)
    keep = [c for c in ("sample_id", "object_id", "split", "seed", "candidate") if c in index.columns]
    out = index[keep].assign(**cols)
    out["object_id"] = object_names(out["object_id"])
    need = out["need_force"].to_numpy() if np.isfinite(out["need_force"]).all() and (out["need_force"] > 0).all() \
        else None  # fmt: skip
    hold = out["hold_force"].to_numpy()
    out["force_bin"] = force_bins(out["object_id"], hold, need) if np.isfinite(hold).all() else -1
    return out


def dataset_rows(root, label_key: str = keys.LABEL) -> pd.DataFrame:
    """Every row of a dataset in index.csv order: sample_id, object_id, split, seed (and candidate), ``label`` =
    the dataset's ``label_key`` (the index column, or the shards' dataset), pad_force (the weaker pad's, N),
    hold_force (N), lever (m, `keys.GRASP_LEVER`), need_force (N) — NaN where the shards lack one — and
    force_bin (`baselines.force_bins` of the hold force: in multiples of need_force where every row has one, else
    the object's quartiles). Read once per dataset and label (cached on index.csv's modification time)."""
    path = index_path(root)
    return _dataset_rows(str(root), label_key, path.stat().st_mtime)


def fold_rows(run: dict) -> tuple[pd.DataFrame, pd.DataFrame] | None:
    """(the run's dataset rows indexed by sample_id, with the label it trained on; the rows it trained on —
    training and validation, the rows of ``train_counts``), or None (the force rules are left out, with a warning
    saying why). The training rows are metrics.json ``train_sample_ids`` where it has them; else the run's budget
    (`folds.budget_indices` of its ``n_samples`` and ``split_seed``) less its test rows, checked against its
    ``train_counts``. The label is the one the run names (`declared_label`), else the dataset's label whose values
    match the run's predictions: the baselines are scored on the label the model was."""
    if "_fold_rows" in run:
        return run["_fold_rows"]
    run["_fold_rows"] = None
    pred, where = _predictions(run), run["_path"]
    if pred is None or not run.get("dataset") or "train_counts" not in run:
        return None
    root = Path(run["dataset"])
    if not index_path(root).is_file():
        log.warning("%s: force rules left out: its dataset %s is not on this machine", where, root)
        return None
    declared = declared_label(run)
    why = []
    for key in [declared] if declared else [keys.LABEL, LABEL_KEYS["stable"]]:
        table = dataset_rows(root, key).set_index("sample_id")
        if not set(pred["sample_id"]) <= set(table.index):
            log.warning("%s: force rules left out: predictions.csv names samples %s has not", where, root)
            return None
        if not (table.loc[pred["sample_id"], "label"].to_numpy() == pred["label"].to_numpy()).all():
            why.append(f"{key}: its values differ from predictions.csv's labels")
            continue
        train = _training_rows(run, table, pred)
        counts = {o: (int((g == 0).sum()), int((g == 1).sum())) for o, g in train["label"].groupby(train["object_id"])}
        if counts != check_counts(run["train_counts"], f"{where}: train_counts"):
            why.append(f"{key}: the training rows rebuilt from it do not give its train_counts")
            continue
        run["_fold_rows"] = (table, train)
        return run["_fold_rows"]
    log.warning("%s: force rules left out: no label of %s fits the run (%s)", where, root, "; ".join(why))
    return None


def _training_rows(run: dict, table: pd.DataFrame, pred: pd.DataFrame) -> pd.DataFrame:
    """The rows the run trained on (training + validation): its ``train_sample_ids``, else its budget less its
    test rows (the budget is drawn stratified by the label ``table`` holds, as the trainer draws it)."""
    if "train_sample_ids" in run:
        return table.loc[run["train_sample_ids"]].reset_index()
    known = table[table["split"] == "known"].reset_index()
    n = int(run["n_samples"])
    budget = known.iloc[budget_indices(known["object_id"], known["label"].astype(int),
                                       n if n < len(known) else None, int(run.get("split_seed") or 0))]
    return budget[~budget["sample_id"].isin(set(pred.loc[pred["split"] == "known", "sample_id"]))]


def uses_force(run: dict) -> bool:
    """Whether the run's model reads a force (the `force` or `hold` modality)."""
    mods = run.get("modalities") or [run["modality"]]
    return any(m in (keys.FORCE_MODALITY, keys.HOLD_MODALITY) or m.endswith(("_force", "_hold")) for m in mods)


def user_masses(object_ids, runs: list[dict]) -> dict[str, float]:
    """{object_id: kg} of the user objects (``objects.user``) among ``object_ids``, from the ``objects.custom``
    entries of the collection config of the datasets the runs trained on (metrics.json ``dataset``): an entry's
    ``mass_kg``, or density x volume where its mesh is at hand."""
    ids, out = set(object_ids), {}
    for root in sorted({str(r["dataset"]) for r in runs if r.get("dataset")}):
        try:
            config = collection_config(root) or {}
        except (OSError, ValueError):
            continue
        objects = config.get("objects") if isinstance(config.get("objects"), dict) else {}
        for i, entry in enumerate(objects.get("custom") or []):
            if not isinstance(entry, dict) or entry.get("id") not in ids - set(out):
                continue
            try:
                obj = parse_user_object(entry, f"{root}: the collection config", i, check_files=False)
                out[obj.id] = obj.mass_kg if obj.mass_kg is not None else obj.spec().mass_kg
            except (ValueError, FileNotFoundError) as e:  # a density whose mesh is not on this machine
                log.warning("no mass for user object %s: %s", entry.get("id"), e)
    return out


def object_masses(object_ids, runs: list[dict] = ()) -> dict[str, float] | None:
    """{object_id: mass in kg}: the catalog mass, or a user object's (`user_masses`); None (the mass rule is left
    out) when an object has neither."""
    ids = set(map(str, object_ids))
    masses = {o: CATALOG[o].mass_kg for o in ids if o in CATALOG}
    masses.update(user_masses(ids - set(masses), list(runs)))
    missing = sorted(ids - set(masses))
    if missing:
        log.warning("mass rule left out: objects %s are neither in the catalog nor user objects of the datasets' "
                    "collection configs", missing)
        return None
    return masses


def evaluations(at: list[dict], split: str) -> pd.DataFrame | None:
    """One row per (run, evaluated sample of ``split``: "known" | "unknown") with the model's and — when every
    run has ``train_counts`` — each baseline's 0/1 correctness (``baselines.rule_correctness``), the run named in
    ``run``. None when a run has no predictions.csv or no rows of that split."""
    preds = [_predictions(r) for r in at]
    if any(p is None or not (p["split"] == split).any() for p in preds):
        return None
    with_counts = all("train_counts" in r for r in at)
    mass = None
    if with_counts:
        ids = {o for p in preds for o in p["object_id"]} | {o for r in at for o in r["train_counts"]}
        mass = object_masses(ids, at)
    frames = []
    folds = [fold_rows(r) for r in at] if with_counts and mass is not None else [None]
    for r, p in zip(at, preds, strict=True):
        rows = p[p["split"] == split].assign(run=r["_path"], fold=r["fold"])
        rows = rule_correctness(rows, r.get("train_counts") if with_counts else None, mass,
                                where=f"{r['_path']}: train_counts")
        if all(f is not None for f in folds):  # every run's training rows at hand: the force rules too
            table, train = r["_fold_rows"]
            test = table.loc[rows["sample_id"]].reset_index()
            correct, fitted = force_rule_correctness(train, test, mass)
            r.setdefault("_fitted", {})[split] = fitted
            rows = rows.assign(**{f"correct_{k}": v for k, v in correct.items()})
            if (test["force_bin"] >= 0).all():  # every row has a hold force
                rows["force_bin"] = test["force_bin"].to_numpy()
        frames.append(rows)
    out = pd.concat(frames, ignore_index=True)
    return out.drop(columns=[c for c in out.columns if c.startswith("correct_") and out[c].isna().any()])


def _stats(at: list[dict], split: str) -> dict | None:
    rows = evaluations(at, split)
    return None if rows is None else summarize(rows, n_boot=N_BOOT, seed=BOOT_SEED)


def _stat_columns(stats: dict | None, reference: str, force: bool = False) -> dict:
    """The object-level columns Tables I and III add to a modality set's row (NaN without predictions): the
    interval, the difference to ``reference``, each force rule's accuracy, and the gain over the best non-learned
    rule with the same information (``rival``: the best force rule for a set that reads a force, else
    ``reference``) with its object-resampled interval."""
    nan = float("nan")
    force_cols = {f"{r}_acc": nan for r in FORCE_RULES}
    rival_cols = dict(rival="", rival_acc=nan, minus_rival=nan, minus_rival_lo=nan, minus_rival_hi=nan)
    if stats is None:
        return dict(ci_lo=nan, ci_hi=nan, within_auroc=nan, within_pairs=0, within_bin_auroc=nan, within_bin_cells=0,
                    n_distinct=nan, n_evaluations=nan,
                    **{f"{reference}_acc": nan, f"minus_{reference}": nan, f"minus_{reference}_lo": nan,
                       f"minus_{reference}_hi": nan}, **force_cols, **rival_cols)
    model = stats["rules"]["model"]
    minus = stats["minus"].get(reference, {"diff": nan, "ci": (nan, nan)})
    ref_acc = stats["rules"].get(reference, {"fold_mean": nan})["fold_mean"]
    force_cols = {f"{r}_acc": stats["rules"][r]["fold_mean"] if r in stats["rules"] else nan for r in FORCE_RULES}
    rival = best_rule(stats, FORCE_RULES if force else (reference,))
    if rival is not None:
        rival_cols = dict(rival=rival, rival_acc=stats["rules"][rival]["fold_mean"],
                          minus_rival=stats["minus"][rival]["diff"], minus_rival_lo=stats["minus"][rival]["ci"][0],
                          minus_rival_hi=stats["minus"][rival]["ci"][1])
    wa, wb = stats["within_auroc"], stats.get("within_bin_auroc") or {"mean": None, "cells": 0}
    return dict(ci_lo=model["ci"][0], ci_hi=model["ci"][1],
                within_auroc=nan if wa["mean"] is None else wa["mean"], within_pairs=wa["pairs"],
                within_bin_auroc=nan if wb["mean"] is None else wb["mean"], within_bin_cells=wb["cells"],
                n_distinct=stats["n_samples"], n_evaluations=stats["n_evaluations"],
                **{f"{reference}_acc": ref_acc, f"minus_{reference}": minus["diff"],
                   f"minus_{reference}_lo": minus["ci"][0], f"minus_{reference}_hi": minus["ci"][1]},
                **force_cols, **rival_cols)


def table1(runs: list[dict]) -> pd.DataFrame:
    """Accuracy per modality set at the largest N each set was run with (mean ± std over folds), with the
    object-bootstrap interval of the pooled test accuracy, the difference to the per-object majority, the
    within-object AUROC and the sample counts (NaN where the runs have no predictions.csv / train_counts)."""
    rows = []
    for mod, at in _at_largest_n(runs).items():
        n_max = at[0]["n_samples"]
        acc = _mean_std([r["test"]["acc"] for r in at])
        bacc = _mean_std([r["test"].get("balanced_acc") for r in at])
        auroc = _mean_std([r["test"].get("auroc") for r in at])
        paper = PAPER_TABLE1.get(mod, (float("nan"), float("nan")))
        rows.append(dict(modality=mod, label=PAPER_LABELS.get(mod, mod), n_samples=n_max, folds=len(at),
                         acc_mean=acc[0], acc_std=acc[1], balanced_acc_mean=bacc[0], auroc_mean=auroc[0],
                         **_stat_columns(_stats(at, "known"), "object_majority", uses_force(at[0])),
                         paper_acc_mean=paper[0] / 100, paper_acc_std=paper[1] / 100))
    return pd.DataFrame(rows).sort_values("acc_mean", ascending=False, ignore_index=True)


def _fits(fits: dict) -> str:
    """One line of what a rule fitted on each fold ({fold: description}): once when every fold fitted the same."""
    if len(set(fits.values())) == 1:
        return f"every fold: {next(iter(fits.values()))}"
    return "; ".join(f"fold {f}: {d}" for f, d in sorted(fits.items()))


def baselines_table(runs: list[dict], modality: str, split: str) -> pd.DataFrame:
    """The baselines on the rows ``modality``'s runs were evaluated on (every set at one N and split seed has the
    same folds, so the same baselines): accuracy mean ± std over folds, object-bootstrap interval, what each rule
    knows of a row (``uses``) and per fold what it fitted."""
    at = _at_largest_n(runs).get(modality, [])
    rows = evaluations(at, split) if at else None
    cols = ["split", "rule", "label", "n_samples", "folds", "acc_mean", "acc_std", "ci_lo", "ci_hi", "fitted", "uses"]
    if rows is None:
        return pd.DataFrame(columns=cols)
    stats = summarize(rows, n_boot=N_BOOT, seed=BOOT_SEED)
    first = ("object_majority",) if split == "known" else ("always_majority",)
    out = []
    for rule in (*first, "mass_rule", *FORCE_RULES):
        if rule not in stats["rules"]:
            continue
        v = stats["rules"][rule]
        fitted = ""
        if rule == "mass_rule":
            mass = object_masses({o for r in at for o in r["train_counts"]}, at)
            fitted = _fits({r["fold"]: fit_mass_rule(r["train_counts"], mass).describe() for r in at})
        elif rule in FORCE_RULES:
            fitted = _fits({r["fold"]: r["_fitted"][split][rule] for r in at})
        out.append(dict(split=split, rule=rule, label=BASELINE_LABELS[rule], n_samples=at[0]["n_samples"],
                        folds=len(at), acc_mean=v["fold_mean"], acc_std=v["fold_std"], ci_lo=v["ci"][0],
                        ci_hi=v["ci"][1], fitted=fitted, uses=(USES if split == "known" else USES_UNSEEN)[rule]))
    return pd.DataFrame(out, columns=cols)


def table2(runs: list[dict], t1: pd.DataFrame, top: int = 3) -> pd.DataFrame:
    """Per-object accuracy (mean over folds at the largest N) for the ``top`` best modality sets of Table I, and
    beside them, on the best set's test rows: each object's test samples, success share and the baselines."""
    at_n = _at_largest_n(runs)
    cols = {}
    for mod in t1["modality"][:top]:
        per_obj = defaultdict(list)
        for r in at_n[mod]:
            for obj, v in (r.get("per_object") or {}).items():
                per_obj[obj].append(v["acc"])
        cols[PAPER_LABELS.get(mod, mod)] = {o: _mean_std(v)[0] for o, v in per_obj.items()}
    rows = evaluations(at_n[t1["modality"][0]], "known") if len(t1) else None
    if rows is not None:
        by_obj = rows.groupby("object_id")
        cols["test samples"] = by_obj["sample_id"].nunique().to_dict()
        cols["success share"] = by_obj["label"].mean().to_dict()
        for rule in ("object_majority", "mass_rule", *FORCE_RULES):
            if f"correct_{rule}" in rows.columns:  # mean over folds, like the sets' columns
                per_fold = rows.groupby(["object_id", "run"])[f"correct_{rule}"].mean()
                cols[BASELINE_LABELS[rule]] = per_fold.groupby("object_id").mean().to_dict()
    df = pd.DataFrame(cols)
    df.index.name = "object_id"
    return df.sort_index()


def table3(runs: list[dict]) -> pd.DataFrame:
    """Unknown-object accuracy per modality set at its largest N (mean ± std over folds); ``n`` counts model
    evaluations (every fold's model sees every unknown sample), ``n_distinct`` the samples; with the
    object-bootstrap interval, the difference to always-majority and the within-object AUROC."""
    rows = []
    for mod, at in _at_largest_n([r for r in runs if r.get("unknown")]).items():
        n_max = at[0]["n_samples"]
        acc = _mean_std([r["unknown"]["acc"] for r in at])
        rows.append(dict(modality=mod, label=PAPER_LABELS.get(mod, mod), n_samples=n_max, acc_mean=acc[0],
                         acc_std=acc[1], n=sum(r["unknown"].get("n", 0) for r in at),
                         **_stat_columns(_stats(at, "unknown"), "always_majority", uses_force(at[0])),
                         paper_acc_mean=PAPER_TABLE3.get(mod, float("nan")) / 100))
    if not rows:
        return pd.DataFrame(columns=["modality", "label", "n_samples", "acc_mean", "acc_std", "n", "paper_acc_mean"])
    return pd.DataFrame(rows).sort_values("acc_mean", ascending=False, ignore_index=True)


def confusion(runs: list[dict]) -> pd.DataFrame:
    """Summed confusion counts per modality set at its largest N."""
    rows = []
    for mod, at in _at_largest_n(runs).items():
        tot = defaultdict(int)
        for r in at:
            for k in ("tp", "fp", "tn", "fn"):
                tot[k] += int((r.get("confusion") or {}).get(k, 0))
        rows.append(dict(modality=mod, label=PAPER_LABELS.get(mod, mod), **tot))
    return pd.DataFrame(rows).sort_values("modality", ignore_index=True)


def accuracy_vs_n(runs: list[dict]) -> pd.DataFrame:
    """Mean and std of test accuracy over folds for every (modality, N)."""
    groups = defaultdict(list)
    for r in runs:
        groups[(r["modality"], r["n_samples"])].append(r["test"]["acc"])
    rows = [dict(modality=m, n_samples=n, acc_mean=_mean_std(v)[0], acc_std=_mean_std(v)[1], folds=len(v))
            for (m, n), v in groups.items()]
    return pd.DataFrame(rows).sort_values(["modality", "n_samples"], ignore_index=True)


def plot_accuracy_vs_n(curve: pd.DataFrame, path: Path) -> None:
    fig = Figure(figsize=(7, 4.5))  # a bare Figure (no pyplot): no global backend state, nothing to close
    ax = fig.subplots()
    for mod, g in curve.groupby("modality"):
        x, m, s = g["n_samples"].to_numpy(), 100 * g["acc_mean"].to_numpy(), 100 * g["acc_std"].to_numpy()
        ax.plot(x, m, marker="o", label=PAPER_LABELS.get(mod, mod))
        ax.fill_between(x, m - s, m + s, alpha=0.15)
    ax.set_xscale("log")
    ax.set_xlabel("samples (train + test)")
    ax.set_ylabel("test accuracy (%)")
    ax.set_title("Grasp-stability accuracy vs. data size (mean ± std over folds)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


BASELINES_NOTE = (
    "\n*Baselines*, learned per fold from that fold's training rows (metrics.json `train_counts`) and scored on its "
    "test rows: *per-object majority* (each object's majority training label), *mass rule* (success iff the "
    "catalog mass is below — or above — one threshold; threshold and direction with the best training accuracy), "
    "*always-majority* (the majority label of all the fold's training rows). *95 % CI (objects)*: percentile "
    f"interval of the pooled accuracy over the folds' test rows, from {N_BOOT} bootstrap replicates that resample "
    "whole objects (seeded; the episodes of one object are not independent); the difference to a baseline is paired "
    "sample by sample. *Within-object AUROC*: mean over (fold, object) pairs whose test rows hold both classes of "
    "the AUROC of P(success) within that object (a rule that only knows the object scores 0.5); *pairs* counts "
    "them. *Test samples*: distinct samples (the folds' test sets are disjoint, so each is evaluated once). "
    "\"–\": the runs have no predictions.csv or no `train_counts` (written before the baselines were added).\n"
    "\n*Force rules*, fitted per fold on exactly the rows the model trained on (its budget less its test rows, "
    "checked against `train_counts`; they need the run's dataset on this machine) and scored on its test rows, on the "
    "label the run trained on: *Coulomb rule* (success iff the weaker pad's force at the capture >= c x the "
    "object's mass; one c), *per-object force threshold* (success iff the weaker pad's force >= the object's own "
    "threshold; an object without training rows gets one threshold of all rows), *lever rule* (a per-object "
    "logistic in ln(weaker pad's force) and the grasp's visible lever from the overhead depth image, one shared "
    "lever coefficient; success iff P >= 0.5; left out where the dataset has no lever). What each rule knows is in "
    "the baselines' *uses* column. *Best rule, same information*: for a set that reads a force (F or H), the best "
    "of the three force rules on these test rows (chosen on them, so the learned set meets its strongest rival); "
    "otherwise the per-object majority (Table I) or always-majority (Table III); *− it*: the learned set's gain, "
    "paired sample by sample, interval resampling whole objects. *Within-(object, force-bin) AUROC*: mean over "
    "(fold, object, force bin) cells holding both classes, the bins of the commanded hold force in multiples of "
    "the force a centred grasp needs (or the object's quartiles where the dataset lacks it): how well the set ranks "
    "grasps held at nearly one force.\n")


def fmt_ci(lo, hi, sep: str = "–") -> str:
    """An interval of shares in percent ("80.3–87.6"); "–" when it has no bounds."""
    if missing(lo) or missing(hi):
        return "–"
    return f"{100 * lo:.1f}{sep}{100 * hi:.1f}"


def fmt_pp(diff, lo=None, hi=None) -> str:
    """A difference of shares in percentage points with its interval ("+29.1 [+23.8, +34.1]"; without bounds the
    difference alone); "–" when there is none."""
    if missing(diff):
        return "–"
    return f"{100 * diff:+.1f}" + ("" if missing(lo) or missing(hi) else f" [{100 * lo:+.1f}, {100 * hi:+.1f}]")


def _within(r, prefix: str = "within") -> str:
    v = r.get(f"{prefix}_auroc")
    count = r.get(f"{prefix}_pairs", r.get(f"{prefix}_cells"))
    return "–" if missing(v) else f"{v:.2f} ({int(count)})"


def _rival_cells() -> dict[str, callable]:
    """The columns of the force rules and of the gain over the best rule with the same information."""
    return {"Coulomb": lambda r: fmt_pct(r.get("coulomb_acc")),
            "force threshold": lambda r: fmt_pct(r.get("force_threshold_acc")),
            "lever rule": lambda r: fmt_pct(r.get("lever_rule_acc")),
            "best rule, same information": lambda r: (f"{BASELINE_LABELS[r['rival']]} {fmt_pct(r['rival_acc'])}"
                                                      if r.get("rival") else "–"),
            "− it (pp) [95 % CI]": lambda r: fmt_pp(r.get("minus_rival"), r.get("minus_rival_lo"),
                                                    r.get("minus_rival_hi"))}


def _count(v) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else str(int(v))


def _baselines_md(bl: pd.DataFrame, rows: str, best: str) -> str:
    """The baseline rows under a table: the same rows the best set was scored on."""
    if bl.empty:
        return ""
    table = _md_table(bl, {"baseline": lambda r: r["label"], "N": lambda r: str(r["n_samples"]),
                           "folds": lambda r: str(r["folds"]), "accuracy": lambda r: fmt_pct(r["acc_mean"], r["acc_std"]),
                           "95 % CI (objects)": lambda r: fmt_ci(r["ci_lo"], r["ci_hi"]),
                           "fitted on each fold's training rows": lambda r: r["fitted"] or "–",
                           "uses": lambda r: r["uses"]})
    return f"\nBaselines on the {rows} of {best}'s folds:\n\n{table}"


def _md_table(df: pd.DataFrame, cols: dict[str, callable]) -> str:
    head = "| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n"
    body = "".join("| " + " | ".join(f(row) for f in cols.values()) + " |\n" for _, row in df.iterrows())
    return head + body


def write_report(folders: list[Path], out: Path, dataset: Path | None = None) -> Path:
    runs = load_runs(folders)
    out.mkdir(parents=True, exist_ok=True)
    t1, t3, conf, curve = table1(runs), table3(runs), confusion(runs), accuracy_vs_n(runs)
    t2 = table2(runs, t1)
    t1.to_csv(out / "table1.csv", index=False)
    t2.to_csv(out / "table2.csv")
    t3.to_csv(out / "table3.csv", index=False)
    conf.to_csv(out / "confusion.csv", index=False)
    curve.to_csv(out / "accuracy_vs_n.csv", index=False)
    plot_accuracy_vs_n(curve, out / "accuracy_vs_n.png")

    bl_known = baselines_table(runs, t1["modality"][0], "known") if len(t1) else baselines_table([], "", "known")
    bl_unknown = baselines_table(runs, t3["modality"][0], "unknown") if len(t3) else baselines_table([], "", "unknown")
    pd.concat([bl_known, bl_unknown], ignore_index=True).to_csv(out / "baselines.csv", index=False)

    md = [f"# Grasp-stability ablation report\n\n{len(runs)} runs from {', '.join(map(str, folders))}.\n",
          "Paper = Chumbley et al., CRV 2022 (PyBullet + TACTO, 10,000 samples, 224 px); shown for reference only.\n",
          "\n## Table I — known objects, accuracy (%) at the largest N\n\n",
          _md_table(t1, {"modality": lambda r: r["label"], "N": lambda r: str(r["n_samples"]),
                         "folds": lambda r: str(r["folds"]), "ours": lambda r: fmt_pct(r["acc_mean"], r["acc_std"]),
                         "95 % CI (objects)": lambda r: fmt_ci(r["ci_lo"], r["ci_hi"]),
                         "per-object majority": lambda r: fmt_pct(r["object_majority_acc"]),
                         "− per-object majority (pp) [95 % CI]": lambda r: fmt_pp(
                             r["minus_object_majority"], r["minus_object_majority_lo"], r["minus_object_majority_hi"]),
                         "within-object AUROC (pairs)": lambda r: _within(r),
                         "test samples": lambda r: _count(r["n_distinct"]),
                         **_rival_cells(),
                         "within-(object, force-bin) AUROC (cells)": lambda r: _within(r, "within_bin"),
                         "balanced acc": lambda r: fmt_pct(r["balanced_acc_mean"]), "AUROC": lambda r: fmt_pct(r["auroc_mean"]),
                         "paper's": lambda r: fmt_pct(r["paper_acc_mean"], r["paper_acc_std"])}),
          _baselines_md(bl_known, "test rows", t1["label"][0] if len(t1) else ""),
          BASELINES_NOTE,
          "\n## Table II — per-object accuracy (%) of the three best sets\n\n",
          _md_table(t2.reset_index(), {"object": lambda r: r["object_id"],
                                       **{c: (lambda r, c=c: _count(r[c]) if c == "test samples" else fmt_pct(r[c]))
                                          for c in t2.columns}}),
          "\nBeside the sets, on the test rows of the best set's folds: each object's distinct test samples, its "
          "share of successes, and the baselines' accuracy (mean over folds).\n" if "test samples" in t2 else "",
          "\n## Table III — unknown objects, accuracy (%)\n\n"]
    if len(t3):
        md.append(_md_table(t3, {"modality": lambda r: r["label"], "N": lambda r: str(r["n_samples"]),
                                 "ours": lambda r: fmt_pct(r["acc_mean"], r["acc_std"]),
                                 "95 % CI (objects)": lambda r: fmt_ci(r.get("ci_lo"), r.get("ci_hi")),
                                 "always-majority": lambda r: fmt_pct(r.get("always_majority_acc", float("nan"))),
                                 "− always-majority (pp) [95 % CI]": lambda r: fmt_pp(
                                     r.get("minus_always_majority"), r.get("minus_always_majority_lo"),
                                     r.get("minus_always_majority_hi")),
                                 "within-object AUROC (pairs)": lambda r: _within(r),
                                 "distinct samples": lambda r: _count(r.get("n_distinct")),
                                 "model evaluations": lambda r: str(r["n"]),
                                 **_rival_cells(),
                                 "paper's (avg)": lambda r: fmt_pct(r["paper_acc_mean"])}))
        md.append(_baselines_md(bl_unknown, "unknown-object samples", t3["label"][0]))
        md.append("\n*Model evaluations*: every fold's model sees every unknown sample, so the samples are counted "
                  "once per fold; the interval resamples the unknown objects (few objects: a wide, rough interval).\n")
    else:
        md.append("No run evaluated unknown objects.\n")
    md += ["\n## Confusion summary (summed over folds, largest N)\n\n",
           _md_table(conf, {"modality": lambda r: r["label"], **{k: (lambda r, k=k: str(r[k])) for k in ("tp", "fp", "tn", "fn")}}),
           "\n## Accuracy vs. training-set size\n\n![accuracy vs N](accuracy_vs_n.png)\n"]
    selection = [p for f in folders for p in sorted(f.rglob("grasp_selection.json"))]
    if selection:
        md.append("\n## Grasp selection by the predictor\n\nLift success (a run's name says where it scored the "
                  "pose-stable label instead) of the planner's first choice vs. the "
                  "predictor's choice among K candidates, from the same saved states; every candidate is lifted, so "
                  "*random* (mean over the K) and *oracle* (some candidate held: the most any ranking of these "
                  "candidates could reach) come from the same episodes.\n\n"
                  "*Also chooses* names the rejected candidates the predictor may pick (\"–\": only those the validity "
                  "rule keeps, as in the dataset; a predictor trained on recorded candidates can rank the others).\n\n"
                  "*Gain 95 % CI*: bootstrap over the episodes, paired (the episodes of one object are not independent "
                  "draws, so it is an interval for these objects).\n\n"
                  "| run | objects | K | margin | also chooses | episodes | planner's first choice | predictor's choice "
                  "| gain (pp) | gain 95 % CI | first valid | random | oracle |\n"
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
        results = [(p, json.loads(p.read_text())) for p in selection]
        groups: dict[str, list[tuple[Path, dict]]] = {}
        for p, s in results:
            groups.setdefault(json.dumps(rule_of(s), sort_keys=True), []).append((p, s))
        pooled = []
        for g in groups.values():
            if len(g) < 2 or not all(episode_details(v) for _, s in g for v in s["splits"].values()):
                continue
            name = f"pooled: {' + '.join(p.parent.name for p, _ in g)}"
            try:
                pooled.append((name, pool([s for _, s in g])))
            except ValueError as e:  # e.g. the same episodes run twice
                log.warning("%s not pooled: %s", name, e)
        for name, s in [(p.parent.name, s) for p, s in results] + pooled:
            if s.get("label", "lift") != "lift":  # a run scored on another label than the lift (select_grasps label=)
                name = f"{name} ({s['label']} label)"
            interval = gain_interval(s)
            also = ", ".join(also_chooses(s.get("skip_reasons"))) or "–"
            for split, v in s["splits"].items():
                extra = " | ".join(fmt_pct(v[c]) if c in v else "–" for c in ("filter_success", "random_success", "oracle_success"))
                md.append(f"| {name} | {split} | {s.get('k', '?')} | {s.get('margin', 0.0)} | {also} | {v['episodes']} | "
                          f"{_gain_cells(v, interval.get(split))} | {extra} |\n")
        if pooled:
            md.append("\n*pooled*: the runs of one rule (same predictor, K, margin, candidates and first-choice noise) "
                      "on different episode seeds, counted as one set of episodes.\n")

        sweeps = [(p, margin_sweep(s)) for p, s in results]
        sweeps = [(p, sw) for p, sw in sweeps if sw]
        if sweeps:
            margins = sorted({m for _, sw in sweeps for v in sw.values() for m in v})
            md.append("\nThe same episodes replayed with other margins (keep a valid first choice unless a candidate's "
                      "P(success) beats it by more than the margin; 0 = plain argmax). This reuses the test episodes, "
                      "so it shows how sensitive the rule is, it does not tune it.\n\n"
                      "| run | objects | " + " | ".join(f"margin {m:g}" for m in margins) + " |\n"
                      "|---|---|" + "---|" * len(margins) + "\n")
            for p, sw in sweeps:
                for split, v in sw.items():
                    md.append(f"| {p.parent.name} | {split} | " + " | ".join(fmt_pct(v[m]) if m in v else "–" for m in margins) + " |\n")
        md += _member_replays([(p, s) for p, s in results if replayable(s)])
        md += _gentle_table(results)
    if dataset is not None:
        render_grid(dataset, per_object=1, out=out / "samples.png")
        md.append("\n## Samples (Fig. 1 style)\n\n![samples](samples.png)\n")
    (out / "report.md").write_text("".join(md))
    log.info("report written to %s", out / "report.md")
    return out / "report.md"


def _gentle_table(results: list[tuple[Path, dict]]) -> list[str]:
    """Markdown: runs with hold-force levels -- the choice's lift success and mean force beside the most likely
    candidate's and the strongest fixed force's (the first grasp at the highest level)."""
    rows = [(p, split, g, s) for p, s in results for split, g in gentle_summary(s).items()]
    if not rows:
        return []
    md = ["\nRuns with hold-force levels (each grasp tried at each force): the choice vs the most likely candidate and "
          "the strongest fixed force (the planner's first grasp at the highest level).\n\n"
          "| run | objects | forces (N) | objective | episodes | chosen: success | mean force (N) | most likely: success "
          "| mean force (N) | strongest fixed: success | force (N) | force saved |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|\n"]
    for p, split, g, s in rows:
        forces = ", ".join(f"{f:g}" for f in s["hold_forces"])
        objective = s.get("objective", "likely") + (f" (τ {s['tau']})" if s.get("objective") == "gentle" else "")
        md.append(f"| {p.parent.name} | {split} | {forces} | {objective} | {g['episodes']} | {fmt_pct(g['chosen_success'])} "
                  f"| {g['chosen_force']:.2f} | {fmt_pct(g['likely_success'])} | {g['likely_force']:.2f} "
                  f"| {fmt_pct(g['strongest_success'])} | {g['strongest_force']:.2f} | {100 * g['force_saving']:.0f} % |\n")
    return md


def _gain_cells(v: dict, interval: tuple[float, float] | None) -> str:
    """Markdown cells "planner | predictor | gain (pp) | gain 95 % CI" of one split of a selection result."""
    ci = "–" if interval is None else "{:+.1f} to {:+.1f}".format(*(100 * x for x in interval))
    return (f"{fmt_pct(v['planner_success'])} | {fmt_pct(v['predictor_success'])} | "
            f"{100 * (v['predictor_success'] - v['planner_success']):+.1f} | {ci}")


def _member_name(checkpoint: str) -> str:
    """.../<group>/<run>/checkpoints/model.ckpt -> "<group>/<run>"."""
    return "/".join(Path(checkpoint).parts[-4:-2]) or str(checkpoint)


def _member_replays(results: list[tuple[Path, dict]]) -> list[str]:
    """Markdown: each ensemble run replayed with every member alone and with its first K/2 candidates."""
    def stored(s: dict) -> bool:
        eps = [e for v in s["splits"].values() for e in episode_details(v)]
        return bool(eps) and all("member_probability" in e for e in eps)

    runs = [(p, s) for p, s in results if isinstance(s.get("checkpoint"), list) and stored(s)]
    if not runs:
        return []
    md = ["\nEnsemble runs replayed from their own episodes (every candidate was lifted and each member's P(success) "
          "stored): each member alone, and the first K/2 candidates only (candidate j does not depend on K), under "
          "the run's margin and rule.\n\n"
          "| run | objects | predictor | K | episodes | planner's first choice | predictor's choice | gain (pp) "
          "| gain 95 % CI | oracle |\n|---|---|---|---|---|---|---|---|---|---|\n"]
    for p, s in runs:
        names = ["mean of " + " + ".join(_member_name(c) for c in s["checkpoint"])]
        names += [_member_name(c) for c in s["checkpoint"]]
        for k in sorted({int(s["k"]), max(1, int(s["k"]) // 2)}, reverse=True):
            for member, name in zip([None, *range(len(s["checkpoint"]))], names, strict=True):
                r = replay(s, k=k, member=member)
                interval = gain_interval(r)
                for split, v in r["splits"].items():
                    md.append(f"| {p.parent.name} | {split} | {name} | {k} | {v['episodes']} | "
                              f"{_gain_cells(v, interval[split])} | {fmt_pct(v['oracle_success'])} |\n")
    return md


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lightning_module.report", description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="folders holding metrics.json files (e.g. a Hydra multirun dir)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: <first runs folder>/report)")
    p.add_argument("--dataset", type=Path, default=None, help="dataset folder for the Fig. 1-style sample grid")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    path = write_report(args.runs, args.out or args.runs[0] / "report", args.dataset)
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
