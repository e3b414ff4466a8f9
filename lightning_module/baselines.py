"""The cheapest rivals of a grasp-stability model, and statistics that treat objects as the unit of sampling.

Pure functions of arrays (no files, no simulator); ``lightning_module.report`` formats what they return.

Why: with a fixed grip the label is mostly a property of the object (docs/training.md, "Baselines"), so an
accuracy means little until it stands beside what knowing the object alone gives, and the episodes of one object
are not independent draws — an interval that resamples episodes is too narrow. Here:

- *per-object majority*: each object's majority label among the fold's training rows;
- *always-majority*: the majority label of all the fold's training rows (the only label rule that can speak for
  an object never trained on);
- *mass rule*: success iff the catalog mass is below (or above) one threshold, both fitted on the training rows;
- *Coulomb rule*: success iff the weaker pad's force >= c x the object's mass (two pads of friction mu hold when
  2 mu F >= m g), the one parameter c fitted on the training rows;
- *per-object force threshold*: success iff the weaker pad's force >= the object's own threshold, fitted on that
  object's training rows (an object without rows gets one threshold fitted on all rows);
- *lever rule*: a per-object logistic in ln(force) and the grasp's visible lever (`ObjectForceRule` with its
  lever term), success iff P >= 0.5;
- *within-object AUROC*: how well P(success) ranks the grasps of one object, averaged over objects;
- *cluster bootstrap*: a percentile interval of a pooled mean that resamples whole objects.

Training rows enter as counts ``{object_id: (n_failure, n_success)}`` (``metrics.json`` field ``train_counts``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import rankdata

from maniskill_tactile import keys

TrainCounts = Mapping[str, Sequence[int]]


def check_counts(counts: TrainCounts, where: str = "train_counts") -> dict[str, tuple[int, int]]:
    """Validated ``{object_id: (n_failure, n_success)}``; ``where`` names the source in the error."""
    out = {}
    for obj, c in dict(counts).items():
        if len(c) != 2 or any(int(v) != v or v < 0 for v in c):
            raise ValueError(f"{where}: {obj!r} must be [n_failure, n_success] (non-negative integers), got {c!r}")
        out[str(obj)] = (int(c[0]), int(c[1]))
    if not out or sum(a + b for a, b in out.values()) == 0:
        raise ValueError(f"{where}: no training rows")
    return out


def overall_majority(counts: TrainCounts) -> int:
    """The majority label of all training rows; a tie counts as success."""
    c = check_counts(counts)
    return int(sum(s for _, s in c.values()) >= sum(f for f, _ in c.values()))


def object_majority(counts: TrainCounts) -> dict[str, int]:
    """{object_id: its majority training label}; a tied object takes the overall majority."""
    c = check_counts(counts)
    default = overall_majority(c)
    return {o: 1 if s > f else 0 if f > s else default for o, (f, s) in c.items()}


def predict_object_majority(counts: TrainCounts, object_id) -> np.ndarray:
    """0/1 per row of ``object_id``; an object without training rows gets the overall majority."""
    table, default = object_majority(counts), overall_majority(counts)
    return np.array([table.get(str(o), default) for o in np.asarray(object_id)], dtype=int)


@dataclass(frozen=True)
class MassRule:
    """Predict success iff ``mass < threshold`` (``light_succeeds``) or ``mass > threshold`` (otherwise).

    A threshold of ±inf is a constant rule (the training rows favour one label whatever the mass)."""

    threshold: float
    """kg; the midpoint between two adjacent training masses, or ±inf."""
    light_succeeds: bool
    train_acc: float
    """accuracy on the training rows it was fitted on."""

    def predict(self, mass) -> np.ndarray:
        m = np.asarray(mass, dtype=np.float64)
        return ((m < self.threshold) if self.light_succeeds else (m > self.threshold)).astype(int)

    def describe(self) -> str:
        if math.isinf(self.threshold):
            always = int(self.light_succeeds == (self.threshold > 0))
            return "always " + ("success" if always else "failure")
        return f"success iff mass {'<' if self.light_succeeds else '>'} {self.threshold:.3f} kg"


def fit_mass_rule(counts: TrainCounts, mass: Mapping[str, float]) -> MassRule:
    """The single threshold and direction on object mass with the highest training accuracy.

    Candidates: ±inf and the midpoints between adjacent distinct masses of the training objects. Ties go to
    "light succeeds" (the physical prior of a fixed grip), then to the lowest threshold, so the fit is
    deterministic. ``mass``: {object_id: kg}; a training object without a mass is a KeyError naming it."""
    c = check_counts(counts)
    missing = sorted(set(c) - set(mass))
    if missing:
        raise KeyError(f"no mass for training objects {missing}")
    objs = sorted(c)
    m = np.array([float(mass[o]) for o in objs])
    fail = np.array([c[o][0] for o in objs])
    succ = np.array([c[o][1] for o in objs])
    u = np.unique(m)
    cuts = np.concatenate([[-np.inf], (u[:-1] + u[1:]) / 2, [np.inf]])
    best = None
    for light in (True, False):
        for t in cuts:
            pred = (m < t) if light else (m > t)
            correct = int(np.where(pred, succ, fail).sum())
            if best is None or correct > best[0]:
                best = (correct, float(t), light)
    return MassRule(threshold=best[1], light_succeeds=best[2], train_acc=best[0] / int(fail.sum() + succ.sum()))


def object_names(object_id) -> list[str]:
    """Object ids as str, one per row (HDF5 strings read back as bytes)."""
    return [o.decode() if isinstance(o, bytes) else str(o) for o in np.asarray(object_id).reshape(-1)]


@dataclass(frozen=True)
class ObjectForceRule:
    """P(success) = sigmoid(a + b ln F) of the commanded hold force F (N), one (a, b) per training object, fitted on
    its rows; an object without rows gets the fit of all rows pooled (as the per-object majority falls back to the
    overall one). It is what knowing the object gives a force choice: the cheapest rival of a learned predictor
    asked "does this grasp hold at 2 N?" (grasp selection's ``hold_forces``).

    With ``lever`` the logit also has a term c * L of the grasp's lever (`keys.GRASP_LEVER`, m: how far the
    object's visible centroid lies from the closing axis), c shared by the known objects (fitted jointly with their
    (a, b)) and refitted for the pooled fallback: within one object, a grasp far from the centre needs more force."""

    coef: Mapping[str, tuple[float, float]]
    pooled: tuple[float, float]
    lever: tuple[float, float] | None = None  # c per metre: (known objects, pooled fallback); None = no lever term

    def probability(self, object_id, force, lever=None) -> np.ndarray:
        f = np.asarray(force, dtype=np.float64).reshape(-1)
        ids = np.asarray(object_id).reshape(-1)
        if len(ids) != len(f) or not (f > 0).all():
            raise ValueError(f"ObjectForceRule: one force > 0 N per object id, got {len(f)} forces for {len(ids)} ids")
        names = object_names(ids)
        ab = np.array([self.coef.get(o, self.pooled) for o in names], dtype=np.float64).reshape(-1, 2)
        logit = ab[:, 0] + ab[:, 1] * np.log(f)
        if self.lever is not None:
            lv = None if lever is None else np.asarray(lever, dtype=np.float64).reshape(-1)
            if lv is None or len(lv) != len(f) or not np.isfinite(lv).all():
                raise ValueError(f"ObjectForceRule with a lever term needs one finite {keys.GRASP_LEVER!r} (m) per "
                                 f"row, got {None if lv is None else lv.tolist()}")
            known = np.array([o in self.coef for o in names])
            logit = logit + np.where(known, self.lever[0], self.lever[1]) * lv
        return 1.0 / (1.0 + np.exp(-logit))


def _fit_design(design: np.ndarray, y: np.ndarray, ridge: float) -> np.ndarray:
    """Weights of a ridge-penalised logistic regression of y on the columns of ``design`` (Newton's method; the
    ridge keeps an object whose rows all share one label finite)."""
    w = np.zeros(design.shape[1])
    for _ in range(100):
        p = 1.0 / (1.0 + np.exp(-design @ w))
        hess = design.T @ (design * (p * (1 - p))[:, None]) + ridge * np.eye(len(w))
        step = np.linalg.solve(hess, design.T @ (p - y) + ridge * w)
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    return w


def _fit_logistic(x: np.ndarray, y: np.ndarray, ridge: float) -> tuple[float, float]:
    """(a, b) of a ridge-penalised logistic regression of y on x."""
    a, b = _fit_design(np.stack([np.ones_like(x), x], 1), y, ridge)
    return float(a), float(b)


LEVER_UNIT = 0.01  # m: the lever enters the fit in cm, so the ridge weighs its coefficient like the others


def fit_object_force_rule(object_id, force, label, ridge: float = 0.1, lever=None) -> ObjectForceRule:
    """`ObjectForceRule` from training rows: object ids, commanded hold forces (N, > 0) and 0/1 labels; with
    ``lever`` (m, one finite value per row: `keys.GRASP_LEVER`) the rule with a lever term."""
    ids, f, y = (np.asarray(a).reshape(-1) for a in (object_id, force, label))
    if not len(ids) or not len(ids) == len(f) == len(y):
        raise ValueError(f"fit_object_force_rule: object_id, force and label need one entry per row, got "
                         f"{len(ids)}, {len(f)}, {len(y)}")
    if not (f > 0).all():
        raise ValueError("fit_object_force_rule: every commanded hold force must be > 0 N (the rule reads ln F)")
    x, y = np.log(f.astype(np.float64)), y.astype(np.float64)
    if lever is None:
        coef = {str(o): _fit_logistic(x[ids == o], y[ids == o], ridge) for o in np.unique(ids)}
        return ObjectForceRule(coef=coef, pooled=_fit_logistic(x, y, ridge))
    lv = np.asarray(lever, dtype=np.float64).reshape(-1)
    if len(lv) != len(y) or not np.isfinite(lv).all():
        raise ValueError(f"fit_object_force_rule: lever needs one finite value (m) per row, got {len(lv)} values "
                         f"for {len(y)} rows, {int((~np.isfinite(lv)).sum())} not finite")
    objs = np.unique(ids)
    design = np.zeros((len(y), 2 * len(objs) + 1))  # one (a, b) per object, one shared lever coefficient
    for i, o in enumerate(objs):
        rows = ids == o
        design[rows, 2 * i], design[rows, 2 * i + 1] = 1.0, x[rows]
    design[:, -1] = lv / LEVER_UNIT
    w = _fit_design(design, y, ridge)
    coef = {str(o): (float(w[2 * i]), float(w[2 * i + 1])) for i, o in enumerate(objs)}
    pa, pb, pc = _fit_design(np.stack([np.ones_like(x), x, lv / LEVER_UNIT], 1), y, ridge)
    return ObjectForceRule(coef=coef, pooled=(float(pa), float(pb)),
                           lever=(float(w[-1]) / LEVER_UNIT, float(pc) / LEVER_UNIT))


def fit_threshold(x, label) -> tuple[float, float]:
    """(t, training accuracy) of the rule "success iff x >= t" with the best accuracy on (x, label): t is the
    lowest training value reaching it (+inf: always failure), so the fit is deterministic and a separable set gets
    its smallest success. Sorts once: O(n log n)."""
    x, y = np.asarray(x, dtype=np.float64).reshape(-1), np.asarray(label).astype(int).reshape(-1)
    if not len(x) or len(x) != len(y) or not np.isfinite(x).all():
        raise ValueError(f"fit_threshold: one finite value per label needed, got {len(x)} values for {len(y)} labels")
    order = np.argsort(x, kind="stable")
    xs, ys = x[order], y[order]
    u, first = np.unique(xs, return_index=True)
    fail_below = np.concatenate([[0], np.cumsum(1 - ys)])[first]  # failures with x < u_k: called failures
    succ_above = ys.sum() - np.concatenate([[0], np.cumsum(ys)])[first]  # successes with x >= u_k: called held
    correct = np.append(fail_below + succ_above, len(ys) - ys.sum())
    k = int(np.argmax(correct))  # the first maximum: the lowest threshold
    return float(np.append(u, np.inf)[k]), float(correct[k] / len(ys))


@dataclass(frozen=True)
class CoulombRule:
    """Success iff ``force >= c * mass``: two pads of friction mu hold an object of mass m when 2 mu F >= m g, so
    c = g / (2 mu) (N/kg) is the rule's one parameter; ``force`` is the weaker pad's (N)."""

    c: float
    train_acc: float

    def predict(self, force, mass) -> np.ndarray:
        return (np.asarray(force, dtype=np.float64) >= self.c * np.asarray(mass, dtype=np.float64)).astype(int)

    def describe(self) -> str:
        if math.isinf(self.c):
            return "always failure"
        mu = 9.81 / (2 * self.c) if self.c > 0 else float("inf")
        return f"c = {self.c:.2f} N/kg (mu = g / 2c = {mu:.2f})"


def fit_coulomb_rule(force, mass, label) -> CoulombRule:
    """`CoulombRule` from training rows: the weaker pad's force (N), the object's mass (kg, > 0), 0/1 labels."""
    f, m = np.asarray(force, dtype=np.float64).reshape(-1), np.asarray(mass, dtype=np.float64).reshape(-1)
    if len(f) != len(m) or not (m > 0).all():
        raise ValueError(f"fit_coulomb_rule: one mass > 0 kg per force needed, got {len(m)} masses for {len(f)} "
                         f"forces, {int((~(m > 0)).sum())} not > 0")
    c, acc = fit_threshold(f / m, label)
    return CoulombRule(c=c, train_acc=acc)


@dataclass(frozen=True)
class ObjectThresholdRule:
    """Success iff the force >= the object's threshold (N), one per training object, fitted on its rows; an object
    without rows gets ``pooled``, one threshold fitted on all training rows."""

    threshold: Mapping[str, float]
    pooled: float

    def thresholds(self, object_id) -> np.ndarray:
        return np.array([self.threshold.get(o, self.pooled) for o in object_names(object_id)], dtype=np.float64)

    def predict(self, object_id, force) -> np.ndarray:
        f = np.asarray(force, dtype=np.float64).reshape(-1)
        t = self.thresholds(object_id)
        if len(t) != len(f):
            raise ValueError(f"ObjectThresholdRule: one force per object id, got {len(f)} forces for {len(t)} ids")
        return (f >= t).astype(int)

    def describe(self) -> str:
        t = np.array([v for v in self.threshold.values() if np.isfinite(v)])
        spread = f"{np.min(t):.2f}-{np.max(t):.2f} N" if len(t) else "none finite"
        return f"{len(self.threshold)} thresholds, {spread}"


def fit_object_threshold_rule(object_id, force, label) -> ObjectThresholdRule:
    """`ObjectThresholdRule` from training rows: object ids, forces (N) and 0/1 labels."""
    ids, f, y = np.array(object_names(object_id)), np.asarray(force, dtype=np.float64).reshape(-1), np.asarray(label)
    if not len(ids) or not len(ids) == len(f) == len(y):
        raise ValueError(f"fit_object_threshold_rule: object_id, force and label need one entry per row, got "
                         f"{len(ids)}, {len(f)}, {len(y)}")
    return ObjectThresholdRule(threshold={o: fit_threshold(f[ids == o], y[ids == o])[0] for o in np.unique(ids)},
                               pooled=fit_threshold(f, y)[0])


MIN_FORCE = 1e-3  # N: the floor of a force the lever rule takes the log of (a pad that read nothing)


def force_rule_correctness(train, test, mass: Mapping[str, float]) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """The force rules fitted on one fold's ``train`` rows and scored on its ``test`` rows (DataFrames with
    object_id, label (0/1), pad_force (the weaker pad's, N) and, for the lever rule, lever (m, `keys.GRASP_LEVER`)).

    Returns ({rule: 0/1 correctness per test row}, {rule: what was fitted}) for ``FORCE_RULES``: the Coulomb rule
    (needs ``mass`` {object_id: kg} for every row's object), the per-object force threshold and the lever rule (left
    out where a row has no finite lever)."""
    y_tr, y_te = train["label"].to_numpy().astype(int), test["label"].to_numpy().astype(int)
    f_tr, f_te = (d["pad_force"].to_numpy(dtype=np.float64) for d in (train, test))
    o_tr, o_te = (np.array(object_names(d["object_id"])) for d in (train, test))
    missing = sorted((set(o_tr) | set(o_te)) - set(mass))
    if missing:
        raise KeyError(f"force_rule_correctness: no mass for objects {missing}")
    m_tr, m_te = (np.array([float(mass[o]) for o in ids]) for ids in (o_tr, o_te))
    correct, fitted = {}, {}
    coulomb = fit_coulomb_rule(f_tr, m_tr, y_tr)
    correct["coulomb"], fitted["coulomb"] = (coulomb.predict(f_te, m_te) == y_te).astype(int), coulomb.describe()
    threshold = fit_object_threshold_rule(o_tr, f_tr, y_tr)
    correct["force_threshold"] = (threshold.predict(o_te, f_te) == y_te).astype(int)
    fitted["force_threshold"] = threshold.describe()
    if "lever" in train.columns and "lever" in test.columns:
        l_tr, l_te = (d["lever"].to_numpy(dtype=np.float64) for d in (train, test))
        if np.isfinite(l_tr).all() and np.isfinite(l_te).all():
            lever = fit_object_force_rule(o_tr, np.maximum(f_tr, MIN_FORCE), y_tr, lever=l_tr)
            p = lever.probability(o_te, np.maximum(f_te, MIN_FORCE), l_te)
            correct["lever_rule"] = ((p >= 0.5).astype(int) == y_te).astype(int)
            fitted["lever_rule"] = f"lever term {lever.lever[0] * LEVER_UNIT:+.2f} logit per cm"
    return correct, fitted


def best_rule(stats: dict, candidates) -> str | None:
    """The rule among ``candidates`` with the highest pooled accuracy in a `summarize` result (ties: the first
    named); None when none was scored. Chosen on the test rows, so the learned set meets its strongest rival."""
    present = [r for r in candidates if r in stats["rules"]]
    return max(present, key=lambda r: stats["rules"][r]["acc"]) if present else None


@dataclass(frozen=True)
class ForceTable:
    """One commanded hold force per object: the lowest calibration level at which no grasp of the object dropped
    that the strongest level held (paired straight closes of the same grasp from the same start state), so the
    table keeps strongest fixed's success on the calibration episodes while gripping as gently as they allow. An
    object without a row gets `strongest`."""

    level: Mapping[str, float]
    strongest: float

    def level_of(self, object_id) -> np.ndarray:
        return np.array([self.level.get(o, self.strongest) for o in object_names(object_id)], dtype=np.float64)


def fit_force_table(object_id, force, label) -> ForceTable:
    """`ForceTable` from paired straight closes: object ids [E], the commanded levels [E, L] (N, the same per row)
    and 0/1 lift labels [E, L], one row per grasp closed at every level."""
    ids = np.asarray(object_id).reshape(-1)
    f, y = np.asarray(force, dtype=np.float64), np.asarray(label).astype(bool)
    if f.ndim != 2 or y.shape != f.shape or len(ids) != len(f) or not len(ids):
        raise ValueError(f"fit_force_table: object_id [E], force and label [E, L] needed, got {ids.shape}, {f.shape}, "
                         f"{y.shape}")
    if not (f == f[:1]).all() or not (np.diff(f[0]) > 0).all():
        raise ValueError(f"fit_force_table: every row needs the same ascending levels, got {np.unique(f, axis=0).tolist()}")
    level = {}
    for o in np.unique(ids):
        rows = y[ids == o]
        dropped = (rows[:, -1:] & ~rows).sum(0)  # per level: grasps the strongest level held that this one dropped
        level[str(o)] = float(f[0][np.flatnonzero(dropped == 0)[0]])  # the strongest level never drops against itself
    return ForceTable(level=level, strongest=float(f[0, -1]))


def auroc(prob, label) -> float | None:
    """Mann–Whitney AUROC (ties count one half); None unless both classes are present."""
    p, y = np.asarray(prob, dtype=np.float64), np.asarray(label).astype(int)
    n1 = int(y.sum())
    n0 = len(y) - n1
    if n1 == 0 or n0 == 0:
        return None
    r = rankdata(p)
    return float((r[y == 1].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def within_object_aurocs(prob, label, object_id) -> dict[str, float]:
    """{object_id: AUROC of ``prob`` among that object's rows}, for the objects whose rows hold both classes.

    A rule that only knows the object (per-object majority) scores 0.5 on every such object."""
    p, y, o = np.asarray(prob, dtype=np.float64), np.asarray(label).astype(int), np.asarray(object_id).astype(str)
    out = {}
    for obj in sorted(set(o)):
        a = auroc(p[o == obj], y[o == obj])
        if a is not None:
            out[obj] = a
    return out


NEED_MULTIPLES = (1.0, 1.5, 2.0, 3.0)
"""Edges of the force bins in multiples of the force a centred grasp needs (`keys.NEED_FORCE`): below 1x, 1-1.5x,
1.5-2x, 2-3x, above 3x."""


def force_bins(object_id, force, need=None, n_quantiles: int = 4) -> np.ndarray:
    """A bin id per row, so that within one (object, bin) the force is nearly fixed: with ``need`` (N, the force a
    centred grasp of the row's object needs) the bin of force / need among `NEED_MULTIPLES`; without, the row's
    ``n_quantiles``-quantile of the force among its object's rows (quartiles by default; ties share a bin)."""
    ids, f = np.array(object_names(object_id)), np.asarray(force, dtype=np.float64).reshape(-1)
    if len(ids) != len(f):
        raise ValueError(f"force_bins: one force per object id, got {len(f)} forces for {len(ids)} ids")
    if need is not None:
        n = np.asarray(need, dtype=np.float64).reshape(-1)
        if len(n) != len(f) or not (n > 0).all():
            raise ValueError(f"force_bins: one need > 0 N per row, got {len(n)} for {len(f)} rows")
        return np.searchsorted(np.asarray(NEED_MULTIPLES), f / n, side="right")
    out = np.zeros(len(f), dtype=int)
    for o in np.unique(ids):
        rows = ids == o
        rank = (rankdata(f[rows], method="max") - 1) / rows.sum()  # share of the object's rows below or tied
        out[rows] = np.minimum((rank * n_quantiles).astype(int), n_quantiles - 1)
    return out


def within_bin_aurocs(prob, label, object_id, bins) -> dict[tuple[str, int], float]:
    """{(object_id, bin): AUROC of ``prob`` among those rows}, for the cells holding both classes: how well a
    quantity ranks the grasps of one object held at one force (`force_bins`)."""
    ids, b = np.array(object_names(object_id)), np.asarray(bins).reshape(-1)
    p, y = np.asarray(prob, dtype=np.float64).reshape(-1), np.asarray(label).astype(int).reshape(-1)
    out = {}
    for o, k in sorted(set(zip(ids.tolist(), b.tolist(), strict=True))):
        rows = (ids == o) & (b == k)
        a = auroc(p[rows], y[rows])
        if a is not None:
            out[(o, int(k))] = a
    return out


def mixed_bins(label, object_id, bins, low: float = 0.2, high: float = 0.8, min_rows: int = 5) -> dict[str, list]:
    """{object_id: [its bins whose success share lies in [low, high]]} for the objects that have one (a bin with
    at least ``min_rows`` rows): where the force alone leaves the outcome open, so something else must decide."""
    ids, b, y = np.array(object_names(object_id)), np.asarray(bins).reshape(-1), np.asarray(label).astype(int)
    out: dict[str, list] = {}
    for o, k in sorted(set(zip(ids.tolist(), b.tolist(), strict=True))):
        rows = (ids == o) & (b == k)
        if rows.sum() >= min_rows and low <= y[rows].mean() <= high:
            out.setdefault(o, []).append(int(k))
    return out


def cluster_bootstrap(values, clusters, n_boot: int = 2000, seed: int = 0, level: float = 0.95,
                      chunk: int = 250) -> tuple[float, float]:
    """Percentile interval of the pooled mean of ``values`` when whole clusters are resampled with replacement.

    ``values``: one number per row (1/0 correct, or a paired difference of two rules' correctness); ``clusters``:
    the row's object id. Each replicate draws as many clusters as there are, with replacement, and takes
    sum(values) / rows over the drawn clusters, so an object's rows stay together. One row per cluster
    (``clusters=np.arange(n)``) is the ordinary bootstrap over episodes. Seeded: the same inputs give the same
    interval. Replicates are drawn ``chunk`` at a time to bound memory with many clusters."""
    v = np.asarray(values, dtype=np.float64)
    c = np.asarray(clusters)
    if v.ndim != 1 or v.shape != c.shape or not len(v):
        raise ValueError(f"values and clusters must be non-empty 1-D of equal length, got {v.shape} and {c.shape}")
    if not 0 < level < 1 or n_boot < 1:
        raise ValueError(f"level must be in (0, 1) and n_boot >= 1, got {level}, {n_boot}")
    _, inv = np.unique(c, return_inverse=True)
    sums, rows = np.bincount(inv, weights=v), np.bincount(inv).astype(np.float64)
    rng = np.random.default_rng(seed)
    stats = []
    for start in range(0, n_boot, chunk):
        idx = rng.integers(len(sums), size=(min(chunk, n_boot - start), len(sums)))
        stats.append(sums[idx].sum(1) / rows[idx].sum(1))
    lo, hi = np.quantile(np.concatenate(stats), [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


RULES = ("object_majority", "always_majority", "mass_rule", "coulomb", "force_threshold", "lever_rule")
"""The baselines ``rule_correctness`` (the first three) and ``force_rule_correctness`` (the rest) add, as columns
``correct_<rule>``, beside ``correct_model``."""
FORCE_RULES = ("coulomb", "force_threshold", "lever_rule")
"""The rules that read the force: the rivals of a learned set that reads it too."""
USES = {
    "object_majority": "which object",
    "always_majority": "nothing (the training rows' label share)",
    "mass_rule": "the object's mass",
    "coulomb": "the object's mass + the weaker pad's force",
    "force_threshold": "which object + the weaker pad's force",
    "lever_rule": "which object + the weaker pad's force + the visible lever (overhead depth)",
}
"""What each rule knows of a test row: the information a learned set must also have to be compared with it."""
USES_UNSEEN = {
    **USES,
    "force_threshold": "the weaker pad's force (one threshold of all training rows: the object is unseen)",
    "lever_rule": "the weaker pad's force + the visible lever (one fit of all training rows: the object is unseen)",
}
"""``USES`` for an object without training rows (unknown objects), where the per-object rules fall back."""


def rule_correctness(rows, counts: TrainCounts | None = None, mass: Mapping[str, float] | None = None,
                     threshold: float = 0.5, where: str = "train_counts"):
    """One run's evaluated rows (a DataFrame with object_id, label, prob) with 0/1 columns ``correct_model``
    (prob >= threshold) and, given the run's training ``counts``, ``correct_object_majority`` and
    ``correct_always_majority``; given ``mass`` ({object_id: kg} for every training and evaluated object) also
    ``correct_mass_rule``, the rule fitted on ``counts``."""
    y = rows["label"].to_numpy().astype(int)
    out = rows.assign(correct_model=((rows["prob"].to_numpy() >= threshold).astype(int) == y).astype(int))
    if counts is None:
        return out
    counts = check_counts(counts, where)
    out["correct_object_majority"] = (predict_object_majority(counts, rows["object_id"]) == y).astype(int)
    out["correct_always_majority"] = (np.full(len(y), overall_majority(counts)) == y).astype(int)
    if mass is not None:
        rule = fit_mass_rule(counts, mass)
        out["correct_mass_rule"] = (rule.predict(rows["object_id"].astype(str).map(mass)) == y).astype(int)
    return out


def summarize(rows, n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> dict:
    """Accuracy, spread and object-level intervals of the model and each baseline present in ``rows``.

    ``rows``: ``rule_correctness`` outputs of several runs (one modality set, its folds) concatenated, with a
    ``run`` column naming the run and ``sample_id``. A sample seen by several runs (unknown objects: one per fold)
    is one sample and several evaluations. Returns::

        {"n_samples": distinct sample ids, "n_evaluations": rows, "n_objects": distinct objects,
         "rules": {"model" | <rule>: {"acc": pooled mean, "fold_mean", "fold_std": over runs, "ci": (lo, hi)}},
         "minus": {<rule>: {"diff": pooled acc(model) - acc(rule), "ci": (lo, hi)}},
         "within_auroc": {"mean": over (run, object) pairs with both classes or None, "pairs", "objects"},
         "within_bin_auroc": as within_auroc over (run, object, force bin) cells, where rows has force_bin}

    Every interval is ``cluster_bootstrap`` over objects with the same seed, so each rule is resampled on the
    same objects; a difference is paired row by row."""
    obj = rows["object_id"].astype(str).to_numpy()
    names = ["model", *(r for r in RULES if f"correct_{r}" in rows.columns)]
    out = {"n_samples": int(rows["sample_id"].nunique()), "n_evaluations": len(rows),
           "n_objects": int(len(set(obj))), "rules": {}, "minus": {}}
    for name in names:
        col = rows[f"correct_{name}"].astype(float)
        per_run = col.groupby(rows["run"]).mean()
        out["rules"][name] = {"acc": float(col.mean()), "fold_mean": float(per_run.mean()),
                              "fold_std": float(per_run.std(ddof=1)) if len(per_run) > 1 else 0.0,
                              "ci": cluster_bootstrap(col.to_numpy(), obj, n_boot, seed, level)}
    model = rows["correct_model"].to_numpy(dtype=np.float64)
    for name in names[1:]:
        d = model - rows[f"correct_{name}"].to_numpy(dtype=np.float64)
        out["minus"][name] = {"diff": float(d.mean()), "ci": cluster_bootstrap(d, obj, n_boot, seed, level)}
    pairs = [(o, a) for _, g in rows.groupby("run")
             for o, a in within_object_aurocs(g["prob"], g["label"], g["object_id"]).items()]
    out["within_auroc"] = {"mean": float(np.mean([a for _, a in pairs])) if pairs else None, "pairs": len(pairs),
                           "objects": len({o for o, _ in pairs})}
    if "force_bin" in rows.columns:  # (run, object, force bin) cells: the model's ranking at a nearly fixed force
        cells = [(c, a) for _, g in rows.groupby("run")
                 for c, a in within_bin_aurocs(g["prob"], g["label"], g["object_id"], g["force_bin"]).items()]
        out["within_bin_auroc"] = {"mean": float(np.mean([a for _, a in cells])) if cells else None,
                                   "cells": len(cells), "objects": len({o for (o, _), _ in cells})}
    return out
