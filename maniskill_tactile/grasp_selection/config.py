"""`SelectionConfig`: every setting of a grasp-selection run, for the library and the CLI alike.

`python -m lightning_module.select_grasps key=value ...` builds one from its arguments (OmegaConf dotlist);
`evaluate_selection(..., cfg)` reads the rule and the episodes from it. Fields that only the CLI uses (where the
predictor and the objects come from, the env, the output folder) are marked so.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hydra.utils import instantiate
from omegaconf import OmegaConf

from maniskill_tactile import CONFIG_DIR
from maniskill_tactile.grasp.episode import EpisodeConfig
from maniskill_tactile.grasp.planner import GraspPerturbation

from .rule import check_skip_reasons

SPLITS = ("known", "unknown")
CANDIDATE_SOURCES = ("perturb", "detector")
PROTOCOLS = ("restore", "deployable")
FORCE_RULES = ("object_force", "object_lever", "force_table")  # per-object force rule, with the lever, and a table
BASELINES = (None, *FORCE_RULES)
PRIORS = (None, *FORCE_RULES)
OBJECTIVES = ("likely", "gentle", "first_sure", "first_valid_gentle")


@dataclass
class SelectionConfig:
    """Settings of a grasp-selection run (protocol: docs/grasp_selection.md); validated on construction."""

    checkpoint: Any = None
    """CLI: a trained model's ``checkpoints/model.ckpt``, or a list of them (their mean P(success))."""
    baseline: str | None = None
    """CLI: instead of a checkpoint, "object_force": the per-object force rule fitted on `dataset`'s known rows
    (`lightning_module.baselines.ObjectForceRule`: P from the object id and the commanded hold force alone);
    "object_lever": the same rule with a term for the grasp's lever (`keys.GRASP_LEVER`: how far the object's
    visible centroid in the planner's overhead image lies from the closing axis), which `dataset` must have;
    "force_table": one level per object (`lightning_module.baselines.ForceTable`, fitted on `rule_source`)."""
    prior: str | None = None
    """CLI: with a checkpoint, "object_force" (or "object_lever", see `baseline`): its P(success) times the
    per-object force rule's, fitted on `dataset`
    (`lightning_module.predictor.ProductPredictor`): a grasp must look like it holds *and* its commanded force must
    be one this object holds at."""
    dataset: str | None = None
    """CLI: a dataset folder; objects, scales and known/unknown splits come from its index.csv."""
    rule_source: str | None = None
    """CLI: what `baseline` / `prior` is fitted on instead of `dataset`: deployable runs made with
    ``direct_levels=true`` (a glob of their ``grasp_selection_deployable.json``), whose straight closes of the
    detector's first grasp at each level calibrate the rule on the robot's own grasps
    (`lightning_module.predictor.straight_closes`). "force_table" (the lowest level per object at which no
    calibration grasp dropped that the strongest level held) is fitted only on these."""
    objects: list[str] = field(default_factory=list)
    """CLI: known objects (when no dataset)."""
    unknown: list[str] = field(default_factory=list)
    """CLI: unknown objects (when no dataset)."""
    scale: float = 0.8
    """CLI: object scale when no dataset."""
    episodes: int = 20
    """Test episodes per object."""
    k: int = 8
    """Candidates per episode: the planner's first choice + k-1 others (see `candidates`)."""
    planner: Any = "analytic"
    """The first choice: a planner config name of ``conf/planner/`` (analytic, grconvnet, ggcnn) or a Hydra
    ``_target_`` dict."""
    hold_forces: list[float] | None = None
    """Hold-force levels (N): every grasp candidate is also tried at each, so K grasps give K x len(hold_forces)
    candidates (grasp-major); None = each candidate holds the episode's own force. In the deployable protocol each
    grasp is closed once and squeezed up through the levels (sorted ascending), one capture per level."""
    direct_levels: bool = False
    """Deployable, with hold_forces: also close the planner's first grasp straight at each level from the
    episode's start state and lift it (``first_grasp_direct_labels``; the top level is the strongest fixed arm,
    so L - 1 closes and lifts more per episode). A force rule that needs no capture (``baseline=object_force`` or
    ``object_lever``: object, commanded force and lever are known before contact) can command its force at the
    close, like the strongest fixed arm commands 8 N; `gentle_offline.py --rule` then replays that robot too. Each
    close below the top level also stores both pads' reading (``first_grasp_direct_pad_forces``) and, after every
    arm, is squeezed on to the top level and lifted (``first_grasp_direct_squeezed_labels``): what a robot that
    reads its grip before the lift and squeezes harder does (`gentle_offline.py --touch-gate`)."""
    objective: str = "likely"
    """"likely": the most likely to hold (`choose`); "gentle": the lowest hold force whose P(success) >= `tau`
    (`choose_gentle`; needs hold_forces); "first_sure": the first candidate in probe order with P(success) >= `tau`
    (`choose_first_sure`; in the deployable protocol it is lifted as held, with no further probes);
    "first_valid_gentle" (deployable, with hold_forces): the first touch-valid grasp, lifted as held at its first
    level with P(success) >= `tau`, else at its strongest (`choose_first_valid_gentle`: no re-grasp after probing)."""
    tau: float = 0.8
    """P(success) a gentle choice must reach."""
    protocol: str = "restore"
    """"restore": every candidate is tried from the episode's saved state and lifted (arms, random and oracle from
    the same episodes); "deployable": candidates probed one after another with no restore, only the chosen one
    lifted, disturbance sensed by the overhead camera (`grasp_selection.deployable`)."""
    candidates: str = "perturb"
    """Where candidates 1..k-1 come from: "perturb" (`candidate_noise` around the first choice) or "detector" (the
    planner's next k-1 distinct peaks, `top_k`: other places and angles; needs a planner that has `top_k`)."""
    margin: float = 0.0
    """Keep a valid first choice unless a candidate's P(success) beats it by more than this (0 = argmax)."""
    seed: int = 0
    """Episode seeds derive from it (disjoint from the collection's)."""
    splits: list[str] | None = None
    """Which of the dataset's splits to run (default: all)."""
    skip_reasons: list[str] | None = None
    """Reject reasons whose candidates are never chosen (default: all of them, i.e. the validity rule)."""
    record: str | None = None
    """CLI: write every candidate (image rows + lift label) as a dataset in this folder."""
    out: str = "outputs/grasp_selection"
    """CLI: folder for grasp_selection.json."""
    candidate_noise: dict = field(default_factory=dict)
    """`GraspPerturbation` fields drawing candidates 1..k-1."""
    first_choice_noise: dict | None = None
    """`GraspPerturbation` fields perturbing the first choice too (a noisy planner); None = the planner's own."""
    episode: dict = field(default_factory=dict)
    """`EpisodeConfig` fields (e.g. hold_force); empty with a `dataset`: the dataset's own (its collection config)."""
    env: dict = field(default_factory=lambda: {"side_camera_size": 224, "tactile": {"backend": "raycast"}})
    """CLI: extra TactileGraspStability-v1 kwargs."""
    num_envs: int = 1
    """CLI: sub-scenes per env (episodes run in parallel)."""
    mesh_source: str = "auto"
    """CLI: object mesh source (see docs/objects.md)."""
    ycb_root: str | None = None
    """CLI: folder of real YCB meshes."""
    device: str | None = None
    """CLI: predictor device (default: cuda if available)."""
    torch_threads: int | None = 1
    """CLI: torch intra-op threads (None = torch's default)."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self):
        for name in ("episodes", "k", "num_envs"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"SelectionConfig.{name} must be an integer >= 1, got {v!r}")
        if not self.margin >= 0:
            raise ValueError(f"SelectionConfig.margin must be >= 0, got {self.margin!r}")
        if not self.scale > 0:
            raise ValueError(f"SelectionConfig.scale must be > 0, got {self.scale!r}")
        if self.torch_threads is not None and self.torch_threads < 1:
            raise ValueError(f"SelectionConfig.torch_threads must be None or >= 1, got {self.torch_threads!r}")
        if self.splits is not None and (not self.splits or set(self.splits) - set(SPLITS)):
            raise ValueError(f"SelectionConfig.splits must be a non-empty subset of {list(SPLITS)}, got {self.splits!r}")
        check_skip_reasons(self.skip_reasons)
        if self.baseline not in BASELINES:
            raise ValueError(f"SelectionConfig.baseline must be one of {BASELINES}, got {self.baseline!r}")
        if self.baseline and (self.checkpoint is not None or not (self.dataset or self.rule_source)):
            raise ValueError(f"SelectionConfig.baseline={self.baseline!r} is fitted on dataset= (or rule_source=) "
                             "and replaces checkpoint=: give one of them and no checkpoint")
        if self.prior not in PRIORS:
            raise ValueError(f"SelectionConfig.prior must be one of {PRIORS}, got {self.prior!r}")
        if self.prior and (self.checkpoint is None or not (self.dataset or self.rule_source)):
            raise ValueError(f"SelectionConfig.prior={self.prior!r} multiplies checkpoint='s P(success) and is fitted "
                             "on dataset= (or rule_source=): give a checkpoint and one of them (baseline= is the rule "
                             "alone)")
        if "force_table" in (self.baseline, self.prior) and not str(self.rule_source or "").endswith(".json"):
            raise ValueError("SelectionConfig: force_table is fitted on deployable runs' straight closes: give "
                             f"rule_source=RUN/grasp_selection_deployable.json (or a glob of them), got {self.rule_source!r}")
        if self.rule_source and not (self.baseline or self.prior):
            raise ValueError(f"SelectionConfig.rule_source={self.rule_source!r} fits baseline= or prior=: give one")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"SelectionConfig.objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.objective in ("gentle", "first_valid_gentle") and not self.hold_forces:
            raise ValueError(f"SelectionConfig.objective={self.objective!r} needs hold_forces (the levels to choose among)")
        if self.direct_levels and (self.protocol != "deployable" or not self.hold_forces):
            raise ValueError("SelectionConfig.direct_levels closes the first grasp at each of hold_forces in the "
                             "deployable protocol: it needs protocol='deployable' and hold_forces")
        if self.objective == "first_valid_gentle" and self.protocol != "deployable":
            raise ValueError("SelectionConfig.objective='first_valid_gentle' is a probing robot's rule: it needs "
                             "protocol='deployable'")
        if self.hold_forces is not None and (not self.hold_forces or min(self.hold_forces) <= 0):
            raise ValueError(f"SelectionConfig.hold_forces must be a non-empty list of forces > 0 N, got {self.hold_forces!r}")
        if not 0.0 <= self.tau <= 1.0:
            raise ValueError(f"SelectionConfig.tau must be in [0, 1], got {self.tau!r}")
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"SelectionConfig.protocol must be one of {PROTOCOLS}, got {self.protocol!r}")
        if self.candidates not in CANDIDATE_SOURCES:
            raise ValueError(f"SelectionConfig.candidates must be one of {CANDIDATE_SOURCES}, got {self.candidates!r}")
        if isinstance(self.planner, str):
            names = sorted(p.stem for p in (CONFIG_DIR / "planner").glob("*.yaml"))
            if self.planner not in names:
                raise ValueError(f"SelectionConfig.planner: no planner config {self.planner!r}; expected one of "
                                 f"{names} (conf/planner/) or a _target_ dict")  # fmt: skip
        elif not (hasattr(self.planner, "keys") and "_target_" in self.planner):
            raise ValueError(f"SelectionConfig.planner must be a conf/planner name or a _target_ dict, got {self.planner!r}")
        # the noise and episode dicts are checked by building what they configure
        for name, cls in (("candidate_noise", GraspPerturbation), ("first_choice_noise", GraspPerturbation),
                          ("episode", EpisodeConfig)):  # fmt: skip
            v = getattr(self, name)
            if v is None and name == "first_choice_noise":
                continue
            try:
                cls(**dict(v))
            except TypeError as e:
                raise ValueError(f"SelectionConfig.{name}: {e} (expected {cls.__name__} fields)") from e

    def make_planner(self):
        """The planner `planner` names, built with Hydra's `instantiate`."""
        spec = self.planner
        if isinstance(spec, str):
            spec = OmegaConf.load(CONFIG_DIR / "planner" / f"{spec}.yaml")
        return instantiate(spec)

    def candidate_perturbation(self) -> GraspPerturbation:
        return GraspPerturbation(**self.candidate_noise)

    def first_choice_perturbation(self) -> GraspPerturbation | None:
        return None if self.first_choice_noise is None else GraspPerturbation(**self.first_choice_noise)

    def episode_config(self) -> EpisodeConfig:
        return EpisodeConfig(**self.episode)
