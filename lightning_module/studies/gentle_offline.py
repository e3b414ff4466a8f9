"""How gently can grasp selection grip? Its force-choosing rules, replayed offline on recorded squeeze-level
candidates or on deployable runs' squeeze tests.

A restore run with ``hold_forces`` and ``record=DIR`` (docs/grasp_selection.md) lifts every grasp at every level
from the episode's start state and writes each candidate, image rows and lift label, as a dataset. This study
scores those candidates with predictors (checkpoint folders, ensembled, or ``object_force``: the per-object force
rule fitted on a training dataset) and replays `rule.choose_first_valid_gentle` at each tau: the first touch-valid
grasp (or, with ``--any-grasp``, the planner's first grasp), lifted at its first level with P >= tau, else at its
strongest. It prints each rule's lift success and mean commanded force beside the strongest fixed force (the first
grasp at the top level) -- the trade-off curve a tau is chosen on, on episodes the test run does not use.

    python -m lightning_module.studies.gentle_offline runs/probe-study/candidates-seed2 \\
        --predictor reg=runs/grip-study/train-regularised --predictor object_force=runs/grip-study/data \\
        --predictor 'reg*object_force=reg*object_force'

No simulator: about 40 s for 1824 candidates and two ensembles on a 2-core CPU.

    python -m lightning_module.studies.gentle_offline --deployable RUN/grasp_selection_deployable.json

replays the any-grasp rule (the planner's first grasp at its first level with P >= tau) on a deployable run
instead: there the first grasp is lifted from every capture of its squeeze test, the path the robot takes, and a
run whose force rule multiplies a checkpoint's P (``force_rule.kind`` with ``checkpoint``) stores each factor's
probabilities, so the product and each factor alone are replayed. ``--rule object_lever=DATA`` (or object_force)
replays a force rule fitted on DATA from the run's stored objects, commanded forces and grasp levers; on a
``force_rule.direct_levels=true`` run also closing straight at the rule's force.
Every JSON input (``--deployable``, a ``--rule`` SOURCE) may also be gzip-compressed (``.json.gz``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lightning_module.predictor import EnsemblePredictor, ProductPredictor, force_rule
from maniskill_tactile import keys
from maniskill_tactile.dataset.index import read_index
from maniskill_tactile.dataset.shards import ShardReader
from maniskill_tactile.grasp_selection.config import FORCE_RULES
from maniskill_tactile.grasp_selection.results import object_bootstrap, read_result
from maniskill_tactile.grasp_selection.rule import choose_first_valid_gentle, first_valid_index

TAUS = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98)


def load(spec: str, loaded: dict | None = None):
    """NAME=PATH -> (name, predictor): PATH a folder of runs (every */checkpoints/model.ckpt, ensembled); for
    a force rule's name (object_force, object_lever, force_table; tagged too, object_force@TAG), what it is fitted
    on (`force_rule`: a dataset, or deployable runs' JSON); or A*B,
    the product of the predictors named A and B earlier (`ProductPredictor`, select_grasps' checkpoint with force_rule.kind=object_force)."""
    name, _, path = spec.partition("=")
    if not path:
        raise SystemExit(f"--predictor expects NAME=PATH, got {spec!r}")
    loaded = loaded or {}
    rule = force_rule_name(name)
    if rule:  # before A*B: a force rule's SOURCE may be a glob
        return name, force_rule(rule, path)
    if "*" in path:
        parts = path.split("*")
        missing = [p for p in parts if p not in loaded]
        if missing:
            raise SystemExit(f"--predictor {spec}: {missing} not named by an earlier --predictor (have {sorted(loaded)})")
        return name, ProductPredictor([loaded[p] for p in parts])
    ckpts = sorted(Path(path).glob("*/checkpoints/model.ckpt"))
    if not ckpts:
        raise SystemExit(f"--predictor {spec}: no */checkpoints/model.ckpt under {path}")
    return name, EnsemblePredictor.from_checkpoints(ckpts, device="cpu")


def force_rule_name(name: str) -> str | None:
    """The force rule a predictor name asks for (config.FORCE_RULES: object_force, object_lever, force_table),
    optionally tagged (``object_force@dep``, to replay one rule fitted on two sources side by side); None for any
    other name."""
    rule = name.partition("@")[0]
    return rule if rule in FORCE_RULES else None


def needs(predictor) -> set[str]:
    """The dataset keys a predictor reads (an ensemble: its members')."""
    members = getattr(predictor, "members", [predictor])
    return {k for m in members for k in getattr(m, "dataset_keys", {}).values()}


def episodes(root: Path, predictors: dict, levels: int):
    """[E, K x L] probabilities per predictor, valid, labels and commanded forces, one row per episode."""
    index = read_index(root, check_shards=False).sort_values(["object_id", "seed", "candidate"])
    reader = ShardReader(root)
    names = sorted({keys.HOLD_FORCE, keys.OBJECT_ID}.union(*(needs(p) for p in predictors.values())))
    rows = [dict(zip(names, reader.read(r.shard, r.row, names), strict=True))
            for r in tqdm(index.itertuples(), total=len(index), desc="read candidates", unit="cand")]  # fmt: skip
    reader.close()
    batch = {k: np.stack([r[k] for r in rows]) for k in names}
    probs = {n: np.concatenate([p.predict({k: v[i:i + 256] for k, v in batch.items()})
                                for i in range(0, len(rows), 256)]) for n, p in predictors.items()}  # fmt: skip
    per_episode = index.groupby(["object_id", "seed"]).size()
    width = int(per_episode.iloc[0])
    if (per_episode != width).any() or width % levels:
        raise SystemExit(f"{root}: episodes hold {sorted(set(per_episode))} candidates, expected one K x {levels}")
    shape = (-1, width)
    return ({n: p.reshape(shape) for n, p in probs.items()}, (index["reason"].fillna("") == "").to_numpy().reshape(shape),
            index["label"].to_numpy().reshape(shape).astype(bool), batch[keys.HOLD_FORCE].reshape(shape))  # fmt: skip


def rule_probability(rule, object_id: str, episode: dict) -> np.ndarray:
    """A force rule's (`force_rule`) P for each of a deployable episode's captures, from what the run
    stored of them: the object, the commanded hold force and, for the lever term, ``grasp_lever``."""
    n = len(episode["hold_force"])
    batch = {keys.OBJECT_ID: np.array([object_id] * n, dtype=object), keys.HOLD_FORCE: np.array(episode["hold_force"])}
    if keys.GRASP_LEVER in rule.needs:
        if "grasp_lever" not in episode:
            raise ValueError("the run stored no grasp_lever per capture (written before it existed): an "
                             "object_lever rule cannot be replayed on it")
        batch[keys.GRASP_LEVER] = np.array(episode["grasp_lever"], dtype=np.float64)
    return np.asarray(rule.predict(batch), dtype=np.float64)


def _lifted(key: str):
    """(episode, level index) -> (label, commanded force): the first grasp lifted at that level, reached along
    `key` (``first_grasp_level_labels``: the squeeze test; ``first_grasp_direct_labels``: closing straight)."""
    return lambda e, c: (e[key][c], e["hold_force"][c])


def _touch_gated(direct: bool, gate: float):
    """Like `_lifted`, for a robot that reads its pads at the chosen level and, where their mean exceeds `gate` x
    the commanded force (the servo could not bring the weaker pad up: the object is pinned against one pad, not
    held between two), squeezes on to the strongest level before the lift. Along the squeeze test the reading is
    the capture's (``mean_pad_force``) and going on is its last capture; closing straight it is
    ``first_grasp_direct_pad_forces`` and ``first_grasp_direct_squeezed_labels`` (that close squeezed on to the
    strongest level and lifted)."""
    def outcome(e, c):
        top = len(e["first_grasp_level_labels"]) - 1
        read = float(np.mean(e["first_grasp_direct_pad_forces"][c])) if direct else e["mean_pad_force"][c]
        if c == top or read <= gate * e["hold_force"][c]:
            return (e["first_grasp_direct_labels"] if direct else e["first_grasp_level_labels"])[c], e["hold_force"][c]
        return (e["first_grasp_direct_squeezed_labels"][c] if direct else e["first_grasp_level_labels"][top],
                e["hold_force"][top])
    return outcome


def replay_deployable(result: dict, taus=TAUS, rules: dict | None = None, touch_gate: float | None = None) -> dict:
    """{split: {"episodes", "strongest", "squeezed", "oracle", "gentlest", "rules": {name: {tau: (success, mean
    force, gain vs strongest fixed, low, high)}}}}: the any-grasp force rule replayed at each tau on a deployable
    run's episodes. Their first grasp was lifted from every capture of its squeeze test (``first_grasp_level_labels``),
    so the rule's outcome at any tau is known; the run's predictor is replayed, for a run whose force rule
    multiplies a checkpoint's P each factor alone (``factor_probability``), and each of `rules` ({name: a
    `force_rule`}, scored here from the stored object, forces and levers). With `touch_gate` each rule is also replayed reading its grip first
    (`_touch_gated`; closing straight only on runs that stored the straight closes' pad forces, else the split
    says ``no_direct_touch_gate``). Gains carry the object-resampled 95 % interval."""
    n_lv = len(result.get("hold_forces") or [])
    out = {}
    for split, v in result["splits"].items():
        eps = {o: d["episodes_detail"] for o, d in v["per_object"].items() if d["episodes_detail"]}
        flat = [e for es in eps.values() for e in es]
        if not flat or "first_grasp_level_labels" not in flat[0]:
            raise ValueError(f"split {split}: no episodes with first_grasp_level_labels (a deployable run with "
                             "hold_forces, written by code that lifts the first grasp from every capture of its squeeze test)")
        lab = np.array([e["first_grasp_level_labels"] for e in flat], dtype=bool)
        force = np.array([e["hold_force"][:n_lv] for e in flat])
        holds = lab.any(1)
        direct = all("first_grasp_direct_labels" in e for e in flat)  # a force_rule.direct_levels=true run
        direct_read = direct and all("first_grasp_direct_pad_forces" in e for e in flat)
        named = {} if result.get("mixed_predictors") else {"predictor": lambda o, e: np.array(e["probability"])}
        for f, name in enumerate(result.get("factors") or []):
            named[name] = lambda o, e, f=f: np.array(e["factor_probability"][f])
        outcome = dict.fromkeys(named, _lifted("first_grasp_level_labels"))
        for name, rule in (rules or {}).items():  # a run's own factor of that name keeps its name
            name = f"{name} (refit)" if name in named else name
            named[name] = lambda o, e, rule=rule: rule_probability(rule, o, e)
            # along the squeeze test; and, a rule knowing its force before contact, closing straight at it
            arms = {"": False, **({", direct close": True} if direct else {})}
            for suffix, straight in arms.items():
                named[f"{name}{suffix}"] = named[name]
                outcome[f"{name}{suffix}"] = _lifted("first_grasp_direct_labels" if straight else "first_grasp_level_labels")
            if touch_gate is not None:  # reading the pads at that force first (straight: runs that stored them)
                for suffix, straight in arms.items():
                    if not straight or direct_read:
                        named[f"{name}{suffix}, touch gate {touch_gate:g}"] = named[name]
                        outcome[f"{name}{suffix}, touch gate {touch_gate:g}"] = _touch_gated(straight, touch_gate)
        replayed = {}
        for name, prob_of in named.items():
            replayed[name] = {}
            probs = {o: np.stack([prob_of(o, e) for e in es]) for o, es in eps.items()}
            for tau in taus:
                diff, got, frc = {}, [], []
                for o, es in eps.items():
                    p = probs[o]
                    chosen, _ = choose_first_valid_gentle(p, np.ones(p.shape, dtype=bool), tau, n_lv)
                    ok, f = np.array([outcome[name](e, c) for e, c in zip(es, chosen, strict=True)], dtype=float).T
                    diff[o] = ok - np.array([e["strongest_fixed_label"] for e in es])
                    got += list(ok)
                    frc += list(f)
                replayed[name][tau] = (float(np.mean(got)), float(np.mean(frc)), *object_bootstrap(diff))
        out[split] = {"episodes": len(flat), "strongest": float(np.mean([e["strongest_fixed_label"] for e in flat])),
                      "squeezed": float(lab[:, -1].mean()), "oracle": float(holds.mean()),
                      "gentlest": float(force[holds, lab[holds].argmax(1)].mean()) if holds.any() else float("nan"),
                      "rules": replayed}  # fmt: skip
        if touch_gate is not None and direct and not direct_read:
            out[split]["no_direct_touch_gate"] = True  # made before straight closes stored their pad forces
        if direct:  # the oracle over straight closes of the first grasp, and its gentlest holding level
            dl = np.array([e["first_grasp_direct_labels"] for e in flat], dtype=bool)
            dh = dl.any(1)
            out[split]["direct_oracle"] = float(dh.mean())
            out[split]["direct_gentlest"] = float(force[dh, dl[dh].argmax(1)].mean()) if dh.any() else float("nan")
    return out


def pooled(results: list[dict]) -> dict:
    """One result whose objects hold the episodes of all `results` (runs on other seeds, the same levels): the
    intervals then resample objects over every run's episodes. Runs made with different predictors pool too
    (``mixed_predictors``): their own predictor and factors are then not replayed, only `replay_deployable`'s
    ``rules``, which are scored from what every run stored."""
    levels = {tuple(r.get("hold_forces") or ()) for r in results}
    if len(levels) != 1:
        raise ValueError(f"--pool: the runs have different hold_forces {sorted(levels)}")
    out = json.loads(json.dumps(results[0]))
    if len({json.dumps([r.get(k) for k in ("checkpoint", "baseline", "prior", "factors")]) for r in results}) > 1:
        out["mixed_predictors"] = True  # the runs' own predictors differ: only --rule replays mean anything pooled
        out["factors"] = None
    for r in results[1:]:
        for split, v in r["splits"].items():
            mine = out["splits"].setdefault(split, {"per_object": {}})["per_object"]
            for o, d in v["per_object"].items():
                mine.setdefault(o, {"episodes_detail": []})["episodes_detail"] += d["episodes_detail"]
    return out


def leave_one_run_out(paths: list[Path], rule: str, taus=TAUS, split: str = "known",
                      touch_gate: float | None = None) -> dict:
    """Choosing tau for a force rule fitted on deployable runs' straight closes, without testing on its own fit:
    each run replayed (closing straight at the rule's force; with `touch_gate`, reading the pads there first,
    `_touch_gated`) with the rule `rule` (config.FORCE_RULES) fitted on every other run's straight closes. {"runs": {path: {tau: (success, force, gain, low, high)}}, "strongest": pooled
    strongest fixed success, "pooled": {tau: (success, mean force)}, episode-weighted over the held-out runs}."""
    if len(paths) < 2:
        raise ValueError("--leave-one-out needs at least two --deployable runs")
    name = f"{rule}, direct close" + (f", touch gate {touch_gate:g}" if touch_gate is not None else "")
    per_run, n, strongest = {}, [], []
    for i, path in enumerate(paths):
        others = [str(p) for j, p in enumerate(paths) if j != i]
        fitted = force_rule(rule, others)
        replayed = replay_deployable(read_result(path), taus, rules={rule: fitted},
                                     touch_gate=touch_gate)
        if split not in replayed or name not in replayed[split]["rules"]:
            need = " that stored the straight closes' pad readings" if touch_gate is not None else ""
            raise ValueError(f"{path}: no {split} episodes closed straight at each level (a force_rule.direct_levels=true run"
                             f"{need})")
        per_run[str(path)] = replayed[split]["rules"][name]
        n.append(replayed[split]["episodes"])
        strongest.append(replayed[split]["strongest"])
    w = np.array(n) / sum(n)
    pooled_cells = {t: (float(sum(wi * c[t][0] for wi, c in zip(w, per_run.values(), strict=True))),
                        float(sum(wi * c[t][1] for wi, c in zip(w, per_run.values(), strict=True)))) for t in taus}
    return {"runs": per_run, "strongest": float(np.dot(w, strongest)), "pooled": pooled_cells, "episodes": sum(n)}


def one_cell_if_tau_free(cells: dict) -> dict:
    """{tau: cell} -> {"any": cell} when every tau gives the same cell (a rule that ignores tau: a force table)."""
    return {"any": next(iter(cells.values()))} if len(set(cells.values())) == 1 else cells


def print_leave_one_run_out(paths: list[Path], rule: str, touch_gate: float | None = None) -> None:
    out = leave_one_run_out(paths, rule, touch_gate=touch_gate)
    gate = f" with the touch gate {touch_gate:g}" if touch_gate is not None else ""
    print(f"{rule} fitted on the other runs' straight closes, replayed closing straight{gate} on each held-out run "
          f"({out['episodes']} known episodes; strongest fixed {out['strongest']:.3f})")
    for path, cells in out["runs"].items():
        print(f"  {path}: " + " | ".join(f"tau {t}: {c[0]:.3f} at {c[1]:.2f} N ({100 * c[2]:+.1f})"
                                        for t, c in one_cell_if_tau_free(cells).items()))
    print("  pooled: " + " | ".join(f"tau {t}: {c[0]:.3f} at {c[1]:.2f} N ({100 * (c[0] - out['strongest']):+.1f})"
                                    for t, c in one_cell_if_tau_free(out["pooled"]).items()))
    print("  (success at mean commanded force; in brackets pp vs strongest fixed on the same episodes)")


def print_deployable(path, result: dict | None = None, rules: dict | None = None,
                     touch_gate: float | None = None) -> None:
    result = read_result(path) if result is None else result
    print(f"{path}: objective={result.get('objective')} tau={result.get('tau')}, levels {result.get('hold_forces')} N")
    try:
        replayed = replay_deployable(result, rules=rules, touch_gate=touch_gate)
    except ValueError as e:
        raise SystemExit(f"{path}: {e}") from None
    for split, r in replayed.items():
        print(f"  {split}: {r['episodes']} episodes; strongest fixed {r['strongest']:.3f}; squeezed strongest "
              f"{r['squeezed']:.3f}; oracle along the squeeze test {r['oracle']:.3f}, its gentlest holding level "
              f"{r['gentlest']:.2f} N mean where one holds"
              + (f"; over straight closes at each level {r['direct_oracle']:.3f}, gentlest {r['direct_gentlest']:.2f} N"
                 if "direct_oracle" in r else ""))
        if r.get("no_direct_touch_gate"):
            print("    (no direct-close touch gate: the run stored no first_grasp_direct_pad_forces, made before they "
                  "existed)")
        for name, cells in r["rules"].items():
            cells = one_cell_if_tau_free(cells)
            print(f"    {name:14s} " + " | ".join(f"tau {t}: {c[0]:.3f} at {c[1]:.2f} N ({100 * c[2]:+.1f} "
                                                  f"[{100 * c[3]:+.1f}, {100 * c[4]:+.1f}])" for t, c in cells.items()))
    print("  (success at mean commanded force; in brackets pp vs strongest fixed, 95 % interval resampling objects)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lightning_module.studies.gentle_offline",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("candidates", type=Path, nargs="?",
                    help="a recorded candidate dataset (select_grasps record=, hold_forces)")
    ap.add_argument("--predictor", action="append", default=[], help="NAME=PATH (repeatable)")
    ap.add_argument("--levels", type=int, default=4, help="force levels per grasp in the recording (default 4)")
    ap.add_argument("--any-grasp", action="store_true", help="the planner's first grasp, valid or not")
    ap.add_argument("--deployable", type=Path, action="append", default=[],
                    help="a deployable run's grasp_selection_deployable.json (or .json.gz) instead (repeatable; no --predictor)")
    ap.add_argument("--pool", action="store_true", help="with several --deployable: one replay of all their episodes")
    ap.add_argument("--rule", action="append", default=[],
                    help="with --deployable: RULE=SOURCE, RULE one of object_force, object_lever, force_table (a "
                         "tag after @ tells two apart: object_force@dep=...), fitted on SOURCE -- a dataset folder, or "
                         "deployable runs' JSON (a glob; their straight closes, lightning_module.predictor."
                         "straight_closes; force_table needs these) -- and replayed from each capture's stored object, "
                         "force and lever (repeatable); a force table commands its level at every tau")
    ap.add_argument("--leave-one-out", choices=FORCE_RULES, default=None,
                    help="with several force_rule.direct_levels=true --deployable runs: replay each, closing straight, with "
                         "this force rule fitted on the other runs' straight closes (to choose its tau)")
    ap.add_argument("--touch-gate", type=float, default=None, metavar="G",
                    help="with --rule (or --leave-one-out): also replay each rule reading its grip at the chosen level, squeezing on to "
                         "the strongest level where the pads' mean reads more than G x the commanded force (along "
                         "the squeeze test, and closing straight on force_rule.direct_levels runs that stored pad forces)")
    args = ap.parse_args(argv)
    if args.touch_gate is not None and (not (args.rule or args.leave_one_out) or args.touch_gate <= 1):
        ap.error("--touch-gate G goes with --rule or --leave-one-out, and G > 1 (a reading G x the commanded force)")
    if args.leave_one_out:
        if args.rule or args.pool:
            ap.error("--leave-one-out fits its own rule on the runs: no --rule or --pool")
        try:
            print_leave_one_run_out(args.deployable, args.leave_one_out, args.touch_gate)
        except ValueError as e:
            raise SystemExit(str(e)) from None
        return 0
    if args.rule and not args.deployable:
        ap.error("--rule replays on --deployable runs; on a candidate recording use --predictor")
    if args.deployable:
        rules = {}
        for spec in args.rule:
            name, path = spec.partition("=")[::2]
            if not force_rule_name(name) or not path:
                ap.error(f"--rule expects RULE[@TAG]=SOURCE, RULE one of {FORCE_RULES}, got {spec!r}")
            try:
                rules[name] = load(spec)[1]
            except ValueError as e:
                raise SystemExit(f"--rule {spec}: {e}") from None
        if not args.pool:
            for path in args.deployable:
                print_deployable(path, rules=rules, touch_gate=args.touch_gate)
            return 0
        try:
            together = pooled([read_result(p) for p in args.deployable])
        except ValueError as e:
            raise SystemExit(str(e)) from None
        print_deployable(" + ".join(map(str, args.deployable)), together, rules=rules, touch_gate=args.touch_gate)
        return 0
    if args.candidates is None or not args.predictor:
        ap.error("give a candidate dataset and --predictor, or --deployable JSON")
    predictors: dict = {}
    for spec in args.predictor:
        name, predictor = load(spec, predictors)
        predictors[name] = predictor
    probs, valid, label, force = episodes(args.candidates, predictors, args.levels)
    rows = np.arange(len(label))
    top = args.levels - 1
    first_valid = first_valid_index(valid, args.levels)  # the deployable protocol's first-valid arm
    print(f"{args.candidates}: {len(label)} episodes; strongest fixed (first grasp at {force[0, top]:g} N) "
          f"{label[:, top].mean():.3f}; first valid at its strongest level {label[rows, first_valid].mean():.3f}; "
          f"oracle {label.any(1).mean():.3f}, among touch-valid candidates {(label & valid).any(1).mean():.3f} "
          f"(held where first valid drops: {((label & valid).any(1) & ~label[rows, first_valid]).mean():.3f})")
    sel = np.ones_like(valid) if args.any_grasp else valid
    for name, p in probs.items():
        cells = []
        for tau in TAUS:
            chosen, _ = choose_first_valid_gentle(p, sel, tau, args.levels)
            cells.append(f"tau {tau}: {label[rows, chosen].mean():.3f} at {force[rows, chosen].mean():.2f} N")
        print(f"  {name:14s} " + " | ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
