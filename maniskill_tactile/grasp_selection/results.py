"""Grasp-selection results (``grasp_selection.json``): rates, per-episode details, replay, pooling, intervals.

Reads and rebuilds what `maniskill_tactile.grasp_selection.online.evaluate_selection` writes; needs no simulator,
so `lightning_module.report` and `lightning_module.metrics` import it. The JSON layout is in
docs/grasp_selection.md.
"""

from __future__ import annotations

import gzip
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maniskill_tactile import keys

from .rule import SelectionResult, check_skip_reasons, choose, selectable_mask

RATES = (
    "planner_success",
    "predictor_success",
    "filter_success",
    "random_success",
    "oracle_success",
    "chose_first_share",
)


RESULT_SUFFIXES = (".json", ".json.gz")  # result files are written plain and committed gzip-compressed


def is_result_file(path: str | Path) -> bool:
    """Whether `path` is named like a result file (``.json`` or ``.json.gz``)."""
    return str(path).endswith(RESULT_SUFFIXES)


def read_result(path: str | Path) -> dict:
    """The result JSON at `path`, decompressed first when its name ends in ``.gz``; an error names the file."""
    path = Path(path)
    try:
        if path.name.endswith(".gz"):
            with gzip.open(path, "rt", encoding="utf-8") as f:
                return json.load(f)
        return json.loads(path.read_text())
    except (json.JSONDecodeError, gzip.BadGzipFile, EOFError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not a JSON result file ({e})") from None


def rates(rows: list[tuple[bool, ...]]) -> dict[str, Any]:
    """Episode count and the mean of each RATES column over `rows`."""
    arr = np.array(rows, dtype=float).reshape(len(rows), len(RATES))
    mean = arr.mean(0) if len(rows) else np.full(len(RATES), float("nan"))
    return {"episodes": len(rows), **{k: float(m) for k, m in zip(RATES, mean, strict=True)}}


def episode_rows(r: SelectionResult, n: int) -> list[tuple[float, ...]]:
    """The RATES row of each of the first `n` sub-scenes of `r`."""
    cols = (r.planner_label, r.predictor_label, r.filter_label, r.random_success, r.oracle_label, r.chosen == 0)
    return [tuple(float(c[j]) for c in cols) for j in range(n)]


def episode_entries(r: SelectionResult, n: int) -> list[dict]:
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
        if r.hold_force is not None:
            d["hold_force"] = [round(float(x), 4) for x in r.hold_force[j]]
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
    if not replayable(result):
        raise ValueError("replay: a run with hold_forces or objective='gentle' is not replayed (its candidates are "
                         "grasp x force pairs and its choice is not choose's)")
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
            obj_rows = episode_rows(r, len(eps))
            per_object[oid] = {**rates(obj_rows), "episodes_detail": episode_entries(r, len(eps))}
            rows += obj_rows
        out["splits"][split] = {**rates(rows), "per_object": per_object}
    if member is not None and isinstance(result.get("checkpoint"), list):  # member checked against the details
        out["checkpoint"] = result["checkpoint"][member]
    return out


def rule_of(result: dict) -> dict:
    """What makes two `grasp_selection.json` results runs of the same rule (all but the episode seeds): k, margin,
    skip_reasons, checkpoint and the candidate / first-choice noise, episode and env settings of the config, and the
    label the arms are scored on."""
    config = result.get("config", {})
    rule = {key: result.get(key) for key in ("k", "margin", "skip_reasons", "checkpoint")}
    rule.update({key: config.get(key) for key in ("candidate_noise", "first_choice_noise", "episode", "env")})
    # results written before the planner and candidate source were configurable used these
    rule.update(planner=config.get("planner", "analytic"), candidates=config.get("candidates", "perturb"))
    objective = result.get("objective", "likely")
    rule.update(objective=objective, tau=result.get("tau") if objective != "likely" else None,
                hold_forces=result.get("hold_forces"), label=result.get("label", "lift"))  # fmt: skip
    return rule


def replayable(result: dict) -> bool:
    """Whether `replay` can rebuild the run (not one with hold_forces or the gentle objective)."""
    return result.get("objective", "likely") == "likely" and not result.get("hold_forces")


def gentle_summary(result: dict) -> dict[str, dict[str, float]]:
    """{split: rates} of a run with ``hold_forces``: lift success and mean commanded hold force (N) of the
    predictor's choice (the run's objective), of the most likely selectable candidate (`choose`, margin 0), and of
    the strongest fixed force -- the planner's first grasp at the highest level -- with the force the choice saves
    over it (``force_saving`` = 1 - its mean force / the strongest level's)."""
    levels = result.get("hold_forces")
    if not levels:
        return {}
    out = {}
    strongest = int(np.argmax(levels))  # grasp 0 at the highest level (candidates are grasp-major)
    for split, v in result["splits"].items():
        eps = [e for e in episode_details(v) if "hold_force" in e]
        if not eps:
            continue
        prob = np.array([e["probability"] for e in eps], dtype=float)
        label = np.array([e["label"] for e in eps], dtype=float)
        force = np.array([e["hold_force"] for e in eps], dtype=float)
        valid = np.array([e["valid"] for e in eps], dtype=bool)
        rows = np.arange(len(eps))
        chosen = np.array([e["chosen"] for e in eps])
        likely = choose(prob, valid, 0.0)[1]
        out[split] = {
            "episodes": len(eps),
            "chosen_success": float(label[rows, chosen].mean()), "chosen_force": float(force[rows, chosen].mean()),
            "likely_success": float(label[rows, likely].mean()), "likely_force": float(force[rows, likely].mean()),
            "strongest_success": float(label[:, strongest].mean()),
            "strongest_force": float(force[:, strongest].mean()),
        }  # fmt: skip
        out[split]["force_saving"] = 1.0 - out[split]["chosen_force"] / out[split]["strongest_force"]
    return out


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

    This reuses the test episodes: a diagnostic of the rule, not a way to tune it. {} for a run `replay` cannot
    rebuild (`replayable`)."""
    if not replayable(result):
        return {}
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


def object_bootstrap(per_object: Mapping[str, Sequence[float]], n_boot: int = 2000, seed: int = 0
                     ) -> tuple[float, float, float]:
    """(mean, low, high): the mean over all episodes of per-episode values grouped by object, with a 95 % interval
    that resamples whole objects (a cluster bootstrap: the episodes of one object are not independent draws)."""
    groups = [np.asarray(v, dtype=float) for v in per_object.values() if len(v)]
    if not groups:
        return float("nan"), float("nan"), float("nan")
    sums, counts = np.array([g.sum() for g in groups]), np.array([len(g) for g in groups])
    pick = np.random.default_rng(seed).integers(0, len(groups), (n_boot, len(groups)))
    boots = sums[pick].sum(1) / counts[pick].sum(1)
    lo, hi = np.percentile(boots, [2.5, 97.5])
    return float(sums.sum() / counts.sum()), float(lo), float(hi)


def _arm_labels(e: dict) -> dict[str, int]:
    """Per-episode lift outcome of each arm: a deployable episode names them; a restore-based one has every
    candidate's label (planner = candidate 0, predictor = the chosen one, first valid = the first kept)."""
    if "predictor_label" in e:
        return {k.removesuffix("_label"): int(v) for k, v in e.items() if k.endswith("_label")}
    label, valid = e["label"], e.get("valid", [True] * len(e["label"]))
    first_valid = valid.index(True) if any(valid) else 0
    return {"first_choice": int(label[0]), "predictor": int(label[e["chosen"]]), "first_valid": int(label[first_valid]),
            "oracle": int(any(label))}  # fmt: skip


def object_gain_interval(result: dict, arm: str = "predictor", over: str = "first_choice", n_boot: int = 2000,
                         seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """{split: (gain, low, high)}: `arm`'s lift success minus `over`'s (arms: first_choice, first_valid, predictor,
    and oracle for restore-based runs), with the object-resampled 95 % interval of `object_bootstrap`."""
    out = {}
    for split, v in result["splits"].items():
        per_object = {}
        for oid, o in v.get("per_object", {}).items():
            arms = [_arm_labels(e) for e in o.get("episodes_detail", [])]
            per_object[oid] = [a[arm] - a[over] for a in arms]
        if any(per_object.values()):
            out[split] = object_bootstrap(per_object, n_boot, seed)
    return out
