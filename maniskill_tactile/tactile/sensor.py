"""SAPIEN glue of the tactile sensor: where the distance maps come from. The physics is in ``model``.

Two interchangeable depth sources give the distance from each undeformed gel surface to the object:

- ``camera`` (default, batched over sub-scenes, the path for GPU rendering): one orthographic SAPIEN camera per
  pad per sub-scene, mounted ``cfg.camera_offset`` behind the gel surface looking out along the pad normal, reading
  the raw float ``Position`` and ``Segmentation`` textures of shader pack ``default`` (ManiSkill's depth is int16
  millimetres, far too coarse for 0.1 mm prints). Pixels of the robot's own links are dropped.
- ``raycast`` (fast on a CPU): rays from the same pixel centres along the same normal are moved into the contacted
  object's frame by the object's and the pad's poses and cast with embree at its mesh (``set_object_meshes``; one
  scene per mesh, built once), only where a vertex lies near the sensing slab and only as far as the slab.

Nothing is rendered until ``capture`` is called, so sensing costs nothing during control steps.
"""

from __future__ import annotations

import itertools
import logging

import numpy as np
import sapien
import torch
import trimesh
from embreex import mesh_construction, rtcore_scene
from mani_skill.render.shaders import PREBUILT_SHADER_CONFIGS, set_shader_pack
from transforms3d.quaternions import mat2quat

from maniskill_tactile import keys
from maniskill_tactile.tactile import model
from maniskill_tactile.tactile.config import TactileSensorConfig

log = logging.getLogger(__name__)

SIDES = (keys.TACTILE_LEFT, keys.TACTILE_RIGHT)
# camera frame (SAPIEN: x forward, y left, z up) in each pad's frame: forward = the pad's outward normal (left -y,
# right +y), up = the pad's +z (towards the fingertip), so image rows run from the fingertip down to the hand.
_CAMERA_ROT = {
    keys.TACTILE_LEFT: np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    keys.TACTILE_RIGHT: np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
}
_SIGN = {keys.TACTILE_LEFT: 1.0, keys.TACTILE_RIGHT: -1.0}  # the gel lies on the sign * y > 0 side of its pad frame
_NEAR = 1e-5
_ids = itertools.count()


def pad_to_image(points: np.ndarray, side: str) -> np.ndarray:
    """Points ``[..., 3]`` in a pad frame -> image frame (x = columns, y = up the image, z = out of the gel)."""
    s = _SIGN[side]
    return np.stack((-s * points[..., 0], points[..., 2], -s * points[..., 1]), axis=-1)


class TactileSensor:
    """Both DIGIT pads of a ``panda_digit`` agent; create it after the agent is loaded (e.g. in ``_load_scene``).

    Args:
        scene: the env's ``ManiSkillScene``.
        agent: the ``PandaDigit`` agent (provides ``pad_links``).
        cfg: sensor parameters; ``cfg.backend`` picks the depth source.
    """

    def __init__(self, scene, agent, cfg: TactileSensorConfig | None = None):
        self.scene = scene
        self.agent = agent
        self.cfg = cfg or TactileSensorConfig()
        self.device = torch.device(scene.device)
        recess = getattr(agent, "GEL_VISUAL_RECESS", None)
        if recess is not None and self.cfg.camera_offset >= recess:
            raise ValueError(
                f"TactileSensorConfig.camera_offset ({self.cfg.camera_offset}) must be < the agent's visual gel "
                f"recess ({recess}) or the camera would see the pad itself"
            )
        self.generator = torch.Generator(device=self.device).manual_seed(self.cfg.seed)
        self._background = model.background(self.cfg, self.device)
        self._robot_ids = self._robot_segment_ids()
        self._meshes: list[trimesh.Trimesh] | None = None
        # ray-cast grid, built once: pixel centres on the camera plane, rays along +z of the image frame
        x, y = (t.numpy() for t in model.pixel_centers(self.cfg, dtype=torch.float64))
        self._grid_x, self._grid_y = x, y
        yy, xx = np.meshgrid(y, x, indexing="ij")
        self._origins = np.stack((xx, yy, np.full_like(xx, -self.cfg.camera_offset)), axis=-1).astype(np.float32)
        self._cameras = {}
        self._camera_group = {}
        if self.cfg.backend == "camera":
            self._mount_cameras()

    # ---------------------------------------------------------------------------------------------- setup
    def _robot_segment_ids(self) -> torch.Tensor:
        """``[B, L]`` per-sub-scene segmentation ids of every robot link (the robot's own links are masked)."""
        ids = [link.per_scene_id for link in self.agent.robot.get_links()]
        return torch.stack([torch.as_tensor(i).reshape(-1) for i in ids], dim=1).to(self.device)

    def _mount_cameras(self):
        cfg = self.cfg
        set_shader_pack(PREBUILT_SHADER_CONFIGS["default"])  # float Position texture
        uid = next(_ids)
        for side, pad in zip(SIDES, self.agent.pad_links, strict=True):
            pose = np.eye(4)
            pose[:3, :3] = _CAMERA_ROT[side]
            pose[1, 3] = _SIGN[side] * cfg.camera_offset
            cam = self.scene.add_camera(
                name=f"{side}_{uid}",
                pose=sapien.Pose(p=pose[:3, 3], q=mat2quat(pose[:3, :3])),
                width=cfg.width,
                height=cfg.height,
                near=_NEAR,
                far=cfg.camera_offset + cfg.depth_range,
                fovy=1.0,  # replaced by the orthographic projection below
                mount=pad,
            )
            # orthographic: a height map has no perspective. SAPIEN 3.0.3's 3-argument form leaves left/right at 0
            # (an infinite projection that renders nothing), so the window is given explicitly; square pixels.
            half_w, half_h = cfg.width * cfg.pixel_size / 2, cfg.height * cfg.pixel_size / 2
            for rc in cam._render_cameras:
                rc.set_orthographic_parameters(_NEAR, cfg.camera_offset + cfg.depth_range, -half_w, half_w, -half_h, half_h)
            self._cameras[side] = cam

    def set_object_meshes(self, meshes: list[trimesh.Trimesh]) -> None:
        """Meshes for the ``raycast`` backend: one per sub-scene, in the object actor's local frame."""
        if len(meshes) != self.scene.num_envs:
            raise ValueError(f"set_object_meshes needs one mesh per sub-scene ({self.scene.num_envs}), got {len(meshes)}")
        self._meshes = [m if isinstance(m, trimesh.Trimesh) else trimesh.Trimesh(**m) for m in meshes]
        # one embree scene per distinct mesh, in the actor's frame, built on first use: the rays are moved into the
        # object's frame instead of the mesh into the pad's (building a scene per capture cost more than casting)
        self._ray_scenes: dict[int, object] = {}
        # longest edge per mesh: a triangle that reaches the sensing slab has every vertex within it of the slab
        self._margins = [float(m.edges_unique_length.max()) if len(m.faces) else 0.0 for m in self._meshes]
        self._corners = [trimesh.bounds.corners(m.bounds if len(m.faces) else np.zeros((2, 3))) for m in self._meshes]

    # --------------------------------------------------------------------------------------- distance maps
    def _camera_distance(self, object_actor) -> dict[str, torch.Tensor]:
        if not self._cameras:
            raise ValueError("this TactileSensor was created with backend='raycast' and has no cameras")
        self.scene.update_render(update_sensors=False, update_human_render_cameras=False)
        out = {}
        for side, cam in self._cameras.items():
            if self.scene.gpu_sim_enabled:
                if side not in self._camera_group:
                    self._camera_group[side] = self.scene.render_system_group.create_camera_group(
                        cam._render_cameras, ["Position", "Segmentation"]
                    )
                group = self._camera_group[side]
                group.take_picture()
                pos = group.get_picture_cuda("Position").torch()
                seg = group.get_picture_cuda("Segmentation").torch()
            else:
                pos_list, seg_list = [], []
                for rc in cam._render_cameras:
                    rc.take_picture()
                    pos_list.append(torch.from_numpy(rc.get_picture("Position")))
                    seg_list.append(torch.from_numpy(rc.get_picture("Segmentation").astype(np.int64)))
                pos, seg = torch.stack(pos_list), torch.stack(seg_list)
            pos, seg = pos.to(self.device), seg[..., 1].to(self.device).long()
            keep = seg != 0  # 0 = nothing within the sensing range
            keep &= ~(seg[..., None] == self._robot_ids[:, None, None, :]).any(-1)
            if object_actor is not None:
                keep &= seg == torch.as_tensor(object_actor.per_scene_id, device=self.device).reshape(-1, 1, 1)
            # Position is in the OpenGL camera frame (looking down -z)
            distance = -pos[..., 2] - self.cfg.camera_offset
            out[side] = torch.where(keep, distance, torch.full_like(distance, torch.inf))
        return out

    def _raycast_distance(self, object_actor, max_distance: dict[str, float]) -> dict[str, torch.Tensor]:
        if object_actor is None or self._meshes is None:
            raise ValueError("the raycast backend needs object_actor in capture() and set_object_meshes() first")
        obj_pose = object_actor.pose.to_transformation_matrix().cpu().numpy()
        out = {}
        for side, pad in zip(SIDES, self.agent.pad_links, strict=True):
            pad_pose = pad.pose.to_transformation_matrix().cpu().numpy()
            to_image = pad_to_image(np.eye(3), side).T  # the pad -> image rotation (pad_to_image is linear)
            maps = []
            for b in range(len(self._meshes)):
                rel = np.linalg.solve(pad_pose[b], obj_pose[b])  # object -> pad frame
                rot, trans = to_image @ rel[:3, :3], to_image @ rel[:3, 3]  # object -> image frame
                maps.append(self._raycast_one(b, rot, trans, max_distance[side]))
            out[side] = torch.from_numpy(np.stack(maps)).to(self.device)
        return out

    def _ray_scene(self, b: int):
        mesh = self._meshes[b]
        scene = self._ray_scenes.get(id(mesh))
        if scene is None:
            scene = rtcore_scene.EmbreeScene()
            mesh_construction.TriangleMesh(
                scene, np.ascontiguousarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.int32)
            )
            self._ray_scenes[id(mesh)] = scene
        return scene

    def _raycast_one(self, b: int, rot: np.ndarray, trans: np.ndarray, max_distance: float) -> np.ndarray:
        """Distance map ``[H, W]`` float32 of sub-scene `b`'s mesh, which ``p_image = rot @ p_object + trans`` puts
        into the image frame (z = distance from the gel); ``inf`` beyond ``max_distance``."""
        cfg = self.cfg
        out = np.full((cfg.height, cfg.width), np.inf, dtype=np.float32)
        if not len(self._meshes[b].faces):
            return out
        # the mesh's bounding box in the image frame: nothing to cast when it does not reach the sensing slab
        box = self._corners[b] @ rot.T + trans
        if box[:, 2].max() < -cfg.camera_offset or box[:, 2].min() > max_distance:
            return out
        # cast only the rays within `margin` (the longest edge) of a vertex near the slab: a triangle hit in it has
        # all its vertices within `margin` of the hit, so one of them is near the slab and inside the image +- margin
        margin = self._margins[b]
        half_w, half_h = cfg.width * cfg.pixel_size / 2, cfg.height * cfg.pixel_size / 2
        verts = self._meshes[b].vertices @ rot.T + trans
        near = (
            (verts[:, 2] >= -cfg.camera_offset - margin) & (verts[:, 2] <= max_distance + margin)
            & (np.abs(verts[:, 0]) <= half_w + margin) & (np.abs(verts[:, 1]) <= half_h + margin)
        )
        if not near.any():
            return out
        lo, hi = verts[near].min(axis=0) - margin, verts[near].max(axis=0) + margin
        x, y = self._grid_x, self._grid_y  # x ascends, y descends
        c0, c1 = np.searchsorted(x, lo[0]), np.searchsorted(x, hi[0], side="right")
        r0, r1 = np.searchsorted(-y, -hi[1]), np.searchsorted(-y, -lo[1], side="right")
        if c1 <= c0 or r1 <= r0:
            return out
        origins = self._origins[r0:r1, c0:c1].reshape(-1, 3).astype(np.float64)
        # image -> object frame: p_object = rot.T @ (p_image - trans); the rays' direction (image +z) likewise
        o = np.ascontiguousarray((origins - trans) @ rot, dtype=np.float32)
        d = np.ascontiguousarray(np.broadcast_to(rot[2].astype(np.float32), o.shape))
        # rays end at the slab: embree skips what lies beyond (its tfar stays there where nothing nearer is hit)
        reach = np.full(len(o), cfg.camera_offset + max_distance + 1e-6, dtype=np.float32)
        tfar = self._ray_scene(b).run(o, d, dists=reach, query="DISTANCE")
        dist = tfar.astype(np.float64) - cfg.camera_offset
        out[r0:r1, c0:c1] = np.where(dist <= max_distance, dist, np.inf).reshape(r1 - r0, c1 - c0)
        return out

    # ------------------------------------------------------------------------------------------- forces
    def imaged_forces(self, object_actor, inset: float = 0.0) -> torch.Tensor | None:
        """``[B, 2]`` float32 N: the normal force ``object_actor`` presses into the *imaged* part of each gel face;
        ``None`` under GPU physics, whose contact reports carry no points.

        The image spans the whole gel face (``panda_digit``'s 26.7 mm pad; TACTO's 30 mm gel left a 1.7 mm strip
        unseen at each end), but the pad's collision box also has side and end faces, and the fingers have bodies:
        a contact there (a screwdriver shaft against the pad's side, a scissors loop under a finger) passes the
        whole-pad 2 N while nothing lies in front of the gel, and the attempt reads "no tactile signal" though the
        sensor imaged exactly what it sees. A contact counts here when its patch reaches the imaged footprint on the
        gel face.
        PhysX reports a face-on-face patch by the corners of the clipped polygon (a box pressed over the whole pad
        gives points at the pad's corners, outside the image), so the test is on the patch's bounding box, with a
        pixel of slack, not on each point; a patch reaches the gel face when a point lies at most
        ``cfg.contact_gap`` behind it (points on the pad's sides and end lie deeper).

        ``inset`` (m) shrinks the footprint by that much on every side: a patch that only wraps the gel's edge onto
        the pad's side or end face does not count. At the edge the rigid contact and the gel disagree: PhysX puts a
        box-corner contact's whole force at the corner point, while the gel, pressed there over a few pixels,
        prints little (a flat screwdriver's handle at a pad's corner: 4 N "imaged", 15 px).
        """
        if self.scene.gpu_sim_enabled:
            return None
        cfg = self.cfg
        half = np.array([cfg.width, cfg.height]) * cfg.pixel_size / 2 + cfg.pixel_size - inset
        frames = []  # pad -> world rotation and origin, per side
        for side, pad in zip(SIDES, self.agent.pad_links, strict=True):
            m = pad._objs[0].entity_pose.to_transformation_matrix()
            frames.append((side, m[:3, :3], m[:3, 3]))
        total = np.zeros((2, 3))
        for i, sign, contact in self.agent.pad_contacts_cpu(object_actor):
            if not contact.points:
                continue
            side, rot, origin = frames[i]
            at = pad_to_image((np.array([p.position for p in contact.points]) - origin) @ rot, side)
            lo, hi = at.min(axis=0), at.max(axis=0)
            if (lo[:2] > half).any() or (hi[:2] < -half).any() or hi[2] < -cfg.contact_gap:
                continue
            impulse = np.sum([p.impulse for p in contact.points], axis=0)
            total[i] += sign * pad_to_image(impulse @ rot, side)
        # the force on a pad points into the gel, i.e. along -z of the image frame
        normal = (-total[:, 2] / self.scene.px.timestep).clip(min=0.0)
        return torch.from_numpy(normal)[None].float().to(self.device)

    # ------------------------------------------------------------------------------------------ capture
    def distance_maps(self, object_actor=None, max_distance: dict[str, float] | None = None) -> dict[str, torch.Tensor]:
        """``{side: [B, H, W] float32}`` metres from each undeformed gel surface to the object (inf = none).

        ``max_distance`` (per side, m; default ``cfg.depth_range``) lets the ray caster skip everything farther away:
        ``capture`` passes the gel model's largest possible approach, beyond which nothing can press the gel.
        """
        if self.cfg.backend == "raycast":
            limits = {side: self.cfg.depth_range for side in SIDES}
            limits.update(max_distance or {})
            return self._raycast_distance(object_actor, limits)
        return self._camera_distance(object_actor)

    def capture(self, forces: torch.Tensor, object_actor=None) -> dict[str, dict[str, torch.Tensor]]:
        """Render both pads now.

        Args:
            forces: ``[B, 2]`` normal force (N) on the (left, right) pad, e.g. ``agent.pad_forces(actor)``.
            object_actor: only this actor may press the gel (required by ``raycast``); ``None`` = anything
                but the robot (camera backend only).

        Returns:
            ``{keys.TACTILE_LEFT: {keys.RGB: [B,H,W,3] uint8, keys.DEFORMATION: [B,H,W] float32 m}, keys.TACTILE_RIGHT: ...}``
        """
        forces = torch.as_tensor(forces, dtype=torch.float32, device=self.device).reshape(-1, 2)
        # nothing farther than the deepest approach the gel model can give the batch's forces can touch the gel
        # (plus the contact gap a touching pad closes, see TactileSensorConfig.contact_gap)
        reach = {
            side: float(model.max_approach(forces[:, i], self.cfg).max()) + self.cfg.contact_gap if len(forces) else 0.0
            for i, side in enumerate(SIDES)
        }
        distances = self.distance_maps(object_actor, reach)
        obs = {}
        for i, side in enumerate(SIDES):
            deformation = model.deformation_from_distance(distances[side].float(), forces[:, i], self.cfg)
            rgb = model.render_rgb(deformation, self.cfg, self.generator, self._background)
            obs[side] = {keys.RGB: rgb, keys.DEFORMATION: deformation}
        return obs
