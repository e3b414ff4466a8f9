"""TactileGraspStability-v1: one object on a table, a top-down grasp, DIGIT tactile pads (Chumbley et al. 2022)."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig, camera_observations_to_images
from mani_skill.utils import sapien_utils
from mani_skill.utils.geometry.rotation_conversions import quaternion_apply
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs.pose import Pose
from mani_skill.utils.structs.types import SimConfig

from maniskill_tactile import keys
from maniskill_tactile.agents.pad_contact import GEL_CONTACT_RADIUS, disc_moment_radius
from maniskill_tactile.envs import arguments, scene_parts
from maniskill_tactile.objects.sources import SOURCES
from maniskill_tactile.objects.user import register_objects
from maniskill_tactile.tactile.attach import tactile_images

log = logging.getLogger(__name__)

ROBOT_BASE = (-0.615, 0.0, 0.0)
# arm folded back and up, hand pointing down: out of the overhead camera's view, so planning depth sees only the scene
READY_QPOS = (0.0, -0.6, 0.0, -2.6, 0.0, 2.0, np.pi / 4, 0.04, 0.04)


@dataclass
class EpisodeSnapshot:
    """A saved episode state (`TactileGraspStabilityEnv.save_episode_state`)."""

    state: dict
    tactile_rng: torch.Tensor | None
    elapsed_steps: torch.Tensor


def _clone(x):
    return {k: _clone(v) for k, v in x.items()} if isinstance(x, dict) else x.clone()


@register_env("TactileGraspStability-v1", max_episode_steps=400)
class TactileGraspStabilityEnv(BaseEnv):
    """
    **Task Description:**
    A top-down parallel-jaw grasp of one object on a table with DIGIT-style tactile pads (Chumbley et al., CRV 2022):
    grasp the object and lift it. The scripted episode (`maniskill_tactile.grasp.episode.run_grasp_episode`) plans a
    grasp from the overhead depth image, closes until both pads feel >= 2 N, records one sample (`capture_sample`)
    and lifts 0.18 m; an RL agent gets the same task through `step` (see the rewards below).

    **Randomizations:**
    - sub-scene i holds object_ids[i % len(object_ids)] at object_scales[i % len(object_scales)]
    - the object's xy is uniform in [-workspace, workspace]^2 around the table centre, its yaw uniform in [0, 2 pi);
      it rests on the table (settled in `settle_time` rounds until it is still, at most `settle_max_time`)

    **Success Conditions:**
    - the lift starts at the first step where the agent grasps the object (`agent.is_grasping`: both pads pressing
      with >= 0.5 N; ``lift_start="grasp"``, the default), or where `mark_lift_start()` is called (always; the
      scripted episode does, and ``lift_start="marked"`` leaves it to the call alone). From there the gripper (TCP)
      rose at least `min_lift` and the object rose >= `success_ratio` (80 %) of the gripper's rise. A grasp let go
      before the object was ever lifted ends its lift (the next grasp starts a new one); a marked start stays.

    **Fail Conditions:**
    - `unstable`: the physics blew up (a non-finite state, or the object > 5 m from the origin);
    - `off_table`: the object's origin fell below the table top by more than 5 cm (knocked or dropped off it);
    - `dropped`: the object was lifted (a success at some step of this lift) and is no longer (it slipped out, was
      dropped, or was put back down).

    **Rewards** (``reward_mode``):
    - "sparse": float ``success - fail`` (1, 0 or -1);
    - "dense": staged like ManiSkill's PickCube: reach ``1 - tanh(5 d)`` (d: TCP to the object's centre of mass, m)
      + grasped (1) + lift ``grasped * clip(rise / lift_goal, 0, 1)`` (rise: the object's centre of mass above where
      it rested, lift_goal = 2 `min_lift`); a success gets the maximum, 4; a failure 0;
    - "normalized_dense": the dense reward / 4, in [0, 1].
    """

    SUPPORTED_ROBOTS = ["panda_digit", "panda_2f85_digit", "panda"]
    SUPPORTED_REWARD_MODES = ("normalized_dense", "dense", "sparse", "none")
    SUPPORTED_OBS_MODES = ("none", "state_dict", "state", "sensor_data", "rgbd", "rgb", "depth")
    LIFT_STARTS = ("grasp", "marked")
    GRASP_FORCE = 0.5
    """N per pad for `is_grasping` (ManiSkill's Panda rule)"""
    MAX_DENSE_REWARD = 4.0

    def __init__(
        self,
        *args,
        robot_uids: str = "panda_digit",
        control_mode: str | None = "pd_joint_pos",  # what the scripted episode drives
        object_ids: list[str] | tuple[str, ...] = ("005_tomato_soup_can",),
        object_scales: list[float] | tuple[float, ...] = (0.8,),
        custom_objects: list[dict] | None = None,
        mesh_source: str = "auto",
        ycb_root: str | None = None,
        tactile: dict | None = None,
        side_camera_size: int = 224,
        overhead_camera_size: int = 300,
        overhead_depth_source: str | None = None,
        workspace: float = 0.1,
        object_friction: float | None = None,
        settle_time: float = 0.1,
        settle_max_time: float = 1.0,
        success_ratio: float = 0.8,
        min_lift: float = 0.02,
        lift_start: str = "grasp",
        sim_freq: int = 100,
        control_freq: int = 20,
        grip_contact_offset: float = 0.001,
        num_envs: int = 1,
        reconfiguration_freq: int | None = None,
        **kwargs,
    ):
        check = arguments.Checker("TactileGraspStability-v1")
        check.robot("robot_uids", robot_uids, self.SUPPORTED_ROBOTS)
        check.modes(dict(kwargs, control_mode=control_mode), "pd_joint_pos", self.SUPPORTED_OBS_MODES,
                    self.SUPPORTED_REWARD_MODES)
        if custom_objects is not None:
            # the user's own meshes (docs/objects.md): known to the catalog from here on, in this process
            register_objects(custom_objects, f"{check.task}: custom_objects")
        self.object_ids = check.object_ids("object_ids", object_ids, lambda i: scene_parts.parse_primitive(i) is not None)
        if any(scene_parts.parse_primitive(i) is not None for i in self.object_ids) and not all(
            scene_parts.parse_primitive(i) is not None for i in self.object_ids
        ):
            check.fail("object_ids", self.object_ids, "all catalog ids or all primitives (not a mix)")
        self.object_scales = check.number_list("object_scales", object_scales, low=0.0)
        self.mesh_source = check.choice("mesh_source", mesh_source, SOURCES)
        self.ycb_root = check.optional_text("ycb_root", ycb_root, "a folder path")
        self.tactile_kwargs = check.tactile_fields("tactile", check.mapping("tactile", tactile))
        self.side_camera_size = check.integer("side_camera_size", side_camera_size, 8, 4096)
        self.overhead_camera_size = check.integer("overhead_camera_size", overhead_camera_size, 8, 4096)
        self._overhead_source_arg = check.choice("overhead_depth_source", overhead_depth_source, (None, "render", "raycast"))
        self.workspace = check.number("workspace", workspace, 0.0, 0.3)
        self.object_friction = check.optional_number("object_friction", object_friction, 0.0)
        self.settle_time = check.number("settle_time", settle_time, 0.0, 10.0)
        self.settle_max_time = check.number("settle_max_time", settle_max_time, 0.0, 60.0)
        self.success_ratio = check.number("success_ratio", success_ratio, 0.0, 1.0, low_open=True)
        self.min_lift = check.number("min_lift", min_lift, 0.0, 1.0, low_open=True)
        self.lift_start = check.choice("lift_start", lift_start, self.LIFT_STARTS)
        sim_freq = check.integer("sim_freq", sim_freq, 1, 10000)
        control_freq = check.integer("control_freq", control_freq, 1, 10000)
        if sim_freq % control_freq:
            check.fail("sim_freq", sim_freq, f"a multiple of control_freq ({control_freq})")
        self._freqs = (sim_freq, control_freq)
        self.grip_contact_offset = check.number("grip_contact_offset", grip_contact_offset, 0.0, 0.02, low_open=True)
        num_envs = check.integer("num_envs", num_envs, 1)
        if reconfiguration_freq is not None:
            reconfiguration_freq = check.integer("reconfiguration_freq", reconfiguration_freq, 0)
        if "render_backend" not in kwargs and not torch.cuda.is_available():
            # ManiSkill defaults to "gpu" and warns on every env build before falling back to the CPU (lavapipe)
            kwargs["render_backend"] = "cpu"
        with arguments.control_mode_named(check, control_mode):
            super().__init__(
                *args,
                robot_uids=robot_uids,
                control_mode=control_mode,
                num_envs=num_envs,
                reconfiguration_freq=0 if reconfiguration_freq is None else reconfiguration_freq,
                **kwargs,
            )

    def reset(self, seed: int | list[int] | None = None, options: dict | None = None):
        seed_gymnasium_rng(self, seed)
        return super().reset(seed=seed, options=options)

    # ---------------------------------------------------------------------------------------------------------------
    @property
    def _default_sim_config(self):
        # a coarse 100 Hz physics step stays stable for a 2 N grip and keeps an attempt cheap on the CPU
        return SimConfig(sim_freq=self._freqs[0], control_freq=self._freqs[1])

    @property
    def _default_sensor_configs(self):
        s = self.side_camera_size
        # side view as in the paper's Fig. 1: gripper, object and the lift all in frame
        side = sapien_utils.look_at(eye=[0.3, 0.45, 0.22], target=[0.0, 0.0, 0.08])
        o = self.overhead_camera_size
        # straight down from 0.65 m; the default shader's float Position texture gives depth in metres
        overhead = sapien.Pose(p=[0.0, 0.0, 0.65], q=[0.7071068, 0.0, 0.7071068, 0.0])
        return [
            CameraConfig(keys.SIDE_CAMERA, side, s, s, np.deg2rad(55), 0.01, 3.0, shader_pack="default"),
            CameraConfig(
                keys.OVERHEAD_CAMERA, overhead, o, o, np.deg2rad(45), 0.05, 2.0, shader_pack="default"
            ),
        ]

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at([0.5, 0.6, 0.5], [0.0, 0.0, 0.1])
        return CameraConfig("render_camera", pose, 512, 512, 1, 0.01, 10, shader_pack="default")

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=ROBOT_BASE))

    @property
    def ready_qpos(self) -> tuple[float, ...]:
        """The robot's folded ready pose (hand open, out of the overhead camera's view): the agent's own
        ``ready_qpos`` where it has one, else `READY_QPOS` (Panda arm and fingers)."""
        return tuple(getattr(self.agent, "ready_qpos", READY_QPOS))

    def _load_scene(self, options: dict):
        self.table_scene = TableSceneBuilder(env=self, robot_init_qpos_noise=0.0)
        self.table_scene.build()
        b = self.num_envs
        self.sub_object_ids = [self.object_ids[i % len(self.object_ids)] for i in range(b)]
        self.sub_scales = [self.object_scales[i % len(self.object_scales)] for i in range(b)]
        built = scene_parts.build_objects(
            self.scene,
            self.sub_object_ids,
            self.sub_scales,
            self.mesh_source,
            self.ycb_root,
            self.object_friction,
        )
        self.obj = built.actor
        # centre of mass in the actor frame per sub-scene: the "disturbed" rule watches its height
        self._obj_com_local = torch.tensor(
            np.array([body.cmass_local_pose.p for body in self.obj._bodies]), dtype=torch.float32, device=self.device
        )
        self.sub_mesh_sources = built.mesh_sources
        self.object_rest_z = torch.tensor(built.rest_heights, dtype=torch.float32, device=self.device)
        self.object_masses = torch.tensor(built.masses, dtype=torch.float32, device=self.device)
        self.grip_friction = torch.tensor(scene_parts.grip_friction(self.agent, self.obj), dtype=torch.float32,
                                          device=self.device)
        self._object_meshes = built.meshes
        # planning depth: ray cast where rendering runs on a CPU (lavapipe renders the whole scene, ~10x slower)
        self.overhead_depth_source = self._overhead_source_arg or (
            "render" if self.backend.render_device.is_cuda() else "raycast"
        )
        tactile = dict(self.tactile_kwargs)
        # unless told otherwise: cameras where a GPU renders, ray casting on a CPU (4 fewer renders per capture)
        tactile.setdefault("backend", "camera" if self.backend.render_device.is_cuda() else "raycast")
        self.tactile = scene_parts.make_tactile_sensor(self.scene, self.agent, tactile, built.contact_meshes)
        # PhysX makes contacts between two shapes closer than the sum of their contact offsets (ManiSkill: 20 mm
        # each). At 40 mm a pad closing past a scan's thin convex hulls kept, in one physics step, a contact 50 mm
        # away with a 40 mm penetration: a 300-2600 N kick that threw the fingers apart and the object onto the
        # fingertips (docs/objects.md). Robot and object shapes get `grip_contact_offset` (robot-object pairs: 2 mm,
        # 10x the closing fingers' travel per physics step); the table keeps 20 mm, so the object's contact with it,
        # and the exact replay of a restored state, are as before.
        robot_shapes = [sh for link in self.agent.robot.get_links() for body in link._bodies
                        for sh in body.get_collision_shapes()]
        for sh in robot_shapes + [sh for body in self.obj._bodies for sh in body.get_collision_shapes()]:
            sh.set_contact_offset(self.grip_contact_offset)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        self._contacts_current = False  # the settling steps below are the object's alone
        with torch.device(self.device):
            b = len(env_idx)
            self.table_scene.initialize(env_idx)  # skips robots it does not know: reset ours below
            qpos = torch.tensor(self.ready_qpos, dtype=torch.float32).repeat(b, 1)
            self.agent.reset(qpos)
            self.agent.robot.set_root_pose(Pose.create_from_pq(torch.tensor(ROBOT_BASE).repeat(b, 1)))
            robot = self.agent.robot
            robot.set_joint_drive_targets(robot.get_qpos()[env_idx], joints=robot.get_active_joints())
            # per-sub-scene generators: sub-scene i's placement depends only on its own seed
            rng = self._batched_episode_rng[env_idx.cpu().numpy()]
            xy = torch.from_numpy(np.asarray(rng.uniform(-self.workspace, self.workspace, size=2))).float()
            yaw = torch.from_numpy(np.asarray(rng.uniform(0.0, 2 * np.pi))).float().reshape(b)
            xyz = torch.cat([xy.reshape(b, 2), self.object_rest_z[env_idx, None]], dim=1)
            q = torch.stack([torch.cos(yaw / 2), 0 * yaw, 0 * yaw, torch.sin(yaw / 2)], dim=1)
            self.obj.set_pose(Pose.create_from_pq(xyz, q))
            self.obj.set_linear_velocity(torch.zeros(b, 3))
            self.obj.set_angular_velocity(torch.zeros(b, 3))
            self._settle()
            if hasattr(self.tactile, "reset_episode"):
                # tactile RGB noise restarts with the episode seeds (all sub-scenes reset), so a seed reproduces the
                # images too; a randomised look is drawn per sub-scene from its own seed
                idx = env_idx.cpu().numpy()
                self.tactile.reset_episode(idx, np.atleast_1d(self._episode_seed)[idx])
            if not hasattr(self, "_init_obj_pose"):
                self._init_obj_pose = self.obj.pose.raw_pose.clone()
                self._lift_start = torch.full((self.num_envs, 2), float("nan"))
                self._lift_flags = torch.zeros((self.num_envs, 2))
            self._init_obj_pose[env_idx] = self.obj.pose.raw_pose[env_idx].clone()
            self._lift_start[env_idx] = float("nan")
            self._lift_flags[env_idx] = 0.0

    def _settle(self, still_speed: float = 0.005, still_spin: float = 0.1):
        """Let the object come to rest on the table before anything looks at it (robot held at its targets).

        Physics-only rounds of `settle_time` until every sub-scene's object is still (< `still_speed` m/s and
        < `still_spin` rad/s) or `settle_max_time` has passed, then its velocity is zeroed. A ball spawned on a
        facet edge rolls for ~0.5 s: one fixed round left it rolling at ~6 cm/s into the approach, where the
        "disturbed" rule rejected it.
        """
        n = int(round(self.settle_time * self.sim_freq))
        if n <= 0:
            return
        rounds = max(1, int(round(self.settle_max_time / self.settle_time)))
        for _ in range(rounds):
            if self.gpu_sim_enabled:
                self.scene._gpu_apply_all()
            for _ in range(n):
                self.scene.step()
            if self.gpu_sim_enabled:
                self.scene._gpu_fetch_all()
            moving = (self.obj.linear_velocity.norm(dim=1) > still_speed) | (
                self.obj.angular_velocity.norm(dim=1) > still_spin
            )
            if not moving.any():
                break
        self.obj.set_linear_velocity(torch.zeros_like(self.obj.linear_velocity))
        self.obj.set_angular_velocity(torch.zeros_like(self.obj.angular_velocity))

    # ---------------------------------------------------------------------------------------------------------------
    def get_state_dict(self) -> dict:
        """ManiSkill's state (actor / articulation poses and velocities, controller) plus ``task``: what this task's
        episode depends on beyond them -- the initial object pose (``obj_shift``, ``obj_com_dz``), the lift start
        (``success``), the lift's flags (``[B,2]``: marked by `mark_lift_start`, lifted once: ``dropped``) and the
        robot's joint drive targets (the arm holds them; a restore without them springs back to the previous
        targets). All [B, ...] float tensors, so ``get_state()`` flattens them as well (ManiSkill's ``set_state()``
        rebuilds only the actors and articulations from a flat vector; `set_state_dict` restores all of it)."""
        state = super().get_state_dict()
        state["task"] = dict(
            init_obj_pose=self._init_obj_pose.clone(),
            lift_start=self._lift_start.clone(),
            lift_flags=self._lift_flags.clone(),
            drive_targets=self.agent.robot.get_drive_targets().clone(),
        )
        return state

    def set_state_dict(self, state: dict, env_idx: torch.Tensor | None = None) -> None:
        """Inverse of `get_state_dict` (also restores the controller, which ``BaseEnv.set_state_dict`` leaves alone).
        A state saved before the lift flags existed restores them as cleared."""
        super().set_state_dict(state, env_idx)
        self._contacts_current = False  # PhysX still reports the contacts of its last step, not of this state
        if "controller" in state:
            self.agent.set_controller_state(state["controller"])
        task = state.get("task")
        if task is None:
            return
        rows = slice(None) if env_idx is None else env_idx
        self._init_obj_pose[rows] = task["init_obj_pose"][rows].to(self._init_obj_pose)
        self._lift_start[rows] = task["lift_start"][rows].to(self._lift_start)
        flags = task.get("lift_flags")
        self._lift_flags[rows] = 0.0 if flags is None else flags[rows].to(self._lift_flags)
        robot = self.agent.robot
        targets = robot.get_drive_targets().clone()
        targets[rows] = task["drive_targets"][rows].to(targets)
        robot.set_joint_drive_targets(targets, joints=robot.get_active_joints())
        self.agent.controller.reset()

    def save_episode_state(self) -> EpisodeSnapshot:
        """Everything an attempt depends on after `reset_episode`, so `restore_episode_state` replays it exactly:
        `get_state_dict`, the tactile noise generator (one for all sub-scenes, so not in the batched state dict)
        and the step counter. Grasp selection tries K candidates from one snapshot."""
        gen = getattr(self.tactile, "generator", None)
        return EpisodeSnapshot(
            state=_clone(self.get_state_dict()),
            tactile_rng=None if gen is None else gen.get_state(),
            elapsed_steps=self.elapsed_steps.clone(),
        )

    def restore_episode_state(self, snap: EpisodeSnapshot) -> None:
        """Inverse of `save_episode_state` (the snapshot stays usable for further restores)."""
        self.set_state_dict(_clone(snap.state))
        if snap.tactile_rng is not None:
            self.tactile.generator.set_state(snap.tactile_rng)
        self._elapsed_steps = snap.elapsed_steps.clone()  # BaseEnv has no setter for its TimeLimit counter

    def park_robot(self) -> None:
        """Put the arm back in its ready pose (folded out of the overhead camera's view), hand open, at rest: the
        free-space move between a probe and the next picture, without simulating the way."""
        robot = self.agent.robot
        q = torch.tensor(self.ready_qpos, dtype=torch.float32, device=self.device).repeat(self.num_envs, 1)
        robot.set_qpos(q)
        robot.set_qvel(torch.zeros_like(q))
        if not self.gpu_sim_enabled:
            robot.set_joint_drive_targets(q, joints=robot.get_active_joints())
        self.agent.controller.reset()

    @property
    def object_com_local(self) -> torch.Tensor:
        """[B,3] the object's centre of mass in its actor frame, per sub-scene."""
        return self._obj_com_local

    def pad_forces(self) -> torch.Tensor:
        """[B,2] newtons, normal force from the object on the (left, right) pad."""
        return scene_parts.pad_forces(self.scene, self.agent, self.obj)

    def gripper_width(self) -> torch.Tensor:
        """[B] metres between the fingers."""
        return scene_parts.gripper_width(self.agent)

    def mark_lift_start(self):
        """Start the lift now: remember object and TCP heights; `evaluate()["success"]` measures the rise from here
        (and no release before the lift clears this start, unlike one latched at a grasp)."""
        self._lift_start = torch.stack([self.obj.pose.p[:, 2], self.agent.tcp.pose.p[:, 2]], dim=1).clone()
        self._lift_flags = torch.stack(
            [torch.ones_like(self._lift_start[:, 0]), torch.zeros_like(self._lift_start[:, 0])], dim=1
        )

    def is_grasping(self) -> torch.Tensor:
        """[B] bool: the agent grasps the object (``agent.is_grasping``: both pads press with >= `GRASP_FORCE` N
        within 85 deg of their normals; an agent without it: both pad forces >= `GRASP_FORCE`)."""
        if hasattr(self.agent, "is_grasping"):
            return self.agent.is_grasping(self.obj, min_force=self.GRASP_FORCE)
        return (self.pad_forces() >= self.GRASP_FORCE).all(dim=1)

    def _needs_grasp_check(self) -> bool:
        return self.lift_start == "grasp" or self._reward_mode in ("dense", "normalized_dense")

    def evaluate(self) -> dict:
        # runs on every control step (BaseEnv.get_info): read each pose once, keep the tensor work small; the grasp
        # check (a pass over the contacts) only where the lift start or the reward needs it
        obj_pose = self.obj.pose.raw_pose
        obj_p = obj_pose[:, :3]
        tcp_p = self.agent.tcp.pose.p
        tcp_z = tcp_p[:, 2]
        grasped = self.is_grasping() if self._needs_grasp_check() else None
        if self.lift_start == "grasp" and self._contacts_current:
            self._latch_lift_start(grasped, obj_p[:, 2], tcp_z)
        started = torch.isfinite(self._lift_start[:, 1])
        # 0 before the lift starts (not NaN: Gymnasium's checkers compare infos, and NaN != NaN)
        obj_rise = torch.where(started, obj_p[:, 2] - self._lift_start[:, 0], 0.0)
        grip_rise = torch.where(started, tcp_z - self._lift_start[:, 1], 0.0)
        lifted = started & (grip_rise >= self.min_lift)
        success = lifted & (obj_rise >= self.success_ratio * grip_rise)
        self._lift_flags[:, 1] = torch.where(success, 1.0, self._lift_flags[:, 1])
        dropped = (self._lift_flags[:, 1] > 0) & ~success
        init = self._init_obj_pose
        shift = torch.linalg.norm(obj_p[:, :2] - init[:, :2], dim=1)
        # tilt = angle between the object's current and initial z axes (|q0 . q| ignores yaw only approximately,
        # so compare the rotated z axes directly)
        z_now = scene_parts.quat_z_axis(obj_pose[:, 3:])
        z_init = scene_parts.quat_z_axis(init[:, 3:])
        tilt = torch.arccos(torch.clamp((z_now * z_init).sum(1), -1.0, 1.0))
        # centre-of-mass height change: a toppled or tipped object changes it, a ball or a lying cylinder rolling in
        # place (large tilt) does not
        com = obj_p + quaternion_apply(obj_pose[:, 3:], self._obj_com_local)
        com_dz = com[:, 2] - (init[:, 2] + quaternion_apply(init[:, 3:], self._obj_com_local)[:, 2])
        unstable, off_table = scene_parts.unstable_or_off_table(obj_pose, self.agent.robot.get_qpos())
        info = dict(
            success=success,
            fail=unstable | off_table | dropped,
            lift_started=started,
            obj_rise=obj_rise,
            grip_rise=grip_rise,
            obj_shift=shift,
            obj_tilt=tilt,
            obj_com_dz=com_dz,
            tcp_to_com_dist=torch.linalg.norm(com - tcp_p, dim=1),
            unstable=unstable,
            off_table=off_table,
            dropped=dropped,
        )
        if grasped is not None:
            info["is_grasped"] = grasped
        return info

    def _after_simulation_step(self):
        self._contacts_current = True

    def _latch_lift_start(self, grasped: torch.Tensor, obj_z: torch.Tensor, tcp_z: torch.Tensor) -> None:
        """``lift_start="grasp"``: a sub-scene without a lift start starts it at its first grasp; a grasp started
        that way and let go before the object was ever lifted clears it (a marked start stays). Only where the
        contacts are the state's own: PhysX reports the contacts of its last step, so after a reset or a restored
        state (`set_state_dict`) the grasp is judged again at the next physics step."""
        start = torch.isnan(self._lift_start[:, 0]) & grasped
        if start.any():
            self._lift_start[start] = torch.stack([obj_z, tcp_z], dim=1)[start].to(self._lift_start)
        released = ~grasped & (self._lift_flags[:, 0] == 0) & (self._lift_flags[:, 1] == 0)
        if released.any():
            self._lift_start[released] = float("nan")

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        """Reach + grasp + lift, 4 at a success, 0 at a failure (see the class docstring); from `evaluate`'s info."""
        reach = 1.0 - torch.tanh(5.0 * info["tcp_to_com_dist"])
        grasped = info["is_grasped"].float()
        lift = grasped * (info["obj_com_dz"] / (2 * self.min_lift)).clamp(0.0, 1.0)
        reward = torch.where(info["success"], self.MAX_DENSE_REWARD, reach + grasped + lift)
        return torch.where(info["fail"], 0.0, reward)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        return self.compute_dense_reward(obs, action, info) / self.MAX_DENSE_REWARD

    def compute_sparse_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        """float ``success - fail``."""
        return info["success"].float() - info["fail"].float()

    def _get_obs_extra(self, info: dict):
        obs = dict(tcp_pose=self.agent.tcp.pose.raw_pose, **{keys.PAD_FORCES: self.pad_forces()})
        if self.obs_mode_struct.state:
            obs.update(obj_pose=self.obj.pose.raw_pose, gripper_width=self.gripper_width())
        return obs

    # ---------------------------------------------------------------------------------------------------------------
    def _get_obs_sensor_data(self, apply_texture_transforms: bool = True) -> dict:
        vis = self.obs_mode_struct.visual
        return self.sensor_observation(rgb=vis.rgb, depth=vis.depth)

    def sensor_observation(self, rgb: bool = True, depth: bool = True) -> dict[str, dict[str, torch.Tensor]]:
        """``obs["sensor_data"]`` with the textures an obs mode asks for (``rgb`` / ``depth``; "rgbd" and
        "sensor_data" both), in ManiSkill's formats:

        - ``side_camera``: {RGB [B,H,W,3] uint8} if rgb; {DEPTH [B,H,W,1] int16 mm, `DEPTH_M` [B,H,W] float32 m} if
          depth (ManiSkill's depth of the float ``Position`` texture, and the metres it comes from);
        - ``overhead_camera`` (the planner's depth camera): {DEPTH, DEPTH_M} if depth (`capture_overhead_depth`);
        - ``tactile_left`` / ``tactile_right``: {RGB} if rgb, {DEFORMATION [B,H,W] float32 m} if depth.

        `capture_sample` (what the collection stores) keeps the side camera's float metres under DEPTH.
        """
        out: dict[str, dict[str, torch.Tensor]] = {}
        textures = [t for t, on in (("Color", rgb), ("Position", depth)) if on]
        if textures:
            pictures = self._render_cameras([keys.SIDE_CAMERA], textures)[keys.SIDE_CAMERA]
            side = {}
            if rgb:
                side[keys.RGB] = (pictures[0][..., :3].clamp(0, 1) * 255).to(torch.uint8)
            if depth:
                side.update(depth_textures(-pictures[-1][..., 2].float()))
            out[keys.SIDE_CAMERA] = side
        if depth:
            out[keys.OVERHEAD_CAMERA] = depth_textures(self.capture_overhead_depth()[keys.DEPTH])
        if textures:
            for pad, maps in self.tactile.capture(self.pad_forces(), self.obj).items():
                out[pad] = {k: v for k, v in maps.items() if (rgb if k == keys.RGB else depth)}
        return out

    def get_sensor_images(self) -> dict[str, dict[str, torch.Tensor]]:
        """What ``render_mode="sensors"`` (and so a ``RecordEpisode`` video) shows, whatever the obs mode: the side
        camera's colour and depth, the overhead depth and each tactile pad's RGB and deformation (grey, white at
        the sensor's ``max_indentation``), as uint8 [B,H,W,3] images."""
        data = self.sensor_observation(rgb=True, depth=True)
        pads = {name: data.pop(name) for name in list(data) if name not in (keys.SIDE_CAMERA, keys.OVERHEAD_CAMERA)}
        images = {name: camera_observations_to_images({k: v for k, v in maps.items() if k != keys.DEPTH_M})
                  for name, maps in data.items()}
        images.update(tactile_images(pads, self.tactile.cfg))
        return images

    def _render_cameras(self, names: list[str], textures: list[str]) -> dict[str, list[torch.Tensor]]:
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        out = {}
        for n in names:
            self.scene.sensors[n].capture()
        for n in names:
            out[n] = self.scene.sensors[n].camera.get_picture(textures)
        return out

    def get_sensor_params(self) -> dict:
        # copies: ManiSkill hands out its cached intrinsics, so one observation's arrays were the next one's
        # (Gymnasium's env checker refuses an env whose observations share memory)
        return _clone(super().get_sensor_params())

    def capture_overhead_depth(self) -> dict[str, torch.Tensor]:
        """{DEPTH: [B,H,W] float32 metres along the optical axis (0 = nothing hit)} of the overhead camera.

        ``overhead_depth_source="render"`` renders the camera; ``"raycast"`` (the default on a CPU) casts the same
        pixel rays at the object's surface mesh and the table plane (see ``scene_parts.raycast_overhead_depth``).
        """
        if self.overhead_depth_source == "render":
            (pos,) = self._render_cameras([keys.OVERHEAD_CAMERA], ["Position"])[keys.OVERHEAD_CAMERA]
            return {keys.DEPTH: -pos[..., 2].float()}
        if getattr(self, "_overhead_rays", None) is None:
            cam = self.overhead_camera_params()
            k, c2w = cam["intrinsic"].cpu().numpy(), cam["cam2world"].cpu().numpy()
            o = self.overhead_camera_size
            self._overhead_rays = [scene_parts.overhead_rays(k[i], c2w[i], o, o) for i in range(len(k))]
        poses = self.obj.pose.to_transformation_matrix().cpu().numpy()
        maps = [
            scene_parts.raycast_overhead_depth(mesh, poses[i], self._overhead_rays[i])
            for i, mesh in enumerate(self._object_meshes)
        ]
        return {keys.DEPTH: torch.from_numpy(np.stack(maps)).to(self.device)}

    def overhead_camera_params(self) -> dict[str, torch.Tensor]:
        """{"intrinsic": [B,3,3], "cam2world": [B,4,4] OpenCV convention (x right, y down, z forward)}."""
        if getattr(self, "_overhead_params", None) is None:
            # the overhead camera is fixed in the world: its parameters never change, compute them once
            p = self.scene.sensors[keys.OVERHEAD_CAMERA].get_params()
            ext = p["extrinsic_cv"]
            world2cam = torch.eye(4, device=ext.device).repeat(ext.shape[0], 1, 1)
            world2cam[:, :3, :] = ext
            self._overhead_params = dict(intrinsic=p["intrinsic_cv"], cam2world=torch.linalg.inv(world2cam))
        return {k: v.clone() for k, v in self._overhead_params.items()}

    def capture_sample(self) -> dict[str, Any]:
        """Render the side camera and both tactile pads now (the only render of an attempt besides planning).

        Returns {SIDE_CAMERA: {RGB: [B,H,W,3] uint8, DEPTH: [B,H,W] float32 m}, TACTILE_LEFT/RIGHT: {RGB, DEFORMATION},
        PAD_FORCES: [B,2] N}.
        """
        rgb, pos = self._render_cameras([keys.SIDE_CAMERA], ["Color", "Position"])[keys.SIDE_CAMERA]
        forces = self.pad_forces()
        out = {
            keys.SIDE_CAMERA: {
                keys.RGB: (rgb[..., :3].clamp(0, 1) * 255).to(torch.uint8),
                keys.DEPTH: -pos[..., 2].float(),
            },
            keys.PAD_FORCES: forces,
        }
        out.update(self.tactile.capture(forces, self.obj))
        return out

    def hand_load(self, forces: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """What each pad carries of an object hanging at rest in the hand: ``([B, P, 2] N in-plane force, [B, P] N m
        moment about the gel's outward normal)`` that the object applies to each pad, in its gel frame (the
        arguments ``tactile.capture`` takes for the shear field).

        PhysX reports no friction impulses (``docs/tactile.md``), so this is the quasi-static estimate: the two
        pads share the object's weight and its moment about the hand's centre (the TCP, on the closing axis) in
        halves, and each pad's share is capped by what friction can carry there: ``mu N`` of force and
        ``mu N r_eff`` of moment, ``r_eff`` the friction moment radius of the gel's print (a uniform disc of
        ``agents.pad_contact.GEL_CONTACT_RADIUS``: 4.1 mm), ``mu`` ``grip_friction``, ``N`` ``forces`` (default:
        ``pad_forces()``). A grasp whose object turns in the hand reads the cap. Valid once the object is off the
        table (the lift probe); resting on it, the table carries what this puts on the pads."""
        forces = self.pad_forces() if forces is None else forces
        b, n_pad = forces.shape
        gravity = torch.as_tensor(self.sim_config.scene_config.gravity, dtype=torch.float32, device=self.device)
        weight = self.object_masses[:, None] * gravity  # gravity's pull on the object, as the scene applies it
        com = self.obj.pose.p + quaternion_apply(self.obj.pose.q, self.object_com_local)
        moment = torch.cross(com - self.agent.tcp.pose.p, weight, dim=1)  # gravity's moment about the TCP
        share = lambda v: (v / n_pad)[:, None, :].expand(b, n_pad, 3)  # noqa: E731  what the object puts on a pad
        tangential = self.tactile.in_gel_frame(share(weight))[..., :2]
        torsion = self.tactile.in_gel_frame(share(moment))[..., 2]
        limit = self.grip_friction[:, None] * forces.clamp(min=0.0)  # [B, P] N
        size = tangential.norm(dim=-1)
        tangential = tangential * torch.where(size > limit, limit / size.clamp(min=1e-12), torch.ones_like(size))[..., None]
        reach = limit * disc_moment_radius(GEL_CONTACT_RADIUS)
        return tangential, torch.maximum(torch.minimum(torsion, reach), -reach)

    def capture_probe(self) -> dict[str, Any]:
        """The lift probe's reading (``grasp.episode``, ``EpisodeConfig.probe_height``): both pads and their forces
        now, no camera; with the sensor's ``shear`` on, each pad's shear field from ``hand_load``. Returns
        {TACTILE_LEFT/RIGHT: {RGB, DEFORMATION[, SHEAR]}, PAD_FORCES: [B,2] N}."""
        forces = self.pad_forces()
        tangential, torsion = self.hand_load(forces)
        return {keys.PAD_FORCES: forces,
                **self.tactile.capture(forces, self.obj, tangential=tangential, torsion=torsion)}


def depth_textures(depth_m: torch.Tensor) -> dict[str, torch.Tensor]:
    """{DEPTH: [B,H,W,1] int16 mm, exactly ManiSkill's conversion of its ``Position`` texture (z = -depth_m),
    DEPTH_M: [B,H,W] float32 m} of a float depth map in metres."""
    return {keys.DEPTH: -((-depth_m[..., None]) * 1000).to(torch.int16), keys.DEPTH_M: depth_m}



def seed_gymnasium_rng(env: gym.Env, seed: int | list[int] | None) -> None:
    """Seed Gymnasium's ``env.np_random`` from a reset's seed (the first one of a list), as ``gymnasium.Env.reset``
    does: ManiSkill's ``BaseEnv.reset`` never calls it, so ``env.np_random`` stayed unseeded and Gymnasium's env
    checker refuses the env. The task's own randomisation draws from ManiSkill's per-sub-scene episode generators."""
    if seed is not None:
        gym.Env.reset(env, seed=int(np.atleast_1d(seed)[0]))
