"""Grasp selection by a trained predictor vs. the planner's first choice, on known and unknown objects.

    python -m lightning_module.select_grasps checkpoint=RUN/checkpoints/model.ckpt dataset=data/tiny \\
        episodes=20 k=8 out=RUN/selection
    python -m lightning_module.select_grasps checkpoint=... objects=[005_tomato_soup_can] unknown=[009_gelatin_box]
    # an ensemble: the mean P(success) of several checkpoints (each member's stored, see selection.replay)
    python -m lightning_module.select_grasps 'checkpoint=[A/model.ckpt,B/model.ckpt]' dataset=data/tiny k=12
    # every candidate (rejected ones too) of other episodes as a training dataset for a ranking predictor
    python -m lightning_module.select_grasps checkpoint=... dataset=data/tiny splits=[known] seed=1 record=data/cand

Arguments are ``key=value`` (OmegaConf dotlist, fields of ``SelectConfig``). ``dataset=`` takes the objects, their
scales and their known/unknown split from the dataset's index.csv. Writes ``<out>/grasp_selection.json`` (read by
``python -m lightning_module.report``); protocol in docs/grasp_selection.md.
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import OmegaConf

log = logging.getLogger(__name__)


@dataclass
class SelectConfig:
    checkpoint: Any = "???"  # a trained model's checkpoints/model.ckpt, or a list of them: their mean P(success)
    dataset: str | None = None  # dataset folder: objects, scales and splits from its index.csv
    objects: list[str] = field(default_factory=list)  # known objects (when no dataset)
    unknown: list[str] = field(default_factory=list)  # unknown objects (when no dataset)
    scale: float = 0.8  # object scale when no dataset
    episodes: int = 20  # test episodes per object
    k: int = 8  # candidates per episode (the planner's first choice + k-1 perturbations)
    margin: float = 0.0  # keep a valid first choice unless a candidate's P(success) beats it by more than this
    seed: int = 0  # episode seeds derive from it (disjoint from the collection's)
    splits: list[str] | None = None  # which of the dataset's splits to run (default: all)
    skip_reasons: list[str] | None = None  # reject reasons never chosen (default: all, i.e. the validity rule)
    record: str | None = None  # write every candidate (image rows + lift label) as a dataset in this folder
    out: str = "outputs/grasp_selection"  # folder for grasp_selection.json
    candidate_noise: dict = field(default_factory=dict)  # GraspPerturbation fields for candidates 1..k-1
    first_choice_noise: dict | None = (
        None  # GraspPerturbation fields: perturb the first choice too (noisy planner)
    )
    episode: dict = field(default_factory=dict)  # EpisodeConfig fields (e.g. hold_force)
    env: dict = field(default_factory=lambda: {"side_camera_size": 224, "tactile": {"backend": "raycast"}})
    num_envs: int = 1
    mesh_source: str = "auto"
    ycb_root: str | None = None
    device: str | None = None  # predictor device (default: cuda if available)
    torch_threads: int | None = 1
    progress: bool = True


def objects_from_dataset(root: str | Path) -> tuple[dict[str, list[str]], dict[str, float]]:
    """({split: [object ids]}, {object id: scale}) from ``<root>/index.csv``."""
    path = Path(root) / "index.csv"
    if not path.is_file():
        raise FileNotFoundError(
            f"dataset index {path} not found (dataset= expects a collected dataset folder)"
        )
    idx = pd.read_csv(path)
    missing = {"object_id", "scale", "split"} - set(idx.columns)
    if missing:
        raise ValueError(f"{path}: missing columns {sorted(missing)}")
    rows = idx[["object_id", "scale", "split"]].drop_duplicates("object_id").sort_values("object_id")
    splits: dict[str, list[str]] = {}
    for r in rows.itertuples():
        splits.setdefault(str(r.split), []).append(str(r.object_id))
    return splits, {str(r.object_id): float(r.scale) for r in rows.itertuples()}


def load_predictor(checkpoint: Any, device: str | None = None):
    """One checkpoint path -> `GraspStabilityPredictor`; a list of them -> `EnsemblePredictor` (mean P(success),
    each member's probabilities stored per candidate)."""
    from .predictor import EnsemblePredictor, GraspStabilityPredictor

    if isinstance(checkpoint, str):
        return GraspStabilityPredictor.from_checkpoint(checkpoint, device=device)
    paths = list(checkpoint) if isinstance(checkpoint, (list, tuple)) else None
    if not paths or not all(isinstance(p, str) for p in paths):
        raise ValueError(f"select_grasps: checkpoint= expects a path or a non-empty list of paths, got {checkpoint!r}")
    return EnsemblePredictor.from_checkpoints(paths, device=device)


def run(cfg: SelectConfig) -> dict:
    import gymnasium as gym
    import torch

    import maniskill_tactile.envs  # noqa: F401  (registers the task)
    from maniskill_tactile.grasp.episode import EpisodeConfig
    from maniskill_tactile.grasp.planner import AnalyticPlanner, GraspPerturbation
    from maniskill_tactile.grasp.selection import evaluate_selection

    if cfg.torch_threads:
        torch.set_num_threads(int(cfg.torch_threads))
    if cfg.dataset:
        splits, scales = objects_from_dataset(cfg.dataset)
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
    recorder = None
    if cfg.record:
        from maniskill_tactile.collect.candidates import CandidateRecorder

        recorder = CandidateRecorder(cfg.record)
    predictor = load_predictor(cfg.checkpoint, cfg.device)
    env_kwargs = OmegaConf.to_container(OmegaConf.create(cfg.env)) if cfg.env else {}

    def make_env(object_id: str):
        return gym.make(
            "TactileGraspStability-v1",
            num_envs=cfg.num_envs,
            object_ids=[object_id],
            object_scales=[scales[object_id]],
            mesh_source=cfg.mesh_source,
            ycb_root=cfg.ycb_root,
            obs_mode="none",
            control_mode="pd_joint_pos",
            **env_kwargs,
        )

    result = evaluate_selection(
        make_env,
        predictor,
        splits,
        cfg.episodes,
        k=cfg.k,
        seed=cfg.seed,
        planner=AnalyticPlanner(),
        perturbation=GraspPerturbation(**cfg.candidate_noise),
        planner_perturbation=None
        if cfg.first_choice_noise is None
        else GraspPerturbation(**cfg.first_choice_noise),
        config=EpisodeConfig(**cfg.episode),
        progress=cfg.progress,
        margin=cfg.margin,
        skip_reasons=cfg.skip_reasons,
        on_result=recorder,
    )
    if recorder is not None:
        log.info("recorded %d candidates -> %s", len(recorder.rows), recorder.close())
    result.update(
        checkpoint=cfg.checkpoint if isinstance(cfg.checkpoint, str) else [str(p) for p in cfg.checkpoint],
        modalities=predictor.modalities,
        scales=scales,
        config=OmegaConf.to_container(OmegaConf.structured(cfg)),
    )
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "grasp_selection.json").write_text(json.dumps(result, indent=2))
    return result


def summary(result: dict) -> str:
    from maniskill_tactile.grasp.selection import also_chooses

    also = ", ".join(also_chooses(result.get("skip_reasons"))) or "none"
    lines = [
        f"grasp selection, k={result['k']}, margin={result.get('margin', 0.0)}, rejected it may choose: {also}: "
        "lift success of the planner's first choice vs. the predictor's pick (random = mean over the K candidates, "
        "oracle = best of the K)"
    ]
    for split, v in result["splits"].items():
        gain = 100 * (v["predictor_success"] - v["planner_success"])
        lines.append(
            f"  {split:8s} episodes={v['episodes']:4d}  planner={v['planner_success']:.3f}  "
            f"predictor={v['predictor_success']:.3f}  gain={gain:+.1f} pp  "
            f"first_valid={v['filter_success']:.3f}  random={v['random_success']:.3f}  "
            f"oracle={v['oracle_success']:.3f}  chose_first={v['chose_first_share']:.2f}"
        )
    if isinstance(result.get("checkpoint"), list):
        from maniskill_tactile.grasp.selection import replay

        for m, ckpt in enumerate(result["checkpoint"]):
            alone = replay(result, member=m)["splits"]
            gains = "  ".join(f"{s}={100 * (v['predictor_success'] - v['planner_success']):+.1f} pp"
                              for s, v in alone.items())
            lines.append(f"  member {m} alone (replayed on these episodes): {gains}  [{ckpt}]")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        print("fields:", ", ".join(SelectConfig.__dataclass_fields__))
        return 0
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    bad = [a for a in argv if "=" not in a]
    if bad:
        raise ValueError(f"select_grasps: arguments are key=value, got {bad}")
    cfg = OmegaConf.merge(OmegaConf.structured(SelectConfig), OmegaConf.from_dotlist(argv))
    result = run(OmegaConf.to_object(cfg))
    print(summary(result))
    print(f"written: {Path(cfg.out) / 'grasp_selection.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
