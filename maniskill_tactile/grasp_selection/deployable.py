"""Grasp selection as a robot would run it: probe the K candidates one after another in the same scene, then lift
only the chosen one.

Each probe approaches, closes to the paper's 2 N, holds, captures and predicts, then opens, rises and parks the
arm (`release_and_retreat`) -- nothing is restored between probes, so whatever a probe did to the object stays
done for the next one. The validity rule a robot can apply at the capture is the touch part of the paper's rule
(missed, one finger, no tactile signal, unstable); "disturbed" is *sensed* after each probe from the overhead
depth camera (`sensed_disturbance`: the visible object moved or tipped), never read from the simulator's object
pose, and is recorded beside the simulator's own verdict so the sensed rule can be checked.

Three arms per episode, each from the episode's start state (the simulator restores it to compare them on the
same scene; a robot runs one of them):

- *first choice*: lift the planner's first grasp, no probing;
- *first valid*: probe in order, lift the first candidate the touch rule keeps (it is already held);
- *predictor*: probe all K, choose with `choose` (the margin rule, among the touch-valid), grasp it again, lift.

The first-valid arm reuses the predictor's probe sequence: its physics up to the first valid capture is the same
sequence, so its lift starts from that capture's saved state (restores are exact).

With ``hold_forces`` (force levels, N) each probe is a squeeze test: close to the paper's 2 N, hold at the lowest
level, capture, then squeeze up to each further level (`squeeze_to`, the hand stays closed) and capture again, so
K grasps give K x L candidates (grasp-major) for the price of K closes. The arms become:

- *first choice*: the planner's first grasp at the episode's own hold force (the dataset's distribution), no probing;
- *strongest fixed*: the planner's first grasp at the highest level, no probing -- the cheap alternative to
  asking a predictor which force holds;
- *squeezed strongest*: the planner's first grasp where its squeeze test ends (the highest level), lifted as held
  from that capture -- strongest fixed reached the way the probing robot reaches it (close at the lowest level,
  squeeze up), so a force-lowering rule on the first grasp differs from it only in the force it chose;
- *first valid*: the first grasp the touch rule keeps, lifted where its squeeze test ends (the highest level);
- *predictor*: the run's objective over all K x L candidates -- "likely" (`choose`) or "gentle" (`choose_gentle`:
  the lowest force predicted to hold with P >= tau) -- grasped again at the chosen force and lifted.

``objective="first_sure"`` (with or without levels) is the sequential robot: it stops at the first probe predicted to
hold (P >= tau, touch-valid) and lifts it as held, from that capture; only where no probe reaches tau is the most
likely one grasped again after all probes.

``objective="first_valid_gentle"`` (with levels) never grasps again: the robot stops at the first touch-valid grasp
and lifts it as held at its first level predicted to hold, else where its squeeze test ends -- the first-valid arm
with the predictor lowering the force. (Its probes after that grasp, which the simulator still runs for the other
arms, are not used; no later probe is physics the lift depends on, since it is lifted from its own capture.)
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Mapping, Sequence
from contextlib import closing
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from maniskill_tactile import keys
from maniskill_tactile.grasp.episode import (
    HoldForce,
    episode_sample,
    execute_grasp,
    lift_and_label,
    overhead_object_points,
    plan_grasp,
    reject_reasons,
    release_and_retreat,
    reset_episode,
    sensed_disturbance,
    squeeze_to,
)
from maniskill_tactile.grasp.planner import GraspPlanner

from .config import SelectionConfig
from .online import (
    Predictor,
    candidate_grasps,
    detector_candidates,
    episode_batches,
    object_envs,
    read_outcome,
)
from .rule import (
    check_skip_reasons,
    choose,
    choose_first_sure,
    choose_first_valid_gentle,
    choose_gentle,
    first_valid_capture,
    selectable_mask,
)

log = logging.getLogger(__name__)

ARMS = ("first_choice", "first_valid", "predictor")
FORCE_ARMS = ("first_choice", "strongest_fixed", "squeezed_strongest", "first_valid", "predictor")  # with hold_forces
ADDED_ARMS = ("squeezed_strongest",)  # absent from results written before it existed


def arms_of(result_or_episode: Mapping) -> tuple[str, ...]:
    """The arms a deployable result (or one of its episodes) has: FORCE_ARMS with hold_forces, else ARMS (less
    ADDED_ARMS an older result lacks)."""
    x = result_or_episode
    if not ("strongest_fixed_label" in x or x.get("hold_forces")):
        return ARMS
    have = ({a for a in ADDED_ARMS if f"{a}_label" in x} if "strongest_fixed_label" in x else
            {a for a in ADDED_ARMS if any(f"{a}_success" in v for v in x.get("splits", {}).values())})
    return tuple(a for a in FORCE_ARMS if a not in ADDED_ARMS or a in have)


def _at(episode, force: float):
    """The episode settings holding one fixed force (N)."""
    return dataclasses.replace(episode, hold_force_dist=HoldForce("fixed", float(force)))


def deployed_episode(env, predictor: Predictor, planner: GraspPlanner, seeds: list[int], cfg: SelectionConfig) -> dict:
    """One batch of deployable-protocol episodes; per sub-scene lists of the probes' results and the arms."""
    episode = cfg.episode_config()
    levels = sorted(float(f) for f in cfg.hold_forces) if cfg.hold_forces else None
    base = env.unwrapped
    cmd = reset_episode(env, seeds)
    first = plan_grasp(env, planner, cfg.first_choice_perturbation(), seeds)
    start = base.save_episode_state()
    if cfg.candidates == "detector":
        cands = detector_candidates(env, planner, first, cfg.k)
    else:
        cands = candidate_grasps(first, cfg.k, cfg.candidate_perturbation(), seeds)
    n_lv = len(levels) if levels else 1

    # arm 1: the first choice, lifted straight away at the episode's own force
    ex = execute_grasp(env, cands[0], episode, cmd, seeds=seeds)
    labels = {"first_choice": read_outcome(lift_and_label(env, ex, episode), ex, cfg.label)}
    arm_force = {"first_choice": ex.hold_force.cpu().numpy().astype(np.float64)}
    # and closed straight at the strongest level (strongest fixed); with force_rule.direct_levels at each level below,
    # with what the pads read there (and each lower close is kept, to be squeezed on to the strongest level and
    # lifted once every arm is done: a restore leaves the physics' history behind, so extra lifts before the
    # arms would change them)
    direct_labels = direct_squeezed = direct_pads = None
    straight, pads, direct_holds = {}, {}, {}
    if levels:
        for force in [levels[-1], *levels[:-1]] if cfg.force_rule.direct_levels else levels[-1:]:
            base.restore_episode_state(start)
            ex = execute_grasp(env, cands[0], _at(episode, force), cmd, seeds=seeds)
            if cfg.force_rule.direct_levels:
                pads[force] = torch.as_tensor(ex.data[keys.PAD_FORCES]).float().cpu().numpy()
                if force < levels[-1]:
                    direct_holds[force] = _held_copy(base, ex)
            straight[force] = read_outcome(lift_and_label(env, ex, episode), ex, cfg.label)
        labels["strongest_fixed"] = straight[levels[-1]]
        arm_force["strongest_fixed"] = np.full(len(seeds), levels[-1])

    # the probe sequence, no restores between probes; with levels, a squeeze test per grasp
    base.restore_episode_state(start)
    view = overhead_object_points(env)
    probs, touch_reasons, sensed, true_disturbed, captures, forces, hold = [], [], [], [], [], [], []
    levers = []  # keys.GRASP_LEVER of each capture: a force rule with the lever term replays from it
    factors, factor_probs = getattr(predictor, "factor_probabilities", None), []
    for cand in cands:
        ex = execute_grasp(env, cand, _at(episode, levels[0]) if levels else episode, cmd, seeds=seeds)
        for li in range(n_lv):
            if li:
                squeeze_to(env, ex, levels[li], episode)
            captures.append(_held_copy(base, ex))
            batch = episode_sample(env, seeds, ex, torch.zeros_like(ex.unstable))
            batch.pop(keys.LABEL)
            if factors is None:
                probs.append(np.asarray(predictor.predict(batch), dtype=np.float64).reshape(-1))
            else:  # a product's factors, stored so that each alone can be replayed (`studies.gentle_offline`)
                factor_probs.append(np.asarray(factors(batch), dtype=np.float64).reshape(-1, len(seeds)))  # [F,B]
                probs.append(factor_probs[-1].prod(0))
            forces.append(np.asarray(batch[keys.PAD_FORCE], dtype=np.float64).mean(1))
            hold.append(ex.hold_force.cpu().numpy().astype(np.float64))
            levers.append(np.asarray(batch[keys.GRASP_LEVER], dtype=np.float64).reshape(-1))
            true_disturbed.append(ex.disturbed.cpu().numpy().copy())
            known = dataclasses.replace(ex, disturbed=torch.zeros_like(ex.disturbed))  # what is known at the capture
            touch_reasons.append(reject_reasons(known, episode))
        release_and_retreat(env, ex, episode)
        after = overhead_object_points(env)
        sensed += [sensed_disturbance(view, after, episode).cpu().numpy()] * n_lv
        view = after
    end = base.save_episode_state()  # all probes done, arm parked: where the predictor's robot now stands
    prob, hold_force = np.stack(probs, 1), np.stack(hold, 1)
    reason = [list(r) for r in zip(*touch_reasons, strict=True)]
    valid = selectable_mask(reason, check_skip_reasons(cfg.skip_reasons))
    held = np.zeros(len(seeds), dtype=bool)  # the choice is lifted as held at its capture (first_sure)
    if cfg.objective == "gentle":
        chosen = choose_gentle(prob, valid, hold_force, cfg.tau)
    elif cfg.objective == "first_sure":
        chosen, held = choose_first_sure(prob, valid, cfg.tau)
    elif cfg.objective == "first_valid_gentle":
        chosen, held = choose_first_valid_gentle(prob, valid, cfg.tau, n_lv)
    else:
        chosen = choose(prob, valid, cfg.margin)[1]

    # arm: the first touch-valid grasp, lifted from its own last capture (the predictor's sequence up to there)
    first_valid = first_valid_capture(reason, n_lv)  # the validity rule's, whatever skip_reasons lets be chosen
    lifted: dict = {}  # capture -> its lift's labels: first valid, the level lifts and a held pick share captures
    labels["first_valid"] = _lift_captures(env, captures, first_valid, episode, lifted, cfg.label)
    # with levels: the planner's first grasp lifted from each capture of its squeeze test, so a force rule on it
    # (objective=first_valid_gentle, skip_reasons=[]) replays at any tau; its last level is an arm of its own,
    # *squeezed strongest*: strongest fixed reached the way the probing robot reaches it
    level_labels = np.stack([_lift_captures(env, captures, np.full(len(seeds), li), episode, lifted, cfg.label)
                             for li in range(n_lv)], 1) if levels else None  # fmt: skip
    if levels:
        labels["squeezed_strongest"] = level_labels[:, -1]

    # arm: the predictor's choice -- lifted as held where the robot stopped probing there (first_sure), else
    # grasped again (at its force) after all probes and lifted
    labels["predictor"] = _lift_captures(env, captures, np.where(held, chosen, -1), episode, lifted, cfg.label)
    for j in np.unique(chosen[~held]):
        base.restore_episode_state(end)
        cand_cfg = _at(episode, levels[j % n_lv]) if levels else episode
        ex = execute_grasp(env, cands[j // n_lv], cand_cfg, cmd, seeds=seeds)
        outcome = read_outcome(lift_and_label(env, ex, episode), ex, cfg.label)
        labels["predictor"] = np.where(~held & (chosen == j), outcome, labels["predictor"])
    if cfg.force_rule.direct_levels and levels:
        # the straight closes below the strongest level squeezed on to it and lifted: a robot that reads its grip
        # after a gentle close and squeezes harder when the reading looks wrong (`studies.gentle_offline --touch-gate`)
        squeezed = {levels[-1]: straight[levels[-1]]}  # the strongest level's close is already that
        for force, (snap, held_ex) in direct_holds.items():
            base.restore_episode_state(snap)
            held_ex = squeeze_to(env, held_ex, levels[-1], episode)
            squeezed[force] = read_outcome(lift_and_label(env, held_ex, episode), held_ex, cfg.label)
        direct_labels = np.stack([straight[f] for f in levels], 1)
        direct_squeezed = np.stack([squeezed[f] for f in levels], 1)
        direct_pads = np.stack([pads[f] for f in levels], 1)
    rows = np.arange(len(seeds))
    arm_force["first_valid"], arm_force["predictor"] = hold_force[rows, first_valid], hold_force[rows, chosen]
    if levels:
        arm_force["squeezed_strongest"] = hold_force[:, n_lv - 1]
    return {
        "seeds": [int(s) for s in seeds],
        "probability": prob,
        "factor_probability": np.stack(factor_probs, 2).transpose(1, 0, 2) if factor_probs else None,  # [B,F,KL]
        "first_grasp_level_labels": level_labels,
        "first_grasp_direct_labels": direct_labels,
        "first_grasp_direct_squeezed_labels": direct_squeezed,
        "first_grasp_direct_pad_forces": direct_pads,
        "reason": reason,
        "sensed_disturbed": np.stack(sensed, 1),
        "true_disturbed": np.stack(true_disturbed, 1),
        "mean_pad_force": np.stack(forces, 1),
        "hold_force": hold_force if levels else None,
        "grasp_lever": np.stack(levers, 1),
        "chosen": chosen,
        "lifted_as_held": held,
        "first_valid": first_valid,
        "labels": labels,
        "arm_force": arm_force,
    }


def _held_copy(base, ex):
    """(saved state, a copy of `ex`): a held grasp to come back to, lifted or squeezed later from exactly here."""
    return base.save_episode_state(), dataclasses.replace(
        ex, hold_w=ex.hold_w.clone(), unstable=ex.unstable.clone(), hold_force=ex.hold_force.clone())


def _lift_captures(env, captures: list, index: np.ndarray, episode, lifted: dict | None = None, label: str = "lift"
                   ) -> np.ndarray:
    """[B] bool outcomes (`label`: lift or stable, `read_outcome`) of sub-scene i lifted from capture ``index[i]``
    (its saved state and execution, as held there: the probe sequence up to it is the same physics); False where
    index is -1. `lifted` (capture -> [B] outcomes, filled here) keeps each capture's lift, so a capture several
    arms share is lifted once."""
    base = env.unwrapped
    lifted = {} if lifted is None else lifted
    out = np.zeros(len(index), dtype=bool)
    for j in np.unique(index[index >= 0]):
        if j not in lifted:
            snap, ex = captures[j]
            base.restore_episode_state(snap)
            ex = dataclasses.replace(ex, hold_w=ex.hold_w.clone(), unstable=ex.unstable.clone())  # lift a copy
            lifted[j] = read_outcome(lift_and_label(env, ex, episode), ex, label)
        out = np.where(index == j, lifted[j], out)
    return out


def _entries(r: dict, n: int) -> list[dict]:
    out = []
    for i in range(n):
        e = {
            "seed": r["seeds"][i],
            "probability": [round(float(x), 6) for x in r["probability"][i]],
            "reason": list(r["reason"][i]),
            "sensed_disturbed": [bool(x) for x in r["sensed_disturbed"][i]],
            "true_disturbed": [bool(x) for x in r["true_disturbed"][i]],
            "mean_pad_force": [round(float(x), 4) for x in r["mean_pad_force"][i]],
            "grasp_lever": [round(float(x), 5) for x in r["grasp_lever"][i]],
            "chosen": int(r["chosen"][i]),
            "lifted_as_held": bool(r["lifted_as_held"][i]),
            "first_valid": int(r["first_valid"][i]),
            **{f"{arm}_label": int(v[i]) for arm, v in r["labels"].items()},
            **{f"{arm}_force": round(float(v[i]), 4) for arm, v in r["arm_force"].items()},
        }  # fmt: skip
        if r["hold_force"] is not None:
            e["hold_force"] = [round(float(x), 4) for x in r["hold_force"][i]]
            e["first_grasp_level_labels"] = [int(x) for x in r["first_grasp_level_labels"][i]]
        if r.get("first_grasp_direct_labels") is not None:
            e["first_grasp_direct_labels"] = [int(x) for x in r["first_grasp_direct_labels"][i]]
        if r.get("first_grasp_direct_squeezed_labels") is not None:
            e["first_grasp_direct_squeezed_labels"] = [int(x) for x in r["first_grasp_direct_squeezed_labels"][i]]
            e["first_grasp_direct_pad_forces"] = [[round(float(x), 4) for x in f]
                                                  for f in r["first_grasp_direct_pad_forces"][i]]
        if r["factor_probability"] is not None:
            e["factor_probability"] = [[round(float(x), 6) for x in f] for f in r["factor_probability"][i]]
        out.append(e)
    return out


def deployable_rates(episodes: list[dict]) -> dict[str, Any]:
    """Episode count, each arm's lift success and mean commanded hold force (N), and how often the sensed
    disturbance agreed with the simulator's."""
    n = len(episodes)
    out: dict[str, Any] = {"episodes": n}
    for arm in arms_of(episodes[0]) if n else ARMS:
        out[f"{arm}_success"] = float(np.mean([e[f"{arm}_label"] for e in episodes])) if n else float("nan")
        if n and f"{arm}_force" in episodes[0]:
            out[f"{arm}_force"] = float(np.mean([e[f"{arm}_force"] for e in episodes]))
    out["chose_first_share"] = float(np.mean([e["chosen"] == 0 for e in episodes])) if n else float("nan")
    out["lifted_as_held_share"] = float(np.mean([e.get("lifted_as_held", False) for e in episodes])) if n else float("nan")
    pairs = [(s, t) for e in episodes for s, t in zip(e["sensed_disturbed"], e["true_disturbed"], strict=True)]
    out["sensed_disturbed_agreement"] = float(np.mean([s == t for s, t in pairs])) if pairs else float("nan")
    return out


def evaluate_deployable(
    env_factory: Callable[[str], Any],
    predictor: Predictor,
    object_ids: Sequence[str] | Mapping[str, Sequence[str]],
    cfg: SelectionConfig,
    planner: GraspPlanner | None = None,
) -> dict:
    """The deployable protocol over `cfg.episodes` seeded episodes per object (the same episode seeds as
    `evaluate_selection`); returns the ``grasp_selection.json`` dict with ``protocol: "deployable"``."""
    splits = dict(object_ids) if isinstance(object_ids, Mapping) else {"known": list(object_ids)}
    planner = planner or cfg.make_planner()
    bar = tqdm(total=cfg.episodes * sum(len(v) for v in splits.values()), desc="deployable selection",
               unit="episode", disable=not cfg.progress)  # fmt: skip
    out: dict = {"protocol": "deployable", "splits": {}, "k": int(cfg.k), "seed": int(cfg.seed),
                 "episodes_per_object": int(cfg.episodes), "margin": float(cfg.margin),
                 "hold_forces": sorted(float(f) for f in cfg.hold_forces) if cfg.hold_forces else None,
                 "objective": cfg.objective, "tau": float(cfg.tau), "label": cfg.label}  # fmt: skip
    everything: dict[str, list] = {split: [] for split in splits}
    per_object: dict[str, dict] = {split: {} for split in splits}
    with closing(object_envs(env_factory, splits)) as envs:  # an error closes the env at once, not at GC
        for split, oid, env in envs:
            eps = []
            for part, n in episode_batches(env, cfg, oid):
                eps += _entries(deployed_episode(env, predictor, planner, part, cfg), n)
                bar.update(n)
            per_object[split][oid] = {**deployable_rates(eps), "episodes_detail": eps}
            everything[split] += eps
            log.info("%s/%s: %s", split, oid, {k: v for k, v in per_object[split][oid].items() if k != "episodes_detail"})
    for split in splits:
        out["splits"][split] = {**deployable_rates(everything[split]), "per_object": per_object[split]}
    bar.close()
    return out
