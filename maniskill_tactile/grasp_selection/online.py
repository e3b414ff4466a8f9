"""Grasp selection by a stability predictor, in the simulator: score K candidate grasps from one saved state.

Per test episode (batched over the env's sub-scenes): reset with the episode seed and plan the first choice;
save the state (`TactileGraspStabilityEnv.save_episode_state`); draw K-1 more candidates around the first choice
(seeded `GraspPerturbation`); for each candidate restore the state, run `execute_grasp` up to the capture, ask the
predictor for P(success), then lift it. Every candidate's outcome is recorded, so one episode compares "lift what
the planner says", "lift what the predictor picks", "lift the first valid one", a random pick (the mean over
candidates) and the best of the K (oracle: the most any ranking of these candidates could reach) -- all on the
same grasps from the same state.

The predictor is anything with ``predict(batch: dict[dataset key, array [B, ...]]) -> [B] probabilities``
(`lightning_module.predictor.GraspStabilityPredictor`), so this module needs no Lightning. One that also has
``member_probabilities(batch) -> [M,B]`` (`EnsemblePredictor`) has every member's probabilities stored, so
`results.replay` can answer "what would one member alone, fewer candidates, or another margin have chosen" from
the same episodes.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import closing
from typing import Any, Protocol

import numpy as np
import torch
from tqdm import tqdm

from maniskill_tactile import keys
from maniskill_tactile.grasp.episode import (
    EpisodeConfig,
    HoldForce,
    episode_sample,
    execute_grasp,
    lift_and_label,
    plan_grasp,
    reject_reasons,
    reset_episode,
    stable_columns,
)
from maniskill_tactile.grasp.planner import Grasp, GraspPerturbation, GraspPlanner
from maniskill_tactile.seeds import derive_seed

from .config import SelectionConfig
from .results import RATES, episode_entries, episode_rows, rates
from .rule import (
    SelectionResult,
    check_skip_reasons,
    choose,
    choose_first_sure,
    choose_gentle,
    selectable_mask,
)

log = logging.getLogger(__name__)


class Predictor(Protocol):
    def predict(self, batch: dict) -> np.ndarray: ...


def read_outcome(lift, ex, label: str = "lift") -> np.ndarray:
    """[B] bool: the outcome `label` names of a grasp `ex` that `lift_and_label` lifted and labelled `lift`.

    ``label="lift"``: `lift` itself; ``"stable"``: the pose-stable label `lift_and_label` left in
    ``ex.label_stable`` (lifted, and the object neither turned nor slid in the hand during the hold)."""
    if label not in keys.LABEL_KEYS:
        raise ValueError(f"label must be one of {list(keys.LABEL_KEYS)}, got {label!r}")
    out = lift if label == "lift" else ex.label_stable
    return np.asarray(out.cpu() if isinstance(out, torch.Tensor) else out).astype(bool)


def lift_outcome(env, ex, config: EpisodeConfig | None = None, label: str = "lift") -> tuple[np.ndarray, np.ndarray]:
    """Lift `ex` (`lift_and_label`): ([B] bool the outcome `label` names (`read_outcome`), [B] bool the lift label)."""
    lift = lift_and_label(env, ex, config)
    return read_outcome(lift, ex, label), read_outcome(lift, ex)


def candidate_grasps(first: Grasp, k: int, perturbation: GraspPerturbation, seeds: list[int]) -> list[Grasp]:
    """[first choice, K-1 perturbations of it]; candidate j's noise depends only on (perturbation.seed, j, seed)."""
    if k < 1:
        raise ValueError(f"k (candidates per episode) must be >= 1, got {k}")
    out = [first]
    for j in range(1, k):
        sub = int(np.random.SeedSequence([int(perturbation.seed), j]).generate_state(1)[0])
        out.append(dataclasses.replace(perturbation, seed=sub).apply(first, seeds))
    return out


def detector_candidates(env, planner: GraspPlanner, first: Grasp, k: int) -> list[Grasp]:
    """[first choice, the planner's next k-1 distinct peaks] (`top_k`: other places and angles on the object).

    Greedy peak picking keeps candidate j the same whatever k is, as `replay` needs."""
    if not hasattr(planner, "top_k"):
        raise ValueError(f"candidates='detector' needs a planner with top_k (e.g. planner=grconvnet), got "
                         f"{type(planner).__name__}")  # fmt: skip
    base = env.unwrapped
    depth = base.capture_overhead_depth()[keys.DEPTH]
    cam = base.overhead_camera_params()
    return [first, *(dataclasses.replace(g, object_xy=first.object_xy)  # the same image: the same centroid
                     for g in planner.top_k(depth, cam["intrinsic"], cam["cam2world"], k)[1:])]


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
    candidates: str = "perturb",
    hold_forces: Sequence[float] | None = None,
    objective: str = "likely",
    tau: float = 0.8,
    label: str = "lift",
) -> SelectionResult:
    """Score K candidates per sub-scene with `predictor` and lift every one; `chosen` = `choose(..., margin)`.

    `perturbation` draws candidates 1..K-1 around the first choice (default `GraspPerturbation()`);
    `planner_perturbation` (default none) perturbs the first choice itself, as `run_grasp_episode(env, seeds,
    planner, planner_perturbation)` does, so the first choice's lift is the same attempt as in a collected dataset.
    Each candidate is lifted straight after its capture (the same as restoring and re-executing it: restores are
    exact), which costs K lifts instead of K captures plus up to 3 executions and lifts for the compared arms.
    `skip_reasons` (default: every reject reason) are the reasons whose candidates are never chosen; a predictor
    trained on every candidate (`record=True` data) can also rank the ones the dataset's validity rule rejects.
    `record=True` keeps each candidate's dataset row, with its lift label, in `samples`. `candidates="detector"`
    takes candidates 1..K-1 from the planner's own next-best peaks (`detector_candidates`) instead.
    `hold_forces` tries every grasp at each force level (K x L candidates, grasp-major: candidate 0 is the first
    choice at the lowest level); `objective="gentle"` then picks `choose_gentle(..., tau)`.
    `label` ("lift" | "stable", `lift_outcome`) is the outcome each candidate is scored on; a recorded row keeps
    both (keys.LABEL, the lift label, and the `stable_columns`).
    """
    cfg = config or EpisodeConfig()
    skip = check_skip_reasons(skip_reasons)
    perturbation = perturbation or GraspPerturbation()
    base = env.unwrapped
    timings = {"reset": 0.0, "plan": 0.0, "score": 0.0, "predict": 0.0, "lift": 0.0}
    t = time.perf_counter()
    cmd = reset_episode(env, seeds)
    timings["reset"] = time.perf_counter() - t
    t = time.perf_counter()
    first = plan_grasp(env, planner, planner_perturbation, seeds)
    snap = base.save_episode_state()
    if candidates == "detector":
        cands = detector_candidates(env, planner, first, k)
    elif candidates == "perturb":
        cands = candidate_grasps(first, k, perturbation, seeds)
    else:
        raise ValueError(f"candidates must be 'perturb' or 'detector', got {candidates!r}")
    configs = [cfg] * len(cands)
    if hold_forces:
        levels = [float(f) for f in hold_forces]
        configs = [dataclasses.replace(cfg, hold_force_dist=HoldForce("fixed", f)) for _ in cands for f in levels]
        cands = [g for g in cands for _ in levels]
    timings["plan"] = time.perf_counter() - t

    members = getattr(predictor, "member_probabilities", None)
    probs, member_probs, reasons, labels, samples, forces = [], [], [], [], [], []
    for cand, cand_cfg in zip(cands, configs, strict=True):
        t = time.perf_counter()
        base.restore_episode_state(snap)
        ex = execute_grasp(env, cand, cand_cfg, cmd)
        forces.append(ex.hold_force.cpu().numpy().astype(np.float64))
        timings["score"] += time.perf_counter() - t
        t = time.perf_counter()
        batch = episode_sample(env, seeds, ex, torch.zeros_like(ex.unstable))
        batch.pop(keys.LABEL)  # not known before the lift
        if members is None:
            probs.append(np.asarray(predictor.predict(batch), dtype=np.float64).reshape(-1))
        else:
            member_probs.append(np.asarray(members(batch), dtype=np.float64).reshape(-1, len(seeds)))  # [M,B]
            probs.append(member_probs[-1].mean(0))
        reasons.append(reject_reasons(ex, cand_cfg))
        timings["predict"] += time.perf_counter() - t
        t = time.perf_counter()
        outcome, lift = lift_outcome(env, ex, cand_cfg, label)
        labels.append(outcome)
        timings["lift"] += time.perf_counter() - t
        if record:  # as episode_sample writes it: the lift label and the pose-stable columns
            samples.append({**batch, keys.LABEL: lift.astype(np.uint8), **stable_columns(ex)})
    prob = np.stack(probs, axis=1)  # [B,K]
    reason = [list(r) for r in zip(*reasons, strict=True)]  # [B][K]
    selectable = selectable_mask(reason, skip).reshape(prob.shape)
    score, chosen = choose(prob, selectable, margin)
    hold_force = np.stack(forces, axis=1)  # [B,K]
    if objective == "gentle":
        chosen = choose_gentle(prob, selectable, hold_force, tau)
    elif objective == "first_sure":
        chosen = choose_first_sure(prob, selectable, tau)[0]
    elif objective != "likely":
        raise ValueError(f"objective must be 'likely', 'gentle' or 'first_sure', got {objective!r}")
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
        hold_force=hold_force if hold_forces else None,
    )


def evaluate_selection(
    env_factory: Callable[[str], Any],
    predictor: Predictor,
    object_ids: Sequence[str] | Mapping[str, Sequence[str]],
    cfg: SelectionConfig,
    planner: GraspPlanner | None = None,
    on_result: Callable[[str, str, SelectionResult, int], None] | None = None,
) -> dict:
    """Success of the planner's first choice vs. the predictor's pick over `cfg.episodes` seeded episodes per
    object, choosing by `cfg`'s rule (k, margin, skip_reasons; candidates from `cfg.candidates`). `planner`
    (default: `cfg.make_planner()`) makes the first choice.

    `object_ids`: a list (all "known") or {split: [ids]} (e.g. {"known": [...], "unknown": [...]}).
    `env_factory(object_id)` builds the env for one object (its `num_envs` sub-scenes run episodes in parallel;
    the caller closes nothing: envs are closed here). Episode seeds are `derive_seed(cfg.seed, "grasp_selection",
    object, 0, episode)`, disjoint from the collection's seeds. `on_result(split, object_id, result, n)` (e.g. a
    `CandidateRecorder`) gets every batch's `SelectionResult`, recorded (`samples` set), of which the first `n`
    sub-scenes are real episodes. Returns the `grasp_selection.json` dict.
    """
    splits = dict(object_ids) if isinstance(object_ids, Mapping) else {"known": list(object_ids)}
    planner = planner or cfg.make_planner()
    total = cfg.episodes * sum(len(v) for v in splits.values())
    bar = tqdm(total=total, desc="grasp selection", unit="episode", disable=not cfg.progress)
    out: dict = {
        "splits": {},
        "k": int(cfg.k),
        "seed": int(cfg.seed),
        "episodes_per_object": int(cfg.episodes),
        "margin": float(cfg.margin),
        "skip_reasons": list(check_skip_reasons(cfg.skip_reasons)),
        "objective": cfg.objective,
        "tau": float(cfg.tau),
        "label": cfg.label,
        "hold_forces": None if cfg.hold_forces is None else [float(f) for f in cfg.hold_forces],
    }
    split_rows: dict[str, list] = {split: [] for split in splits}
    per_object: dict[str, dict] = {split: {} for split in splits}
    with closing(object_envs(env_factory, splits)) as envs:  # an error closes the env at once, not at GC
        for split, oid, env in envs:
            record = None if on_result is None else (lambda r, n, s=split, o=oid: on_result(s, o, r, n))
            rows, details = _evaluate_object(env, predictor, planner, oid, cfg, bar, record)
            per_object[split][oid] = {**rates(rows), "episodes_detail": details}
            split_rows[split] += rows
            log.info("%s/%s: %s", split, oid, {r: round(per_object[split][oid][r], 3) for r in RATES})
    for split in splits:
        out["splits"][split] = {**rates(split_rows[split]), "per_object": per_object[split]}
    bar.close()
    return out


def object_envs(env_factory: Callable[[str], Any], splits: Mapping[str, Sequence[str]]):
    """(split, object_id, env) for every object of every split, one env alive at a time: the next env is built
    before the last is closed (SAPIEN keeps its compiled shaders while one env lives); the last one is closed when
    the iteration ends, however it ends."""
    env = None
    try:
        for split, ids in splits.items():
            for oid in ids:
                old, env = env, env_factory(oid)
                if old is not None:
                    old.close()
                yield split, oid, env
    finally:
        if env is not None:
            env.close()


def episode_batches(env, cfg: SelectionConfig, object_id: str):
    """(seeds, n) per batch of `cfg.episodes` episodes of one object: the seeds `derive_seed(cfg.seed,
    "grasp_selection", object, 0, episode)` in batches of the env's sub-scenes, the last padded with its last seed;
    the first `n` are real episodes."""
    b = env.unwrapped.num_envs
    seeds = [derive_seed(cfg.seed, "grasp_selection", object_id, 0.0, i) for i in range(cfg.episodes)]
    for i in range(0, len(seeds), b):
        part = seeds[i : i + b]
        yield part + part[-1:] * (b - len(part)), len(part)


def _evaluate_object(env, predictor, planner, oid: str, cfg: SelectionConfig, bar, record=None):
    """The RATES rows and per-episode details of one object's `cfg.episodes` selection episodes."""
    perturbation, first_noise, episode = cfg.candidate_perturbation(), cfg.first_choice_perturbation(), cfg.episode_config()
    rows, details = [], []
    for part, n in episode_batches(env, cfg, oid):
        r = select_grasps(env, predictor, planner, part, cfg.k, perturbation, episode, first_noise, cfg.margin,
                          cfg.skip_reasons, record=record is not None, candidates=cfg.candidates,
                          hold_forces=cfg.hold_forces, objective=cfg.objective, tau=cfg.tau,
                          label=cfg.label)  # fmt: skip
        if record is not None:
            record(r, n)
        rows += episode_rows(r, n)
        details += episode_entries(r, n)
        bar.update(n)
    return rows, details
