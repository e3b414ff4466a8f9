"""The scripted grasp episode over a batched `TactileGraspStability-v1` env (Chumbley et al. 2022 protocol).

plan from overhead depth -> put the open hand above the grasp -> descend -> close at constant speed until each pad
feels >= `force_threshold` N from the object (or the gripper is shut, or a timeout) -> hold the grip (a fixed
`hold_force` on the weaker pad, or a per-attempt force drawn from `hold_force_dist` on each pad) -> record one
sample (the only render of the attempt besides planning) -> lift vertically at a fixed speed for a fixed time ->
label from `env.evaluate()["success"]` -> hold still at the top (`stable_hold_time`) -> the pose-stable label
(the object's rotation and slip in the hand since the capture, `lift_and_label`).

Every phase is one loop over control steps on [B] tensors: sub-scenes finish their close independently through
masks, never a Python loop over sub-scenes. The phases are public functions (`reset_episode`, `plan_grasp`,
`execute_grasp`, `lift_and_label`) and `run_grasp_episode` is their composition, so grasp selection can run
several candidates up to the capture from one saved state without a second copy of the controller.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
import torch
from mani_skill.agents.controllers.utils.kinematics import Kinematics
from mani_skill.utils.geometry.rotation_conversions import (
    matrix_to_quaternion,
    quaternion_apply,
    quaternion_invert,
    quaternion_multiply,
)
from mani_skill.utils.structs.pose import Pose

from maniskill_tactile import keys
from maniskill_tactile.grasp.planner import Grasp, GraspPerturbation, GraspPlanner, deproject

log = logging.getLogger(__name__)

PHASES = ("reset", "plan", "approach", "close", "sense", "lift", "hold")
HOLD_FORCE_KINDS = ("fixed", "uniform", "log_uniform")
GRAVITY = 9.81  # m/s^2, as in ManiSkill's scenes
_FORCE_STREAM = 14  # third seed word: the force draw is independent of GraspPerturbation's (seed, attempt) stream


@dataclass
class HoldForce:
    """Per-attempt hold force (N on each pad), drawn from the attempt's seed alone, so it is reproducible and does
    not depend on other attempts (TACTO's grasp experiment drew 5-20 N).

    ``fixed``: always ``low``; ``uniform``: U(low, high); ``log_uniform``: exp U(ln low, ln high), i.e. as many
    attempts in 2.5-5 N as in 10-20 N.

    ``per_weight``: ``low`` and ``high`` are multiples of the grasped object's weight m * g (N per N) instead of
    newtons, so every object is gripped from too weakly to amply whatever its mass (`forces` scales the draw).

    ``per_need``: ``low`` and ``high`` are multiples of the force a *centred* two-pad friction grasp of the object
    needs on each pad, `need_force` = m g / (2 mu) (mu: the pad-object static friction PhysX applies), so the range
    sits around where the friction law alone would decide and an off-centre grasp (a lever arm of the weight)
    decides the rest. One of per_weight / per_need at most.

    ``cover`` (with per_weight or per_need; newtons ``[lo, hi]``): each object's range is widened to include lo-hi N,
    i.e. it runs from min(low x unit, lo) to max(high x unit, hi). A predictor asked about fixed force levels (grasp
    selection's ``hold_forces``) has then seen every level on every object: with 0.15-4 x weight alone the scissors'
    samples end at 3.2 N and the nine-hole peg's begin at 2.2 N, so 8 N and 1 N were extrapolations there.
    """

    kind: str = "fixed"  # one of HOLD_FORCE_KINDS
    low: float = 2.5  # N, or x the object's weight with per_weight (the fixed value for kind="fixed")
    high: float | None = None  # same unit, > low; required unless kind="fixed"
    per_weight: bool = False
    per_need: bool = False  # low / high in multiples of need_force (m g / (2 mu)) instead
    cover: tuple[float, float] | None = None  # N, with per_weight / per_need: a range every object's range includes

    def __post_init__(self):
        if self.kind not in HOLD_FORCE_KINDS:
            raise ValueError(f"HoldForce.kind must be one of {HOLD_FORCE_KINDS}, got {self.kind!r}")
        if not self.low > 0:
            raise ValueError(f"HoldForce.low must be > 0 N, got {self.low}")
        if self.kind != "fixed" and (self.high is None or not self.high > self.low):
            raise ValueError(f"HoldForce({self.kind!r}) needs high > low, got low={self.low}, high={self.high}")
        if self.per_weight and self.per_need:
            raise ValueError("HoldForce: per_weight (low/high x m g) and per_need (low/high x m g / (2 mu)) are two "
                             "units for the same range; set at most one, got both True")
        if self.cover is not None:
            cover = tuple(float(c) for c in self.cover)
            if not (self.per_weight or self.per_need) or self.kind == "fixed":
                raise ValueError("HoldForce.cover widens a per-object range: it needs per_weight=True or "
                                 f"per_need=True and a kind other than 'fixed', got kind={self.kind!r}, "
                                 f"per_weight={self.per_weight}, per_need={self.per_need}")
            if len(cover) != 2 or not 0 < cover[0] < cover[1]:
                raise ValueError(f"HoldForce.cover must be [lo, hi] newtons with 0 < lo < hi, got {self.cover!r}")
            self.cover = cover

    def draw(self, seeds) -> np.ndarray:
        """[B] float64 newtons, one per attempt seed."""
        if self.kind == "fixed":
            return np.full(len(seeds), float(self.low))
        return self._span(self._unit(seeds), self.low, self.high)

    @staticmethod
    def _unit(seeds) -> np.ndarray:
        """[B] U(0, 1), one per attempt seed, from a stream of its own (not the grasp perturbation's)."""
        return np.array([np.random.default_rng([int(s), _FORCE_STREAM]).random() for s in seeds])

    def _span(self, u, low, high):
        """The draw u in [0, 1] placed in [low, high] (scalars or [B]) by the kind."""
        if self.kind == "uniform":
            return low + u * (high - low)
        return np.exp(np.log(low) + u * (np.log(high) - np.log(low)))

    def forces(self, seeds, masses=None, frictions=None) -> np.ndarray:
        """[B] float64 newtons: `draw`, times each attempt's object weight (masses [B] kg) when ``per_weight`` or
        its `need_force` (masses and the pad-object frictions [B]) when ``per_need``, widened to ``cover`` where
        set."""
        if not (self.per_weight or self.per_need):
            return self.draw(seeds)
        which = "per_weight" if self.per_weight else "per_need"
        m = np.asarray(masses if masses is not None else [], dtype=np.float64).reshape(-1)
        if m.shape != (len(seeds),) or not (m > 0).all():
            raise ValueError(f"HoldForce({which}=True) needs one positive mass per attempt (kg), got {masses!r}")
        if self.per_weight:
            unit = m * GRAVITY
        else:
            mu = np.asarray(frictions if frictions is not None else [], dtype=np.float64).reshape(-1)
            if mu.shape != (len(seeds),) or not (mu > 0).all():
                raise ValueError("HoldForce(per_need=True) needs one positive pad-object friction coefficient per "
                                 f"attempt, got {frictions!r}")
            unit = need_force(m, mu)
        if self.cover is None:
            return self.draw(seeds) * unit
        low, high = np.minimum(self.low * unit, self.cover[0]), np.maximum(self.high * unit, self.cover[1])
        return self._span(self._unit(seeds), low, high)


def need_force(masses, frictions):
    """Newtons on each pad a centred two-pad friction grasp needs to carry the object: m g / (2 mu).

    Two pads, each pressing with F, hold at most 2 mu F of tangential load; the weight m g is that load when the
    grasp is centred (no moment). masses kg and frictions (the pad-object static friction, e.g. the env's
    ``grip_friction``) broadcast as numpy arrays or torch tensors."""
    return masses * GRAVITY / (2 * frictions)


@dataclass
class EpisodeConfig:
    """Controller parameters (defaults documented in docs/task.md)."""

    pregrasp_height: float = 0.04  # the open hand starts this far above the grasp (fingertips ~5 mm above the top), m
    descend_speed: float = 0.1  # m/s (at 0.2 the fingers knocked balls that barely fit the opening more often)
    # the hand opens to the planned width plus this (capped at fully open), m: 2 sigma of GraspPerturbation's 10 mm
    # on each side; at 0.015 (12.5 mm a side with width_margin) a pad landed on the top of a tall narrow box in
    # 7 of 16 attempts (sugar box scan: 9/16 kept; 13/16 at 0.03)
    preshape_margin: float = 0.03
    close_speed: float = 0.04  # m/s of gripper width (each finger half of it), constant until contact
    force_threshold: float = 2.0  # N on each pad from the object ends the close (the paper's 2 N)
    hold_force: float = (
        2.5  # N on the weaker pad, held by a force servo from the end of the close to the label
    )
    servo_gain: float = 0.5  # share of the force error corrected per control step
    servo_max_step: float = 0.002  # m of gripper width per control step
    # None: the hold above (weaker pad, fixed hold_time: what every dataset so far used). A HoldForce (or its fields
    # as a dict): the weaker pad is servoed to a force drawn per attempt, and the capture waits until it is reached
    hold_force_dist: HoldForce | dict | None = None
    force_servo_gain: float = 0.8  # HoldForce servo: share of the force error corrected per control step
    squeeze_cap: float = 2.0  # HoldForce servo: the pads' mean never beyond this x the hold force (no wind-up)
    force_servo_max_step: float = 0.01  # m of gripper width per control step (5 N per pad at k = 1000 N/m; also
    # the speed, 0.2 m/s, at which the fingers close again after losing the object)
    hold_tolerance: float = 0.05  # HoldForce servo: the capture waits until the weaker pad is within this share of it
    hold_max_time: float = 0.6  # s: ... or this long after the close (then it captures what it has)
    close_timeout: float = 2.0  # s
    hold_time: float = 0.15  # s between the end of the close and the capture (forces settle); the minimum
    lift_height: float = 0.18  # m (TACTO: 60 x 3 mm)
    lift_speed: float = 0.3  # m/s
    post_lift_time: float = 0.1  # s held at the top before the (lift) label is read
    # the pose-stable label: held this much longer at the top, then the object's rotation and slip in the hand
    # since the capture are read (>= 0.5 s: two quarter-periods of a 0.2 m handle swinging about a grasp 30 mm off
    # its centre of mass, ~0.2 s each, so a grasp that lets the object turn has turned by then); 0 = read them
    # with the lift label
    stable_hold_time: float = 0.5
    # the lift probe (off at 0): after the capture, lift this far at lift_speed, hold probe_hold_time, then read both
    # pads again (the object now hangs in the hand: its weight and its moment about the hand load the pads,
    # env.capture_probe) before the lift goes on to lift_height; ~1 cm clears the table without the swing of a
    # full lift. The pose-stable label still measures from the capture
    probe_height: float = 0.0  # m
    probe_hold_time: float = 0.2  # s: one quarter-period of the slowest swing (see stable_hold_time) to settle
    stable_max_rotation: float = 10.0  # degrees of the object's rotation in the hand, capture -> end of the hold
    stable_max_slip: float = 0.01  # m its centre of mass moved in the hand over the same span
    touch_force: float = 0.2  # N: below this on both pads the grasp "missed"
    deform_threshold: float = 1e-4  # m: a tactile pixel counts as deformed beyond this (0.1 mm)
    min_deformed_pixels: int = 100  # per pad
    disturb_shift: float = 0.01  # m of object xy motion before the close = disturbed
    disturb_com_dz: float = 0.003  # m of centre-of-mass height change before the close = disturbed (tipped over)

    def __post_init__(self):
        if isinstance(self.hold_force_dist, Mapping):  # a dict, or Hydra's DictConfig
            self.hold_force_dist = HoldForce(**self.hold_force_dist)
        for name in ("stable_hold_time", "stable_max_rotation", "stable_max_slip", "probe_height", "probe_hold_time"):
            v = getattr(self, name)
            zero_ok = name in ("stable_hold_time", "probe_height", "probe_hold_time")
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) or v < 0 or \
                    (not zero_ok and v == 0):
                raise ValueError(f"EpisodeConfig.{name} must be a finite number {'>= 0' if zero_ok else '> 0'}, "
                                 f"got {v!r}")
        if self.probe_height >= self.lift_height:
            raise ValueError(f"EpisodeConfig.probe_height ({self.probe_height} m) must stay below lift_height "
                             f"({self.lift_height} m): the probe is a pause on the way up")


@dataclass
class EpisodeResult:
    """One attempt per sub-scene, batched over num_envs."""

    sample: dict[str, np.ndarray]  # dataset keys (keys.py) -> [B, ...]
    label: np.ndarray  # [B] bool, evaluate()["success"] after the lift
    reject_reason: list[str]  # "" = kept, else one of keys.REJECT_*
    timings: dict[str, float] = field(default_factory=dict)  # seconds per phase (PHASES)
    label_stable: np.ndarray | None = None  # [B] bool, the pose-stable label (`lift_and_label`)


# ------------------------------------------------------------------------------------------------ commands
def topdown_pose(center: torch.Tensor, yaw: torch.Tensor) -> Pose:
    """World TCP pose: approach (TCP z) straight down, closing (TCP y) along yaw."""
    c, s, z = torch.cos(yaw), torch.sin(yaw), torch.zeros_like(yaw)
    y_axis = torch.stack([c, s, z], dim=1)
    z_axis = torch.stack([z, z, -torch.ones_like(yaw)], dim=1)
    x_axis = torch.linalg.cross(y_axis, z_axis)
    rot = torch.stack([x_axis, y_axis, z_axis], dim=2)
    return Pose.create_from_pq(center, matrix_to_quaternion(rot))


class Commander:
    """`pd_joint_pos` actions from TCP poses: IK only at a few waypoints, joint-space interpolation between them.

    Solving IK on every control step (what `pd_ee_pose` does) cost more than the physics on a CPU; vertical
    segments of a few centimetres stay straight to well under a millimetre when interpolated in joint space.
    """

    def __init__(self, env):
        if env.control_mode != "pd_joint_pos":
            raise ValueError(
                f"run_grasp_episode needs control_mode='pd_joint_pos', the env has {env.control_mode!r}"
            )
        self.env = env
        agent = env.agent
        arm = agent.controller.controllers["arm"]
        self.arm_idx = arm.active_joint_indices
        self.kin = Kinematics(agent.urdf_path, agent.ee_link_name, agent.robot, self.arm_idx)
        grip = agent.controller.controllers["gripper"]
        self.g_lo, self.g_hi, self.g_norm = (
            float(grip.config.lower),
            float(grip.config.upper),
            grip.config.normalize_action,
        )
        # the finger drive is a spring: force ~= stiffness x (position - target)
        self.g_stiffness = float(np.max(grip.config.stiffness))

    def ik(self, pose: Pose, q0: torch.Tensor) -> torch.Tensor | None:
        """[B,7] arm joints reaching world TCP `pose`, seeded from full qpos `q0`; None if IK fails."""
        base = self.env.agent.robot.pose.inv() * pose
        q = q0.clone()
        for _ in range(
            1 if not self.kin.use_gpu_ik else 30
        ):  # GPU IK is one Levenberg-Marquardt step per call
            arm_q = self.kin.compute_ik(base, q)
            if arm_q is None:
                return None
            q[:, self.arm_idx] = arm_q
        return q[:, self.arm_idx]

    def line(
        self,
        start: torch.Tensor,
        end: torch.Tensor,
        yaw: torch.Tensor,
        q0: torch.Tensor,
        n_steps: int,
        seg: float = 0.03,
    ) -> list[torch.Tensor] | None:
        """Arm joint targets for n_steps control steps moving the TCP straight from start to end ([B,3] world)."""
        length = float(torch.linalg.norm(end - start, dim=1).max())
        n_seg = max(1, int(np.ceil(length / seg)))
        knots = [q0[:, self.arm_idx]]
        q = q0.clone()
        for k in range(1, n_seg + 1):
            arm_q = self.ik(topdown_pose(start + (end - start) * (k / n_seg), yaw), q)
            if arm_q is None:
                return None
            knots.append(arm_q)
            q[:, self.arm_idx] = arm_q
        out = []
        for i in range(1, n_steps + 1):
            f = i / n_steps * n_seg
            k = min(int(f), n_seg - 1)
            out.append(knots[k] + (knots[k + 1] - knots[k]) * (f - k))
        return out

    def action(self, arm_q: torch.Tensor, width: torch.Tensor) -> torch.Tensor:
        q = (width / 2).clamp(self.g_lo, self.g_hi)
        g = 2 * (q - self.g_lo) / (self.g_hi - self.g_lo) - 1 if self.g_norm else q
        return torch.cat([arm_q, g[:, None]], dim=1)

    def teleport(self, pose: Pose, width: torch.Tensor) -> bool:
        """Put the arm at `pose` by IK without simulating the way there (collision-free above the object)."""
        robot = self.env.agent.robot
        q = robot.get_qpos().clone()
        arm_q = self.ik(pose, q)
        if arm_q is None:
            return False
        q[:, self.arm_idx] = arm_q
        q[:, -2:] = (width / 2)[:, None].clamp(self.g_lo, self.g_hi)
        robot.set_qpos(q)
        robot.set_qvel(torch.zeros_like(q))
        if not self.env.gpu_sim_enabled:
            robot.set_joint_drive_targets(q, joints=robot.get_active_joints())
        self.env.agent.controller.reset()
        return True


# ------------------------------------------------------------------------------------------------ phases
@dataclass
class GraspExecution:
    """Where `execute_grasp` left a batch of attempts: holding at `hold_force`, sample captured, not yet lifted."""

    grasp: Grasp  # what was executed
    data: dict  # capture_sample() at the end of the hold
    width: torch.Tensor  # [B] gripper width at the capture, m
    obj_pose: torch.Tensor  # [B,7] object pose at the capture
    grasp_q: torch.Tensor  # [B,7] commanded arm joints at the grasp (the lift starts from these)
    hold_w: torch.Tensor  # [B] the force servo's current gripper width target, m
    unstable: torch.Tensor  # [B] bool, physics blew up so far (the lift keeps adding to it)
    disturbed: torch.Tensor  # [B] bool, the approach moved or tipped the object
    commander: Commander
    hold_force: torch.Tensor | None = None  # [B] N, the commanded hold force of each attempt
    squeeze_servo: bool = False  # the hold is the HoldForce servo (capped squeeze), not the legacy `_servo`
    close_reached: torch.Tensor | None = None  # [B] bool, both pads reached force_threshold during the close
    close_deformed: torch.Tensor | None = None  # [B,2] deformed pixels per pad at the end of the close (HoldForce)
    close_forces: torch.Tensor | None = None  # [B,2] N, pad forces at the end of the close (HoldForce)
    in_hand: tuple[torch.Tensor, torch.Tensor] | None = None  # `object_in_hand` at the capture
    hold_rotation: torch.Tensor | None = None  # [B] deg, the object's rotation in the hand, capture -> end of hold
    hold_slip: torch.Tensor | None = None  # [B] m, its centre of mass's motion in the hand over the same span
    label_stable: torch.Tensor | None = None  # [B] bool: lift label, rotation and slip below the thresholds
    probe: dict | None = None  # env.capture_probe() after the small lift (EpisodeConfig.probe_height > 0)


def reset_episode(env, seeds: list[int]) -> Commander:
    """Reset sub-scene i with `seeds[i]`; the commander that drives the arm in the other phases."""
    base = env.unwrapped
    if len(seeds) != base.num_envs:
        raise ValueError(f"reset_episode: need one seed per sub-scene ({base.num_envs}), got {len(seeds)}")
    base.reset(seed=[int(s) for s in seeds])
    return Commander(base)


def plan_grasp(
    env,
    planner: GraspPlanner,
    perturbation: GraspPerturbation | None = None,
    seeds: list[int] | None = None,
    config: EpisodeConfig | None = None,
    commander: Commander | None = None,
) -> Grasp:
    """The planner's grasp from the overhead depth image now, perturbed by `perturbation` drawn for `seeds`.

    With `config` (the episode's, for the hand's pre-shaped opening) the perturbation is drawn again where the open
    pads would come down on the object in that depth image (`GraspPerturbation.apply_clear`); without it, once."""
    base = env.unwrapped
    depth = base.capture_overhead_depth()[keys.DEPTH]
    cam = base.overhead_camera_params()
    grasp = planner.plan(depth, cam["intrinsic"], cam["cam2world"])
    view = _object_points(depth, cam)
    xy = visible_centroid(view)
    xy[~view[1].flatten(1).any(1)] = float("nan")  # nothing above the table: no centroid, so no lever
    grasp = replace(grasp, object_xy=xy)
    if perturbation is not None:
        if seeds is None:
            raise ValueError("plan_grasp: a perturbation needs the attempts' seeds")
        if config is not None and perturbation.redraws > 0:
            seen = torch.where((depth > 0) & torch.isfinite(depth), depth, torch.full_like(depth, float("nan")))
            points = deproject(seen, cam["intrinsic"], cam["cam2world"]).flatten(1, 2)
            cmd = commander or Commander(base)
            # each draw is checked with its own opening (along the axis the planned width changes with the draw)
            grasp, _ = perturbation.apply_clear(grasp, seeds, points, lambda g: _open_width(g, config, cmd))
        else:
            grasp = perturbation.apply(grasp, seeds)
    return grasp


def _stepper(base, unstable: torch.Tensor):
    def step(action):
        unstable[:] = unstable | base.step(action)[-1]["unstable"]

    return step


def execute_grasp(
    env,
    grasp: Grasp,
    config: EpisodeConfig | None = None,
    commander: Commander | None = None,
    timings: dict[str, float] | None = None,
    seeds: list[int] | None = None,
) -> GraspExecution:
    """Approach, close and hold `grasp` from the env's current state, then capture the one sample of the attempt.

    `seeds` (default: the seeds the sub-scenes were last reset with) draw the hold force when
    `config.hold_force_dist` is set.
    """
    cfg = config or EpisodeConfig()
    base = env.unwrapped
    cmd = commander or Commander(base)
    squeeze = cfg.hold_force_dist is not None
    if squeeze:
        seeds = [int(x) for x in np.atleast_1d(base._episode_seed)] if seeds is None else seeds
        dist, masses, frictions = cfg.hold_force_dist, None, None
        if dist.per_weight or dist.per_need:
            needs = ("object_masses",) + (("grip_friction",) if dist.per_need else ())
            for attr in needs:
                if not hasattr(base, attr):
                    raise ValueError(f"HoldForce({'per_weight' if dist.per_weight else 'per_need'}=True) needs an env "
                                     f"with {' and '.join(needs)} (per sub-scene: the object's mass, the pad-object "
                                     f"friction; TactileGraspStability-v1 has them); {type(base).__name__} lacks {attr}")
            masses = base.object_masses.cpu().numpy()
            frictions = base.grip_friction.cpu().numpy() if dist.per_need else None
        hold_force = torch.as_tensor(dist.forces(seeds, masses, frictions), dtype=torch.float32, device=base.device)
    else:
        hold_force = torch.full((base.num_envs,), float(cfg.hold_force), device=base.device)
    timings = {} if timings is None else timings
    b, dt = base.num_envs, base.control_timestep
    unstable = torch.zeros(b, dtype=torch.bool, device=base.device)
    step = _stepper(base, unstable)

    # --- approach: IK-placed above the grasp, then a simulated straight descent (the part that can hit things)
    t = time.perf_counter()
    open_w = _open_width(grasp, cfg, cmd)
    above = grasp.center + torch.tensor([0.0, 0.0, cfg.pregrasp_height], device=base.device)
    if not cmd.teleport(topdown_pose(above, grasp.yaw), open_w):
        log.warning("IK found no pre-grasp pose for grasps %s", grasp.as_array().tolist())
        unstable[:] = True
    n_desc = max(1, int(np.ceil(cfg.pregrasp_height / (cfg.descend_speed * dt))))
    path = cmd.line(above, grasp.center, grasp.yaw, base.agent.robot.get_qpos(), n_desc)
    if path is None:
        log.warning("IK found no descent for grasps %s", grasp.as_array().tolist())
        unstable[:] = True
        path = [base.agent.robot.get_qpos()[:, cmd.arm_idx]] * n_desc
    for arm_q in path + path[-1:] * 2:  # +2 steps for the arm to arrive
        step(cmd.action(arm_q, open_w))
    grasp_q = path[-1]
    info = base.evaluate()
    # moved in the plane, or tipped (its centre of mass rose or fell): a ball or a lying screwdriver that only rolls
    # in place keeps its centre of mass where it was, so rolling alone is not a disturbance (a 0.2 rad tilt rule
    # rejected them while the grasp itself was fine)
    disturbed = (info["obj_shift"] > cfg.disturb_shift) | (info["obj_com_dz"].abs() > cfg.disturb_com_dz)
    timings["approach"] = timings.get("approach", 0.0) + time.perf_counter() - t

    # --- close at constant speed; each sub-scene latches into a position hold when both pads reach the threshold
    t = time.perf_counter()
    target = open_w.clone()
    holding = torch.zeros(b, dtype=torch.bool, device=base.device)
    reached = torch.zeros(b, dtype=torch.bool, device=base.device)
    hold_w = target.clone()
    for _ in range(int(np.ceil(cfg.close_timeout / dt))):
        forces = base.pad_forces()
        reached = reached | (~holding & (forces >= cfg.force_threshold).all(1))
        done = (forces >= cfg.force_threshold).all(1) | (target <= 2 * cmd.g_lo)
        latch = done & ~holding
        hold_w = torch.where(latch, target, hold_w)
        holding = holding | done
        if holding.all():
            break
        target = torch.where(holding, hold_w, target - cfg.close_speed * dt)
        step(cmd.action(grasp_q, target))
    hold_w = torch.where(holding, hold_w, target)  # timed out: servo from where the close got to
    close_deformed = close_forces = None
    if squeeze:
        # the paper judges its tactile rule at the 2 N close; the drawn hold may relax below it (a flat face at
        # 1 N spreads < 0.1 mm over the pad), so the rule reads a tactile-only capture here and the sample is
        # captured at the hold force below
        close_forces = base.pad_forces()
        close_deformed = _deformed_pixels(cfg, base.tactile.capture(close_forces, base.obj))
    timings["close"] = timings.get("close", 0.0) + time.perf_counter() - t

    # --- sense: let the hold settle, then the one capture of the attempt
    t = time.perf_counter()
    n_min = max(1, int(round(cfg.hold_time / dt)))
    if squeeze:
        hold_w = _settle_squeeze(base, cmd, cfg, step, grasp_q, hold_w, hold_force)
    else:
        for _ in range(n_min):
            step(cmd.action(grasp_q, hold_w))
            hold_w = _servo(base, cmd, cfg, hold_w)
    data = base.capture_sample()
    width = base.gripper_width()
    obj_pose = base.obj.pose.raw_pose.clone()
    in_hand = object_in_hand(base)
    timings["sense"] = timings.get("sense", 0.0) + time.perf_counter() - t
    return GraspExecution(
        grasp, data, width, obj_pose, grasp_q, hold_w, unstable, disturbed, cmd, hold_force, squeeze, reached,
        close_deformed, close_forces, in_hand,
    )


def _settle_squeeze(base, cmd: Commander, cfg: EpisodeConfig, step, grasp_q, hold_w, hold_force) -> torch.Tensor:
    """Hold with the HoldForce servo for at least hold_time, then until the force is within the tolerance (or
    hold_max_time): a 2 -> 20 N ramp takes ~0.2 s, and the fixed 0.15 s at <= 1 N per step captured 4 N / 8 N for
    a commanded 10 N (issue 14). Returns the servo's width target."""
    dt = base.control_timestep
    n_min = max(1, int(round(cfg.hold_time / dt)))
    for i in range(max(n_min, int(round(cfg.hold_max_time / dt)))):
        step(cmd.action(grasp_q, hold_w))
        hold_w, settled = _squeeze_servo(base, cmd, cfg, hold_w, hold_force)
        if settled.all() and i + 1 >= n_min:
            break
    return hold_w


def squeeze_to(env, ex: GraspExecution, force, config: EpisodeConfig | None = None,
               timings: dict[str, float] | None = None) -> GraspExecution:
    """Re-servo a held grasp to a new hold force (N, a float or [B]) without opening the hand, then capture again:
    a robot's squeeze test, one probe per force level. Updates and returns `ex` (its sample, width, object pose,
    hold force); the close, and so the validity rule's close-time reading, stay those of `execute_grasp`."""
    if not ex.squeeze_servo:
        raise ValueError("squeeze_to needs a grasp executed with a HoldForce (EpisodeConfig.hold_force_dist)")
    cfg = config or EpisodeConfig()
    base = env.unwrapped
    timings = {} if timings is None else timings
    t = time.perf_counter()
    ex.hold_force = torch.as_tensor(force, dtype=torch.float32, device=base.device).expand(base.num_envs).clone()
    ex.hold_w = _settle_squeeze(base, ex.commander, cfg, _stepper(base, ex.unstable), ex.grasp_q, ex.hold_w,
                                ex.hold_force)
    ex.data = base.capture_sample()
    ex.width = base.gripper_width()
    ex.obj_pose = base.obj.pose.raw_pose.clone()
    ex.in_hand = object_in_hand(base)
    timings["sense"] = timings.get("sense", 0.0) + time.perf_counter() - t
    return ex


def _open_width(grasp: Grasp, cfg: EpisodeConfig, cmd: Commander) -> torch.Tensor:
    """[B] m: the hand pre-shaped to the planned opening plus a margin (capped at fully open), so the
    constant-speed close starts near contact."""
    return (grasp.width + cfg.preshape_margin).clamp(max=cmd.g_hi * 2)


def _servo(base, cmd: Commander, cfg: EpisodeConfig, w: torch.Tensor) -> torch.Tensor:
    """One step of the hold's force servo on the weaker pad.

    After the close both fingers share one position target (mimic drive) and act as springs
    (force ~ k x (q - target)), so the target moves by the force error / k each step until the weaker pad reads
    hold_force. It behaves like the paper's force-limited finger motors: an object that twists into line with the
    pads, or slides under its weight during the lift, is squeezed, not let go.
    """
    err = cfg.hold_force - base.pad_forces().amin(1)
    return w - (2 * cfg.servo_gain * err / cmd.g_stiffness).clamp(-cfg.servo_max_step, cfg.servo_max_step)


def _squeeze_servo(
    base, cmd: Commander, cfg: EpisodeConfig, w: torch.Tensor, force: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """One step of the HoldForce servo: the weaker pad to `force`, the squeeze capped; (width target [B], settled [B]).

    The fingers are coupled (ManiSkill builds the URDF's mimic joint as a fixed tendon of 1e5 N/m, 100x the drive),
    so like a real parallel gripper's motor the one shared target sets the *sum* of the finger forces; how the sum
    splits between the pads is decided by what else holds the object (table friction, the palm). Servoing only the
    weaker pad, as `_servo` does, winds up without bound when the object is pinned against one pad (bleach bottle
    pressed into the table by the palm: 35 N on one pad, 1.5 N on the other), so the pads' mean is capped at
    `squeeze_cap` x `force`. Once the object is lifted free both pads read the same, i.e. `force`.
    settled: the weaker pad was within `hold_tolerance` of `force`, or the mean at its cap, before this correction.
    """
    forces = base.pad_forces()
    weak_err, cap_err = force - forces.amin(1), cfg.squeeze_cap * force - forces.mean(1)
    err = torch.minimum(weak_err, cap_err)
    dw = (2 * cfg.force_servo_gain * err / cmd.g_stiffness).clamp(-cfg.force_servo_max_step, cfg.force_servo_max_step)
    tol = cfg.hold_tolerance * force
    return w - dw, (weak_err.abs() <= tol) | (cap_err.abs() <= tol)


def lift_and_label(
    env, ex: GraspExecution, config: EpisodeConfig | None = None, timings: dict[str, float] | None = None
) -> torch.Tensor:
    """Lift an executed grasp straight up at fixed speed for a fixed time; [B] bool label from `evaluate()`.

    The lift label (the paper's) is read `post_lift_time` after the top is reached, exactly as before the hold
    existed; then the hand holds still at the top for `stable_hold_time` more and the pose-stable label is set in
    ``ex`` (`hold_rotation`, `hold_slip`, `label_stable`): the lift label, and the object turned less than
    `stable_max_rotation` and its centre of mass moved less than `stable_max_slip` in the hand (TCP frame) since
    the capture. Updates `ex.unstable` and `ex.hold_w`; an attempt that went unstable anywhere is labelled a
    failure (both labels; unstable before the lift label: the lift label's failure).
    """
    cfg = config or EpisodeConfig()
    base = env.unwrapped
    cmd, grasp = ex.commander, ex.grasp
    timings = {} if timings is None else timings
    step = _stepper(base, ex.unstable)
    t = time.perf_counter()
    base.mark_lift_start()

    def line(start_height: float, end_height: float, q_from: torch.Tensor) -> list[torch.Tensor]:
        n = max(1, int(round((end_height - start_height) / (cfg.lift_speed * base.control_timestep))))
        up = torch.tensor([0.0, 0.0, 1.0], device=base.device)
        q_now = base.agent.robot.get_qpos().clone()
        q_now[:, cmd.arm_idx] = q_from  # plan from the commanded pose, not the (contact-sagged) measured one
        path = cmd.line(grasp.center + start_height * up, grasp.center + end_height * up, grasp.yaw, q_now, n)
        if path is None:
            log.warning("IK found no lift for grasps %s", grasp.as_array().tolist())
            ex.unstable[:] = True
            path = [q_from] * n
        return path

    def hold(arm_q):
        step(cmd.action(arm_q, ex.hold_w))
        if ex.squeeze_servo:
            ex.hold_w = _squeeze_servo(base, cmd, cfg, ex.hold_w, ex.hold_force)[0]
        else:
            ex.hold_w = _servo(base, cmd, cfg, ex.hold_w)

    q_from, start = ex.grasp_q, 0.0
    if cfg.probe_height > 0:  # rise probe_height, hold, read the pads with the object hanging, then go on
        probe = line(0.0, cfg.probe_height, q_from)
        for arm_q in probe + probe[-1:] * int(round(cfg.probe_hold_time / base.control_timestep)):
            hold(arm_q)
        ex.probe = base.capture_probe()
        q_from, start = probe[-1], cfg.probe_height
    path = line(start, cfg.lift_height, q_from)
    for arm_q in path + path[-1:] * int(round(cfg.post_lift_time / base.control_timestep)):
        hold(arm_q)
    label = base.evaluate()["success"] & ~ex.unstable
    timings["lift"] = timings.get("lift", 0.0) + time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(int(round(cfg.stable_hold_time / base.control_timestep))):
        hold(path[-1])  # the same force-limited hold: what a robot carrying the object does
    if ex.in_hand is None:  # an execution made without the capture's in-hand pose: measure from now
        ex.in_hand = object_in_hand(base)
    ex.hold_rotation, ex.hold_slip = hand_motion(ex.in_hand, object_in_hand(base))
    ex.label_stable = (label & ~ex.unstable & (ex.hold_rotation < cfg.stable_max_rotation)
                       & (ex.hold_slip < cfg.stable_max_slip))
    timings["hold"] = timings.get("hold", 0.0) + time.perf_counter() - t
    return label


def object_in_hand(base) -> tuple[torch.Tensor, torch.Tensor]:
    """The object in the hand's (TCP) frame now: ([B,4] wxyz rotation, [B,3] m centre-of-mass position)."""
    rel = base.agent.tcp.pose.inv() * base.obj.pose
    com_local = getattr(base, "object_com_local", None)
    com = rel.p if com_local is None else rel.p + quaternion_apply(rel.q, com_local.to(rel.p))
    return rel.q.clone(), com.clone()


def hand_motion(before: tuple[torch.Tensor, torch.Tensor], after: tuple[torch.Tensor, torch.Tensor]
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """([B] degrees, [B] m) between two `object_in_hand` readings: the angle of the relative rotation (axis-angle,
    0-180) and the distance the centre of mass moved in the hand. Non-finite readings give NaN."""
    dq = quaternion_multiply(after[0], quaternion_invert(before[0]))
    angle = 2 * torch.atan2(torch.linalg.norm(dq[:, 1:], dim=1), dq[:, 0].abs())
    return torch.rad2deg(angle), torch.linalg.norm(after[1] - before[1], dim=1)


def probe_columns(ex: GraspExecution) -> dict[str, np.ndarray]:
    """The lift probe's dataset columns (keys.PROBE_*: both prints, the shear fields when the sensor gives them, the
    pad forces); {} when the attempt had no probe."""
    if ex.probe is None:
        return {}
    out = {keys.PROBE_PAD_FORCE: ex.probe[keys.PAD_FORCES].detach().cpu().numpy().astype(np.float32)}
    for pad, rgb, deformation, shear in (
        (keys.TACTILE_LEFT, keys.PROBE_TACTILE_LEFT_RGB, keys.PROBE_TACTILE_LEFT_DEFORMATION,
         keys.PROBE_TACTILE_LEFT_SHEAR),
        (keys.TACTILE_RIGHT, keys.PROBE_TACTILE_RIGHT_RGB, keys.PROBE_TACTILE_RIGHT_DEFORMATION,
         keys.PROBE_TACTILE_RIGHT_SHEAR),
    ):
        reading = ex.probe[pad]
        out[rgb] = reading[keys.RGB].detach().cpu().numpy()
        out[deformation] = reading[keys.DEFORMATION].detach().cpu().numpy().astype(np.float32)
        if keys.SHEAR in reading:
            out[shear] = reading[keys.SHEAR].detach().cpu().numpy().astype(np.float32)
    return out


def stable_columns(ex: GraspExecution) -> dict[str, np.ndarray]:
    """The pose-stable dataset columns of a lifted grasp (keys.HOLD_ROTATION_DEG, HOLD_SLIP_MM, LABEL_STABLE); {}
    before `lift_and_label` has run (a capture-only sample, e.g. a grasp-selection candidate's, has none)."""
    if ex.label_stable is None:
        return {}
    return {keys.HOLD_ROTATION_DEG: ex.hold_rotation.detach().cpu().numpy().astype(np.float32),
            keys.HOLD_SLIP_MM: (ex.hold_slip.detach().cpu().numpy() * 1000).astype(np.float32),
            keys.LABEL_STABLE: ex.label_stable.detach().cpu().numpy().astype(np.uint8)}


def release_and_retreat(
    env, ex: GraspExecution, config: EpisodeConfig | None = None, timings: dict[str, float] | None = None
) -> None:
    """A probe's end instead of a lift: open the hand where it grasped, rise back to the pre-grasp height, then
    park the arm out of the overhead camera's view (a free-space move, teleported like the approach's start).

    What a robot does between candidates it only feels; whatever the close and the opening did to the object
    stays done (no restore)."""
    cfg = config or EpisodeConfig()
    base = env.unwrapped
    cmd, grasp = ex.commander, ex.grasp
    timings = {} if timings is None else timings
    step = _stepper(base, ex.unstable)
    t = time.perf_counter()
    dt = base.control_timestep
    open_w = _open_width(grasp, cfg, cmd)
    n_open = max(1, int(np.ceil(float((open_w - ex.hold_w).clamp(min=0).max()) / (cfg.close_speed * dt))))
    for _ in range(n_open + 2):  # open at the close's speed, +2 steps for the fingers to arrive
        step(cmd.action(ex.grasp_q, open_w))
    above = grasp.center + torch.tensor([0.0, 0.0, cfg.pregrasp_height], device=base.device)
    n_up = max(1, int(np.ceil(cfg.pregrasp_height / (cfg.descend_speed * dt))))
    q_now = base.agent.robot.get_qpos().clone()
    q_now[:, cmd.arm_idx] = ex.grasp_q
    path = cmd.line(grasp.center, above, grasp.yaw, q_now, n_up)
    if path is None:
        log.warning("IK found no retreat for grasps %s", grasp.as_array().tolist())
        ex.unstable[:] = True
        path = [ex.grasp_q] * n_up
    for arm_q in path:
        step(cmd.action(arm_q, open_w))
    base.park_robot()
    timings["retreat"] = timings.get("retreat", 0.0) + time.perf_counter() - t


def overhead_object_points(env) -> tuple[torch.Tensor, torch.Tensor]:
    """What the overhead depth camera sees of the object now: ([B,H,W,3] world points, [B,H,W] bool above the
    table by more than 4 mm). The robot must be parked out of view (`park_robot`)."""
    base = env.unwrapped
    return _object_points(base.capture_overhead_depth()[keys.DEPTH], base.overhead_camera_params())


def _object_points(depth: torch.Tensor, cam: dict) -> tuple[torch.Tensor, torch.Tensor]:
    pts = deproject(depth, cam["intrinsic"], cam["cam2world"])
    return pts, pts[..., 2] > 0.004


def visible_centroid(view: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
    """[B,2] world x, y: the mean of an `overhead_object_points` view's object pixels (the origin where none)."""
    pts, mask = view
    n = mask.flatten(1).sum(1).clamp(min=1)
    return (pts[..., :2] * mask[..., None]).flatten(1, 2).sum(1) / n[:, None]


def sensed_disturbance(before, after, config: EpisodeConfig | None = None) -> torch.Tensor:
    """[B] bool: the object moved between two `overhead_object_points` views by more than the episode's
    disturbance thresholds -- its visible centroid by `disturb_shift` in the plane, or its visible top (the 90th
    percentile height) by `disturb_com_dz`. The sensed stand-in for the simulator-pose rule of `execute_grasp`:
    a robot has the camera, not the object's true pose."""
    cfg = config or EpisodeConfig()

    def summary(view):
        pts, mask = view
        xy = visible_centroid(view)
        z = torch.where(mask, pts[..., 2], torch.full_like(pts[..., 2], float("nan"))).flatten(1)
        return xy, torch.nanquantile(z, 0.9, dim=1), mask.flatten(1).any(1)

    (xy0, top0, seen0), (xy1, top1, seen1) = summary(before), summary(after)
    moved = (torch.linalg.norm(xy1 - xy0, dim=1) > cfg.disturb_shift) | ((top1 - top0).abs() > cfg.disturb_com_dz)
    return torch.where(seen0 & seen1, moved.nan_to_num(True), seen0 != seen1)  # vanished or appeared: moved


def reject_reasons(ex: GraspExecution, config: EpisodeConfig | None = None) -> list[str]:
    """The paper's validity rule for an executed grasp: "" = kept, else one of keys.REJECT_* per attempt.

    With a per-attempt hold force (`hold_force_dist`) the whole rule (missed, one finger, tactile signal) is judged
    where the paper applies it, at the end of the 2 N close; what the drawn hold does after it is the grasp's
    outcome, not a reason to drop the attempt. A light hold can let a heavy object lean onto one pad, which then
    reads ~0 N at the capture: that attempt is a low-force failure the dataset needs, and a capture-time touch test
    had dropped 75 of the mustard stand-in's 140 attempts (and 13-17 of the scissors', clamp's and wood block's)
    as `one_finger`, mostly at holds below 2 N."""
    if not ex.squeeze_servo:
        return _reject_reasons(config or EpisodeConfig(), ex.data, ex.unstable, ex.disturbed)
    return _reject_reasons(config or EpisodeConfig(), ex.data, ex.unstable, ex.disturbed, ex.close_reached,
                           ex.close_deformed, ex.close_forces)  # fmt: skip


def episode_sample(env, seeds: list[int], ex: GraspExecution, label: torch.Tensor) -> dict[str, np.ndarray]:
    """The dataset row (keys.py -> [B, ...] arrays) of an executed, labelled grasp (with `stable_columns` once
    lifted, and `probe_columns` after a lift probe)."""
    return _sample(env.unwrapped, seeds, ex.data, ex.grasp, ex.width, ex.obj_pose, label, ex.hold_force) \
        | stable_columns(ex) | probe_columns(ex)


# ------------------------------------------------------------------------------------------------ episode
def run_grasp_episode(
    env,
    seeds: list[int],
    planner: GraspPlanner,
    perturbation: GraspPerturbation | None = None,
    config: EpisodeConfig | None = None,
) -> EpisodeResult:
    """One grasp attempt in each of the env's sub-scenes; `seeds[i]` reproduces sub-scene i's attempt.

    reset_episode -> plan_grasp -> execute_grasp -> lift_and_label; the phases are public so that grasp
    selection (`maniskill_tactile.grasp.selection`) can execute several candidates from one saved state.
    """
    cfg = config or EpisodeConfig()
    timings = dict.fromkeys(PHASES, 0.0)

    t = time.perf_counter()
    cmd = reset_episode(env, seeds)
    timings["reset"] = time.perf_counter() - t

    t = time.perf_counter()
    grasp = plan_grasp(env, planner, perturbation, seeds, cfg, cmd)
    timings["plan"] = time.perf_counter() - t

    ex = execute_grasp(env, grasp, cfg, cmd, timings, seeds)
    label = lift_and_label(env, ex, cfg, timings)
    # the reasons see instability during the lift too
    reasons = reject_reasons(ex, cfg)
    sample = episode_sample(env, seeds, ex, label)
    return EpisodeResult(
        sample=sample, label=label.cpu().numpy().astype(bool), reject_reason=reasons, timings=timings,
        label_stable=ex.label_stable.cpu().numpy().astype(bool),
    )


def _deformed_pixels(cfg: EpisodeConfig, tactile: dict) -> torch.Tensor:
    """[B,2] pixels per pad (left, right) deformed beyond `deform_threshold`."""
    return torch.stack(
        [(tactile[s][keys.DEFORMATION] > cfg.deform_threshold).flatten(1).sum(1) for s in keys.TACTILE_SENSORS],
        dim=1,
    )


def _reject_reasons(cfg: EpisodeConfig, data: dict, unstable, disturbed, close_reached=None,
                    close_deformed=None, close_forces=None) -> list[str]:  # fmt: skip
    """The paper's validity rule, one reason per rejected attempt, checked in this order. ``close_reached`` [B]
    (both pads reached the threshold during the close), ``close_deformed`` [B,2] (the prints then) and
    ``close_forces`` [B,2] (the pad forces then) replace the capture-time forces and prints when given."""
    forces = data[keys.PAD_FORCES]
    if close_reached is None:
        one_finger = (forces < cfg.force_threshold).any(1)
        touched = forces
    else:
        one_finger = ~close_reached.to(forces.device)
        touched = forces if close_forces is None else close_forces.to(forces.device)
    deformed = _deformed_pixels(cfg, data) if close_deformed is None else close_deformed.to(forces.device)
    checks = [
        (keys.REJECT_UNSTABLE, unstable | ~torch.isfinite(forces).all(1)),
        (keys.REJECT_DISTURBED, disturbed),
        (keys.REJECT_MISSED, (touched < cfg.touch_force).all(1)),
        (keys.REJECT_ONE_FINGER, one_finger),
        (keys.REJECT_NO_TACTILE, (deformed < cfg.min_deformed_pixels).any(1)),
    ]
    reasons = [""] * forces.shape[0]
    for name, bad in checks:
        for i in torch.nonzero(bad.cpu()).flatten().tolist():
            reasons[i] = reasons[i] or name
    return reasons


def _or_nan(x: torch.Tensor | None, n: int) -> np.ndarray:
    """[n] float32: x, or NaN where there is no such value (None: no planning image, no footprint, no friction)."""
    return np.full(n, np.nan, dtype=np.float32) if x is None else x.detach().cpu().numpy().astype(np.float32)


def _sample(base, seeds, data, grasp: Grasp, width, obj_pose, label, hold_force) -> dict[str, np.ndarray]:
    def np_(x):
        return x.detach().cpu().numpy()

    tl, tr = data[keys.TACTILE_LEFT], data[keys.TACTILE_RIGHT]
    return {
        keys.SIDE_RGB: np_(data[keys.SIDE_CAMERA][keys.RGB]),
        keys.SIDE_DEPTH: np_(data[keys.SIDE_CAMERA][keys.DEPTH]).astype(np.float32),
        keys.TACTILE_LEFT_RGB: np_(tl[keys.RGB]),
        keys.TACTILE_RIGHT_RGB: np_(tr[keys.RGB]),
        keys.TACTILE_LEFT_DEFORMATION: np_(tl[keys.DEFORMATION]).astype(np.float32),
        keys.TACTILE_RIGHT_DEFORMATION: np_(tr[keys.DEFORMATION]).astype(np.float32),
        keys.PAD_FORCE: np_(data[keys.PAD_FORCES]).astype(np.float32),
        keys.HOLD_FORCE: np_(hold_force).astype(np.float32),
        keys.GRIPPER_WIDTH: np_(width).astype(np.float32),
        keys.GRASP: np_(grasp.as_array()).astype(np.float32),
        keys.GRASP_LEVER: _or_nan(grasp.lever(), len(seeds)),
        keys.GRASP_ALONG: _or_nan(grasp.along_offset(), len(seeds)),
        keys.GRASP_HALF_LENGTH: _or_nan(grasp.half_length(), len(seeds)),
        keys.GRASP_SPREAD: (np_(grasp.spread).astype(np.int8) if grasp.spread is not None
                            else np.full(len(seeds), -1, dtype=np.int8)),
        keys.OBJECT_POSE: np_(obj_pose).astype(np.float32),
        keys.OBJECT_ID: np.array(base.sub_object_ids, dtype=object),
        keys.MESH_SOURCE: np.array(base.sub_mesh_sources, dtype=object),
        keys.SCALE: np.array(base.sub_scales, dtype=np.float32),
        keys.SEED: np.array(seeds, dtype=np.int64),
        keys.LABEL: np_(label).astype(np.uint8),
        keys.NEED_FORCE: _or_nan(need_force(base.object_masses, base.grip_friction)
                                 if hasattr(base, "grip_friction") else None, len(seeds)),
    }
