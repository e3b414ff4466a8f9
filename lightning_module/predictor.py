"""Inference: grasp-success probabilities from a trained checkpoint, for dataset rows or live observations.

    predictor = GraspStabilityPredictor.from_checkpoint("outputs/.../checkpoints/model.ckpt")
    p = predictor.predict({"side_rgb": rgb_uint8_bhw3, "tactile_left_rgb": ..., "tactile_right_rgb": ...})  # [B]
    p = predictor.predict(result.sample)  # result = run_grasp_episode(env, seeds, planner): a grasp-time sample
    p = predictor.predict(obs)  # an env observation taken while the gripper holds the object (obs_mode="sensor_data")

The checkpoint carries the modalities, touch source, normalisation statistics and image size; the inputs go
through the same ``Preprocess`` as in training. A modality the model needs but the input lacks raises; so does an
env observation that is not a ``sensor_data`` one, or one taken before a grasp (a pad that touches nothing).
"""

from __future__ import annotations

import glob
import pickle
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from maniskill_tactile import keys
from maniskill_tactile.grasp_selection.results import is_result_file, read_result

from .data import check_modalities, dataset_keys
from .module import GraspStabilityModule


class CheckpointError(ValueError):
    """A checkpoint file that cannot be this project's model: names the file and what is wrong with it."""

    def __init__(self, path: Path, why: str):
        super().__init__(f"checkpoint {path}: {why}")
        self.path, self.why = Path(path), why

    def __reduce__(self):  # a launcher (joblib, submitit, Ray) pickles a job's error back to the sweep
        return type(self), (self.path, self.why)


def read_checkpoint(path: str | Path) -> dict:
    """The checkpoint dict of a ``lightning_module.train`` run, checked: readable, a Lightning checkpoint with
    ``state_dict`` and this model's ``hyper_parameters``, valid modalities. `CheckpointError` says what is wrong
    (truncated, not a checkpoint, wrong modalities) instead of passing torch's unpickling errors through."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} not found")
    try:
        # tensors and plain data only: this project's checkpoints hold nothing else, and nothing foreign is run
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, zipfile.BadZipFile, EOFError) as e:
        raise CheckpointError(path, f"truncated or damaged - not a complete torch.save file ({type(e).__name__}: "
                              f"{str(e).splitlines()[0].split('. ')[0]})") from None  # fmt: skip
    except pickle.UnpicklingError as e:
        why = "holds Python objects besides tensors and plain data" if "Weights only" in str(e) else "not a PyTorch file"
        raise CheckpointError(path, f"{why}: not a checkpoint written by lightning_module.train") from None
    except (OSError, ValueError, AttributeError, ImportError, KeyError, TypeError, IndexError) as e:
        # what torch's unpickler raises on arbitrary bytes depends on the bytes
        raise CheckpointError(path, f"not a PyTorch checkpoint ({type(e).__name__})") from None
    if not isinstance(ck, dict) or "state_dict" not in ck:
        raise CheckpointError(path, f"not a Lightning checkpoint (a {type(ck).__name__} without 'state_dict')")
    hp = ck.get("hyper_parameters")
    need = ("modalities", "in_channels", "norm", "image_size", "touch_source")
    if not isinstance(hp, dict) or any(k not in hp for k in need):
        raise CheckpointError(path, f"not a GraspStabilityModule checkpoint: hyper_parameters lack some of {need}")
    try:
        mods = check_modalities(hp["modalities"])
    except ValueError as e:
        raise CheckpointError(path, f"wrong modalities: {e}") from None
    for field in ("in_channels", "norm"):
        if sorted(hp[field]) != mods:
            raise CheckpointError(path, f"wrong modalities: hyper_parameters.{field} covers {sorted(hp[field])}, "
                                  f"modalities are {mods}")  # fmt: skip
    return ck


# live observation (sensor, field) -> dataset key
OBS_TO_DATASET = {
    (keys.SIDE_CAMERA, keys.RGB): keys.SIDE_RGB,
    (keys.SIDE_CAMERA, keys.DEPTH): keys.SIDE_DEPTH,
    (keys.TACTILE_LEFT, keys.RGB): keys.TACTILE_LEFT_RGB,
    (keys.TACTILE_RIGHT, keys.RGB): keys.TACTILE_RIGHT_RGB,
    (keys.TACTILE_LEFT, keys.DEFORMATION): keys.TACTILE_LEFT_DEFORMATION,
    (keys.TACTILE_RIGHT, keys.DEFORMATION): keys.TACTILE_RIGHT_DEFORMATION,
}


GRASP_TIME = ("a grasp-time observation: maniskill_tactile.grasp.episode.run_grasp_episode(env, seeds, "
              "planner).sample, or the env's obs_mode='sensor_data' observation while the gripper holds the object")


def obs_to_dataset_batch(obs: dict) -> dict:
    """Env observation dict (``obs["sensor_data"][sensor][field]``, ``obs["extra"]["pad_forces"]``) -> {dataset
    key: array} for what is present. The side depth is read from the metres (``depth_m``) where the env gives
    them, else from ``depth`` (ManiSkill's int16 millimetres, or float metres)."""
    sensors = obs["sensor_data"]
    out = {dk: sensors[s][f] for (s, f), dk in OBS_TO_DATASET.items() if s in sensors and f in sensors[s]}
    side = sensors.get(keys.SIDE_CAMERA) or {}
    if keys.DEPTH_M in side:
        out[keys.SIDE_DEPTH] = side[keys.DEPTH_M]
    extra = obs.get("extra") or {}
    if keys.PAD_FORCES in extra:
        out[keys.PAD_FORCE] = extra[keys.PAD_FORCES]
    return out


def _obs_path(dataset_key: str) -> str:
    """Where an env observation holds ``dataset_key`` (or why it holds none)."""
    for (s, f), dk in OBS_TO_DATASET.items():
        if dk == dataset_key:
            return f'obs["sensor_data"]["{s}"]["{f}"]'
    if dataset_key == keys.PAD_FORCE:
        return f'obs["extra"]["{keys.PAD_FORCES}"]'
    return f"{dataset_key} (the commanded force: no observation holds it)"


def _as_numpy(x) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


def check_grasped(obs: dict) -> None:
    """ValueError unless every sub-scene of the env observation ``obs`` shows a grasp: both pads pressing on the
    object (``obs["extra"]["pad_forces"]`` > 0 on each), or, without the forces, both pads' deformation maps
    touched. A reset observation shows neither, and a model asked about it answers about no grasp at all."""
    forces = (obs.get("extra") or {}).get(keys.PAD_FORCES)
    if forces is not None:
        f = _as_numpy(forces).astype(np.float64).reshape(-1, 2)
        idle = np.flatnonzero((f <= 0).any(1))
        seen = f"pad forces {np.round(f[idle], 3).tolist()} N (left, right)"
    else:
        sensors = obs["sensor_data"]
        maps = [sensors[s][keys.DEFORMATION] for s in keys.TACTILE_SENSORS
                if keys.DEFORMATION in (sensors.get(s) or {})]
        if len(maps) < 2:
            return  # neither signal: nothing to tell a grasp by
        flat = [_as_numpy(m) for m in maps]  # [B,H,W] metres (or one [H,W])
        pressed = np.stack([a.reshape(a.shape[0] if a.ndim == 3 else 1, -1).max(1) for a in flat], 1)
        idle = np.flatnonzero((pressed <= 0).any(1))
        seen = "a tactile pad's deformation map all zero"
    if len(idle):
        raise ValueError(f"predict: the observation shows no grasp in sub-scene(s) {idle.tolist()} ({seen}): the "
                         f"predictor judges a grasp held before the lift, so it needs {GRASP_TIME}")


def _image_tensor(key: str, arr) -> torch.Tensor:
    """HWC uint8 RGB or HW metres (optionally HW1; integer depth = ManiSkill millimetres) -> [B,C,H,W]; a shear field
    HW2 metres -> [B,2,H,W]; the pad forces (at the capture or the lift probe) [B,2] (or [2]) newtons -> [B,2]
    float32; the commanded hold force [B] (or a scalar) -> [B,1]."""
    t = torch.as_tensor(np.asarray(arr) if not isinstance(arr, torch.Tensor) else arr)
    if key == keys.HOLD_FORCE:
        if t.ndim > 1:
            raise ValueError(f"{key}: expected [B] or a scalar newtons (the commanded hold force), got {tuple(t.shape)}")
        return t.float().reshape(-1, 1)
    if key in (keys.PAD_FORCE, keys.PROBE_PAD_FORCE):
        t = t if t.ndim == 2 else t[None]
        if t.ndim != 2 or t.shape[1] != 2:
            raise ValueError(f"{key}: expected [B,2] or [2] newtons (left, right), got {tuple(t.shape)}")
        return t.float()
    if key.endswith("_shear"):  # a field of in-plane vectors, as the lift probe records it
        if not torch.is_floating_point(t) or t.shape[-1] != 2 or t.ndim not in (3, 4):
            raise ValueError(f"{key}: expected float [B,H,W,2] or [H,W,2] metres (x, y), got {t.dtype} {tuple(t.shape)}")
        t = t if t.ndim == 4 else t[None]
        return t.float().movedim(-1, 1).contiguous()
    if key.endswith("_rgb"):
        if t.dtype != torch.uint8 or t.shape[-1] != 3 or t.ndim not in (3, 4):
            raise ValueError(f"{key}: expected uint8 [B,H,W,3] or [H,W,3], got {t.dtype} {tuple(t.shape)}")
        t = t if t.ndim == 4 else t[None]
        return t.movedim(-1, 1).contiguous()
    if t.ndim == 4 and t.shape[-1] == 1:
        t = t[..., 0]
    if t.ndim not in (2, 3):
        raise ValueError(f"{key}: expected [B,H,W] (or [B,H,W,1], [H,W]) metres, got {tuple(t.shape)}")
    if not torch.is_floating_point(t):
        t = t.float() / 1000.0  # ManiSkill camera depth comes as int16 millimetres
    t = t if t.ndim == 3 else t[None]
    return t.float()[:, None]


class GraspStabilityPredictor:
    """Wraps a trained ``GraspStabilityModule`` for inference on raw arrays."""

    def __init__(self, module: GraspStabilityModule, device: str | torch.device | None = None):
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        self.module = module.to(self.device).eval()
        hp = module.hparams
        self.modalities: list[str] = list(module.modalities)
        self.touch_source: str = hp.touch_source
        self.image_size: int = hp.image_size
        self.dataset_keys: dict[str, str] = dataset_keys(self.modalities, self.touch_source)

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str | torch.device | None = None) -> GraspStabilityPredictor:
        path = Path(path)
        ck = read_checkpoint(path)
        # pretrained=None: the trained weights are in the checkpoint; don't look for the init file again
        module = GraspStabilityModule(**{**ck["hyper_parameters"], "pretrained": None})
        try:
            module.load_state_dict(ck["state_dict"])
        except RuntimeError as e:  # missing / unexpected / mis-shaped weights
            raise CheckpointError(path, f"its weights do not fit a model of its modalities {module.modalities} "
                                  f"({str(e).splitlines()[0]}; {len(str(e).splitlines()) - 1} more lines)") from None
        return cls(module, device)

    def _from_observation(self, obs: dict) -> dict:
        """An env observation as {dataset key: array}: a ``sensor_data`` one with the fields this model's
        modalities need (the missing ones named where the env puts them), taken at grasp time (`check_grasped`)."""
        batch = obs_to_dataset_batch(obs)
        missing = {m: k for m, k in self.dataset_keys.items() if k not in batch}
        if missing:
            hints = "".join(self._touch_hint(m, batch) for m in missing)
            raise KeyError(f"the observation lacks {[_obs_path(k) for k in missing.values()]} for the modalities "
                           f"{self.modalities}{hints}; make the env with obs_mode='sensor_data' and pass {GRASP_TIME}")
        check_grasped(obs)
        return batch

    def _touch_hint(self, modality: str, batch: dict) -> str:
        """Why a touch modality's key is missing when the other touch source's is there."""
        key = self.dataset_keys[modality]
        other = dataset_keys([modality], "deformation" if self.touch_source == "rgb" else "rgb")[modality]
        if other != key and other in batch:
            return f" (got {other!r}: this model was trained with touch_source={self.touch_source!r})"
        return ""

    def to_model_batch(self, batch: dict) -> dict[str, torch.Tensor]:
        """{dataset key: HWC/HW array} or an env observation -> {modality: [B,C,H,W] tensor} on the device."""
        if not isinstance(batch, Mapping):  # obs_mode="state" gives one flat tensor: no image in it
            shape = tuple(getattr(batch, "shape", ()))
            raise TypeError(f"predict: expected a dict of dataset keys or an env observation with 'sensor_data', got "
                            f"a {type(batch).__name__}{f' of shape {shape}' if shape else ''} (an obs_mode='state' "
                            f"observation holds no images); it needs {GRASP_TIME}")
        if "sensor_data" in batch:
            batch = self._from_observation(batch)
        elif {"agent", "extra"} & set(batch) and not set(self.dataset_keys.values()) & set(batch):
            raise KeyError(f"predict: an env observation without 'sensor_data' (obs_mode='state_dict'?) holds no "
                           f"images; the modalities {self.modalities} need {sorted(self.dataset_keys.values())}: "
                           f"pass {GRASP_TIME}")
        out = {}
        for m, key in self.dataset_keys.items():
            if key not in batch:
                raise KeyError(f"input lacks {key!r} for modality {m!r}{self._touch_hint(m, batch)}; the checkpoint "
                               f"needs {sorted(self.dataset_keys.values())}, got {sorted(batch)}")
            out[m] = _image_tensor(key, batch[key]).to(self.device)
        sizes = {m: t.shape[0] for m, t in out.items()}
        if len(set(sizes.values())) != 1:
            raise ValueError(f"inputs disagree on the batch size: {sizes}")
        return out

    @torch.no_grad()
    def predict(self, batch: dict) -> np.ndarray:
        """Success probabilities, float32 [B]."""
        return torch.sigmoid(self.module(self.to_model_batch(batch))).float().cpu().numpy()


class EnsemblePredictor:
    """The mean P(success) of several trained predictors (a deep ensemble), e.g. one trained on the collected
    dataset and one on recorded grasp-selection candidates. Each member reads the inputs its own checkpoint needs.

    ``member_probabilities(batch)`` gives every member's [M,B] probabilities, so a selection run can store them and
    any one member's choice can be replayed from the same episodes (`maniskill_tactile.grasp_selection.results.replay`).
    """

    def __init__(self, members: list[GraspStabilityPredictor]):
        if not members:
            raise ValueError("EnsemblePredictor needs at least one member")
        self.members = list(members)
        self.modalities: list[str] = sorted({m for p in self.members for m in p.modalities})

    @classmethod
    def from_checkpoints(cls, paths: list[str | Path], device: str | torch.device | None = None) -> EnsemblePredictor:
        return cls([GraspStabilityPredictor.from_checkpoint(p, device) for p in paths])

    def member_probabilities(self, batch: dict) -> np.ndarray:
        """Success probabilities of each member, float32 [M,B]."""
        return np.stack([p.predict(batch) for p in self.members])

    def predict(self, batch: dict) -> np.ndarray:
        """Mean success probability over the members, float32 [B]."""
        return self.member_probabilities(batch).mean(0)


def straight_closes(pattern: str | Path | list, lever: bool = False) -> dict:
    """The straight closes of deployable runs made with ``force_rule.direct_levels=true`` (`pattern`: one
    ``grasp_selection_deployable.json``, a glob, globs joined by commas, or a list of paths), known objects:
    {"object_id" [E], "force" [E, L] (the commanded levels, N), "label" [E, L] (0/1: the planner's first grasp closed
    at that level from the episode's start state and lifted, ``first_grasp_direct_labels``), "lever" [E] (that
    grasp's ``grasp_lever``, m; NaN unless `lever`)}. What a force rule is calibrated on when it should grip the detector's grasps as the robot
    will. An episode met twice (a run named twice, or its copies in runs/ and docs/) raises."""
    if isinstance(pattern, (list, tuple)):
        paths = [str(p) for p in pattern]
    else:  # one glob, or several joined by commas
        paths = [p for g in str(pattern).split(",")
                 for p in (sorted(glob.glob(g)) or ([g] if Path(g).is_file() else []))]
    if not paths or not all(is_result_file(p) and Path(p).is_file() for p in paths):
        raise ValueError(f"straight_closes: {str(pattern)!r} names no deployable run's JSON file (a "
                         f"grasp_selection_deployable.json, or a glob of them), got {paths}")
    ids, force, label, arm, levels, seen = [], [], [], [], set(), {}
    for i, path in enumerate(paths):
        result = read_result(path)
        n_lv = len(result.get("hold_forces") or [])
        eps = [(o, e) for o, d in ((result.get("splits") or {}).get("known") or {}).get("per_object", {}).items()
               for e in d.get("episodes_detail") or []]  # fmt: skip
        if not eps or not n_lv:
            raise ValueError(f"straight_closes: {path} holds no known episodes with hold_forces (a deployable run's "
                             "grasp_selection_deployable.json)")
        levels.add(tuple(result["hold_forces"]))
        for o, e in eps:
            first = seen.setdefault((o, e["seed"]), i) if "seed" in e else i
            if first != i:  # the same run named twice (or its copies in runs/ and in docs/) would count twice
                raise ValueError(f"straight_closes: {path} repeats episode {e['seed']} of {o} from {paths[first]}")
            if "first_grasp_direct_labels" not in e or (lever and "grasp_lever" not in e):
                need = "first_grasp_direct_labels (a force_rule.direct_levels=true run)" + (" and grasp_lever" if lever else "")
                raise ValueError(f"straight_closes: {path}: episode {e.get('seed')} of {o} lacks {need}")
            ids.append(o)
            force.append(e["hold_force"][:n_lv])
            label.append(e["first_grasp_direct_labels"])
            arm.append(e["grasp_lever"][0] if lever else np.nan)
    if len(levels) > 1:
        raise ValueError(f"straight_closes: the runs {paths} have different hold_forces {sorted(levels)}")
    return {"object_id": np.array(ids), "force": np.array(force, dtype=np.float64),
            "label": np.array(label, dtype=np.int64), "lever": np.array(arm, dtype=np.float64)}


def _require(predictor, batch: dict) -> None:
    """KeyError naming the first of a force rule's `needs` that the batch lacks."""
    for k in predictor.needs:
        if k not in batch:
            raise KeyError(f"{type(predictor).__name__} needs {k!r} in the batch, got {sorted(batch)}")


class ForceTablePredictor:
    """`baselines.ForceTable` behind the predictor interface: P(success) = 1 from the object's table level up and 0
    below it, so any gentle tau commands the table's level (an object without a row gets the strongest level).
    Fitted on deployable runs' straight closes (`from_deployable`, `straight_closes`)."""

    modalities: list[str] = []
    needs = (keys.OBJECT_ID, keys.HOLD_FORCE)

    def __init__(self, table):
        self.table = table

    @classmethod
    def from_deployable(cls, pattern: str | Path | list) -> ForceTablePredictor:
        from .baselines import fit_force_table

        closes = straight_closes(pattern)
        return cls(fit_force_table(closes["object_id"], closes["force"], closes["label"]))

    def predict(self, batch: dict) -> np.ndarray:
        """1.0 where the commanded force reaches the object's table level, else 0.0; float32 [B]."""
        _require(self, batch)
        level = self.table.level_of(batch[keys.OBJECT_ID])
        return (np.asarray(batch[keys.HOLD_FORCE], dtype=np.float64).reshape(-1) >= level * (1 - 1e-6)).astype(np.float32)


class ObjectForcePredictor:
    """`baselines.ObjectForceRule` behind the predictor interface: P(success) from each candidate's object id and
    commanded hold force (keys.OBJECT_ID, keys.HOLD_FORCE), no image -- what knowing the object gives grasp
    selection's force choice. Fitted on a dataset's known rows (`from_dataset`); unknown objects get the pooled fit.
    ``from_dataset(root, lever=True)`` adds the grasp's lever (keys.GRASP_LEVER, from the planner's overhead image)
    to the rule, which then reads it from each batch too."""

    modalities: list[str] = []

    def __init__(self, rule):
        self.rule = rule

    @classmethod
    def from_dataset(cls, root: str | Path, lever: bool = False) -> ObjectForcePredictor:
        from maniskill_tactile.dataset.index import read_index
        from maniskill_tactile.dataset.shards import ShardReader

        from .baselines import fit_object_force_rule

        index = read_index(root, check_shards=False)
        known = index[index["split"] == "known"]
        if known.empty:
            raise ValueError(f"ObjectForcePredictor: {root} has no known rows to fit on")
        names = [keys.HOLD_FORCE, keys.GRASP_LEVER] if lever else [keys.HOLD_FORCE]
        reader = ShardReader(root)
        try:
            rows = [[float(v) for v in reader.read(r.shard, r.row, names)] for r in known.itertuples()]
        except KeyError as e:
            what = ("the rule needs the commanded force of every row" if not lever else
                    f"lever=True also needs {keys.GRASP_LEVER!r}, which datasets collected before it existed lack "
                    "(collect again)")  # fmt: skip
            raise ValueError(f"ObjectForcePredictor: {root} lacks a per-attempt key ({e}); {what}") from None
        finally:
            reader.close()
        cols = np.asarray(rows, dtype=np.float64).reshape(len(rows), len(names))
        if lever and not np.isfinite(cols[:, 1]).all():
            bad = known["shard"].to_numpy()[~np.isfinite(cols[:, 1])]
            raise ValueError(f"ObjectForcePredictor: {root}: {len(bad)} known rows have no {keys.GRASP_LEVER!r} "
                             f"(NaN: planned without an overhead image), e.g. in {bad[0]}")
        return cls(fit_object_force_rule(known["object_id"].to_numpy(), cols[:, 0], known["label"].to_numpy(),
                                         lever=cols[:, 1] if lever else None))

    @classmethod
    def from_deployable(cls, pattern: str | Path | list, lever: bool = False) -> ObjectForcePredictor:
        """The rule fitted on the robot's own path instead (`straight_closes`): each known episode of deployable
        runs made with ``force_rule.direct_levels=true`` gives one row per level -- the planner's first grasp closed at that
        force from the start state and lifted, with that grasp's stored lever. A training dataset's grasps come
        from another planner and noise; these are the detector's, as the robot will grip them."""
        from .baselines import fit_object_force_rule

        closes = straight_closes(pattern, lever=lever)
        n_lv = closes["force"].shape[1]
        return cls(fit_object_force_rule(np.repeat(closes["object_id"], n_lv), closes["force"].reshape(-1),
                                         closes["label"].reshape(-1),
                                         lever=np.repeat(closes["lever"], n_lv) if lever else None))

    @classmethod
    def fit(cls, source: str | Path | list, lever: bool = False) -> ObjectForcePredictor:
        """`from_deployable` when `source` names result JSON (a file, a glob ending in .json or .json.gz, or a list
        of paths), else `from_dataset`."""
        if isinstance(source, (list, tuple)) or is_result_file(source):
            return cls.from_deployable(source, lever=lever)
        return cls.from_dataset(source, lever=lever)

    @property
    def needs(self) -> tuple[str, ...]:
        return (keys.OBJECT_ID, keys.HOLD_FORCE) + ((keys.GRASP_LEVER,) if self.rule.lever is not None else ())

    def predict(self, batch: dict) -> np.ndarray:
        """Success probabilities, float32 [B]."""
        _require(self, batch)
        lever = batch[keys.GRASP_LEVER] if self.rule.lever is not None else None
        return self.rule.probability(batch[keys.OBJECT_ID], batch[keys.HOLD_FORCE], lever).astype(np.float32)


def force_rule(name: str, source: str | Path | list):
    """The force rule `name` (grasp_selection.config.FORCE_RULES) fitted on `source`: object_force / object_lever
    (`ObjectForcePredictor.fit`: a dataset folder, or deployable runs' JSON) or force_table (`ForceTablePredictor`:
    deployable runs' JSON only)."""
    if name == "force_table":
        return ForceTablePredictor.from_deployable(source)
    if name in ("object_force", "object_lever"):
        return ObjectForcePredictor.fit(source, lever=name == "object_lever")
    raise ValueError(f"force_rule: unknown rule {name!r} (object_force, object_lever or force_table)")


class ProductPredictor:
    """P(success) as the product of its factors' P: a grasp is trusted only as far as every factor trusts it, as if
    each judged an independent requirement. Grasp selection's ``force_rule.kind=object_force`` with a checkpoint multiplies its P (what
    the images and pads say of this grasp) by `ObjectForcePredictor`'s (what this object needs at this commanded
    force): the learned predictor cannot tell a heavy object from the side image, the per-object rule cannot see the
    grasp. Reads the union of the factors' inputs."""

    def __init__(self, factors: list):
        if len(factors) < 2:
            raise ValueError(f"ProductPredictor needs at least two factors, got {len(factors)}")
        self.factors = list(factors)
        self.modalities: list[str] = sorted({m for p in self.factors for m in p.modalities})
        self.dataset_keys: dict[str, str] = {}
        for p in self.factors:
            for m in getattr(p, "members", [p]):
                self.dataset_keys.update(getattr(m, "dataset_keys", {}))

    def factor_probabilities(self, batch: dict) -> np.ndarray:
        """Success probabilities of each factor, float32 [F,B] (a selection run stores them, so each factor alone
        can be replayed on its episodes)."""
        return np.stack([np.asarray(p.predict(batch), dtype=np.float32).reshape(-1) for p in self.factors])

    def predict(self, batch: dict) -> np.ndarray:
        """The product of the factors' success probabilities, float32 [B]."""
        return self.factor_probabilities(batch).prod(0)
