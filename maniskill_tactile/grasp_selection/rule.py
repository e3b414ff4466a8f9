"""The grasp-selection rule and the arms it is compared with, on [B,K] arrays: pure numpy, no simulator.

`choose` is the rule (the predictor's pick among K candidates); `SelectionResult` holds one batch of episodes with
every candidate's outcome, so each arm (planner's first choice, first valid, random, oracle, predictor) is a gather.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from maniskill_tactile import keys


def _selectable_score(prob: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """[B,K] probabilities, -inf where a candidate is not selectable (`valid` False); where no candidate of a
    sub-scene is selectable, its raw probabilities."""
    return np.where(valid | ~valid.any(1, keepdims=True), prob, -np.inf)


def choose(prob: np.ndarray, valid: np.ndarray, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """[B,K] probabilities and selectability -> ([B,K] score, [B] chosen index).

    A candidate that is not selectable (`valid` False: by default, any the validity rule rejects) scores -inf (it
    would not be lifted); where no candidate of a sub-scene is selectable the raw probabilities rank them. The
    choice is the argmax of the score, except that a selectable first choice (index 0) is kept unless another
    candidate beats its probability by more than `margin` (0 = plain argmax). Ties go to the lower index, i.e.
    towards the planner's first choice.
    """
    score = _selectable_score(prob, valid)
    best = score.argmax(1)
    keep_first = valid[:, 0] & (score.max(1) - score[:, 0] <= margin)
    return score, np.where(keep_first, 0, best)


def choose_gentle(prob: np.ndarray, valid: np.ndarray, force: np.ndarray, tau: float) -> np.ndarray:
    """[B] chosen index of the gentlest grasp predicted to hold: among the selectable candidates with P(success) >=
    `tau`, the lowest hold force (ties: the higher P, then the lower index); where none reaches `tau`, the most
    likely selectable one (as `choose` with margin 0)."""
    score = _selectable_score(prob, valid)
    sure = score >= tau
    # lexicographic: force ascending, then probability descending (index ascending breaks the rest: argmin's rule)
    key = np.where(sure, force - 1e-9 * prob, np.inf)
    return np.where(sure.any(1), key.argmin(1), score.argmax(1))


def choose_first_sure(prob: np.ndarray, valid: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """([B] chosen index, [B] bool sure): the first selectable candidate, in probe order, with P(success) >= `tau`
    -- a robot that stops probing there and lifts what it holds (with force levels, the gentlest level of the
    first grasp it trusts); where none reaches `tau`, the most likely selectable one (as `choose` with margin 0)
    and sure is False."""
    score = _selectable_score(prob, valid)
    sure = score >= tau
    return np.where(sure.any(1), sure.argmax(1), score.argmax(1)), sure.any(1)


def _first_grasp(valid: np.ndarray, n_levels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grasp-major [B, K x L] selectability -> ([B] first grasp with a selectable level, 0 where none; [B,L] its
    levels' selectability; [B] its last selectable level, L-1 where none)."""
    b, kl = valid.shape
    if kl % n_levels:
        raise ValueError(f"{kl} candidates are not grasps x {n_levels} levels")
    g_valid = valid.reshape(b, -1, n_levels)
    first = g_valid.any(2).argmax(1)
    levels = g_valid[np.arange(b), first]
    return first, levels, n_levels - 1 - levels[:, ::-1].argmax(1)


def choose_first_valid_gentle(prob: np.ndarray, valid: np.ndarray, tau: float, n_levels: int
                              ) -> tuple[np.ndarray, np.ndarray]:
    """([B] chosen index, [B] bool held) of a robot that stops at the first selectable grasp: candidates are
    grasp-major, `n_levels` force levels per grasp in probe (ascending) order. It lifts that grasp, as held, at its
    first selectable level with P(success) >= `tau`, else at its last selectable level (its strongest); the
    predictor only lowers the force. Where no grasp is selectable: `choose_first_sure`'s fallback, held False."""
    try:
        first, levels, last = _first_grasp(valid, n_levels)
    except ValueError as e:
        raise ValueError(f"choose_first_valid_gentle: {e}") from None
    b = len(prob)
    sure = levels & (prob.reshape(b, -1, n_levels)[np.arange(b), first] >= tau)
    level = np.where(sure.any(1), sure.argmax(1), last)
    held = valid.any(1)
    return np.where(held, first * n_levels + level, choose_first_sure(prob, valid, tau)[0]), held


def first_valid_index(valid: np.ndarray, n_levels: int) -> np.ndarray:
    """[B] index of the *first valid* arm's capture among grasp-major K x `n_levels` candidates, `valid` [B, K x L]:
    the first grasp with a valid level, at its last valid level (where its squeeze test ends); grasp 0's last level
    where none is valid."""
    first, _, last = _first_grasp(valid, n_levels)
    return first * n_levels + last


def first_valid_capture(reasons: list[list[str]], n_levels: int) -> np.ndarray:
    """`first_valid_index` of the validity rule's own verdict on [B][K x L] reject reasons (not `skip_reasons`)."""
    return first_valid_index(selectable_mask(reasons), n_levels)


def selectable_mask(reasons: list[list[str]], skip: Sequence[str] = keys.REJECT_REASONS) -> np.ndarray:
    """[B][K] reject reasons -> [B,K] bool, True where the candidate was kept ("") or its reason is not in `skip`."""
    return np.array([[r == "" or r not in skip for r in row] for row in reasons], dtype=bool)


def check_skip_reasons(skip: Sequence[str] | None) -> tuple[str, ...]:
    """None -> every reject reason (the validity rule decides what may be lifted); else checked against keys."""
    if skip is None:
        return keys.REJECT_REASONS
    bad = [r for r in skip if r not in keys.REJECT_REASONS]
    if bad:
        raise ValueError(f"skip_reasons: unknown reject reasons {bad}; expected a subset of {list(keys.REJECT_REASONS)}")
    return tuple(skip)


def also_chooses(skip: Sequence[str] | None) -> list[str]:
    """The reject reasons whose candidates may still be chosen under `skip` (none for the validity rule)."""
    skip = check_skip_reasons(skip)
    return [r for r in keys.REJECT_REASONS if r not in skip]


@dataclass
class SelectionResult:
    """One selection episode per sub-scene (B), K candidates each."""

    seeds: list[int]
    object_id: list[str]
    candidates: np.ndarray  # [B,K,6] keys.GRASP layout; candidate 0 = the planner's first choice
    probability: np.ndarray  # [B,K] predictor's P(success) at the capture
    score: np.ndarray  # [B,K] probability, -inf where the candidate was rejected (unless all were)
    reject_reason: list[list[str]]  # [B][K], "" = valid
    chosen: np.ndarray  # [B] int, `choose` of the score
    label: np.ndarray  # [B,K] bool, lift outcome of every candidate
    timings: dict[str, float] = field(default_factory=dict)
    skip_reasons: tuple[str, ...] = keys.REJECT_REASONS  # reject reasons whose candidates are never chosen
    samples: list[dict] | None = None  # with record=True: [K] dataset rows ([B, ...] arrays), lift label set
    member_probability: np.ndarray | None = None  # [B,M,K] each ensemble member's P(success) (probability = mean)
    hold_force: np.ndarray | None = None  # [B,K] N, each candidate's commanded hold force (with hold_forces)

    def _at(self, idx: np.ndarray) -> np.ndarray:
        return self.label[np.arange(len(idx)), idx]

    @property
    def valid(self) -> np.ndarray:
        """[B,K] bool, the candidates the validity rule keeps."""
        return selectable_mask(self.reject_reason)

    @property
    def selectable(self) -> np.ndarray:
        """[B,K] bool, the candidates the predictor may choose (valid, or rejected for a reason not skipped)."""
        return selectable_mask(self.reject_reason, self.skip_reasons)

    @property
    def predictor_label(self) -> np.ndarray:
        """[B] bool, lift of the chosen candidate."""
        return self._at(self.chosen)

    @property
    def planner_label(self) -> np.ndarray:
        """[B] bool, lift of candidate 0 (the planner's first choice)."""
        return self.label[:, 0]

    @property
    def filter_label(self) -> np.ndarray:
        """[B] bool, lift of the first candidate the validity rule keeps (the filter alone, no predictor)."""
        return self._at(choose(np.zeros(self.label.shape), self.valid)[1])

    @property
    def oracle_label(self) -> np.ndarray:
        """[B] bool, some candidate held: the best any ranking of these K candidates could do."""
        return self.label.any(1)

    @property
    def random_success(self) -> np.ndarray:
        """[B] float, expected success of a uniformly random pick among the K candidates."""
        return self.label.mean(1)
