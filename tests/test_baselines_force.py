"""The force rules beside the learned sets (issue 32, item 6): each recovers what was planted in a synthetic set."""

import numpy as np
import pandas as pd
import pytest

from lightning_module import baselines as bl


def test_coulomb_rule_recovers_the_planted_friction():
    # two pads of mu = 0.6 hold where the weaker pad's force >= g / (2 mu) x mass = 8.175 N/kg x mass
    rng = np.random.default_rng(0)
    mass = rng.choice([0.1, 0.2, 0.4, 0.8, 1.2], 3000)
    force = mass * np.exp(rng.uniform(np.log(2.0), np.log(30.0), 3000))
    c_true = 9.81 / (2 * 0.6)
    label = (force >= c_true * mass).astype(int)
    rule = bl.fit_coulomb_rule(force, mass, label)
    assert rule.c == pytest.approx(c_true, rel=0.01) and rule.train_acc == 1.0
    assert "mu = g / 2c = 0.60" in rule.describe()
    # 10 % of the labels flipped: the fitted c stays near the truth, the training accuracy near 90 %
    noisy = np.where(rng.random(3000) < 0.1, 1 - label, label)
    rule = bl.fit_coulomb_rule(force, mass, noisy)
    assert rule.c == pytest.approx(c_true, rel=0.1) and 0.85 < rule.train_acc < 0.95
    with pytest.raises(ValueError, match="mass > 0 kg"):
        bl.fit_coulomb_rule([1.0], [0.0], [1])


def test_per_object_force_threshold_recovers_planted_thresholds_and_pools_for_an_unseen_object():
    rng = np.random.default_rng(1)
    planted = {"a": 1.0, "b": 2.5, "c": 4.0, "d": 7.5}
    obj = np.array(list(planted) * 250)
    force = rng.uniform(0.2, 10.0, len(obj))
    label = (force >= np.array([planted[o] for o in obj])).astype(int)
    rule = bl.fit_object_threshold_rule(obj, force, label)
    for o, t in planted.items():
        assert t <= rule.threshold[o] < t + 0.15  # the smallest training force that held
    assert 1.0 < rule.pooled < 7.5
    assert rule.predict(["b", "b", "zz"], [2.4, 2.6, 9.9]).tolist() == [0, 1, 1]
    # an object whose training rows all dropped: always failure (an infinite threshold)
    never = bl.fit_object_threshold_rule(["x", "x"], [1.0, 5.0], [0, 0])
    assert np.isinf(never.threshold["x"]) and never.predict(["x"], [100.0]).tolist() == [0]


def test_fit_threshold_takes_the_lowest_of_equally_good_cuts():
    assert bl.fit_threshold([1.0, 2.0, 3.0, 4.0], [0, 0, 1, 1]) == (3.0, 1.0)
    assert bl.fit_threshold([1.0, 2.0], [1, 1]) == (1.0, 1.0)  # always success
    assert bl.fit_threshold([1.0, 1.0, 2.0], [1, 0, 1]) == (1.0, pytest.approx(2 / 3))


def test_force_rule_correctness_scores_test_rows_with_rules_fitted_on_the_training_rows():
    rng = np.random.default_rng(2)
    n = 800
    obj = np.array(["light", "heavy"] * (n // 2))
    mass = {"light": 0.1, "heavy": 1.0}
    force = rng.uniform(0.1, 15.0, n)
    lever = rng.uniform(0.0, 0.02, n)
    need = np.where(obj == "light", 1.0, 8.0) * (1 + lever / 0.01)  # a grasp 1 cm off the centre needs twice
    df = pd.DataFrame({"object_id": obj, "pad_force": force, "lever": lever, "label": (force >= need).astype(int)})
    correct, fitted = bl.force_rule_correctness(df.iloc[:600], df.iloc[600:], mass)
    assert set(correct) == set(bl.FORCE_RULES) and all(len(v) == 200 for v in correct.values())
    acc = {k: v.mean() for k, v in correct.items()}
    assert acc["lever_rule"] > 0.9 and acc["lever_rule"] > acc["force_threshold"] + 0.05  # the lever decides too
    assert "N/kg (mu = g / 2c" in fitted["coulomb"] and "2 thresholds" in fitted["force_threshold"]
    no_lever, _ = bl.force_rule_correctness(df.iloc[:600].assign(lever=np.nan), df.iloc[600:], mass)
    assert "lever_rule" not in no_lever  # a dataset without the lever: the rule is left out
    with pytest.raises(KeyError, match="no mass for objects"):
        bl.force_rule_correctness(df, df, {"light": 0.1})


def test_force_bins_by_need_multiples_and_by_quartiles():
    assert bl.force_bins(["a"] * 5, [0.5, 1.2, 1.8, 2.5, 9.0], need=[1.0] * 5).tolist() == [0, 1, 2, 3, 4]
    q = bl.force_bins(["a"] * 8 + ["b"] * 4, [*range(8), 10, 20, 30, 40])
    assert q.tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 0, 1, 2, 3]  # each object's own quartiles
    cells = bl.within_bin_aurocs([0.1, 0.9, 0.5, 0.5], [0, 1, 0, 1], ["a"] * 4, [0, 0, 1, 1])
    assert cells == {("a", 0): 1.0, ("a", 1): 0.5}
    assert bl.mixed_bins([0, 1, 1, 1, 1, 1], ["a"] * 6, [0, 0, 1, 1, 1, 1], min_rows=2) == {"a": [0]}
