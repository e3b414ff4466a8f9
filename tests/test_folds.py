"""Sample budget and fold protocol (lightning_module.folds): disjoint, covering, stratified, seeded."""

import numpy as np
import pytest

from lightning_module.folds import budget_indices, fold_splits


def _data(seed=0):
    rng = np.random.default_rng(seed)
    objs = rng.choice(["a", "b", "c", "d", "e"], size=503, p=[0.4, 0.3, 0.15, 0.1, 0.05])
    labels = (rng.random(503) < np.where(objs == "a", 0.8, 0.35)).astype(int)
    return objs, labels


def _counts(objs, labels, idx):
    keys = [f"{o}/{y}" for o, y in zip(objs[idx], labels[idx], strict=True)]
    u, c = np.unique(keys, return_counts=True)
    return dict(zip(u, c, strict=True))


def test_folds_disjoint_covering_and_test_sets_disjoint():
    objs, labels = _data()
    folds = fold_splits(objs, labels, n_folds=3, test_fraction=0.2, seed=1)
    assert len(folds) == 3
    all_idx = set(range(len(objs)))
    for train, test in folds:
        assert not set(train) & set(test)
        assert set(train) | set(test) == all_idx
        assert len(test) in (len(objs) // 5, len(objs) // 5 + 1)  # exact 80/20
    tests = [set(t) for _, t in folds]
    assert not (tests[0] & tests[1] or tests[0] & tests[2] or tests[1] & tests[2])


def test_folds_stratified_by_object_and_label():
    objs, labels = _data()
    whole = _counts(objs, labels, np.arange(len(objs)))
    for _, test in fold_splits(objs, labels, n_folds=5, test_fraction=0.2, seed=3):
        got = _counts(objs, labels, test)
        for stratum, c in whole.items():
            assert np.floor(c / 5) <= got.get(stratum, 0) <= np.ceil(c / 5), stratum


def test_folds_seeded():
    objs, labels = _data()
    a = fold_splits(objs, labels, seed=7)
    b = fold_splits(objs, labels, seed=7)
    c = fold_splits(objs, labels, seed=8)
    assert all(np.array_equal(x[1], y[1]) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0][1], c[0][1])


def test_folds_reject_bad_protocol():
    objs, labels = _data()
    with pytest.raises(ValueError, match="n_folds=6"):
        fold_splits(objs, labels, n_folds=6, test_fraction=0.2)
    with pytest.raises(ValueError, match="test_fraction"):
        fold_splits(objs, labels, n_folds=2, test_fraction=0.3)


@pytest.mark.parametrize("n", [1, 50, 137, 502])
def test_budget_respects_strata(n):
    objs, labels = _data()
    idx = budget_indices(objs, labels, n, seed=2)
    assert len(idx) == n and len(np.unique(idx)) == n and idx.min() >= 0 and idx.max() < len(objs)
    whole = _counts(objs, labels, np.arange(len(objs)))
    got = _counts(objs, labels, idx)
    for stratum, c in whole.items():
        assert abs(got.get(stratum, 0) - n * c / len(objs)) < 1, stratum


def test_budget_seeded_all_and_too_large():
    objs, labels = _data()
    assert np.array_equal(budget_indices(objs, labels, 100, seed=4), budget_indices(objs, labels, 100, seed=4))
    assert not np.array_equal(budget_indices(objs, labels, 100, seed=4), budget_indices(objs, labels, 100, seed=5))
    assert np.array_equal(budget_indices(objs, labels, None), np.arange(len(objs)))
    with pytest.raises(ValueError, match="n=10000"):
        budget_indices(objs, labels, 10000)


def test_grouped_folds_keep_each_group_in_one_part():
    objs, labels = _data()
    groups = np.arange(len(objs)) // 6  # six consecutive rows = one episode's candidates
    folds = fold_splits(objs, labels, n_folds=3, test_fraction=0.2, seed=1, groups=groups)
    n_groups = groups.max() + 1
    tests = []
    for train, test in folds:
        assert not set(groups[train]) & set(groups[test])  # no episode on both sides
        assert set(train) | set(test) == set(range(len(objs)))
        assert len(set(groups[test])) in (n_groups // 5, n_groups // 5 + 1)  # exact 80/20 in groups
        tests.append(set(test))
    assert not (tests[0] & tests[1] or tests[0] & tests[2] or tests[1] & tests[2])
    with pytest.raises(ValueError, match="groups"):
        fold_splits(objs, labels, groups=groups[:-1])
