"""Sample budgets and cross-validation folds as pure, seeded functions of (object id, label) arrays.

The known-object protocol of Chumbley et al. splits *samples*, stratified by object and label — test samples come
from the training objects. Unknown objects are a separate held-out set and never enter these functions.

Protocol (docs/training.md):
1. ``budget_indices``: draw N samples stratified by (object, label): every stratum gets its proportional share,
   rounded by largest remainder, each stratum's members drawn by a seeded permutation.
2. ``fold_splits``: order the budget stratum by stratum (seeded permutation inside each stratum) and deal the
   samples round-robin into P = 1/test_fraction parts (5 for 80/20), so every part is stratified to within one
   sample per stratum. Fold k tests on part k and trains on the other P-1 parts; the K folds (K <= P) have
   disjoint test sets and each is an exact 80/20 split of the budget.
"""

from __future__ import annotations

import numpy as np


def _strata(object_ids, labels) -> tuple[np.ndarray, np.ndarray]:
    """Stratum id per sample (sorted, so independent of input order) and the stratum keys."""
    obj = np.asarray(object_ids).astype(str)
    lab = np.asarray(labels).astype(int)
    if obj.shape != lab.shape or obj.ndim != 1:
        raise ValueError(f"object_ids and labels must be 1-D of equal length, got {obj.shape} and {lab.shape}")
    keys = np.char.add(np.char.add(obj, "\x00"), lab.astype(str))
    uniq, inv = np.unique(keys, return_inverse=True)
    return inv, uniq


def budget_indices(object_ids, labels, n: int | None, seed: int = 0) -> np.ndarray:
    """Indices (sorted) of ``n`` samples drawn stratified by (object, label); ``n=None`` keeps all.

    Each stratum s of size c_s gets floor(n c_s / T) samples plus one for the strata with the largest remainders
    (ties broken by a seeded permutation), so every stratum is within one sample of its proportional share."""
    strata, _ = _strata(object_ids, labels)
    total = len(strata)
    if n is None or n == total:
        return np.arange(total)
    if not 0 < n <= total:
        raise ValueError(f"sample budget n={n} must be in 1..{total} (the number of known-object samples)")
    rng = np.random.default_rng(seed)
    counts = np.bincount(strata)
    exact = n * counts / total
    share = np.floor(exact).astype(int)
    order = np.lexsort((rng.permutation(len(counts)), -(exact - share)))  # largest remainder, seeded ties
    share[order[: n - share.sum()]] += 1
    picked = [rng.permutation(np.flatnonzero(strata == s))[: share[s]] for s in range(len(counts))]
    return np.sort(np.concatenate(picked))


def fold_splits(
    object_ids, labels, n_folds: int = 3, test_fraction: float = 0.2, seed: int = 0, groups=None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n_folds`` (train, test) index pairs; test sets disjoint across folds, each fold an exact
    (1 - test_fraction)/test_fraction split, stratified by (object, label). Indices are sorted.

    ``groups`` (e.g. the episode seed of grasp-selection candidates, which share one saved state): samples of
    a group stay in one part, so no test sample shares a state with a training one. Groups are dealt like
    samples, stratified by (object, label of the group's first sample); the split is then exact in groups."""
    if groups is not None:
        g = np.asarray(groups)
        if g.shape != np.asarray(labels).shape:
            raise ValueError(f"groups must be 1-D like labels, got {g.shape} and {np.asarray(labels).shape}")
        _, first, inv = np.unique(g, return_index=True, return_inverse=True)
        folds = fold_splits(np.asarray(object_ids)[first], np.asarray(labels)[first], n_folds, test_fraction, seed)
        all_idx = np.arange(len(g))
        return [(all_idx[~np.isin(inv, te)], all_idx[np.isin(inv, te)]) for _, te in folds]
    parts_f = 1.0 / test_fraction
    n_parts = int(round(parts_f))
    if abs(parts_f - n_parts) > 1e-6 or n_parts < 2:
        raise ValueError(f"test_fraction={test_fraction} must be 1/P for an integer P >= 2 (0.2 -> 5 parts)")
    if not 1 <= n_folds <= n_parts:
        raise ValueError(f"n_folds={n_folds} must be in 1..{n_parts} for test_fraction={test_fraction}, "
                         "so the folds' test sets stay disjoint")
    strata, _ = _strata(object_ids, labels)
    if len(strata) < n_parts:
        raise ValueError(f"{len(strata)} samples cannot be split into {n_parts} parts")
    rng = np.random.default_rng(seed)
    # deal stratum by stratum with one running counter: each stratum spreads evenly over the parts and the
    # parts' sizes differ by at most one overall
    order = np.concatenate([rng.permutation(np.flatnonzero(strata == s)) for s in rng.permutation(strata.max() + 1)])
    part = np.empty(len(strata), int)
    part[order] = (np.arange(len(order)) + rng.integers(n_parts)) % n_parts
    all_idx = np.arange(len(strata))
    return [(all_idx[part != k], all_idx[part == k]) for k in range(n_folds)]
