"""Grasp selection by a trained predictor vs. the planner's first choice, on known and unknown objects.

    python -m lightning_module.select_grasps checkpoint=RUN/checkpoints/model.ckpt dataset=data/tiny \\
        episodes=20 k=8 out=RUN/selection
    python -m lightning_module.select_grasps checkpoint=... objects=[005_tomato_soup_can] unknown=[009_gelatin_box]
    # an ensemble: the mean P(success) of several checkpoints (each member's stored, see results.replay)
    python -m lightning_module.select_grasps 'checkpoint=[A/model.ckpt,B/model.ckpt]' dataset=data/tiny k=12
    # the gentlest force both the checkpoints and the per-object force rule trust (their P multiplied)
    python -m lightning_module.select_grasps 'checkpoint=[...]' force_rule.kind=object_force dataset=DATA \\
        protocol=deployable 'hold_forces=[1,2,4,8]' objective=first_valid_gentle tau=0.6 'skip_reasons=[]'
    # the force rule alone (no checkpoint: it replaces the predictor)
    python -m lightning_module.select_grasps force_rule.kind=object_lever dataset=DATA protocol=deployable ...
    # every candidate (rejected ones too) of other episodes as a training dataset for a ranking predictor
    python -m lightning_module.select_grasps checkpoint=... dataset=data/tiny splits=[known] seed=1 record=data/cand
    python -m lightning_module.select_grasps --help            # every option, its default and what it does
    python -m lightning_module.select_grasps k=4 --cfg job     # the config these arguments make; runs nothing

Arguments are ``key=value`` (an OmegaConf dotlist over the fields of
``maniskill_tactile.grasp_selection.config.SelectionConfig``; values are YAML). ``dataset=`` takes the objects,
their scales and their known/unknown split from the dataset's index.csv. Writes ``<out>/grasp_selection.json``
(``grasp_selection_deployable.json`` with protocol=deployable; read by ``python -m lightning_module.report``);
protocol in docs/grasp_selection.md.

Why not ``@hydra.main`` like ``train`` and ``collect``: a Hydra app makes a run folder (and its log file) per
call and parses overrides with its own grammar, while the results must land exactly in ``out=`` and the scripts'
arguments parse as they always did; so ``--help`` and ``--cfg job`` are answered here, from the dataclass.
"""

from __future__ import annotations

import json
import logging
import sys
import textwrap
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf

from maniskill_tactile.dataset.candidates import CandidateRecorder
from maniskill_tactile.dataset.card import collection_config
from maniskill_tactile.dataset.index import objects_by_split, read_index
from maniskill_tactile.envs.factory import make_env
from maniskill_tactile.grasp_selection.config import (
    FORCE_RULES,
    SelectionConfig,
    field_docs,
    from_overrides,
    options,
)
from maniskill_tactile.grasp_selection.deployable import arms_of, evaluate_deployable
from maniskill_tactile.grasp_selection.online import evaluate_selection
from maniskill_tactile.grasp_selection.results import gentle_summary, object_gain_interval, replay, replayable
from maniskill_tactile.grasp_selection.rule import also_chooses

from .predictor import EnsemblePredictor, GraspStabilityPredictor, ProductPredictor, force_rule

log = logging.getLogger(__name__)


def load_predictor(checkpoint: Any, device: str | None = None):
    """One checkpoint path -> `GraspStabilityPredictor`; a list of them -> `EnsemblePredictor` (mean P(success),
    each member's probabilities stored per candidate)."""
    if isinstance(checkpoint, str):
        return GraspStabilityPredictor.from_checkpoint(checkpoint, device=device)
    paths = list(checkpoint) if isinstance(checkpoint, (list, tuple)) else None
    if not paths or not all(isinstance(p, str) for p in paths):
        raise ValueError(f"select_grasps: checkpoint= expects a path or a non-empty list of paths, got {checkpoint!r}")
    return EnsemblePredictor.from_checkpoints(paths, device=device)


def run(cfg: SelectionConfig) -> dict:
    rule = cfg.force_rule
    if cfg.checkpoint is None and not rule.kind:
        raise ValueError("select_grasps: checkpoint= is required (a checkpoints/model.ckpt, or a list of them), "
                         f"or force_rule.kind= one of the force rules {list(FORCE_RULES)}")
    if cfg.torch_threads:
        torch.set_num_threads(int(cfg.torch_threads))
    if cfg.dataset:
        # objects, scales and splits only: the shards are not read here
        splits, scales = objects_by_split(read_index(cfg.dataset, check_shards=False))
    else:
        if not cfg.objects and not cfg.unknown:
            raise ValueError("select_grasps: give dataset=DIR or objects=[...] (and/or unknown=[...])")
        splits = {s: list(v) for s, v in (("known", cfg.objects), ("unknown", cfg.unknown)) if v}
        scales = {o: float(cfg.scale) for v in splits.values() for o in v}
    if cfg.splits is not None:
        absent = sorted(set(cfg.splits) - set(splits))
        if absent:
            raise ValueError(f"select_grasps: splits={list(cfg.splits)} but {absent} not among {sorted(splits)}")
        splits = {s: v for s, v in splits.items() if s in cfg.splits}
    if cfg.dataset and not cfg.episode:
        cfg.episode = dataset_episode(cfg.dataset)
    recorder = CandidateRecorder(cfg.record) if cfg.record else None
    predictor = None if cfg.checkpoint is None else load_predictor(cfg.checkpoint, cfg.device)
    if rule.kind:  # without a checkpoint the rule alone; with one, the checkpoint's P times the rule's
        fitted = force_rule(rule.kind, rule.source or cfg.dataset)
        predictor = fitted if predictor is None else ProductPredictor([predictor, fitted])
    env_kwargs = OmegaConf.to_container(OmegaConf.create(cfg.env)) if cfg.env else {}

    def env_for(object_id: str):
        return make_env(object_id, scales[object_id], cfg.num_envs, cfg.mesh_source, cfg.ycb_root,
                        obs_mode="none", control_mode="pd_joint_pos", **env_kwargs)  # fmt: skip

    if cfg.protocol == "deployable":
        if recorder is not None:
            raise ValueError("select_grasps: record= needs protocol=restore (every candidate is lifted only there)")
        result = evaluate_deployable(env_for, predictor, splits, cfg)
    else:
        result = evaluate_selection(env_for, predictor, splits, cfg, on_result=recorder)
    if recorder is not None:
        log.info("recorded %d candidates -> %s", len(recorder.rows), recorder.close())
    result.update(
        checkpoint=cfg.checkpoint if cfg.checkpoint is None or isinstance(cfg.checkpoint, str)
        else [str(p) for p in cfg.checkpoint],
        baseline=cfg.baseline,  # the rule's role, as the result's readers know it: replacing or multiplying
        prior=cfg.prior,
        factors=["checkpoint", cfg.prior] if cfg.prior else None,  # the order of factor_probability's rows
        modalities=list(predictor.modalities),
        scales=scales,
        config=OmegaConf.to_container(OmegaConf.structured(cfg)),
    )
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / result_name(cfg.protocol)).write_text(json.dumps(result, indent=2))
    return result


def dataset_episode(root: str) -> dict:
    """The episode settings (`EpisodeConfig` fields) the dataset was collected with, so selection episodes grip
    like the dataset's attempts (e.g. its hold-force distribution); {} (the defaults) when it has none."""
    config = collection_config(root) or {}
    episode = dict((config.get("attempt") or {}).get("episode_config") or {})
    episode.pop("_target_", None)
    if episode:
        log.info("episode settings from %s's collection config: %s", root, episode)
    return episode


def result_name(protocol: str) -> str:
    """The JSON a run writes: the report reads grasp_selection.json (restore) and grasp_selection_deployable.json."""
    return "grasp_selection.json" if protocol == "restore" else f"grasp_selection_{protocol}.json"


def outcome_name(result: dict) -> str:
    """What a result's success rates count: the lift label (the default, and every result written before label=
    existed) or the pose-stable one."""
    label = result.get("label", "lift")
    return "the pose-stable label" if label == "stable" else f"the {label} label"


def deployable_summary(result: dict) -> str:
    levels = result.get("hold_forces")
    lines = [f"deployable grasp selection, k={result['k']}, margin={result['margin']}: candidates probed in one scene "
             f"(no restore), only the chosen lifted; success = {outcome_name(result)}; gains with 95 % intervals "
             "resampling whole objects"]
    if levels:
        lines.append(f"  hold forces {levels} N (a squeeze test per grasp), objective={result.get('objective')} "
                     f"(tau={result.get('tau')}); arm success, and its mean commanded hold force")
    arms = arms_of(result)
    for split, v in result["splits"].items():
        rates = "  ".join(f"{arm}={v[f'{arm}_success']:.3f}"
                          + (f" ({v[f'{arm}_force']:.2f} N)" if f"{arm}_force" in v and levels else "") for arm in arms)
        gains = []
        for over in [a for a in arms if a != "predictor"]:
            g = object_gain_interval(result, "predictor", over).get(split)
            if g is not None:
                gains.append(f"vs {over} {100 * g[0]:+.1f} pp [{100 * g[1]:+.1f}, {100 * g[2]:+.1f}]")
        lines.append(f"  {split:8s} episodes={v['episodes']:4d}  {rates}")
        lines.append(f"  {'':8s} predictor " + "  ".join(gains)
                     + f"  sensed_disturbed_agreement={v['sensed_disturbed_agreement']:.2f}")
    return "\n".join(lines)


def summary(result: dict) -> str:
    also = ", ".join(also_chooses(result.get("skip_reasons"))) or "none"
    lines = [
        f"grasp selection, k={result['k']}, margin={result.get('margin', 0.0)}, rejected it may choose: {also}: "
        f"success ({outcome_name(result)}) of the planner's first choice vs. the predictor's pick (random = mean "
        "over the K candidates, oracle = best of the K)"
    ]
    for split, v in result["splits"].items():
        gain = 100 * (v["predictor_success"] - v["planner_success"])
        lines.append(
            f"  {split:8s} episodes={v['episodes']:4d}  planner={v['planner_success']:.3f}  "
            f"predictor={v['predictor_success']:.3f}  gain={gain:+.1f} pp  "
            f"first_valid={v['filter_success']:.3f}  random={v['random_success']:.3f}  "
            f"oracle={v['oracle_success']:.3f}  chose_first={v['chose_first_share']:.2f}"
        )
        gains = [(arm, object_gain_interval(result, arm, "first_valid").get(split)) for arm in ("oracle", "predictor")]
        if all(g is not None for _, g in gains):
            lines.append(f"  {'':8s} over first valid, 95 % intervals resampling whole objects: " + "  ".join(
                f"{arm} {100 * g[0]:+.1f} pp [{100 * g[1]:+.1f}, {100 * g[2]:+.1f}]" for arm, g in gains))
    for split, g in gentle_summary(result).items():
        lines.append(
            f"  {split:8s} hold forces {result['hold_forces']} N, objective={result['objective']} (tau="
            f"{result['tau']}): chosen success={g['chosen_success']:.3f} at {g['chosen_force']:.2f} N mean; most "
            f"likely {g['likely_success']:.3f} at {g['likely_force']:.2f} N; strongest fixed (first grasp at "
            f"{max(result['hold_forces']):g} N) {g['strongest_success']:.3f}; force saved {100 * g['force_saving']:.0f} %"
        )
    if isinstance(result.get("checkpoint"), list) and replayable(result):
        for m, ckpt in enumerate(result["checkpoint"]):
            alone = replay(result, member=m)["splits"]
            gains = "  ".join(f"{s}={100 * (v['predictor_success'] - v['planner_success']):+.1f} pp"
                              for s, v in alone.items())
            lines.append(f"  member {m} alone (replayed on these episodes): {gains}  [{ckpt}]")
    return "\n".join(lines)


def _flow(v: Any) -> str:
    """A value as it is written on the command line (YAML flow style)."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_flow(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_flow(x)}" for k, x in v.items()) + "}"
    return str(v)


def help_text() -> str:
    """``--help``: every option as KEY=DEFAULT with the first line of its docstring, the user's first ones first,
    then the force_rule group, then the examples of this module's docstring."""
    defaults = OmegaConf.to_container(OmegaConf.structured(SelectionConfig))
    rows = {}
    for name, (cls, f) in options().items():
        value = defaults
        for part in name.split("."):
            value = value[part]
        rows[name] = (f"{name}={_flow(value)}", field_docs(cls)[f.name].splitlines()[0])
    width = 34
    groups = {"": [n for n in rows if not n.startswith("force_rule.")],
              "force_rule": [n for n in rows if n.startswith("force_rule.")]}  # fmt: skip
    lines = ["select_grasps: grasp selection by a trained predictor vs. the planner's first choice "
             "(docs/grasp_selection.md)", "",
             "usage: python -m lightning_module.select_grasps [KEY=VALUE ...] [--cfg job] [--help]",
             "  --cfg job: print the config the arguments make and run nothing; --help: this text", "",
             "== Options (KEY=DEFAULT; values are YAML: lists [a,b], dicts {a: 1}, null) =="]
    for group, names in groups.items():
        if group:
            lines += ["", f"== {group}: {field_docs(SelectionConfig)[group].splitlines()[0]} =="]
        for name in names:
            option, doc = rows[name]
            lines.append(f"  {option:{width}s} {doc}" if len(option) <= width else f"  {option}\n  {'':{width}s} {doc}")
    examples = textwrap.indent(textwrap.dedent(__doc__.split("\n\n")[1]), "  ")  # the docstring's commands
    return "\n".join([*lines, "", "== Examples ==", examples.rstrip()])


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help") for a in argv):
        print(help_text())
        return 0
    show = None  # Hydra's spelling: --cfg job / --cfg=job / -c job
    for flag in ("--cfg", "-c"):
        if flag in argv:
            i = argv.index(flag)
            show = argv[i + 1] if i + 1 < len(argv) else ""
            del argv[i : i + 2]
    show = next((a.split("=", 1)[1] for a in argv if a.startswith("--cfg=")), show)
    argv = [a for a in argv if not a.startswith("--cfg=")]
    if show not in (None, "job"):
        print(f"select_grasps: --cfg takes 'job' (the only config this CLI has), got {show!r}", file=sys.stderr)
        return 2
    try:
        cfg = from_overrides(argv)
    except ValueError as e:  # a wrong argument: its message, not a traceback
        print(e if str(e).startswith("select_grasps") else f"select_grasps: {e}", file=sys.stderr)
        return 2
    if show == "job":
        print(OmegaConf.to_yaml(OmegaConf.structured(cfg)), end="")
        return 0
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    result = run(cfg)
    print(deployable_summary(result) if result.get("protocol") == "deployable" else summary(result))
    print(f"written: {Path(cfg.out) / result_name(cfg.protocol)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
