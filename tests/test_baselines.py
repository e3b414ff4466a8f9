"""Baselines and object-level statistics on constructed rows whose answers are known by hand."""

import math

import numpy as np
import pandas as pd
import pytest

from lightning_module import baselines as bl

# a: 3 failures 1 success -> 0; b: 1 failure 4 successes -> 1; c: tied 2/2 -> the overall majority
# (overall 6 failures vs 7 successes -> 1)
COUNTS = {"a": [3, 1], "b": [1, 4], "c": [2, 2]}


def test_majorities_and_their_ties():
    assert bl.overall_majority(COUNTS) == 1
    assert bl.object_majority(COUNTS) == {"a": 0, "b": 1, "c": 1}
    assert bl.overall_majority({"a": [2, 2]}) == 1  # a tie counts as success
    assert bl.object_majority({"a": [5, 0], "b": [1, 1]}) == {"a": 0, "b": 0}  # tied b takes the overall 0
    # an object never trained on (unknown objects) gets the overall majority
    assert bl.predict_object_majority(COUNTS, ["a", "b", "zz"]).tolist() == [0, 1, 1]


def test_counts_are_checked_with_their_source_named():
    with pytest.raises(ValueError, match=r"run7/metrics.json: 'a' must be \[n_failure, n_success\]"):
        bl.check_counts({"a": [1, 2, 3]}, "run7/metrics.json")
    with pytest.raises(ValueError, match="no training rows"):
        bl.check_counts({"a": [0, 0]})


def test_per_object_majority_scored_on_test_rows_is_exactly_computable():
    test = pd.DataFrame({"object_id": ["a"] * 4 + ["b"] * 4 + ["c"] * 2,
                         "label": [0, 0, 0, 1, 1, 1, 0, 0, 1, 0], "prob": [0.9] * 10})
    r = bl.rule_correctness(test, COUNTS)
    # a predicts 0: 3 of 4 right; b predicts 1: 2 of 4; c predicts 1: 1 of 2 -> 6 / 10
    assert r["correct_object_majority"].mean() == pytest.approx(0.6)
    assert r["correct_always_majority"].mean() == pytest.approx(0.4)  # always 1: four successes
    assert r["correct_model"].mean() == pytest.approx(0.4)  # prob 0.9 -> 1 everywhere
    assert "correct_mass_rule" not in r


def test_mass_rule_finds_the_best_threshold_and_direction():
    mass = {"a": 1.0, "b": 0.1, "c": 0.5, "d": 0.3}
    counts = {"a": [10, 0], "c": [8, 2], "b": [0, 10], "d": [1, 9]}  # light succeed, heavy fail
    rule = bl.fit_mass_rule(counts, mass)
    assert rule.light_succeeds and rule.threshold == pytest.approx(0.4)  # between d (0.3) and c (0.5)
    assert rule.train_acc == pytest.approx(37 / 40)
    assert rule.predict([0.05, 0.39, 0.41, 2.0]).tolist() == [1, 1, 0, 0]
    assert rule.describe() == "success iff mass < 0.400 kg"
    flipped = bl.fit_mass_rule({k: v[::-1] for k, v in counts.items()}, mass)  # heavy succeed
    assert not flipped.light_succeeds and flipped.threshold == pytest.approx(0.4)
    # one label everywhere: a constant rule (±inf), which also speaks for masses outside the training range
    const = bl.fit_mass_rule({"a": [0, 3], "b": [1, 5]}, mass)
    assert math.isinf(const.threshold) and const.describe() == "always success"
    assert const.predict([0.0, 100.0]).tolist() == [1, 1]
    with pytest.raises(KeyError, match=r"no mass for training objects \['zz'\]"):
        bl.fit_mass_rule({"zz": [1, 1]}, mass)


def test_rule_correctness_fits_the_mass_rule_on_training_counts_and_scores_unseen_objects():
    mass = {"a": 1.0, "b": 0.1, "u_light": 0.05, "u_heavy": 2.0}
    rows = pd.DataFrame({"object_id": ["u_light", "u_heavy"], "label": [1, 1], "prob": [0.2, 0.2]})
    r = bl.rule_correctness(rows, {"a": [4, 0], "b": [0, 4]}, mass)
    assert r["correct_mass_rule"].tolist() == [1, 0] and r["correct_model"].tolist() == [0, 0]


def test_auroc_matches_hand_counts_and_needs_both_classes():
    # pairs (pos, neg): (0.8, 0.1) > ; (0.8, 0.8) tie = 1/2; (0.4, 0.1) > ; (0.4, 0.8) <  -> 2.5 / 4
    assert bl.auroc([0.1, 0.8, 0.8, 0.4], [0, 0, 1, 1]) == pytest.approx(0.625)
    assert bl.auroc([0.1, 0.2], [1, 1]) is None


def test_within_object_auroc_is_one_for_a_perfect_within_object_ranking_while_pooled_is_not():
    # object a is mostly held and scored high, b mostly fails and scored low; inside each the held grasps
    # rank above the failed ones, yet b's held grasp scores below a's failed ones
    obj = ["a"] * 4 + ["b"] * 4 + ["c"] * 2
    prob = [0.9, 0.8, 0.7, 0.6, 0.4, 0.3, 0.2, 0.1, 0.5, 0.5]
    label = [1, 1, 1, 0, 1, 0, 0, 0, 1, 1]  # c holds one class only: it does not count
    within = bl.within_object_aurocs(prob, label, obj)
    assert within == {"a": 1.0, "b": 1.0}
    assert bl.auroc(prob, label) < 0.95


def test_object_bootstrap_is_wider_than_episode_bootstrap_when_objects_differ():
    rng = np.random.default_rng(0)
    obj = np.repeat(np.arange(10), 30)
    # half the objects are always right, half right 20 % of the time: the objects, not the episodes, vary
    p = np.where(obj < 5, 1.0, 0.2)
    correct = (rng.random(len(obj)) < p).astype(float)
    lo_o, hi_o = bl.cluster_bootstrap(correct, obj, n_boot=1000, seed=1)
    lo_e, hi_e = bl.cluster_bootstrap(correct, np.arange(len(obj)), n_boot=1000, seed=1)
    assert lo_o <= correct.mean() <= hi_o and lo_e <= correct.mean() <= hi_e
    assert hi_o - lo_o > 2 * (hi_e - lo_e)
    assert bl.cluster_bootstrap(correct, obj, n_boot=1000, seed=1) == (lo_o, hi_o)  # seeded
    # every object alike and constant: no spread to resample
    assert bl.cluster_bootstrap(np.ones(20), np.repeat(np.arange(4), 5)) == (1.0, 1.0)
    with pytest.raises(ValueError, match="equal length"):
        bl.cluster_bootstrap([1.0, 0.0], [0])


def test_summarize_counts_samples_and_evaluations_and_pairs_the_difference():
    # two runs (folds) both evaluate the same 4 unknown samples of objects x and y
    base = pd.DataFrame({"sample_id": [1, 2, 3, 4], "object_id": ["x", "x", "y", "y"], "label": [1, 0, 1, 1]})
    r0 = bl.rule_correctness(base.assign(prob=[0.9, 0.1, 0.9, 0.2], run="f0"), COUNTS)  # 3 of 4 right
    r1 = bl.rule_correctness(base.assign(prob=[0.9, 0.9, 0.9, 0.9], run="f1"), COUNTS)  # 3 of 4 right
    s = bl.summarize(pd.concat([r0, r1]), n_boot=200)
    assert (s["n_samples"], s["n_evaluations"], s["n_objects"]) == (4, 8, 2)
    m = s["rules"]["model"]
    assert m["acc"] == pytest.approx(0.75) and m["fold_mean"] == pytest.approx(0.75) and m["fold_std"] == 0.0
    # always-majority (1) is right on 3 of 4 in each run: the same accuracy, the paired difference is 0
    assert s["rules"]["always_majority"]["acc"] == pytest.approx(0.75)
    assert s["minus"]["always_majority"]["diff"] == pytest.approx(0.0)
    lo, hi = s["rules"]["model"]["ci"]
    assert 0.5 <= lo <= 0.75 <= hi <= 1.0
    # only x holds both classes: f0 ranks it right (1.0), f1 ties (0.5)
    assert s["within_auroc"] == {"mean": pytest.approx(0.75), "pairs": 2, "objects": 1}
    assert "mass_rule" not in s["rules"]


def test_object_force_rule_places_each_objects_threshold_and_pools_for_the_rest():
    # object "light" holds from 2 N, "heavy" from 8 N (log-uniform 1-20 N, 300 rows each): each fit crosses
    # P = 0.5 at its own threshold, and an object with no rows gets the pooled fit, between the two
    rng = np.random.default_rng(0)
    f = np.exp(rng.uniform(0.0, np.log(20.0), 600))
    obj = np.array(["light", "heavy"] * 300)
    label = np.where(obj == "light", f > 2.0, f > 8.0).astype(int)
    rule = bl.fit_object_force_rule(obj, f, label)
    p = rule.probability(["light"] * 3 + ["heavy"] * 3, [1.0, 2.0, 4.0, 4.0, 8.0, 16.0])
    assert p[0] < 0.1 and 0.2 < p[1] < 0.8 and p[2] > 0.9
    assert p[3] < 0.1 and 0.2 < p[4] < 0.8 and p[5] > 0.9
    a, b = rule.coef["light"]
    assert math.exp(-a / b) == pytest.approx(2.0, rel=0.15) and b > 0  # the fitted 50 % force
    assert rule.probability([b"light"], [4.0])[0] == p[2]  # an id read back from HDF5 (bytes) is the same object
    pooled = rule.probability(["never_seen"], [4.0])[0]
    assert p[3] < pooled < p[2]


def test_object_force_rule_with_a_lever_term_asks_more_force_of_a_grasp_far_from_the_centre():
    # one object that holds where F > 2 N * (1 + lever / 1 cm): a grasp 1 cm off the centre needs twice the force
    rng = np.random.default_rng(1)
    f = np.exp(rng.uniform(0.0, np.log(20.0), 800))
    lever = rng.uniform(0.0, 0.02, 800)
    obj = np.array(["a", "b"] * 400)
    label = (f > 2.0 * (1 + lever / 0.01)).astype(int)
    rule = bl.fit_object_force_rule(obj, f, label, lever=lever)
    assert rule.lever[0] < 0 and rule.lever[1] < 0
    near, far = rule.probability(["a", "a"], [3.0, 3.0], lever=[0.0, 0.015])
    assert near > 0.8 and far < 0.2  # 3 N holds at the centre (needs 2 N), not 1.5 cm off it (needs 5 N)
    # where the lever carries no information, the plain rule's threshold stays and c is ~0
    blind = bl.fit_object_force_rule(obj, f, (f > 2.0).astype(int), lever=lever)
    assert abs(blind.lever[0]) * 0.01 < 0.5
    plain = bl.fit_object_force_rule(obj, f, label)
    assert plain.lever is None and plain.probability(["a"], [3.0]).shape == (1,)
    with pytest.raises(ValueError, match="one finite value"):
        bl.fit_object_force_rule(obj, f, label, lever=np.where(lever > 0.01, np.nan, lever))
    with pytest.raises(ValueError, match="grasp_lever"):
        rule.probability(["a"], [3.0])  # the rule with a lever term needs one per row


def test_object_force_rule_refuses_bad_rows():
    with pytest.raises(ValueError, match="> 0 N"):
        bl.fit_object_force_rule(["a", "a"], [1.0, 0.0], [0, 1])
    with pytest.raises(ValueError, match="one entry per row"):
        bl.fit_object_force_rule(["a"], [1.0, 2.0], [0, 1])
    rule = bl.fit_object_force_rule(["a", "a"], [1.0, 4.0], [0, 1])  # one label per force: the ridge keeps it finite
    assert np.isfinite(rule.coef["a"]).all()
    with pytest.raises(ValueError, match="one force > 0 N per object id"):
        rule.probability(["a", "a"], [1.0])
