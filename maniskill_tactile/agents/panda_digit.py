"""``panda_digit``: ManiSkill's Panda with a DIGIT-sized gel pad on each fingertip.

The URDF is derived at first use from ManiSkill's ``panda_v2.urdf`` by the pad patcher (see ``digit_urdf`` and
``pad_patcher``). Each pad link's frame lies on its gel surface, centred, with the gel behind it: the left pad's
outward normal (towards the object) is its -y axis, the right pad's is +y.
"""

from __future__ import annotations

from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.panda.panda import Panda

from maniskill_tactile.agents import digit_urdf
from maniskill_tactile.agents.gel_gripper import GelPaddedGripper
from maniskill_tactile.agents.pad_contact import GRIPPER_MATERIALS, PAD_MATERIAL  # the gel: docs/contact.md


@register_agent()
class PandaDigit(GelPaddedGripper, Panda):
    """Franka Panda whose fingertips are DIGIT gel pads (20 mm x 26.7 mm), with pad-level force and width queries."""

    uid = "panda_digit"
    urdf_config = dict(
        _materials=GRIPPER_MATERIALS,
        link=dict(
            panda_leftfinger=dict(PAD_MATERIAL),
            panda_rightfinger=dict(PAD_MATERIAL),
            panda_leftfinger_pad=dict(PAD_MATERIAL),
            panda_rightfinger_pad=dict(PAD_MATERIAL),
        ),
    )
    keyframes = Panda.keyframes

    GRIPPER_MAX_OPENING = 0.08
    """metres between the two gel surfaces with the gripper fully open (2 x the 0.04 m finger joint limit)"""
    PAD_WIDTH = digit_urdf.PAD_WIDTH
    PAD_HEIGHT = digit_urdf.PAD_HEIGHT
    GEL_THICKNESS = digit_urdf.GEL_THICKNESS
    GEL_VISUAL_RECESS = digit_urdf.GEL_VISUAL_RECESS
    gel_pads = digit_urdf.GEL_PADS
    """the two DIGIT gels (see ``agents.gel_pads``): each pad link's frame lies on its gel's outer face; left pad:
    outward normal -y, image columns along -x, rows from the fingertip (+z) down; right pad: normal +y, columns +x"""

    @property
    def urdf_path(self) -> str:
        # a property, not a class constant: the derived file is written on first use, not at import
        return str(digit_urdf.panda_digit_urdf_path())
