"""`SelectionConfig`: every setting of a grasp-selection run, for the library and the CLI alike.

`python -m lightning_module.select_grasps key=value ...` builds one with `from_overrides` (OmegaConf dotlist);
`evaluate_selection(..., cfg)` reads the rule and the episodes from it. Where the predictor and the objects come
from (checkpoint, force_rule, dataset, objects, unknown, scale), the env, the output folder and the recording are
read by the CLI only. The first line of each field's docstring is its ``--help`` line (`field_docs`).
"""

from __future__ import annotations

import ast
import difflib
import inspect
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import cache
from typing import Any

from hydra.utils import instantiate
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from maniskill_tactile import CONFIG_DIR, keys
from maniskill_tactile.grasp.episode import EpisodeConfig
from maniskill_tactile.grasp.planner import GraspPerturbation

from .results import is_result_file
from .rule import check_skip_reasons

SPLITS = ("known", "unknown")
CANDIDATE_SOURCES = ("perturb", "detector")
PROTOCOLS = ("restore", "deployable")
FORCE_RULES = ("object_force", "object_lever", "force_table")  # per-object force rule, with the lever, and a table
OBJECTIVES = ("likely", "gentle", "first_sure", "first_valid_gentle")
# the flat keys the force_rule group replaced: the CLI refuses them and names the new key
RENAMED = {
    "baseline": "force_rule.kind (without checkpoint= the rule replaces the checkpoint)",
    "prior": "force_rule.kind (with checkpoint= the rule multiplies the checkpoint's P(success))",
    "rule_source": "force_rule.source",
    "direct_levels": "force_rule.direct_levels",
}


@dataclass
class ForceRuleConfig:
    """The per-object force rule (`lightning_module.predictor.force_rule`): P(success) from the object and the
    commanded hold force. With a checkpoint it multiplies the checkpoint's P(success)
    (`lightning_module.predictor.ProductPredictor`: a grasp must look like it holds *and* its force must be one this
    object holds at); without one it replaces the checkpoint."""

    kind: str | None = None
    """The rule: null (none), object_force, object_lever (object_force with the grasp's lever) or force_table.
    "object_force": fitted on `source`'s known rows (`lightning_module.baselines.ObjectForceRule`: P from the object
    id and the commanded hold force alone); "object_lever": the same with a term for the grasp's lever
    (`keys.GRASP_LEVER`: how far the object's visible centroid in the planner's overhead image lies from the closing
    axis), which `source` must have; "force_table": one level per object (`lightning_module.baselines.ForceTable`:
    the lowest level at which no calibration grasp dropped that the strongest level held), fitted only on deployable
    runs' straight closes (`direct_levels`)."""
    source: str | None = None
    """What the rule is fitted on: a dataset folder, or a glob of deployable runs' JSON (default: dataset=).
    Deployable runs made with ``force_rule.direct_levels=true`` (their ``grasp_selection_deployable.json``): their
    straight closes of the first grasp at each level calibrate the rule on the robot's own grasps
    (`lightning_module.predictor.straight_closes`)."""
    direct_levels: bool = False
    """Deployable, with hold_forces: also close the first grasp straight at each level and lift it (calibration).
    Stored as ``first_grasp_direct_labels`` (the top level is the strongest fixed arm, so L - 1 closes and lifts
    more per episode). A rule that needs no capture (object_force, object_lever: object, commanded force and lever
    are known before contact) can command its force at the close, like the strongest fixed arm commands 8 N;
    `lightning_module.studies.gentle_offline --rule` replays that robot. Each close below the top level also stores
    both pads' reading (``first_grasp_direct_pad_forces``) and, after every arm, is squeezed on to the top level and
    lifted (``first_grasp_direct_squeezed_labels``): a robot that reads its grip before the lift and squeezes
    harder (`lightning_module.studies.gentle_offline --touch-gate`)."""

    def __post_init__(self):
        if self.kind not in (None, *FORCE_RULES):
            raise ValueError(f"SelectionConfig.force_rule.kind must be null or one of {list(FORCE_RULES)}, "
                             f"got {self.kind!r}")
        if self.source and not self.kind:
            raise ValueError(f"SelectionConfig.force_rule.source={self.source!r} is what a rule is fitted on: give "
                             f"force_rule.kind (one of {list(FORCE_RULES)})")
        if self.kind == "force_table" and not is_result_file(self.source or ""):
            raise ValueError("SelectionConfig.force_rule.kind=force_table is fitted on deployable runs' straight "
                             "closes: give force_rule.source=RUN/grasp_selection_deployable.json (or a glob of "
                             f"them), got {self.source!r}")


@dataclass
class SelectionConfig:
    """Settings of a grasp-selection run (protocol: docs/grasp_selection.md); validated on construction."""

    # what a user sets first
    checkpoint: Any = None
    """A trained model's checkpoints/model.ckpt, or a list of them (an ensemble: their mean P(success))."""
    dataset: str | None = None
    """A dataset folder: objects, scales and known/unknown splits come from its index.csv."""
    k: int = 8
    """Candidates per episode: the planner's first choice + k-1 others (see candidates)."""
    planner: Any = "analytic"
    """The first choice: a conf/planner/ name (analytic, grconvnet, ggcnn) or a Hydra _target_ dict."""
    protocol: str = "restore"
    """restore (each candidate tried from the saved start state and lifted) or deployable (probed in one scene).
    "restore": arms, random and oracle come from the same episodes; "deployable": candidates probed one after
    another with no restore, only the chosen one lifted, disturbance sensed by the overhead camera
    (`grasp_selection.deployable`)."""
    episodes: int = 20
    """Test episodes per object."""
    out: str = "outputs/grasp_selection"
    """Output folder: grasp_selection.json (restore) or grasp_selection_deployable.json."""
    # the objects when there is no dataset, and which episodes
    objects: list[str] = field(default_factory=list)
    """Known objects, when no dataset."""
    unknown: list[str] = field(default_factory=list)
    """Unknown objects, when no dataset."""
    scale: float = 0.8
    """Object scale, when no dataset."""
    splits: list[str] | None = None
    """Which of the dataset's splits to run (known, unknown; null = all)."""
    seed: int = 0
    """Episode seeds derive from it (disjoint from the collection's)."""
    label: str = "lift"
    """Which outcome every arm (and the oracle) is scored on: lift (the paper's) or stable (pose-stable).
    "lift": the object rose with the hand (`lift_and_label`'s return); "stable": lifted, and it neither turned nor
    slid in the hand during the hold at the top (`GraspExecution.label_stable`, the label a ``data.label=stable``
    predictor was trained on)."""
    # the choice
    candidates: str = "perturb"
    """Where candidates 1..k-1 come from: perturb (candidate_noise around the first choice) or detector.
    "detector": the planner's next k-1 distinct peaks (`top_k`: other places and angles; needs a planner that has
    `top_k`, e.g. grconvnet)."""
    margin: float = 0.0
    """Keep a valid first choice unless a candidate's P(success) beats it by more than this (0 = argmax)."""
    objective: str = "likely"
    """How the predictor chooses: likely, gentle, first_sure or first_valid_gentle (the last three need tau).
    "likely": the most likely to hold (`choose`); "gentle": the lowest hold force whose P(success) >= `tau`
    (`choose_gentle`; needs hold_forces); "first_sure": the first candidate in probe order with P(success) >= `tau`
    (`choose_first_sure`; in the deployable protocol it is lifted as held, with no further probes);
    "first_valid_gentle" (deployable, with hold_forces): the first touch-valid grasp, lifted as held at its first
    level with P(success) >= `tau`, else at its strongest (`choose_first_valid_gentle`: no re-grasp after probing)."""
    tau: float = 0.8
    """P(success) a gentle or first_sure choice must reach."""
    hold_forces: list[float] | None = None
    """Hold-force levels (N) every grasp is also tried at (K grasps -> K x L candidates); null = the episode's own.
    Candidates are grasp-major. In the deployable protocol each grasp is closed once and squeezed up through the
    levels (sorted ascending), one capture per level."""
    skip_reasons: list[str] | None = None
    """Reject reasons whose candidates are never chosen (null = all of them: the validity rule)."""
    # the episodes
    candidate_noise: dict = field(default_factory=dict)
    """GraspPerturbation fields drawing candidates 1..k-1 (candidates=perturb)."""
    first_choice_noise: dict | None = None
    """GraspPerturbation fields perturbing the first choice too (a noisy planner); null = the planner's own."""
    episode: dict = field(default_factory=dict)
    """EpisodeConfig fields (e.g. episode.hold_force=2); empty with a dataset: the dataset's own."""
    record: str | None = None
    """Write every candidate (image rows + lift label) as a dataset in this folder (protocol=restore)."""
    # where it runs
    env: dict = field(default_factory=lambda: {"side_camera_size": 224, "tactile": {"backend": "raycast"}})
    """Extra TactileGraspStability-v1 kwargs."""
    num_envs: int = 1
    """Sub-scenes per env (episodes run in parallel)."""
    mesh_source: str = "auto"
    """Object mesh source (see docs/objects.md)."""
    ycb_root: str | None = None
    """Folder of real YCB meshes."""
    device: str | None = None
    """Predictor device (null: cuda if available)."""
    torch_threads: int | None = 1
    """Torch intra-op threads (null = torch's default)."""
    progress: bool = True
    """Show a progress bar."""
    force_rule: ForceRuleConfig = field(default_factory=ForceRuleConfig)
    """The per-object force rule: with a checkpoint it multiplies its P(success), without one it replaces it."""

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
        if isinstance(self.force_rule, Mapping):  # a plain dict from Python code
            try:
                self.force_rule = ForceRuleConfig(**self.force_rule)
            except TypeError as e:
                names = [f.name for f in fields(ForceRuleConfig)]
                raise ValueError(f"SelectionConfig.force_rule: {e} (expected {names})") from e
        rule = self.force_rule
        if rule.kind and not (rule.source or self.dataset):
            raise ValueError(f"SelectionConfig.force_rule.kind={rule.kind!r} is fitted on force_rule.source= or "
                             "dataset=: give one of them")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"SelectionConfig.objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.objective in ("gentle", "first_valid_gentle") and not self.hold_forces:
            raise ValueError(f"SelectionConfig.objective={self.objective!r} needs hold_forces (the levels to choose among)")
        if rule.direct_levels and (self.protocol != "deployable" or not self.hold_forces):
            raise ValueError("SelectionConfig.force_rule.direct_levels closes the first grasp at each of hold_forces "
                             "in the deployable protocol: it needs protocol='deployable' and hold_forces")
        if self.objective == "first_valid_gentle" and self.protocol != "deployable":
            raise ValueError("SelectionConfig.objective='first_valid_gentle' is a probing robot's rule: it needs "
                             "protocol='deployable'")
        if self.hold_forces is not None and (not self.hold_forces or min(self.hold_forces) <= 0):
            raise ValueError(f"SelectionConfig.hold_forces must be a non-empty list of forces > 0 N, got {self.hold_forces!r}")
        if not 0.0 <= self.tau <= 1.0:
            raise ValueError(f"SelectionConfig.tau must be in [0, 1], got {self.tau!r}")
        if self.label not in keys.LABELS:
            raise ValueError(f"SelectionConfig.label must be one of {list(keys.LABELS)} (the outcome every arm is "
                             f"scored on), got {self.label!r}")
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

    @property
    def baseline(self) -> str | None:
        """The force rule where it replaces the checkpoint (the result's ``baseline``), else None."""
        return self.force_rule.kind if self.checkpoint is None else None

    @property
    def prior(self) -> str | None:
        """The force rule where it multiplies the checkpoint's P(success) (the result's ``prior``), else None."""
        return self.force_rule.kind if self.checkpoint is not None else None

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


@cache
def field_docs(cls: type) -> dict[str, str]:
    """{field: docstring} of a dataclass, from the string literal under each field in its source (Python keeps no
    attribute docstrings at run time)."""
    node = ast.parse(inspect.getsource(cls)).body[0]
    out = {}
    for stmt, nxt in zip(node.body, node.body[1:], strict=False):
        if isinstance(stmt, ast.AnnAssign) and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
            out[stmt.target.id] = inspect.cleandoc(nxt.value.value)
    return out


def options() -> dict[str, tuple[type, Any]]:
    """{option: (its dataclass, its field)} in `SelectionConfig`'s order, the force_rule group's fields as
    ``force_rule.<name>``: what the CLI accepts and ``--help`` lists."""
    out = {}
    for f in fields(SelectionConfig):
        if f.name == "force_rule":
            out.update({f"force_rule.{g.name}": (ForceRuleConfig, g) for g in fields(ForceRuleConfig)})
        else:
            out[f.name] = (SelectionConfig, f)
    return out


def _check_override(key: str, text: str, value: Any) -> None:
    """A ValueError naming what ``key=text`` should have been, where `key` is no option or takes a dict."""
    known = options()
    dicts = {n for n, (_, f) in known.items() if str(f.type).startswith("dict")}
    if key in dicts | {"force_rule"} and value is not None and not isinstance(value, Mapping):
        near = difflib.get_close_matches(key, [n for n in known if n != key], n=1)
        doc = field_docs(SelectionConfig)[key].splitlines()[0].rstrip(".")
        raise ValueError(f"select_grasps: {key}={text}: {key} takes a dict, as {key}.NAME=VALUE or "
                         f"'{key}={{NAME: VALUE}}' ({doc})" + "".join(f"; did you mean {n}={text}?" for n in near))
    if key in known or key == "force_rule" or key.split(".")[0] in dicts:  # a dict's keys: checked when it is built
        return
    if key in RENAMED:
        raise ValueError(f"select_grasps: {key}= was replaced by {RENAMED[key]}: give {RENAMED[key].split()[0]}={text}")
    near = difflib.get_close_matches(key, list(known), n=3)
    raise ValueError(f"select_grasps: unknown option {key!r}" + (f"; did you mean {' or '.join(near)}?" if near else "")
                     + " (--help lists the options)")


def from_overrides(overrides: Sequence[str]) -> SelectionConfig:
    """The `SelectionConfig` of ``key=value`` overrides (an OmegaConf dotlist: the CLI's arguments), validated.

    Raises ValueError naming the option: an unknown key (with the closest known ones), a flat key the force_rule
    group replaced (with its new name), a value of the wrong type (with what the option expects)."""
    bad = [a for a in overrides if "=" not in a]
    if bad:
        raise ValueError(f"select_grasps: arguments are key=value, got {bad}")
    cfg = OmegaConf.structured(SelectionConfig)
    for arg in overrides:
        key, text = arg.split("=", 1)
        item = OmegaConf.from_dotlist([arg])
        value = OmegaConf.select(item, key)
        _check_override(key, text, OmegaConf.to_container(value) if OmegaConf.is_config(value) else value)
        try:
            cfg = OmegaConf.merge(cfg, item)
        except OmegaConfBaseException as e:
            cls, f = options().get(key, (None, None))
            expects = f"; {key} expects {f.type}: {field_docs(cls)[f.name].splitlines()[0]}" if f else ""
            raise ValueError(f"select_grasps: {arg}: {str(e).splitlines()[0]}{expects}") from None
    return OmegaConf.to_object(cfg)
