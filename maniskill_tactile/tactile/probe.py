"""A minimal scene for checking and benchmarking the tactile sensor: ``panda_digit`` plus one box or sphere.

Not a task (no reward, no registration): tests, ``scripts/bench_tactile.py`` and ``scripts/make_fig1.py`` use it
to put an object in a known contact with the gel, either kinematically (``place_against_pad``) or by closing the
gripper on it under physics.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
import trimesh
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.building import actors
from mani_skill.utils.structs.pose import Pose

from maniskill_tactile import keys
from maniskill_tactile.agents.digit_urdf import cache_dir
from maniskill_tactile.agents.panda_digit import PandaDigit  # noqa: F401  (registers panda_digit)
from maniskill_tactile.tactile.config import TactileSensorConfig
from maniskill_tactile.tactile.sensor import TactileSensor

# gripper pointing straight down, fingers along world y, hand high enough that nothing else is near the pads
GRASP_QPOS = np.array([0.0, 0.0, 0.0, -np.pi / 2, 0.0, np.pi / 2, np.pi / 4, 0.04, 0.04])


class TactileProbeEnv(BaseEnv):
    """``panda_digit`` above a floor with one object (``shape`` "box" or "sphere", ``size`` half-extents / radius).

    ``kinematic=True`` makes the object a kinematic actor (placed by ``place_against_pad``), else dynamic.
    """

    SUPPORTED_ROBOTS = ["panda_digit"]

    def __init__(self, *args, shape="box", size=(0.02, 0.02, 0.02), kinematic=True, tactile_cfg=None,
                 robot_uids="panda_digit", **kwargs):
        self.shape, self.size, self.kinematic = shape, size, kinematic
        self.tactile_cfg = tactile_cfg or TactileSensorConfig()
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    @property
    def _default_sensor_configs(self):
        # looks at the pads at GRASP_QPOS (fingertips around (0.105, 0, 0.52) in the world)
        pose = sapien_utils.look_at(eye=[0.26, 0.13, 0.58], target=[0.105, 0.0, 0.515])
        return [CameraConfig(keys.SIDE_CAMERA, pose, 320, 240, np.pi / 3, 0.01, 10, shader_pack="default")]

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=[-0.45, 0, 0]))

    def _load_scene(self, options: dict):
        builder = self.scene.create_actor_builder()
        if self.shape == "box":
            builder.add_box_collision(half_size=self.size)
            builder.add_box_visual(half_size=self.size, material=sapien.render.RenderMaterial(base_color=[0.8, 0.3, 0.2, 1]))
            self.object_mesh = trimesh.creation.box(extents=2 * np.asarray(self.size))
        elif self.shape == "sphere":
            builder.add_sphere_collision(radius=float(self.size))
            self.object_mesh = trimesh.creation.icosphere(subdivisions=5, radius=float(self.size))
            # the visual is the very mesh the ray caster gets, so both depth sources see one surface
            path = cache_dir() / f"probe_sphere_{float(self.size):.6f}.obj"
            if not path.is_file():
                self.object_mesh.export(path)
            builder.add_visual_from_file(str(path), material=sapien.render.RenderMaterial(base_color=[0.2, 0.5, 0.8, 1]))
        else:
            raise ValueError(f"TactileProbeEnv shape must be 'box' or 'sphere', got {self.shape!r}")
        builder.initial_pose = sapien.Pose(p=[0, 0, 0.5])
        self.obj = builder.build_kinematic("object") if self.kinematic else builder.build("object")
        self.ground = actors.build_box(
            self.scene, half_sizes=[0.4, 0.4, 0.01], color=[0.9, 0.9, 0.88, 1], name="floor", body_type="static",
            initial_pose=sapien.Pose(p=[0, 0, -0.01]),
        )
        self.tactile = TactileSensor(self.scene, self.agent, self.tactile_cfg)
        self.tactile.set_object_meshes([self.object_mesh] * self.num_envs)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        # TableSceneBuilder would silently skip an unknown robot uid; reset panda_digit ourselves
        qpos = torch.as_tensor(GRASP_QPOS, dtype=torch.float32).repeat(len(env_idx), 1)
        self.agent.reset(qpos)
        # hold the arm where it is: the joint drives' targets would otherwise stay at 0, and a bare scene.step()
        # moved the pads ~20 mm per step, so contacts came from one pad pose and the pad's frame from another
        self.agent.robot.set_joint_drive_targets(qpos, self.agent.robot.get_active_joints())
        self.agent.robot.set_pose(sapien.Pose(p=[-0.45, 0, 0]))

    def place_against_pad(self, side: int, distance: float, offset=(0.0, 0.0), rotation=None):
        """Put the object so its nearest point lies ``distance`` m in front of pad ``side`` (0 left, 1 right) at
        ``offset`` (pad x, pad z) from the pad centre; box faces are parallel to the gel."""
        pad = self.agent.pad_links[side]
        pad_T = pad.pose.to_transformation_matrix()[0].cpu().numpy()
        normal = -pad_T[:3, 1] if side == 0 else pad_T[:3, 1]
        extent = self.size[1] if self.shape == "box" else float(self.size)
        p = pad_T[:3, 3] + pad_T[:3, 0] * offset[0] + pad_T[:3, 2] * offset[1] + normal * (distance + extent)
        q = [1, 0, 0, 0] if rotation is None else rotation
        # the box's y axis is along the pad normal (the gripper closes along world y at GRASP_QPOS)
        self.obj.set_pose(Pose.create_from_pq(p=torch.tensor(p, dtype=torch.float32), q=torch.tensor(q, dtype=torch.float32)))

    def _get_obs_extra(self, info: dict):
        return {keys.PAD_FORCES: self.agent.pad_forces(self.obj)}

    def evaluate(self):
        return {}

    def compute_dense_reward(self, obs, action, info):
        return torch.zeros(self.num_envs, device=self.device)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)
