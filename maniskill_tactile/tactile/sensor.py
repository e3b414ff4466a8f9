"""SAPIEN glue of the tactile sensor: where the distance maps and pad forces come from. The physics is in ``model``.

A sensor is a set of gel pads (``agents.gel_pads.GelPad``): the agent's ``gel_pads`` by default, or pads on any
robot links from ``TactileSensorConfig.links`` / ``mount_poses``. Every pad is imaged in its gel frame (OpenCV
convention of a camera behind the gel: +z out of the gel, +x along the image columns, +y down the rows).

Two interchangeable depth sources give the distance from each undeformed gel surface to the object:

- ``camera`` (default, batched over sub-scenes, the path for GPU rendering): one orthographic SAPIEN camera per
  pad per sub-scene, mounted ``cfg.camera_offset`` behind the gel surface looking out along the gel normal, reading
  the raw float ``Position`` and ``Segmentation`` textures of shader pack ``default`` (ManiSkill's depth is int16
  millimetres, far too coarse for 0.1 mm prints). Pixels of the robot's own links are dropped.
- ``raycast`` (fast on a CPU): rays from the same pixel centres along the same normal are moved into each imaged
  actor's frame by its and the pad's poses and cast with embree at its mesh (the one ``set_object_meshes`` gave,
  else the actor's collision shapes, built once). Only the rays whose pixel lies under a triangle reaching the
  sensing slab are cast, and in ``capture`` only as far as anything can press the gel (``_pressing_limits``); a
  ray's distance does not depend on which other rays are cast or how far beyond it they look, so the prints are
  those of casting every ray through the whole slab.

``capture(forces, object_actor)`` renders with forces the caller measured; ``capture()`` reads each pad's normal
force itself from PhysX's contacts against every non-robot actor (``pad_forces``) and images the actors in contact.
Nothing is rendered until ``capture`` is called, so sensing costs nothing during control steps.
"""

from __future__ import annotations

import functools
import itertools
import logging
import warnings
from typing import NamedTuple

import numpy as np
import sapien
import torch
import trimesh
from embreex import mesh_construction, rtcore_scene
from mani_skill.render.shaders import PREBUILT_SHADER_CONFIGS, set_shader_pack
from mani_skill.utils.geometry.trimesh_utils import get_component_mesh
from mani_skill.utils.structs.pose import Pose
from transforms3d.quaternions import mat2quat

from maniskill_tactile import keys
from maniskill_tactile.agents.gel_gripper import link_contacts_cpu
from maniskill_tactile.agents.gel_pads import GelPad
from maniskill_tactile.tactile import model, randomize
from maniskill_tactile.tactile.config import TactileSensorConfig

log = logging.getLogger(__name__)

# the SAPIEN camera frame (x forward, y left, z up) in the gel frame: forward = the gel's +z (out), left = -x (the
# columns run to the right), up = -y (the rows run down)
_CAMERA_IN_GEL = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
# the gel frame (OpenCV, y down the rows) -> the model's image frame (x = columns, y = up the image, z = out)
_GEL_TO_IMAGE = np.diag([1.0, -1.0, 1.0])
_NEAR = 1e-5
# m: slack of the ray culling (a ray's hit lies on its triangle up to float32 rounding, ~1e-9 m here)
_PIXEL_TOL = 1e-6
# m: what the ray caster looks beyond the depth that can press the gel (covers float32 rounding, ~1e-9 m there)
_REACH_SLACK = 1e-7
_ids = itertools.count()


def _snap(rot: np.ndarray) -> np.ndarray:
    """A rotation matrix with entries within 1e-12 of -1, 0 or 1 set to them: an axis-aligned mount given by a
    quaternion of sqrt(1/2)s then maps coordinates exactly (a permutation with signs), as a hand-written matrix."""
    near = np.round(rot)
    return np.where(np.abs(rot - near) < 1e-12, near, rot)


def gel_pads_for(agent, cfg: TactileSensorConfig) -> tuple[GelPad, ...]:
    """The pads a sensor images: from ``cfg.links`` / ``mount_poses`` / ``names`` when given (the gel has the
    config's size), else the agent's ``gel_pads``."""
    if cfg.links is None:
        pads = getattr(agent, "gel_pads", None)
        if not pads:
            raise ValueError(
                f"agent {type(agent).__name__} has no gel_pads: give TactileSensorConfig.links (and mount_poses) to "
                "say which robot links carry a gel")
        return tuple(pads)
    poses = cfg.mount_poses or [[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]] * len(cfg.links)
    names = cfg.names or [f"tactile_{link}" for link in cfg.links]
    pads = []
    for name, link, pose in zip(names, cfg.links, poses, strict=True):
        q = np.asarray(pose[3:], dtype=np.float64)
        q = q / np.linalg.norm(q)
        pads.append(GelPad(name, link, tuple(pose[:3]), tuple(float(v) for v in q), cfg.gel_width, cfg.gel_height,
                           cfg.gel_thickness))
    return tuple(pads)


def _world_matrices(structs) -> list[np.ndarray]:
    """``[B, 4, 4]`` float32 world poses of each struct (links, actors; its ``pose``), from one
    ``to_transformation_matrix`` call over all of them (row by row the same numbers as one call each)."""
    raws = [s.pose.raw_pose for s in structs]
    mats = Pose.create(torch.cat(raws)).to_transformation_matrix().cpu().numpy()
    return np.split(mats, np.cumsum([len(r) for r in raws])[:-1])


class _RayMesh(NamedTuple):
    """A mesh as the ray caster uses it: its embree scene, vertices ``[3, V]`` and faces ``[3, F]``, longest edge (m),
    bounding-box corners, and the mesh itself (kept so that its id, the cache key, stays its own)."""

    scene: rtcore_scene.EmbreeScene
    vertices: np.ndarray
    faces: np.ndarray
    margin: float
    corners: np.ndarray
    mesh: trimesh.Trimesh


class _View:
    """A mesh as one pad sees it: ``p_image = rot @ p_mesh + trans``; ``verts`` ``[3, V]`` its vertices in the
    image frame, computed on first use."""

    def __init__(self, mesh: _RayMesh, rot: np.ndarray, trans: np.ndarray):
        self.mesh, self.rot, self.trans = mesh, rot, trans

    @functools.cached_property
    def verts(self) -> np.ndarray:
        return self.rot @ self.mesh.vertices + self.trans[:, None]


class TactileSensor:
    """The gel pads of a robot; create it after the agent is loaded (e.g. in ``_load_scene``).

    Args:
        scene: the env's ``ManiSkillScene``.
        agent: the robot's agent: a gel-padded one (``gel_pads``, e.g. ``panda_digit``), or any agent when
            ``cfg.links`` names the pad links.
        cfg: sensor parameters (shared by every pad); ``cfg.backend`` picks the depth source.

    ``names`` are the pads' keys, in order; ``forces`` and ``capture`` outputs follow it.
    """

    def __init__(self, scene, agent, cfg: TactileSensorConfig | None = None):
        self.scene = scene
        self.agent = agent
        self.cfg = cfg or TactileSensorConfig()
        self.device = torch.device(scene.device)
        self.pads = gel_pads_for(agent, self.cfg)
        self.names = tuple(pad.name for pad in self.pads)
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"gel pad names must be distinct, got {self.names}")
        if len({pad.link for pad in self.pads}) != len(self.pads):
            raise ValueError(f"one gel pad per link, got links {[pad.link for pad in self.pads]}")
        links = agent.robot.links_map
        missing = [pad.link for pad in self.pads if pad.link not in links]
        if missing:
            raise ValueError(f"gel pad link(s) {missing} not in robot {agent.robot.name}; its links: {sorted(links)}")
        self.links = [links[pad.link] for pad in self.pads]
        for pad in self.pads:
            recess = pad.visual_recess if pad.visual_recess is not None else getattr(agent, "GEL_VISUAL_RECESS", None)
            if recess is not None and self.cfg.camera_offset >= recess:
                raise ValueError(
                    f"TactileSensorConfig.camera_offset ({self.cfg.camera_offset}) must be < the agent's visual gel "
                    f"recess ({recess}) or the camera would see the pad itself"
                )
            span = np.array([self.cfg.width, self.cfg.height]) * self.cfg.pixel_size
            if (span > np.array([pad.width, pad.height]) + 1e-6).any():
                warnings.warn(f"the {span[0] * 1e3:.1f} x {span[1] * 1e3:.1f} mm image is larger than pad "
                              f"{pad.name}'s {pad.width * 1e3:.1f} x {pad.height * 1e3:.1f} mm gel", stacklevel=2)
        # per pad: gel -> link rotation, gel origin in the link, link -> image rotation, outward normal in the link
        self._gel_rot = [_snap(pad.rotation()) for pad in self.pads]
        self._mount_p = [np.asarray(pad.mount_p, dtype=np.float64) for pad in self.pads]
        self._to_image = [_GEL_TO_IMAGE @ rot.T for rot in self._gel_rot]
        self._normal = [rot[:, 2].copy() for rot in self._gel_rot]
        self.generator = torch.Generator(device=self.device).manual_seed(self.cfg.seed)
        if self.cfg.background is not None:
            self._background = model.load_background(self.cfg.background, self.cfg, self.device)
        else:
            self._background = model.background(self.cfg, self.device)
        self._robot_ids = self._robot_segment_ids()
        self._meshes: list[trimesh.Trimesh] | None = None
        self._ray_meshes: dict[int, _RayMesh] = {}
        self._target_meshes: dict[tuple[str, int], trimesh.Trimesh] = {}
        self._targets = None
        self._gpu_query = None
        self._looks = None  # per-sub-scene randomised looks (randomize.Look), when cfg.randomization.enabled
        if self.cfg.randomization.enabled:
            self.reset_episode(torch.arange(scene.num_envs), None)
        # ray-cast grid, built once: pixel centres on the camera plane, rays along +z of the image frame
        x, y = (t.numpy() for t in model.pixel_centers(self.cfg, dtype=torch.float64))
        self._grid_x, self._grid_y = x, y
        yy, xx = np.meshgrid(y, x, indexing="ij")
        origins = np.stack((xx, yy, np.full_like(xx, -self.cfg.camera_offset)), axis=-1).astype(np.float32)
        self._origins64 = origins.reshape(-1, 3).astype(np.float64)  # the float32 origins, as cast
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
        for i, (pad, link) in enumerate(zip(self.pads, self.links, strict=True)):
            rot = self._gel_rot[i] @ _CAMERA_IN_GEL
            pos = self._mount_p[i] - cfg.camera_offset * self._normal[i]  # behind the gel's outer face
            cam = self.scene.add_camera(
                name=f"{pad.name}_{uid}",
                pose=sapien.Pose(p=pos, q=mat2quat(rot)),
                width=cfg.width,
                height=cfg.height,
                near=_NEAR,
                far=cfg.camera_offset + cfg.depth_range,
                fovy=1.0,  # replaced by the orthographic projection below
                mount=link,
            )
            # orthographic: a height map has no perspective. SAPIEN 3.0.3's 3-argument form leaves left/right at 0
            # (an infinite projection that renders nothing), so the window is given explicitly; square pixels.
            half_w, half_h = cfg.width * cfg.pixel_size / 2, cfg.height * cfg.pixel_size / 2
            for rc in cam._render_cameras:
                rc.set_orthographic_parameters(_NEAR, cfg.camera_offset + cfg.depth_range, -half_w, half_w, -half_h, half_h)
            self._cameras[pad.name] = cam

    def set_object_meshes(self, meshes: list[trimesh.Trimesh]) -> None:
        """Meshes for the ``raycast`` backend's ``object_actor``: one per sub-scene, in the actor's local frame
        (without them the actor's collision shapes are cast at, as for every other actor)."""
        if len(meshes) != self.scene.num_envs:
            raise ValueError(f"set_object_meshes needs one mesh per sub-scene ({self.scene.num_envs}), got {len(meshes)}")
        self._meshes = [m if isinstance(m, trimesh.Trimesh) else trimesh.Trimesh(**m) for m in meshes]

    # --------------------------------------------------------------------------------------- the other actors
    def _scene_targets(self) -> list[tuple]:
        """Every non-robot rigid body, once: ``(actor or link, index among its bodies, sub-scene, component)``;
        built on first use (after the scene is loaded) and kept."""
        if self._targets is None:
            robot = self.agent.robot
            structs = list(self.scene.actors.values())
            for art in self.scene.articulations.values():
                if art is not robot and art.name != robot.name:
                    structs.extend(art.get_links())
            seen, targets = set(), []
            for struct in structs:
                for j, body in enumerate(struct._bodies):
                    if id(body) not in seen:
                        seen.add(id(body))
                        targets.append((struct, j, int(struct._scene_idxs[j]), body))
            self._targets = targets
        return self._targets

    def _read_contacts(self, object_actor=None, with_tangential: bool = False):
        """``([B, P] float32 N, touching)``: each pad's normal force from every non-robot actor (only
        ``object_actor`` when given), and ``touching[b][i]``, the targets (indices into ``_scene_targets``) in
        contact with pad ``i`` in sub-scene ``b``. ``with_tangential``: a third entry, ``[B, P, 2]`` float32 N, the
        in-plane part of the same contacts' force on each pad in its gel frame (x along the columns, y down the
        rows), from the same summed force vector as the normal force."""
        targets = self._scene_targets()
        if object_actor is not None:
            mine = {id(body) for body in object_actor._bodies}
            allowed = {k for k, t in enumerate(targets) if id(t[3]) in mine}
        else:
            allowed = None
        n_env, n_pad = self.scene.num_envs, len(self.pads)
        if self.scene.gpu_sim_enabled:
            force, pairs = self._gpu_pair_forces()
            keep = torch.ones(len(pairs), dtype=torch.bool) if allowed is None else torch.tensor(
                [k in allowed for _, _, k in pairs], dtype=torch.bool)
            keep = keep.to(force.device)
            total = torch.zeros(n_env, n_pad, 3, device=force.device, dtype=force.dtype)
            env = torch.tensor([e for e, _, _ in pairs], device=force.device)
            pad = torch.tensor([i for _, i, _ in pairs], device=force.device)
            total.index_put_((env[keep], pad[keep]), force[keep], accumulate=True)
            touching = [[[] for _ in range(n_pad)] for _ in range(n_env)]
            hit = (force.norm(dim=1) > 0) & keep
            for k in hit.nonzero().flatten().tolist():
                e, i, t = pairs[k]
                touching[e][i].append(t)
            normals = torch.stack([
                link.pose.to_transformation_matrix()[..., :3, :3].float() @ torch.as_tensor(
                    n, dtype=torch.float32, device=force.device)
                for link, n in zip(self.links, self._normal, strict=True)], dim=1)  # [B, P, 3]
            total = total.float()
        else:
            total, touching, normals = self._cpu_pad_forces(targets, allowed)
            total, normals = torch.from_numpy(total)[None], torch.from_numpy(normals)[None]
        # the force on a pad points into it, i.e. against its outward normal
        normal = -(total * normals).sum(dim=-1)
        normal = normal.clamp(min=0.0).to(torch.float32).to(self.device)
        if with_tangential:
            return normal, touching, self._in_gel_plane(total)
        return normal, touching

    def _in_gel_plane(self, total: torch.Tensor) -> torch.Tensor:
        """``[B, P, 2]`` float32: world force vectors ``[B, P, 3]`` on the pads in each pad's gel frame, x and y."""
        return self.in_gel_frame(total)[..., :2]

    def in_gel_frame(self, total: torch.Tensor) -> torch.Tensor:
        """``[B, P, 3]`` float32: world vectors ``[B, P, 3]`` (a force or a moment on each pad) in each pad's gel
        frame: x along the image columns, y down the rows, z the gel's outward normal (towards the object)."""
        if self.scene.gpu_sim_enabled:
            rots = torch.stack([link.pose.to_transformation_matrix()[..., :3, :3] for link in self.links], dim=1)
        else:
            rots = torch.from_numpy(np.stack([link._objs[0].entity_pose.to_transformation_matrix()[:3, :3]
                                              for link in self.links]))[None]
        rots = rots.to(device=total.device, dtype=torch.float64)  # [B, P, 3, 3] link -> world
        gel = torch.from_numpy(np.stack(self._gel_rot)).to(device=total.device, dtype=torch.float64)  # gel -> link
        world_to_gel = gel.transpose(-1, -2)[None] @ rots.transpose(-1, -2)  # [B, P, 3, 3]
        f = (world_to_gel @ total.to(torch.float64)[..., None])[..., 0]
        return f.to(torch.float32).to(self.device)

    def pad_tangential_forces(self, object_actor=None) -> torch.Tensor:
        """``[B, P, 2]`` float32 N: the in-plane (shear) force every non-robot actor (only ``object_actor`` when
        given) applies to each pad, in its gel frame (x along the image columns, y down the rows); the contacts
        ``pad_forces`` sums. CPU physics from the contact impulses, GPU physics from the pairwise contact forces.

        Neither carries friction: PhysX reports each contact point's impulse along its normal only (measured: the
        off-normal part is < 1e-8 of it; a box squeezed at 23 N and holding its weight reads exactly 0 here), and
        SAPIEN's GPU pair query sums the same impulses. What this returns is the in-plane part of tilted or curved
        contacts' normals, not the shear a real gel feels; it is a lower bound of the tangential load."""
        return self._read_contacts(object_actor, with_tangential=True)[2]

    def _cpu_pad_forces(self, targets, allowed):
        """CPU physics (one sub-scene): one pass over ``px.get_contacts()``; ``([P, 3] force on each pad (N),
        touching, [P, 3] world outward normals)``."""
        pad_of = {link._bodies[0].entity: i for i, link in enumerate(self.links)}
        robot = {body.entity for link in self.agent.robot.get_links() for body in link._bodies}
        target_of = {t[3].entity: k for k, t in enumerate(targets)}
        total = np.zeros((len(self.pads), 3))
        touching = [set() for _ in self.pads]
        for contact in self.scene.px.get_contacts():
            e0, e1 = contact.bodies[0].entity, contact.bodies[1].entity
            if e0 in pad_of and e1 not in robot:
                i, other, sign = pad_of[e0], e1, 1.0  # the impulse is the one applied on bodies[0]
            elif e1 in pad_of and e0 not in robot:
                i, other, sign = pad_of[e1], e0, -1.0
            else:
                continue
            k = target_of.get(other)
            if allowed is not None and k not in allowed:
                continue
            impulse = sign * np.sum([p.impulse for p in contact.points], axis=0) if contact.points else np.zeros(3)
            total[i] += impulse
            if k is not None and np.any(impulse != 0):
                touching[i].add(k)
        normals = np.array([link._objs[0].entity_pose.to_transformation_matrix()[:3, :3] @ n
                            for link, n in zip(self.links, self._normal, strict=True)])
        return total / self.scene.px.timestep, [[sorted(t) for t in touching]], normals

    def _gpu_pair_forces(self):
        """GPU physics: ``([K, 3] force (N) on the pad of each (sub-scene, pad, target) pair, pairs)`` from
        one PhysX contact-pair query over every pad and non-robot body of the same sub-scene, built once."""
        if self._gpu_query is None:
            targets = self._scene_targets()
            pairs, bodies = [], []
            for i, link in enumerate(self.links):
                pad_body = {int(e): body for e, body in zip(link._scene_idxs.tolist(), link._bodies, strict=True)}
                for k, (_, _, env, body) in enumerate(targets):
                    if env in pad_body:
                        pairs.append((env, i, k))
                        bodies.append((pad_body[env], body))
            self._gpu_query = (self.scene.px.gpu_create_contact_pair_impulse_query(bodies), pairs)
        query, pairs = self._gpu_query
        self.scene.px.gpu_query_contact_pair_impulses(query)
        force = query.cuda_impulses.torch().clone() / self.scene.px.timestep  # impulse on the pad, [K, 3]
        return force, pairs

    def pad_forces(self, object_actor=None) -> torch.Tensor:
        """``[B, P]`` float32 N: the normal force every non-robot actor (only ``object_actor`` when given) presses
        into each pad's link, 0 when pulling away; what ``capture()`` uses when given no forces."""
        return self._read_contacts(object_actor)[0]

    # --------------------------------------------------------------------------------------- distance maps
    def _camera_distance(self, object_actor) -> dict[str, torch.Tensor]:
        if not self._cameras:
            raise ValueError("this TactileSensor was created with backend='raycast' and has no cameras")
        self.scene.update_render(update_sensors=False, update_human_render_cameras=False)
        out = {}
        for name, cam in self._cameras.items():
            if self.scene.gpu_sim_enabled:
                if name not in self._camera_group:
                    self._camera_group[name] = self.scene.render_system_group.create_camera_group(
                        cam._render_cameras, ["Position", "Segmentation"]
                    )
                group = self._camera_group[name]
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
            out[name] = torch.where(keep, distance, torch.full_like(distance, torch.inf))
        return out

    def _views(self, object_actor=None, touching=None) -> list[list[list[tuple]]]:
        """``views[i][b]``: every actor pad ``i`` images in sub-scene ``b`` as a ``_View`` of its mesh:
        ``object_actor`` (its ``set_object_meshes`` meshes, else its collision
        shapes) when given, else the actors in ``touching[b][i]`` (``_read_contacts``)."""
        n_env = self.scene.num_envs
        views = [[[] for _ in range(n_env)] for _ in self.pads]
        targets = self._scene_targets()
        if object_actor is not None:
            if self._meshes is not None:
                meshes = self._meshes
            else:
                by_body = {id(t[3]): t for t in targets}
                meshes = [self._target_mesh(by_body[id(body)]) for body in object_actor._bodies]
            seen = [(i, b, object_actor, b, mesh) for i in range(len(self.pads)) for b, mesh in enumerate(meshes)]
        else:
            seen = [(i, targets[k][2], targets[k][0], targets[k][1], self._target_mesh(targets[k]))
                    for row in touching for i, ks in enumerate(row) for k in ks]
        if not seen:
            return views
        # every pose once, in one conversion; every object-in-pad pose in one solve
        structs = list({id(s): s for _, _, s, _, _ in seen}.values())
        mats = _world_matrices(self.links + structs)
        pads, poses = mats[: len(self.links)], dict(zip(map(id, structs), mats[len(self.links):], strict=True))
        rel = np.linalg.solve(np.stack([pads[i][env] for i, env, _, _, _ in seen]),
                              np.stack([poses[id(s)][j] for _, _, s, j, _ in seen]))  # object -> link frames
        for (i, env, _, _, mesh), r in zip(seen, rel, strict=True):
            to_image = self._to_image[i]
            views[i][env].append(_View(self._ray_mesh(mesh), to_image @ r[:3, :3],
                                       to_image @ (r[:3, 3] - self._mount_p[i])))
        return views

    def _raycast_maps(self, views, limits) -> dict[str, torch.Tensor]:
        """``{pad name: [B, H, W] float32}``: the nearest of each pad's ``views`` (``_views``) per pixel, ray-cast
        as far as ``limits[i][b]`` (m)."""
        cfg = self.cfg
        out = {}
        for i, pad in enumerate(self.pads):
            maps = np.full((self.scene.num_envs, cfg.height, cfg.width), np.inf, dtype=np.float32)
            for b, seen in enumerate(views[i]):
                for view in seen:
                    self._raycast_one(view, limits[i][b], maps[b])
            out[pad.name] = torch.from_numpy(maps).to(self.device)
        return out

    def _pressing_limits(self, views, approach: np.ndarray) -> list[list[float]]:
        """``limits[i][b]`` (m): how far the ray caster must look for ``deformation_from_distance`` to give the
        same print as from the whole slab, with ``approach[b, i]`` the gel model's largest approach
        (``model.max_approach``).

        The model re-zeroes a map at its nearest point ``n`` when ``n <= contact_gap`` and then presses the gel
        with an approach of at most ``approach``, so only pixels nearer than ``approach + n`` (re-zeroed) or
        ``approach`` (not) take part; everything farther adds exactly nothing, to the solve or the print. ``n`` is
        at most the distance ``d0`` of any single ray, so a probe (``_probe_distance``) bounds it: with
        ``d0 <= contact_gap`` the rays go to ``approach + max(d0, 0)`` (+ 0.1 um for float32 rounding), else as far
        as ``approach + contact_gap``."""
        gap = self.cfg.contact_gap
        limits = []
        for i, per_env in enumerate(views):
            row = []
            for b, seen in enumerate(per_env):
                full = float(approach[b, i]) + gap
                d0 = min((self._probe_distance(view, full) for view in seen), default=np.inf)
                row.append(min(full, float(approach[b, i]) + max(d0, 0.0) + _REACH_SLACK) if d0 <= gap - _REACH_SLACK
                           else full)
            limits.append(row)
        return limits

    def _probe_distance(self, view: _View, max_distance: float) -> float:
        """The distance (m, ``inf`` = none within ``max_distance``) of the nearest of two pixel rays aimed where the
        mesh comes nearest the gel: under its nearest vertex over the image, and the image pixel nearest its nearest
        vertex within one edge of the image (for a face larger than the image); vertices behind the rays' origins or
        beyond ``max_distance`` plus an edge are not looked at (a triangle hit within it has none beyond)."""
        cfg, rm = self.cfg, view.mesh
        if not rm.faces.shape[1]:
            return np.inf
        x, y, z = view.verts
        half_w, half_h = cfg.width * cfg.pixel_size / 2, cfg.height * cfg.pixel_size / 2
        near = np.flatnonzero((z >= -cfg.camera_offset) & (z <= max_distance + rm.margin))
        x, y, z = x[near], y[near], z[near]
        pixels = []
        for reach in (0.0, rm.margin):
            over = (np.abs(x) <= half_w + reach) & (np.abs(y) <= half_h + reach)
            if over.any():
                k = np.flatnonzero(over)[np.argmin(z[over])]
                col = int(np.clip(np.floor((x[k] - self._grid_x[0]) / cfg.pixel_size + 0.5), 0, cfg.width - 1))
                row = int(np.clip(np.floor((self._grid_y[0] - y[k]) / cfg.pixel_size + 0.5), 0, cfg.height - 1))
                pixels.append(row * cfg.width + col)
        if not pixels:
            return np.inf
        return float(self._cast(view, np.array(pixels, dtype=np.int64), max_distance).min())

    def _target_mesh(self, target) -> trimesh.Trimesh:
        """The collision shapes of one body, in its frame (cached by struct name and body)."""
        struct, j, _, body = target
        key = (struct.name, j)
        mesh = self._target_meshes.get(key)
        if mesh is None:
            mesh = get_component_mesh(body, to_world_frame=False) or trimesh.Trimesh()
            self._target_meshes[key] = mesh
        return mesh

    def _ray_mesh(self, mesh: trimesh.Trimesh) -> _RayMesh:
        """The embree scene and plain arrays of a mesh, built on first use: the rays are moved into the mesh's frame
        instead of the mesh into the pad's (building a scene per capture cost more than casting)."""
        entry = self._ray_meshes.get(id(mesh))
        if entry is None:
            vertices = np.array(mesh.vertices, dtype=np.float64).reshape(-1, 3)
            faces = np.array(mesh.faces, dtype=np.int64).reshape(-1, 3)
            scene = rtcore_scene.EmbreeScene()
            if len(faces):
                mesh_construction.TriangleMesh(scene, vertices.astype(np.float32), faces.astype(np.int32))
            # stored [3, V] and [3, F]: the culling reads one coordinate / corner of every vertex / face at a time
            vertices, faces = np.ascontiguousarray(vertices.T), np.ascontiguousarray(faces.T)
            margin = float(mesh.edges_unique_length.max()) if faces.shape[1] else 0.0
            corners = trimesh.bounds.corners(mesh.bounds if faces.shape[1] else np.zeros((2, 3)))
            entry = _RayMesh(scene, vertices, faces, margin, corners, mesh)
            self._ray_meshes[id(mesh)] = entry
        return entry

    def _pixels_under(self, rm: _RayMesh, verts: np.ndarray, lo: float, hi: float) -> np.ndarray:
        """Flat indices of the pixels whose ray can meet a triangle of the mesh (vertices ``verts`` ``[3, V]`` in the
        image frame) between image depths ``lo`` and ``hi``: those whose centre lies in the x-y bounding box
        (+ 1 um) of a triangle that reaches that depth range. A hit lies on its triangle, so no other ray can hit
        there."""
        cfg = self.cfg
        half_w, half_h = cfg.width * cfg.pixel_size / 2, cfg.height * cfg.pixel_size / 2
        margin = rm.margin
        # a triangle in the range and over the image has every vertex within its longest edge of the range and image
        x, y, z = verts
        near = (z >= lo - margin) & (z <= hi + margin) & (np.abs(x) <= half_w + margin) & (np.abs(y) <= half_h + margin)
        a, b, c = rm.faces[:, near[rm.faces[0]]]
        za, zb, zc = z[a], z[b], z[c]
        reach = (np.minimum(np.minimum(za, zb), zc) <= hi) & (np.maximum(np.maximum(za, zb), zc) >= lo)
        a, b, c = a[reach], b[reach], c[reach]
        if not len(a):
            return np.zeros(0, dtype=np.int64)
        (xa, ya), (xb, yb), (xc, yc) = (x[a], y[a]), (x[b], y[b]), (x[c], y[c])
        x_lo, x_hi = np.minimum(np.minimum(xa, xb), xc), np.maximum(np.maximum(xa, xb), xc)
        y_lo, y_hi = np.minimum(np.minimum(ya, yb), yc), np.maximum(np.maximum(ya, yb), yc)
        p, tol = cfg.pixel_size, _PIXEL_TOL
        x0, y0 = self._grid_x[0], self._grid_y[0]  # x ascends along the columns, y descends down the rows
        c0 = np.clip(np.ceil((x_lo - tol - x0) / p), 0, cfg.width).astype(np.int64)
        c1 = np.clip(np.floor((x_hi + tol - x0) / p) + 1, 0, cfg.width).astype(np.int64)
        r0 = np.clip(np.ceil((y0 - y_hi - tol) / p), 0, cfg.height).astype(np.int64)
        r1 = np.clip(np.floor((y0 - y_lo + tol) / p) + 1, 0, cfg.height).astype(np.int64)
        ok = (c1 > c0) & (r1 > r0)
        c0, c1, r0, r1 = c0[ok], c1[ok], r0[ok], r1[ok]
        # the union of the boxes [r0, r1) x [c0, c1): +1 / -1 at their corners, summed along both axes
        w1, size = cfg.width + 1, (cfg.height + 1) * (cfg.width + 1)
        up = np.bincount(np.concatenate((r0 * w1 + c0, r1 * w1 + c1)), minlength=size)
        down = np.bincount(np.concatenate((r0 * w1 + c1, r1 * w1 + c0)), minlength=size)
        cover = (up - down).reshape(cfg.height + 1, w1).cumsum(axis=1).cumsum(axis=0)[: cfg.height, : cfg.width]
        return np.flatnonzero(cover > 0)

    def _cast(self, view: _View, pixels: np.ndarray, max_distance: float) -> np.ndarray:
        """Distances (float64 m, ``inf`` beyond ``max_distance``) of the rays through flat pixel indices
        ``pixels`` to the viewed mesh."""
        cfg, rot, trans = self.cfg, view.rot, view.trans
        # image -> object frame: p_object = rot.T @ (p_image - trans); the rays' direction (image +z) likewise
        o = np.ascontiguousarray((self._origins64[pixels] - trans) @ rot, dtype=np.float32)
        d = np.ascontiguousarray(np.broadcast_to(rot[2].astype(np.float32), o.shape))
        # rays end at the slab: embree skips what lies beyond (its tfar stays there where nothing nearer is hit)
        reach = np.full(len(o), cfg.camera_offset + max_distance + 1e-6, dtype=np.float32)
        tfar = view.mesh.scene.run(o, d, dists=reach, query="DISTANCE")
        dist = tfar.astype(np.float64) - cfg.camera_offset
        return np.where(dist <= max_distance, dist, np.inf)

    def _raycast_one(self, view: _View, max_distance: float, out: np.ndarray) -> None:
        """Lower the distance map ``out`` ``[H, W]`` float32 (m from the gel, ``inf`` = nothing) to the viewed mesh's
        distances up to ``max_distance``. Only the rays that can hit are cast (``_pixels_under``; embree casts each
        ray alone, so the others give the same distances whatever else is cast)."""
        cfg, rm = self.cfg, view.mesh
        if not rm.faces.shape[1]:
            return
        # the mesh's bounding box in the image frame: nothing to cast when it does not reach the sensing slab
        box = rm.corners @ view.rot.T + view.trans
        if box[:, 2].max() < -cfg.camera_offset or box[:, 2].min() > max_distance:
            return
        pixels = self._pixels_under(rm, view.verts, -cfg.camera_offset - _PIXEL_TOL, max_distance + _PIXEL_TOL)
        if len(pixels):
            flat = out.reshape(-1)
            flat[pixels] = np.minimum(flat[pixels], self._cast(view, pixels, max_distance))

    # ------------------------------------------------------------------------------------------- forces
    def imaged_forces(self, object_actor, inset: float = 0.0) -> torch.Tensor | None:
        """``[B, P]`` float32 N: the normal force ``object_actor`` presses into the *imaged* part of each gel face;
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
        frames = []  # link -> world rotation and origin, per pad
        for link in self.links:
            m = link._objs[0].entity_pose.to_transformation_matrix()
            frames.append((m[:3, :3], m[:3, 3]))
        total = np.zeros((len(self.pads), 3))
        for i, sign, contact in link_contacts_cpu(self.scene, self.links, object_actor):
            if not contact.points:
                continue
            rot, origin = frames[i]
            to_image, mount = self._to_image[i], self._mount_p[i]
            at = ((np.array([p.position for p in contact.points]) - origin) @ rot - mount) @ to_image.T
            lo, hi = at.min(axis=0), at.max(axis=0)
            if (lo[:2] > half).any() or (hi[:2] < -half).any() or hi[2] < -cfg.contact_gap:
                continue
            impulse = np.sum([p.impulse for p in contact.points], axis=0)
            total[i] += sign * ((impulse @ rot) @ to_image.T)
        # the force on a pad points into the gel, i.e. along -z of the image frame
        normal = (-total[:, 2] / self.scene.px.timestep).clip(min=0.0)
        return torch.from_numpy(normal)[None].float().to(self.device)

    # ------------------------------------------------------------------------------------------ capture
    def distance_maps(self, object_actor=None, max_distance: dict[str, float] | None = None,
                      touching=None) -> dict[str, torch.Tensor]:
        """``{pad name: [B, H, W] float32}`` metres from each undeformed gel surface to the object (inf = none).

        ``max_distance`` (per pad, m; default ``cfg.depth_range``) lets the ray caster skip everything farther away:
        ``capture`` passes the gel model's largest possible approach, beyond which nothing can press the gel.
        The ray caster images ``object_actor`` when given, else the actors in ``touching`` (``_read_contacts``;
        read now when not given); the camera sees everything but the robot, or only ``object_actor``.
        """
        if self.cfg.backend == "raycast":
            limit = {name: self.cfg.depth_range for name in self.names}
            limit.update(max_distance or {})
            if object_actor is None and touching is None:
                touching = self._read_contacts()[1]
            views = self._views(object_actor, touching)
            return self._raycast_maps(views, [[limit[name]] * self.scene.num_envs for name in self.names])
        return self._camera_distance(object_actor)

    def capture(self, forces: torch.Tensor | None = None, object_actor=None,
                tangential: torch.Tensor | None = None,
                torsion: torch.Tensor | None = None) -> dict[str, dict[str, torch.Tensor]]:
        """Render every pad now.

        Args:
            forces: ``[B, P]`` normal force (N) on each pad (in ``names`` order), e.g. ``agent.pad_forces(actor)``;
                ``None``: read from PhysX's contacts against every non-robot actor (``pad_forces``), and the ray
                caster images the actors in contact.
            object_actor: only this actor may press the gel (and, with ``forces=None``, only its force counts);
                ``None`` = anything but the robot.
            tangential: with ``cfg.shear``, ``[B, P, 2]`` in-plane force (N) on each pad in its gel frame (x along
                the columns, y down the rows) for the shear field; ``None``: ``pad_tangential_forces``, which sees
                only the in-plane part of the contact normals (PhysX reports no friction impulses, see
                ``docs/tactile.md``), so a caller with a friction estimate should pass it here.
            torsion: with ``cfg.shear``, ``[B, P]`` moment (N m) the object applies to each pad about its gel's
                outward normal, added to the shear field as a swirl (``model.shear_field``); ``None``: none (PhysX
                reports no friction, so nothing here measures it; ``grasp.episode.hand_load`` estimates it).

        Returns:
            ``{pad name: {keys.RGB: [B,H,W,3] uint8, keys.DEFORMATION: [B,H,W] float32 m}}``, e.g.
            ``keys.TACTILE_LEFT`` / ``keys.TACTILE_RIGHT`` for ``panda_digit``; with ``cfg.shear`` also
            ``keys.SHEAR: [B,H,W,2] float32 m`` (``model.shear_field``), the tangential force read from PhysX's
            contacts against ``object_actor`` (every non-robot actor when ``None``) even when ``forces`` is
            given, unless ``tangential`` is.
        """
        touching = None
        if forces is None:
            if self.cfg.shear and tangential is None:
                forces, touching, tangential = self._read_contacts(object_actor, with_tangential=True)
            else:
                forces, touching = self._read_contacts(object_actor)
        elif self.cfg.shear and tangential is None:
            tangential = self.pad_tangential_forces(object_actor)
        if self.cfg.shear and tangential is not None:
            tangential = torch.as_tensor(tangential, dtype=torch.float32, device=self.device).reshape(
                -1, len(self.pads), 2)
        else:
            tangential = None
        twist = None if tangential is None or torsion is None else torch.as_tensor(
            torsion, dtype=torch.float32, device=self.device).reshape(-1, len(self.pads))
        forces = torch.as_tensor(forces, dtype=torch.float32, device=self.device).reshape(-1, len(self.pads))
        if self.cfg.backend == "raycast":
            if object_actor is None and touching is None:
                touching = self._read_contacts()[1]
            views = self._views(object_actor, touching)
            # nothing beyond the deepest approach the gel model can give each pad's force presses the gel (plus the
            # contact gap a touching pad closes, see TactileSensorConfig.contact_gap; _pressing_limits)
            approach = torch.stack([model.max_approach(forces[:, i], self.cfg) for i in range(len(self.pads))], dim=1)
            distances = self._raycast_maps(views, self._pressing_limits(views, approach.double().cpu().numpy()))
        else:
            distances = self._camera_distance(object_actor)
        # all pads in one call of the model, each pad's sub-scenes solved and their noise drawn as one call per pad
        n_pad, n = len(self.pads), forces.shape[0]
        stacked = model.deformation_from_distance(torch.cat([distances[name].float() for name in self.names]),
                                                  forces.T.reshape(-1), self.cfg, groups=n_pad)
        deformations = [stacked[i * n : (i + 1) * n].clone() for i in range(n_pad)]
        rgbs = self._render_rgb(stacked, n_pad)
        obs = {}
        for i, name in enumerate(self.names):
            obs[name] = {keys.RGB: rgbs[i], keys.DEFORMATION: deformations[i]}
            if tangential is not None:
                obs[name][keys.SHEAR] = model.shear_field(deformations[i], tangential[:, i], self.cfg,
                                                          None if twist is None else twist[:, i])
        return obs

    def _render_rgb(self, deformation: torch.Tensor, n_pad: int) -> list[torch.Tensor]:
        """Each pad's ``[B, H, W, 3]`` uint8 image of the pads' deformations ``[P * B, H, W]`` (pad after pad):
        one ``model.render_rgb`` call for all (the noise drawn pad after pad, as one call per pad would)."""
        n = deformation.shape[0] // n_pad
        if self._looks is None:
            rgb = model.render_rgb(deformation, self.cfg, self.generator, self._background, noise_draws=n_pad)
            return [rgb[i * n : (i + 1) * n].clone() for i in range(n_pad)]
        # randomised looks: each sub-scene with its own lights, gain, noise, background and noise generator
        return [torch.cat([
            model.render_rgb(deformation[i * n + b : i * n + b + 1], look.cfg, look.generator, look.background)
            for b, look in enumerate(self._looks)
        ]) for i in range(n_pad)]

    # ------------------------------------------------------------------------------------------- episodes
    def reset_episode(self, env_idx, seeds=None) -> None:
        """Start an episode in sub-scenes ``env_idx``: with ``seeds`` (their episode seeds) the noise restarts from
        them, so a seed reproduces the images; with ``cfg.randomization.enabled`` each sub-scene draws a new look
        (lights, gain, noise, background) from its own generator, reseeded from its seed when given."""
        env_idx = [int(e) for e in torch.as_tensor(env_idx).reshape(-1).tolist()]
        if seeds is not None:
            seeds = [int(s) for s in np.atleast_1d(np.asarray(seeds)).reshape(-1)]
            if len(seeds) != len(env_idx):
                raise ValueError(f"reset_episode: {len(seeds)} seeds for {len(env_idx)} sub-scenes")
            if len(env_idx) == self.scene.num_envs:
                # the formula TactileGraspStability-v1 has always used, so its images stay as they were
                self.generator.manual_seed(int(np.random.SeedSequence([int(self.cfg.seed)] + seeds).generate_state(1)[0]))
        if not self.cfg.randomization.enabled:
            return
        if self._looks is None:
            self._looks = [randomize.LookDrawer(self.cfg, self.device, b) for b in range(self.scene.num_envs)]
        for n, b in enumerate(env_idx):
            self._looks[b].draw(None if seeds is None else seeds[n], self._background_source())

    def _background_source(self):
        """The configured background frame when it comes from a file (else each look draws its procedural one)."""
        return self._background if self.cfg.background is not None else None
