"""Scene glue for the grasp task: objects per sub-scene, the tactile sensor, pad forces.

Objects come from `maniskill_tactile.objects` (catalog ids). Ids of the form ``box:LxWxH@M`` / ``cylinder:DxH@M``
(millimetres, kilograms; sizes times the scale, mass as given) build primitives here, for tests and calibration:
a box of known size, mass and yaw is the analytic reference a grasp controller can be checked against.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass

import numpy as np
import sapien
import sapien.physx as physx
import torch
import trimesh
from embreex import mesh_construction, rtcore_scene
from mani_skill.utils.structs.actor import Actor

from maniskill_tactile import keys
from maniskill_tactile.objects import builder
from maniskill_tactile.objects.catalog import get_spec
from maniskill_tactile.tactile.config import TactileSensorConfig
from maniskill_tactile.tactile.sensor import TactileSensor

log = logging.getLogger(__name__)

_PRIMITIVE = re.compile(r"^(box|cylinder):([0-9.x]+)@([0-9.]+)$")


@dataclass
class BuiltObjects:
    actor: Actor  # merged over sub-scenes
    meshes: list[trimesh.Trimesh]  # surface (scan) mesh per sub-scene, actor frame: what cameras see
    contact_meshes: list[trimesh.Trimesh]  # the collision geometry PhysX touches, per sub-scene, actor frame
    rest_heights: list[float]  # z of the actor origin when resting on the table (table top z = 0)
    masses: list[float]
    mesh_sources: list[str]  # keys.MESH_SOURCE value per sub-scene


def parse_primitive(object_id: str) -> tuple[str, list[float], float] | None:
    """("box", [l, w, h] m, mass kg) | ("cylinder", [d, h] m, mass) for primitive ids, None for catalog ids."""
    m = _PRIMITIVE.match(object_id)
    if m is None:
        return None
    kind, dims, mass = m.group(1), [float(v) / 1000.0 for v in m.group(2).split("x")], float(m.group(3))
    if (kind == "box" and len(dims) != 3) or (kind == "cylinder" and len(dims) != 2) or min(dims) <= 0:
        raise ValueError(f"object id {object_id!r}: expected box:LxWxH@kg or cylinder:DxH@kg (mm)")
    return kind, dims, mass


def _primitive_mesh(kind: str, dims: list[float], scale: float) -> trimesh.Trimesh:
    if kind == "box":
        return trimesh.creation.box(extents=np.array(dims) * scale)
    return trimesh.creation.cylinder(radius=dims[0] * scale / 2, height=dims[1] * scale, sections=48)


PRIMITIVE_FRICTION = 0.6  # the catalog's default surface friction


def grip_friction(agent, obj: Actor) -> list[float]:
    """Per sub-scene: the static friction coefficient PhysX applies between the gel pads and the object.

    Read from the shapes themselves (the pads' material is the agent's, the object's the catalog's or the env's
    ``object_friction``), combined as PhysX does for this pair: SAPIEN's ``PhysxMaterial`` never sets a combine mode
    (sapien src/physx/material.cpp only sets eIMPROVED_PATCH_FRICTION), so PhysX's default ``eAVERAGE`` applies,
    mu = (mu_pad + mu_object) / 2 (2.0 and 0.5 give 1.25). Over several shapes (two per pad, a scan's convex
    parts) the mean of each side. An agent without ``pad_links`` (ManiSkill's Panda) counts its finger links."""
    links = getattr(agent, "pad_links", None) or [agent.finger1_link, agent.finger2_link]
    pad = [sh.physical_material.static_friction for link in links for body in link._bodies
           for sh in body.get_collision_shapes()]
    mu_pad = float(np.mean(pad))
    return [(mu_pad + float(np.mean([sh.physical_material.static_friction for sh in body.get_collision_shapes()])))
            / 2 for body in obj._bodies]


def _material(friction: float) -> physx.PhysxMaterial:
    return physx.PhysxMaterial(static_friction=friction, dynamic_friction=friction, restitution=0.0)


def build_objects(scene, object_ids, scales, mesh_source, ycb_root, friction: float | None) -> BuiltObjects:
    """One dynamic object per sub-scene (sub-scene i: object_ids[i], scales[i]), merged into one Actor.

    ``friction`` None keeps each object's own (catalog) friction; a number overrides it for every object.
    """
    if all(parse_primitive(i) is not None for i in object_ids):
        return _build_primitives(scene, object_ids, scales, _material(friction or PRIMITIVE_FRICTION))
    if any(parse_primitive(i) is not None for i in object_ids):
        raise ValueError("object_ids: mix of primitive and catalog ids in one env is not supported")
    ids, scales = list(object_ids), list(scales)
    actor = builder.build_objects_per_subscene(scene, ids, scales, source=mesh_source, ycb_root=ycb_root)
    if friction is not None:
        material = _material(friction)
        for sub in actor._objs:
            for shape in sub.find_component_by_type(physx.PhysxRigidDynamicComponent).get_collision_shapes():
                shape.set_physical_material(material)
    pairs = list(zip(ids, scales, strict=True))
    return BuiltObjects(
        actor,
        meshes=[builder.object_mesh(i, s, mesh_source, ycb_root) for i, s in pairs],
        # the gel is pressed by what PhysX touches: the convex parts, which lie up to millimetres outside a scan
        contact_meshes=[builder.object_mesh(i, s, mesh_source, ycb_root, kind="collision") for i, s in pairs],
        rest_heights=[float(builder.rest_height(i, s, mesh_source, ycb_root)) for i, s in pairs],
        masses=[float(get_spec(i).mass_kg) for i in ids],
        mesh_sources=[builder.prepare_object(i, mesh_source, ycb_root).resolved.source for i in ids],
    )


def _build_primitives(scene, object_ids, scales, material) -> BuiltObjects:
    subs, meshes, rest, masses = [], [], [], []
    for i, (oid, s) in enumerate(zip(object_ids, scales, strict=True)):
        kind, dims, mass = parse_primitive(oid)
        mesh = _primitive_mesh(kind, dims, s)
        density = mass / mesh.volume  # uniform solid of exactly the requested mass
        b = scene.create_actor_builder()
        if kind == "box":
            half = [d * s / 2 for d in dims]
            b.add_box_collision(half_size=half, material=material, density=density)
            b.add_box_visual(
                half_size=half, material=sapien.render.RenderMaterial(base_color=[0.8, 0.3, 0.2, 1])
            )
            rest.append(half[2])
        else:
            r, h = dims[0] * s / 2, dims[1] * s / 2
            # SAPIEN cylinders run along x: turn them upright
            up = sapien.Pose(q=[0.7071068, 0, 0.7071068, 0])
            b.add_cylinder_collision(pose=up, radius=r, half_length=h, material=material, density=density)
            b.add_cylinder_visual(
                pose=up,
                radius=r,
                half_length=h,
                material=sapien.render.RenderMaterial(base_color=[0.2, 0.4, 0.8, 1]),
            )
            rest.append(h)
        b.initial_pose = sapien.Pose(p=[0.0, 0.0, rest[-1]])
        b.set_scene_idxs([i])
        actor = b.build(name=f"object-{i}")
        subs.append(actor)
        meshes.append(mesh)
        masses.append(mass)
    for a in subs:
        scene.remove_from_state_dict_registry(a)
    merged = Actor.merge(subs, name="grasp_object")
    scene.add_to_state_dict_registry(merged)
    # a primitive's mesh is its collision shape: cameras and the gel see one surface
    return BuiltObjects(merged, meshes, meshes, rest, masses, ["proxy"] * len(subs))


# --------------------------------------------------------------------------------------------------------------
def make_tactile_sensor(scene, agent, tactile_kwargs: dict, meshes: list[trimesh.Trimesh]):
    """The DIGIT sensor pair (`TactileSensor`) of a gel-padded agent (one with ``gel_pads``), or zero images for a
    robot without gel pads.

    ``meshes`` (one per sub-scene, actor frame) are what the ``raycast`` backend images: pass the collision
    geometry (``BuiltObjects.contact_meshes``), so a pad that PhysX presses always finds the surface it presses.
    """
    if not (hasattr(agent, "gel_pads") or hasattr(agent, "pad_links")):
        # e.g. the stock "panda" robot (no gel pads) used for controller work
        log.warning(
            "no tactile sensor for robot %s: tactile images are zeros (stand-in)", type(agent).__name__
        )
        return _ZeroTactile(scene.num_envs, tactile_kwargs)
    sensor = TactileSensor(scene, agent, TactileSensorConfig(**tactile_kwargs))
    sensor.set_object_meshes(meshes)
    return sensor


class _ZeroTactile:
    def __init__(self, b: int, kw: dict):
        self.cfg = TactileSensorConfig(**kw)
        self.b, self.h, self.w = b, self.cfg.height, self.cfg.width

    def capture(self, forces, actor):
        z = {
            keys.RGB: torch.zeros(self.b, self.h, self.w, 3, dtype=torch.uint8),
            keys.DEFORMATION: torch.zeros(self.b, self.h, self.w),
        }
        return {keys.TACTILE_LEFT: dict(z), keys.TACTILE_RIGHT: dict(z)}


def pad_forces(scene, agent, actor: Actor) -> torch.Tensor:
    """[B,2] N from the object on (left, right) pad; the agent's own method when it has one."""
    if hasattr(agent, "pad_forces"):
        return agent.pad_forces(actor)
    # stock panda: the pads are the finger links' contact boxes
    left = scene.get_pairwise_contact_forces(agent.finger1_link, actor)
    right = scene.get_pairwise_contact_forces(agent.finger2_link, actor)
    return torch.stack([torch.linalg.norm(left, dim=1), torch.linalg.norm(right, dim=1)], dim=1)


def gripper_width(agent) -> torch.Tensor:
    """[B] m between the fingers."""
    if hasattr(agent, "gripper_width"):
        return agent.gripper_width()
    return agent.robot.get_qpos()[:, -2:].sum(dim=1)


OFF_TABLE_DROP = 0.05
"""m below the table top (z = 0) at which an object's origin counts as off the table"""


def unstable_or_off_table(pose: torch.Tensor, qpos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``([B] unstable, [B] off_table)`` bools for an object's raw poses ``[B,7]`` and the robot's qpos: unstable =
    the physics blew up (a non-finite state, or the object > 5 m from the origin); off_table = its origin more than
    `OFF_TABLE_DROP` below the table top (knocked or dropped off it)."""
    finite = torch.isfinite(pose).all(dim=1) & torch.isfinite(qpos).all(dim=1)
    return ~finite | (pose[:, :3].abs() > 5.0).any(dim=1), pose[:, 2] < -OFF_TABLE_DROP


def quat_z_axis(q: torch.Tensor) -> torch.Tensor:
    """[B,3] the body z axis in world for wxyz quaternions [B,4]."""
    w, x, y, z = q.unbind(-1)
    return torch.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], dim=-1)


# --------------------------------------------------------------------------------------------------------------
@dataclass
class OverheadRays:
    """The overhead camera's pixel rays (world frame), built once per camera: see ``raycast_overhead_depth``."""

    origin: np.ndarray  # [3] camera centre
    dirs: np.ndarray  # [H, W, 3] float32, camera-frame z = 1, so a hit's ray parameter is its optical-axis depth
    table_depth: np.ndarray  # [H, W] float32 depth of the table plane (0 where the ray never reaches it)
    rot: np.ndarray  # [3, 3] camera -> world rotation
    intrinsic: np.ndarray  # [3, 3] OpenCV K


def overhead_rays(intrinsic: np.ndarray, cam2world: np.ndarray, height: int, width: int, table_z: float = 0.0):
    """Pinhole rays of an ``height x width`` OpenCV camera (pixel centres at +0.5) and the table plane's depth."""
    k, c2w = np.asarray(intrinsic, dtype=np.float64), np.asarray(cam2world, dtype=np.float64)
    v, u = np.meshgrid(np.arange(height) + 0.5, np.arange(width) + 0.5, indexing="ij")
    ray_cam = np.stack(((u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)), axis=-1)
    dirs = ray_cam @ c2w[:3, :3].T
    origin = c2w[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_table = (table_z - origin[2]) / dirs[..., 2]
    table = np.where(np.isfinite(t_table) & (t_table > 0), t_table, 0.0).astype(np.float32)
    return OverheadRays(origin, dirs.astype(np.float32), table, c2w[:3, :3], k)


def raycast_overhead_depth(mesh: trimesh.Trimesh, obj_pose: np.ndarray, rays: OverheadRays) -> np.ndarray:
    """``[H, W]`` float32 depth (m, along the optical axis) of one object standing on the table plane.

    The CPU stand-in for rendering the overhead camera (a lavapipe render of the whole scene costs ~50-100 ms, this
    a few ms): the camera's pixel ``rays`` hit the object's surface mesh (actor frame, placed by the 4x4
    ``obj_pose``) or else the table plane. Nothing else may be in view (the robot waits folded outside the image
    before planning); ``test_env`` checks this against the render.
    """
    depth = rays.table_depth.copy()
    height, width = depth.shape
    if len(mesh.faces) == 0:
        return depth
    verts = mesh.vertices @ obj_pose[:3, :3].T + obj_pose[:3, 3]
    # cast only the rays inside the object's image bounding box; all others see the table
    cam_pts = (verts - rays.origin) @ rays.rot  # world -> camera frame (the rotation is orthonormal)
    if (cam_pts[:, 2] > 1e-6).all():
        k = rays.intrinsic
        pu = k[0, 0] * cam_pts[:, 0] / cam_pts[:, 2] + k[0, 2]
        pv = k[1, 1] * cam_pts[:, 1] / cam_pts[:, 2] + k[1, 2]
        c0, c1 = max(0, int(np.floor(pu.min()))), min(width, int(np.ceil(pu.max())) + 1)
        r0, r1 = max(0, int(np.floor(pv.min()))), min(height, int(np.ceil(pv.max())) + 1)
        if c1 <= c0 or r1 <= r0:
            return depth
    else:  # the object reaches behind the camera plane: cast everything
        r0, r1, c0, c1 = 0, height, 0, width
    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(
        scene, np.ascontiguousarray(verts, dtype=np.float32), np.ascontiguousarray(mesh.faces, dtype=np.int32)
    )
    d = np.ascontiguousarray(rays.dirs[r0:r1, c0:c1].reshape(-1, 3))
    o = np.ascontiguousarray(np.broadcast_to(rays.origin.astype(np.float32), d.shape))
    hit = scene.run(o, d, output=1)
    t_obj = np.where(hit["primID"] >= 0, hit["tfar"], np.inf).reshape(r1 - r0, c1 - c0)
    box = depth[r0:r1, c0:c1]
    depth[r0:r1, c0:c1] = np.where(t_obj < np.where(box > 0, box, np.inf), t_obj, box)
    return depth
