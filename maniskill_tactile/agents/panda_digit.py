"""``panda_digit``: ManiSkill's Panda with a DIGIT-sized gel pad on each fingertip.

The URDF is derived at first use from ManiSkill's ``panda_v2.urdf`` (see ``digit_urdf``). Each pad link's frame
lies on its gel surface, centred, with the gel behind it: the left pad's outward normal (towards the object) is
its -y axis, the right pad's is +y.
"""

from __future__ import annotations

import numpy as np
import torch
from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.panda.panda import Panda
from mani_skill.utils import common, sapien_utils
from mani_skill.utils.structs.actor import Actor
from mani_skill.utils.structs.link import Link

from maniskill_tactile.agents import digit_urdf

_PAD_MATERIAL = dict(material="gripper", patch_radius=0.1, min_patch_radius=0.1)


@register_agent()
class PandaDigit(Panda):
    """Franka Panda whose fingertips are DIGIT gel pads (20 mm x 26.7 mm), with pad-level force and width queries."""

    uid = "panda_digit"
    urdf_config = dict(
        _materials=dict(gripper=dict(static_friction=2.0, dynamic_friction=2.0, restitution=0.0)),
        link=dict(
            panda_leftfinger=dict(_PAD_MATERIAL),
            panda_rightfinger=dict(_PAD_MATERIAL),
            panda_leftfinger_pad=dict(_PAD_MATERIAL),
            panda_rightfinger_pad=dict(_PAD_MATERIAL),
        ),
    )
    keyframes = Panda.keyframes

    GRIPPER_MAX_OPENING = 0.08
    """metres between the two gel surfaces with the gripper fully open (2 x the 0.04 m finger joint limit)"""
    PAD_WIDTH = digit_urdf.PAD_WIDTH
    PAD_HEIGHT = digit_urdf.PAD_HEIGHT
    GEL_THICKNESS = digit_urdf.GEL_THICKNESS
    GEL_VISUAL_RECESS = digit_urdf.GEL_VISUAL_RECESS

    @property
    def urdf_path(self) -> str:
        # a property, not a class constant: the derived file is written on first use, not at import
        return str(digit_urdf.panda_digit_urdf_path())

    def _after_init(self):
        super()._after_init()
        links = self.robot.get_links()
        self._pad_links = (
            sapien_utils.get_obj_by_name(links, "panda_leftfinger_pad"),
            sapien_utils.get_obj_by_name(links, "panda_rightfinger_pad"),
        )

    @property
    def pad_links(self) -> tuple[Link, Link]:
        """(left, right) gel pad links; each frame sits on its gel surface (see the module docstring)."""
        return self._pad_links

    def pad_normals(self) -> torch.Tensor:
        """``[B, 2, 3]`` world-frame outward normals of the (left, right) gel surfaces (towards the object)."""
        if not self.scene.gpu_sim_enabled:
            # CPU: read the poses straight from SAPIEN (ManiSkill's batched Pose costs ~0.5 ms per link here)
            normals = np.array(
                [
                    [sign * obj.entity_pose.to_transformation_matrix()[:3, 1] for obj in pad._objs]
                    for sign, pad in zip((-1.0, 1.0), self._pad_links, strict=True)
                ]
            )  # [2, B, 3]
            return torch.from_numpy(normals.transpose(1, 0, 2)).float().to(self.device)
        left = self._pad_links[0].pose.to_transformation_matrix()[..., :3, 1]
        right = self._pad_links[1].pose.to_transformation_matrix()[..., :3, 1]
        return torch.stack((-left, right), dim=1)

    def pad_contact_forces(self, actor: Actor | Link) -> torch.Tensor:
        """``[B, 2, 3]`` contact force vectors (N) that ``actor`` exerts on the (left, right) pad."""
        if not self.scene.gpu_sim_enabled:
            return self._pad_contact_forces_cpu(actor)
        return torch.stack([self.scene.get_pairwise_contact_forces(pad, actor) for pad in self._pad_links], dim=1)

    def _pad_contact_forces_cpu(self, actor: Actor | Link) -> torch.Tensor:
        """CPU physics: one pass over ``px.get_contacts()`` for both pads, the same sums as ManiSkill's
        ``get_pairwise_contact_forces`` (which walks the whole contact list once per pad, in Python)."""
        total = np.zeros((2, 3))
        for i, sign, contact in self.pad_contacts_cpu(actor):
            total[i] += sign * np.sum([point.impulse for point in contact.points], axis=0)
        return torch.from_numpy(total / self.scene.px.timestep)[None].float().to(self.device)

    def pad_contacts_cpu(self, actor: Actor | Link):
        """CPU physics: ``(pad index, sign, contact)`` for every PhysX contact between ``actor`` and a pad (0 left,
        1 right); ``sign * impulse`` of a contact point is the impulse on the pad."""
        pads = [pad._bodies[0].entity for pad in self._pad_links]
        obj = actor._bodies[0].entity
        for contact in self.scene.px.get_contacts():
            e0, e1 = contact.bodies[0].entity, contact.bodies[1].entity
            if e1 == obj:
                pad, sign = e0, 1.0  # the impulse is the one applied on bodies[0]
            elif e0 == obj:
                pad, sign = e1, -1.0
            else:
                continue
            if pad in pads:
                yield pads.index(pad), sign, contact

    def pad_forces(self, actor: Actor | Link) -> torch.Tensor:
        """``[B, 2]`` float32 normal force (N) ``actor`` presses into the (left, right) gel; 0 when pulling away."""
        forces = self.pad_contact_forces(actor)
        # the force on a pad points into it, i.e. against its outward normal
        normal = -(forces * self.pad_normals()).sum(dim=-1)
        return normal.clamp(min=0.0).to(torch.float32)

    def is_grasping(self, object: Actor, min_force: float = 0.5, max_angle: float = 85) -> torch.Tensor:
        """``[B]`` bool: both gel pads push on ``object`` with >= ``min_force`` N within ``max_angle`` deg of
        their normals (ManiSkill's Panda rule, applied to the pads instead of the whole fingers)."""
        forces = self.pad_contact_forces(object)
        inward = -self.pad_normals()
        magnitude = torch.linalg.norm(forces, dim=-1)
        angle = torch.stack(
            [common.compute_angle_between(inward[:, i], forces[:, i]) for i in range(2)], dim=1
        )
        ok = (magnitude >= min_force) & (torch.rad2deg(angle) <= max_angle)
        return ok.all(dim=1)

    def gripper_width(self) -> torch.Tensor:
        """``[B]`` metres between the two gel surfaces (each finger joint is its pad's distance from the centre)."""
        return self.robot.get_qpos()[..., -2:].sum(dim=-1)
