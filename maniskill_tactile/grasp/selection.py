"""Grasp selection by a stability predictor: score K candidate grasps from one saved state, lift the best.

Per test episode (batched over the env's sub-scenes): reset with the episode seed and plan the first choice;
save the state; draw K-1 more candidates around the first choice (seeded `GraspPerturbation`); for each candidate
restore the state, run `execute_grasp` up to the capture, ask the predictor for P(success), then lift it. Every
candidate's outcome is recorded, so one episode compares "lift what the planner says", "lift what the predictor
picks", "lift the first valid one", a random pick (the mean over candidates) and the best of the K (oracle: the
most any ranking of these candidates could reach) -- all on the same grasps from the same state.

The predictor is anything with ``predict(batch: dict[dataset key, array [B, ...]]) -> [B] probabilities``
(`lightning_module.predictor.GraspStabilityPredictor`), so this module needs no Lightning. One that also has
``member_probabilities(batch) -> [M,B]`` (`EnsemblePredictor`) has every member's probabilities stored, so `replay`
can answer "what would one member alone, fewer candidates, or another margin have chosen" from the same episodes.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import torch

from maniskill_tactile import keys
from maniskill_tactile.grasp.episode import (
    EpisodeConfig,
    episode_sample,
    execute_grasp,
    lift_and_label,
    plan_grasp,
    reject_reasons,
    reset_episode,
)
from maniskill_tactile.grasp.planner import AnalyticPlanner, Grasp, GraspPerturbation, GraspPlanner

log = logging.getLogger(__name__)


class Predictor(Protocol):
    def predict(self, batch: dict) -> np.ndarray: ...


# ------------------------------------------------------------------------------------------------ state
@dataclass
class EpisodeSnapshot:
    """Everything an attempt depends on after `reset_episode`, so a restore replays it exactly.

    The env's `get_state_dict()` (ManiSkill's poses, velocities and controller state, plus the task's initial object
    pose, lift start and joint drive targets: `TactileGraspStabilityEnv.get_state_dict`), the tactile noise generator
    (one for all sub-scenes, so not in the batched state dict) and the step counter.
    """

    state: dict
    tactile_rng: torch.Tensor | None
    elapsed_steps: torch.Tensor


def _clone(x):
    return {k: _clone(v) for k, v in x.items()} if isinstance(x, dict) else x.clone()


def save_episode_state(env) -> EpisodeSnapshot:
    base = env.unwrapped
    gen = getattr(base.tactile, "generator", None)
    return EpisodeSnapshot(
        state=_clone(base.get_state_dict()),
        tactile_rng=None if gen is None else gen.get_state(),
        elapsed_steps=base.elapsed_steps.clone(),
    )


def restore_episode_state(env, snap: EpisodeSnapshot) -> None:
    base = env.unwrapped
    base.set_state_dict(_clone(snap.state))
    if snap.tactile_rng is not None:
        base.tactile.generator.set_state(snap.tactile_rng)
    base._elapsed_steps = snap.elapsed_steps.clone()  # BaseEnv has no setter for its TimeLimit counter


# ------------------------------------------------------------------------------------------------ candidates
def candidate_grasps(first: Grasp, k: int, perturbation: GraspPerturbation, seeds: list[int]) -> list[Grasp]:
    """[first choice, K-1 perturbations of it]; candidate j's noise depends only on (perturbation.seed, j, seed)."""
    if k < 1:
        raise ValueError(f"k (candidates per episode) must be >= 1, got {k}")
    out = [first]
    for j in range(1, k):
        sub = int(np.random.SeedSequence([int(perturbation.seed), j]).generate_state(1)[0])
        out.append(dataclasses.replace(perturbation, seed=sub).apply(first, seeds))
    return out


def choose(prob: np.ndarray, valid: np.ndarray, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """[B,K] probabilities and selectability -> ([B,K] score, [B] chosen index).

    A candidate that is not selectable (`valid` False: by default, any the validity rule rejects) scores -inf (it
    would not be lifted); where no candidate of a sub-scene is selectable the raw probabilities rank them. The
    choice is the argmax of the score, except that a selectable first choice (index 0) is kept unless another
    candidate beats its probability by more than `margin` (0 = plain argmax). Ties go to the lower index, i.e.
    towards the planner's first choice.
    """
    score = np.where(valid | ~valid.any(1, keepdims=True), prob, -np.inf)
    best = score.argmax(1)
    keep_first = valid[:, 0] & (score.max(1) - score[:, 0] <= margin)
    return score, np.where(keep_first, 0, best)


# ------------------------------------------------------------------------------------------------ selection
def selectable_mask(reasons: list[list[str]], skip: Sequence[str] = keys.REJECT_REASONS) -> np.ndarray:
    """[B][K] reject reasons -> [B,K] bool, True where the candidate was kept ("") or its reason is not in `skip`."""
    return np.array([[r == "" or r not in skip for r in row] for row in reasons], dtype=bool)


def also_chooses(skip: Sequence[str] | None) -> list[str]:
    """The reject reasons whose candidates may still be chosen under `skip` (none for the validity rule)."""
    skip = check_skip_reasons(skip)
    return [r for r in keys.REJECT_REASONS if r not in skip]


def check_skip_reasons(skip: Sequence[str] | None) -> tuple[str, ...]:
    """None -> every reject reason (the validity rule decides what may be lifted); else checked against keys."""
    if skip is None:
        return keys.REJECT_REASONS
    bad = [r for r in skip if r not in keys.REJECT_REASONS]
    if bad:
        raise ValueError(f"skip_reasons: unknown reject reasons {bad}; expected a subset of {list(keys.REJECT_REASONS)}")
    return tuple(skip)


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


def select_grasps(
    env,
    predictor: Predictor,
    planner: GraspPlanner,
    seeds: list[int],
    k: int = 8,
    perturbation: GraspPerturbation | None = None,
    config: EpisodeConfig | None = None,
    planner_perturbation: GraspPerturbation | None = None,
    margin: float = 0.0,
    skip_reasons: Sequence[str] | None = None,
    record: bool = False,
) -> SelectionResult:
    """Score K candidates per sub-scene with `predictor` and lift every one; `chosen` = `choose(..., margin)`.

    `perturbation` draws candidates 1..K-1 around the first choice (default `GraspPerturbation()`);
    `planner_perturbation` (default none) perturbs the first choice itself, as `run_grasp_episode(env, seeds,
    planner, planner_perturbation)` does, so the first choice's lift is the same attempt as in a collected dataset.
    Each candidate is lifted straight after its capture (the same as restoring and re-executing it: restores are
    exact), which costs K lifts instead of K captures plus up to 3 executions and lifts for the compared arms.
    `skip_reasons` (default: every reject reason) are the reasons whose candidates are never chosen; a predictor
    trained on every candidate (`record=True` data) can also rank the ones the dataset's validity rule rejects.
    `record=True` keeps each candidate's dataset row, with its lift label, in `samples`.
    """
    cfg = config or EpisodeConfig()
    skip = check_skip_reasons(skip_reasons)
    perturbation = perturbation or GraspPerturbation()
    timings = {"reset": 0.0, "plan": 0.0, "score": 0.0, "predict": 0.0, "lift": 0.0}
    t = time.perf_counter()
    cmd = reset_episode(env, seeds)
    timings["reset"] = time.perf_counter() - t
    t = time.perf_counter()
    first = plan_grasp(env, planner, planner_perturbation, seeds)
    snap = save_episode_state(env)
    cands = candidate_grasps(first, k, perturbation, seeds)
    timings["plan"] = time.perf_counter() - t

    members = getattr(predictor, "member_probabilities", None)
    probs, member_probs, reasons, labels, samples = [], [], [], [], []
    for cand in cands:
        t = time.perf_counter()
        restore_episode_state(env, snap)
        ex = execute_grasp(env, cand, cfg, cmd)
        timings["score"] += time.perf_counter() - t
        t = time.perf_counter()
        batch = episode_sample(env, seeds, ex, torch.zeros_like(ex.unstable))
        batch.pop(keys.LABEL)  # not known before the lift
        if members is None:
            probs.append(np.asarray(predictor.predict(batch), dtype=np.float64).reshape(-1))
        else:
            member_probs.append(np.asarray(members(batch), dtype=np.float64).reshape(-1, len(seeds)))  # [M,B]
            probs.append(member_probs[-1].mean(0))
        reasons.append(reject_reasons(ex, cfg))
        timings["predict"] += time.perf_counter() - t
        t = time.perf_counter()
        labels.append(lift_and_label(env, ex, cfg).cpu().numpy().astype(bool))
        timings["lift"] += time.perf_counter() - t
        if record:
            samples.append({**batch, keys.LABEL: labels[-1].astype(np.uint8)})  # as episode_sample writes it
    prob = np.stack(probs, axis=1)  # [B,K]
    reason = [list(r) for r in zip(*reasons, strict=True)]  # [B][K]
    score, chosen = choose(prob, selectable_mask(reason, skip).reshape(prob.shape), margin)
    base = env.unwrapped
    return SelectionResult(
        seeds=[int(s) for s in seeds],
        object_id=list(base.sub_object_ids),
        candidates=torch.stack([c.as_array() for c in cands], dim=1).cpu().numpy(),
        probability=prob,
        score=score,
        reject_reason=reason,
        chosen=chosen,
        label=np.stack(labels, axis=1),
        timings=timings,
        skip_reasons=skip,
        samples=samples if record else None,
        member_probability=np.stack(member_probs, axis=2).transpose(1, 0, 2) if member_probs else None,
    )


# ------------------------------------------------------------------------------------------------ evaluation
RATES = (
    "planner_success",
    "predictor_success",
    "filter_success",
    "random_success",
    "oracle_success",
    "chose_first_share",
)


def _rates(rows: list[tuple[bool, ...]]) -> dict[str, Any]:
    """Episode count and the mean of each RATES column over `rows`."""
    arr = np.array(rows, dtype=float).reshape(len(rows), len(RATES))
    mean = arr.mean(0) if len(rows) else np.full(len(RATES), float("nan"))
    return {"episodes": len(rows), **{k: float(m) for k, m in zip(RATES, mean, strict=True)}}


def evaluate_selection(
    env_factory: Callable[[str], Any],
    predictor: Predictor,
    object_ids: Sequence[str] | Mapping[str, Sequence[str]],
    episodes_per_object: int,
    k: int = 8,
    seed: int = 0,
    planner: GraspPlanner | None = None,
    perturbation: GraspPerturbation | None = None,
    planner_perturbation: GraspPerturbation | None = None,
    config: EpisodeConfig | None = None,
    progress: bool = True,
    margin: float = 0.0,
    skip_reasons: Sequence[str] | None = None,
    on_result: Callable[[str, str, SelectionResult, int], None] | None = None,
) -> dict:
    """Success of the planner's first choice vs. the predictor's pick over `episodes_per_object` seeded episodes.

    `object_ids`: a list (all "known") or {split: [ids]} (e.g. {"known": [...], "unknown": [...]}).
    `env_factory(object_id)` builds the env for one object (its `num_envs` sub-scenes run episodes in parallel;
    the caller closes nothing: envs are closed here). Episode seeds are `derive_seed(seed, "grasp_selection",
    object, 0, episode)`, disjoint from the collection's seeds. `on_result(split, object_id, result, n)` (e.g. a
    `CandidateRecorder`) gets every batch's `SelectionResult`, recorded (`samples` set), of which the first `n`
    sub-scenes are real episodes. Returns the `grasp_selection.json` dict.
    """
    from tqdm import tqdm

    if episodes_per_object < 1:
        raise ValueError(f"episodes_per_object must be >= 1, got {episodes_per_object}")
    splits = dict(object_ids) if isinstance(object_ids, Mapping) else {"known": list(object_ids)}
    planner = planner or AnalyticPlanner()
    total = episodes_per_object * sum(len(v) for v in splits.values())
    bar = tqdm(total=total, desc="grasp selection", unit="episode", disable=not progress)
    out: dict = {
        "splits": {},
        "k": int(k),
        "seed": int(seed),
        "episodes_per_object": int(episodes_per_object),
        "margin": float(margin),
        "skip_reasons": list(check_skip_reasons(skip_reasons)),
    }
    env = None
    try:
        for split, ids in splits.items():
            split_rows, per_object = [], {}
            for oid in ids:
                # the next env before closing the last: SAPIEN keeps its compiled shaders while one env lives
                old, env = env, env_factory(oid)
                if old is not None:
                    old.close()
                record = None if on_result is None else (lambda r, n, s=split, o=oid: on_result(s, o, r, n))
                rows, details = _evaluate_object(
                    env, predictor, planner, oid, episodes_per_object, k, seed, perturbation, config,
                    planner_perturbation, margin, bar, skip_reasons, record,
                )  # fmt: skip
                per_object[oid] = {**_rates(rows), "episodes_detail": details}
                split_rows += rows
                log.info("%s/%s: %s", split, oid, {r: round(per_object[oid][r], 3) for r in RATES})
            out["splits"][split] = {**_rates(split_rows), "per_object": per_object}
    finally:
        if env is not None:
            env.close()
    bar.close()
    return out


def _evaluate_object(
    env, predictor, planner, oid, episodes, k, seed, perturbation, config, planner_perturbation, margin, bar,
    skip_reasons=None, record=None,
) -> tuple[list[tuple[float, ...]], list[dict]]:
    """The RATES rows and per-episode details of one object's `episodes` selection episodes."""
    from maniskill_tactile.collect.seeds import derive_seed

    b = env.unwrapped.num_envs
    seeds = [derive_seed(seed, "grasp_selection", oid, 0.0, i) for i in range(episodes)]
    rows, details = [], []
    for i in range(0, len(seeds), b):
        part = seeds[i : i + b]
        n = len(part)
        part = part + part[-1:] * (b - n)  # a batched env runs b episodes: pad, drop the padding
        r = select_grasps(env, predictor, planner, part, k, perturbation, config, planner_perturbation, margin,
                          skip_reasons, record=record is not None)  # fmt: skip
        if record is not None:
            record(r, n)
        rows += _rows(r, n)
        details += _details(r, n)
        bar.update(n)
    return rows, details


def _rows(r: SelectionResult, n: int) -> list[tuple[float, ...]]:
    """The RATES row of each of the first `n` sub-scenes of `r`."""
    cols = (r.planner_label, r.predictor_label, r.filter_label, r.random_success, r.oracle_label, r.chosen == 0)
    return [tuple(float(c[j]) for c in cols) for j in range(n)]


def _details(r: SelectionResult, n: int) -> list[dict]:
    """The `episodes_detail` entries (what `replay` needs) of the first `n` sub-scenes of `r`."""
    out = []
    for j in range(n):
        d = {
            "seed": int(r.seeds[j]),
            "probability": [round(float(x), 6) for x in r.probability[j]],
            "label": [int(x) for x in r.label[j]],
            "valid": r.valid[j].tolist(),
            "reason": list(r.reject_reason[j]),
            "chosen": int(r.chosen[j]),
        }
        if r.member_probability is not None:
            d["member_probability"] = [[round(float(x), 6) for x in m] for m in r.member_probability[j]]
        out.append(d)
    return out


def episode_details(split: dict) -> list[dict]:
    """The per-episode details of one split of a `grasp_selection.json` result, over all its objects."""
    return [e for o in split.get("per_object", {}).values() for e in o.get("episodes_detail", [])]


def _from_details(
    details: list[dict], object_id: str, k: int | None, member: int | None, margin: float, skip: tuple[str, ...]
) -> SelectionResult:
    """The `SelectionResult` (no poses, images or timings) of recorded episodes, choosing again among their first
    `k` candidates by `member`'s probabilities (None: the run's own) under `margin` and `skip`."""
    if member is not None:
        counts = {len(e.get("member_probability", [])) for e in details}
        if min(counts) <= member:
            raise ValueError(f"replay: member={member}, but the episodes store {min(counts)} members' probabilities "
                             "(only a run with several checkpoints stores member_probability)")
    prob = np.array([(e["probability"] if member is None else e["member_probability"][member])[:k] for e in details],
                    dtype=float).reshape(len(details), -1)
    if all("reason" in e for e in details):
        reason = [list(e["reason"][:k]) for e in details]
    elif set(skip) == set(keys.REJECT_REASONS):  # an older result: only which candidates were valid is known
        reason = [["" if v else keys.REJECT_REASONS[0] for v in e["valid"][:k]] for e in details]
    else:
        raise ValueError(f"replay: skip_reasons={list(skip)} needs each candidate's reject reason; these episodes "
                         "store only valid (a result written before reasons were stored)")
    score, chosen = choose(prob, selectable_mask(reason, skip).reshape(prob.shape), margin)
    members = None
    if member is None and all("member_probability" in e for e in details):
        members = np.array([[m[:k] for m in e["member_probability"]] for e in details], dtype=float)
    return SelectionResult(
        seeds=[int(e.get("seed", 0)) for e in details],
        object_id=[object_id] * len(details),
        candidates=np.zeros((*prob.shape, 0)),
        probability=prob,
        score=score,
        reject_reason=reason,
        chosen=chosen,
        label=np.array([e["label"][:k] for e in details], dtype=bool).reshape(prob.shape),
        skip_reasons=skip,
        member_probability=members,
    )


def replay(
    result: dict,
    k: int | None = None,
    member: int | None = None,
    margin: float | None = None,
    skip_reasons: Sequence[str] | None = None,
) -> dict:
    """A `grasp_selection.json` result as if the run had used only its first `k` candidates, one ensemble
    `member`'s probabilities, another `margin` or other `skip_reasons` (None: the run's own), from its per-episode
    details.

    Every candidate was lifted, candidate j does not depend on K (`candidate_grasps`) and restores are exact, so
    this is the result such a run would have written on the same episodes. Splits without per-episode details are
    left out. Replaying the test episodes with settings chosen on them is a diagnostic, not a way to tune them.
    """
    rule = {
        "k": result.get("k") if k is None else int(k),  # None (an older result without k): all candidates
        "member": member,
        "margin": float(result.get("margin", 0.0) if margin is None else margin),
        "skip_reasons": list(check_skip_reasons(result.get("skip_reasons") if skip_reasons is None else skip_reasons)),
    }
    if k is not None and not 1 <= k <= int(result.get("k", k)):
        raise ValueError(f"replay: k={k}, but the run drew {result.get('k')} candidates per episode")
    out = {key: v for key, v in result.items() if key != "splits"}
    out.update({key: rule[key] for key in ("k", "margin", "skip_reasons")}, replay=rule, splits={})
    for split, v in result["splits"].items():
        if not episode_details(v):
            continue
        rows, per_object = [], {}
        for oid, o in v["per_object"].items():
            eps = o.get("episodes_detail", [])
            if not eps:
                raise ValueError(f"replay: {split}/{oid} has no episodes_detail")
            r = _from_details(eps, oid, rule["k"], member, rule["margin"], tuple(rule["skip_reasons"]))
            obj_rows = _rows(r, len(eps))
            per_object[oid] = {**_rates(obj_rows), "episodes_detail": _details(r, len(eps))}
            rows += obj_rows
        out["splits"][split] = {**_rates(rows), "per_object": per_object}
    if member is not None and isinstance(result.get("checkpoint"), list):  # member checked against the details
        out["checkpoint"] = result["checkpoint"][member]
    return out


def rule_of(result: dict) -> dict:
    """What makes two `grasp_selection.json` results runs of the same rule (all but the episode seeds): k, margin,
    skip_reasons, checkpoint and the candidate / first-choice noise, episode and env settings of the config."""
    config = result.get("config", {})
    rule = {key: result.get(key) for key in ("k", "margin", "skip_reasons", "checkpoint")}
    rule.update({key: config.get(key) for key in ("candidate_noise", "first_choice_noise", "episode", "env")})
    return rule


def pool(results: Sequence[dict]) -> dict:
    """Several `grasp_selection.json` results of one rule (same k, margin, skip_reasons, checkpoint and candidate
    and first-choice noise; other episode seeds) as one result over all their episodes, rates recomputed.

    Episodes with the same seed in two results would be counted twice: that raises."""
    if not results:
        raise ValueError("pool: no results")
    rule = rule_of(results[0])
    for i, r in enumerate(results[1:], 1):
        diff = [key for key, v in rule_of(r).items() if v != rule[key]]
        if diff:
            raise ValueError(f"pool: result {i} differs from result 0 in {diff}; only runs of one rule pool")
    seen: set[int] = set()
    splits: dict[str, dict] = {}
    for r in results:
        for split, v in r["splits"].items():
            for oid, o in v.get("per_object", {}).items():
                eps = o.get("episodes_detail", [])
                dup = seen & {int(e["seed"]) for e in eps}
                if dup:
                    raise ValueError(f"pool: {split}/{oid} repeats episode seeds {sorted(dup)[:3]}")
                seen |= {int(e["seed"]) for e in eps}
                per = splits.setdefault(split, {"per_object": {}})["per_object"]
                per.setdefault(oid, {"episodes_detail": []})["episodes_detail"] += eps
    out = replay({**results[0], "splits": splits})
    out.pop("replay")
    out.update(seed=[r.get("seed") for r in results], pooled=len(results))
    return out


def margin_sweep(result: dict, margins: Sequence[float] = (0.0, 0.05, 0.1, 0.2, 0.3)) -> dict[str, dict]:
    """Predictor success per split if `choose` had used each margin (`replay`): {split: {margin: success}}.

    This reuses the test episodes: a diagnostic of the rule, not a way to tune it."""
    runs = {float(m): replay(result, margin=m)["splits"] for m in margins}
    splits = next(iter(runs.values()), {})
    return {s: {m: float(r[s]["predictor_success"]) for m, r in runs.items()} for s in splits}


def gain_interval(result: dict, n_boot: int = 2000, seed: int = 0) -> dict[str, tuple[float, float]]:
    """{split: (low, high)} 95 % bootstrap interval of the predictor's gain over the first choice, in success share.

    Resamples episodes (paired: both arms of an episode move together) from the per-episode details. Episodes of
    one object are not independent draws of the task, so read it as the interval for these objects."""
    out: dict[str, tuple[float, float]] = {}
    rng = np.random.default_rng(seed)
    for split, v in result["splits"].items():
        eps = [e for e in episode_details(v) if "chosen" in e]
        if not eps:
            continue
        diff = np.array([e["label"][e["chosen"]] - e["label"][0] for e in eps], dtype=float)
        boots = diff[rng.integers(0, len(diff), (n_boot, len(diff)))].mean(1)
        lo, hi = np.percentile(boots, [2.5, 97.5])
        out[split] = (float(lo), float(hi))
    return out
