"""Filtering and balancing (paper §III-F) as pure functions on counts and label lists.

Rules, in order:
1. at most ``max_per_object`` valid attempts per object;
2. successes and failures as even as the data allows: the smaller class is kept whole and the larger one fills
   the rest (700 valid with 200 successes -> 200 successes + 300 failures);
3. an object with fewer than ``unknown_below`` valid attempts becomes an "unknown" (held-out) object, unless the
   split is fixed by the config;
4. a global ``num_samples`` budget on the known objects (the paper's 10,000 = 20 known objects x 500; its unknown
   objects are a held-out test set on top): a common per-object cap is lowered (water filling) until the known
   total fits, and each object is re-balanced at its new size.
Which rows are taken is deterministic: the earliest attempts of each class.
"""

from __future__ import annotations

from dataclasses import dataclass

KNOWN = "known"
UNKNOWN = "unknown"


def balanced_counts(successes: int, failures: int, n: int) -> tuple[int, int]:
    """(successes, failures) to keep for a sample of at most ``n`` rows, as even as the data allows."""
    if min(successes, failures, n) < 0:
        raise ValueError(f"counts must be >= 0, got successes={successes} failures={failures} n={n}")
    n = min(n, successes + failures)
    n_s = min(successes, n // 2)
    n_f = min(failures, n - n_s)
    n_s = min(successes, n - n_f)  # failures ran short: successes fill the rest
    return n_s, n_f


def budget_cap(sizes: list[int], budget: int | None) -> int | None:
    """Largest common cap c with sum(min(s, c)) <= budget (None = no budget needed)."""
    if budget is None or sum(sizes) <= budget:
        return None
    if budget < 0:
        raise ValueError(f"num_samples must be >= 0, got {budget}")
    lo, hi = 0, max(sizes)
    while lo < hi:  # binary search the largest feasible cap
        mid = (lo + hi + 1) // 2
        if sum(min(s, mid) for s in sizes) <= budget:
            lo = mid
        else:
            hi = mid - 1
    return lo


@dataclass(frozen=True)
class ObjectPlan:
    """What balancing keeps of one object."""

    object_id: str
    valid: int
    valid_successes: int
    successes: int  # kept
    failures: int  # kept
    split: str

    @property
    def total(self) -> int:
        return self.successes + self.failures


def plan_balance(
    counts: dict[str, tuple[int, int]],
    max_per_object: int = 500,
    unknown_below: int | None = None,
    split: dict[str, str] | None = None,
    num_samples: int | None = None,
) -> dict[str, ObjectPlan]:
    """Per-object keep counts from ``counts[object_id] = (valid successes, valid failures)``.

    ``split`` fixes known/unknown per object (objects missing from it default to "known"); without it, objects
    with fewer than ``unknown_below`` (default ``max_per_object``) valid attempts are "unknown". The
    ``num_samples`` budget applies to the known objects together.
    """
    unknown_below = max_per_object if unknown_below is None else unknown_below
    for obj, s in (split or {}).items():
        if s not in (KNOWN, UNKNOWN):
            raise ValueError(f"balance split of {obj!r} must be 'known' or 'unknown', got {s!r}")
    sizes = {o: min(max_per_object, s + f) for o, (s, f) in counts.items()}
    if split is not None:
        which = {o: split.get(o, KNOWN) for o in counts}
    else:
        which = {o: UNKNOWN if s + f < unknown_below else KNOWN for o, (s, f) in counts.items()}
    cap = budget_cap([sizes[o] for o in counts if which[o] == KNOWN], num_samples)
    plans = {}
    for obj, (s, f) in counts.items():
        n = sizes[obj] if cap is None or which[obj] == UNKNOWN else min(sizes[obj], cap)
        n_s, n_f = balanced_counts(s, f, n)
        plans[obj] = ObjectPlan(obj, s + f, s, n_s, n_f, which[obj])
    return plans


def take_rows(labels: list[int], n_successes: int, n_failures: int) -> list[int]:
    """Positions (in attempt order) of the first ``n_successes`` successes and first ``n_failures`` failures."""
    out, got_s, got_f = [], 0, 0
    for i, y in enumerate(labels):
        if y and got_s < n_successes:
            out.append(i)
            got_s += 1
        elif not y and got_f < n_failures:
            out.append(i)
            got_f += 1
    if got_s < n_successes or got_f < n_failures:
        raise ValueError(
            f"asked for {n_successes} successes + {n_failures} failures, have {got_s} + {got_f} in {len(labels)} rows"
        )
    return out
