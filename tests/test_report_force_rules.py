"""The report's force rules (issue 32, item 6) on a fake dataset and runs split exactly as the trainer splits."""

import json
import logging

import h5py
import numpy as np
import pandas as pd
import pytest

from lightning_module import baselines as bl
from lightning_module import report
from lightning_module.fake_data import make_fake_dataset
from lightning_module.folds import fold_splits
from maniskill_tactile import keys
from maniskill_tactile.dataset.index import read_index

STABLE = report.LABEL_KEYS["stable"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A fake dataset with a pose-stable label beside the lift label: held and the lever below its median."""
    root = make_fake_dataset(tmp_path_factory.mktemp("force") / "data", n_samples=150, side_size=(8, 8),
                             tactile_size=(8, 8), rows_per_shard=60)
    index = read_index(root, check_shards=False)
    cols = {k: np.zeros(len(index)) for k in ("pad", "lever", "stable")}
    for shard, pos in index.groupby("shard").indices.items():
        with h5py.File(root / shard, "r") as f:
            r = index["row"].to_numpy()[pos]
            cols["pad"][pos] = f[keys.PAD_FORCE][:][r].min(1)
            cols["lever"][pos] = f[keys.GRASP_LEVER][:][r]
    cols["stable"] = index["label"].to_numpy() * (cols["lever"] < np.median(cols["lever"]))
    for shard, pos in index.groupby("shard").indices.items():
        with h5py.File(root / shard, "a") as f:
            stable = np.zeros(len(f[keys.LABEL]), np.uint8)
            stable[index["row"].to_numpy()[pos]] = cols["stable"][pos]
            f.create_dataset(STABLE, data=stable)
    return root, index.assign(pad_force=cols["pad"], lever=cols["lever"], stable=cols["stable"])


def _write_runs(root, dataset, modality="force", label="label", declare=None, tamper=False):
    """Three folds of one modality set, as lightning_module.train writes them: the test rows' predictions (a noisy
    read of the weaker pad's force), the unknown rows', and the training rows' counts."""
    data, index = dataset
    rng = np.random.default_rng(0)
    known = index[index["split"] == "known"].reset_index(drop=True)
    unknown = index[index["split"] == "unknown"]
    y = known[label].astype(int)
    for fold, (train, test) in enumerate(fold_splits(known["object_id"], y, 3, 0.2, 0)):
        d = root / f"{modality}_f{fold}"
        (d / ".hydra").mkdir(parents=True)
        if declare:
            (d / ".hydra" / "config.yaml").write_text(f"data:\n  label: {declare}\n")
        rows = pd.concat([known.iloc[test].assign(split="known"), unknown.assign(split="unknown")])
        prob = 1 / (1 + np.exp(-(rows["pad_force"] - 5.0 + rng.normal(0, 1.0, len(rows)))))
        pd.DataFrame({"sample_id": rows["sample_id"], "object_id": rows["object_id"], "label": rows[label].astype(int),
                      "prob": prob, "split": rows["split"]}).to_csv(d / "predictions.csv", index=False)
        tr = known.iloc[train]
        counts = {str(o): [int((g == 0).sum()), int((g == 1).sum())] for o, g in tr[label].groupby(tr["object_id"])}
        if tamper:
            o = next(iter(counts))
            counts[o][0] += 1
        m = {"modality": modality, "modalities": [modality], "n_samples": len(known), "fold": fold, "n_folds": 3,
             "seed": 0, "split_seed": 0, "test": {"acc": 0.8, "balanced_acc": 0.8, "auroc": 0.8, "n": len(test)},
             "per_object": {}, "unknown": {"acc": 0.7, "n": len(unknown)}, "confusion": {},
             "train_counts": counts, "dataset": str(data)}
        (d / "metrics.json").write_text(json.dumps(m))
    return root


def _by_hand(dataset, label="label"):
    """Each fold's Coulomb rule and per-object threshold fitted on its training rows, scored on its test rows."""
    _, index = dataset
    known = index[index["split"] == "known"].reset_index(drop=True)
    y = known[label].astype(int).to_numpy()
    mass = known["object_id"].map({o: report.CATALOG[o].mass_kg for o in known["object_id"]}).to_numpy()
    acc = {"coulomb": [], "force_threshold": []}
    for train, test in fold_splits(known["object_id"], y, 3, 0.2, 0):
        f, o = known["pad_force"].to_numpy(), known["object_id"].to_numpy()
        c = bl.fit_coulomb_rule(f[train], mass[train], y[train])
        acc["coulomb"].append((c.predict(f[test], mass[test]) == y[test]).mean())
        t = bl.fit_object_threshold_rule(o[train], f[train], y[train])
        acc["force_threshold"].append((t.predict(o[test], f[test]) == y[test]).mean())
    return {k: float(np.mean(v)) for k, v in acc.items()}


def test_force_rules_beside_every_table_fitted_on_the_runs_training_rows(dataset, tmp_path):
    runs = _write_runs(tmp_path / "runs", dataset)
    _write_runs(tmp_path / "runs", dataset, modality="vision")
    out = tmp_path / "report"
    text = report.write_report([runs], out).read_text()
    t1 = pd.read_csv(out / "table1.csv").set_index("modality")
    hand = _by_hand(dataset)
    for rule in ("coulomb", "force_threshold"):
        assert t1.loc["force", f"{rule}_acc"] == pytest.approx(hand[rule])
        assert t1.loc["vision", f"{rule}_acc"] == pytest.approx(hand[rule])  # the same folds, the same rules
    assert np.isfinite(t1.loc["force", "lever_rule_acc"])
    # a set that reads the force meets the best force rule; one that does not, the per-object majority
    assert t1.loc["force", "rival"] in bl.FORCE_RULES and t1.loc["vision", "rival"] == "object_majority"
    best = max(bl.FORCE_RULES, key=lambda r: t1.loc["force", f"{r}_acc"])  # equal-sized folds: fold mean = pooled
    assert t1.loc["force", "rival"] == best
    for col in ("coulomb_acc", "force_threshold_acc", "lever_rule_acc", "minus_rival", "minus_rival_lo",
                "within_bin_auroc"):
        assert col in t1.columns
    for head in ("| Coulomb | force threshold | lever rule | best rule, same information | − it (pp) [95 % CI] |",
                 "within-(object, force-bin) AUROC (cells)"):
        assert head in text
    bls = pd.read_csv(out / "baselines.csv").set_index(["split", "rule"])
    for split, uses in (("known", bl.USES), ("unknown", bl.USES_UNSEEN)):
        for rule in bl.FORCE_RULES:
            assert bls.loc[(split, rule), "uses"] == uses[rule]
    assert "N/kg (mu = g / 2c" in bls.loc[("known", "coulomb"), "fitted"]
    t3 = pd.read_csv(out / "table3.csv").set_index("modality")
    assert t3.loc["force", "rival"] in bl.FORCE_RULES and t3.loc["vision", "rival"] == "always_majority"
    t2 = pd.read_csv(out / "table2.csv")
    assert {"Coulomb rule", "per-object force threshold", "lever rule"} <= set(t2.columns)


def test_the_gain_over_the_rival_has_an_interval_that_resamples_objects(dataset, tmp_path):
    runs = report.load_runs([_write_runs(tmp_path / "runs", dataset)])
    at = report._at_largest_n(runs)["force"]
    rows = report.evaluations(at, "known")
    t1 = report.table1(runs).set_index("modality").loc["force"]
    d = (rows["correct_model"] - rows[f"correct_{t1['rival']}"]).to_numpy(dtype=float)
    assert t1["minus_rival"] == pytest.approx(d.mean())
    objects = bl.cluster_bootstrap(d, rows["object_id"].to_numpy(), report.N_BOOT, report.BOOT_SEED)
    episodes = bl.cluster_bootstrap(d, np.arange(len(d)), report.N_BOOT, report.BOOT_SEED)
    assert (t1["minus_rival_lo"], t1["minus_rival_hi"]) == pytest.approx(objects)
    assert objects != pytest.approx(episodes)


@pytest.mark.parametrize("declare", [None, "stable"])
def test_the_rules_are_scored_on_the_label_the_run_trained_on(dataset, tmp_path, declare):
    runs = _write_runs(tmp_path / "runs", dataset, label="stable", declare=declare)
    t1 = report.table1(report.load_runs([runs])).set_index("modality").loc["force"]
    hand, lift = _by_hand(dataset, "stable"), _by_hand(dataset)
    assert hand["coulomb"] != pytest.approx(lift["coulomb"])  # the two labels differ, so this tells them apart
    assert t1["coulomb_acc"] == pytest.approx(hand["coulomb"])
    assert t1["force_threshold_acc"] == pytest.approx(hand["force_threshold"])


def test_runs_whose_training_rows_cannot_be_rebuilt_leave_the_force_rules_out(dataset, tmp_path, caplog):
    runs = _write_runs(tmp_path / "runs", dataset, tamper=True)
    with caplog.at_level(logging.WARNING):
        t1 = report.table1(report.load_runs([runs])).iloc[0]
    assert "do not give its train_counts" in caplog.text
    # a set that reads the force has no rival with its information left: no gain is claimed
    assert np.isnan(t1["coulomb_acc"]) and not t1["rival"] and np.isnan(t1["minus_rival"])
    assert np.isfinite(t1["object_majority_acc"])  # the count-based baselines stay
