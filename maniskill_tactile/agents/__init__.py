"""Robots; importing this module registers ``panda_digit`` with ManiSkill's agent registry."""

from maniskill_tactile.agents.panda_digit import PandaDigit

__all__ = ["PandaDigit"]
