"""maniskill-tactile: DIGIT-style tactile sensing for ManiSkill3 and grasp-stability data.

Importing the package registers the ``panda_digit`` and ``panda_2f85_digit`` robots and the
``TactileGraspStability-v1`` and ``TactilePickCube-v1`` tasks with ManiSkill's own registries.
"""

from pathlib import Path

from omegaconf import OmegaConf

from maniskill_tactile import (
    agents,  # noqa: F401
    envs,  # noqa: F401
)

__version__ = "0.5.0"
CONFIG_DIR = Path(__file__).resolve().parent / "conf"  # the Hydra configs (package data; the repo's conf/ links here)


def groups_help(*groups: str) -> str:
    """``${groups_help:objects,planner}`` in a ``hydra.help.template``: each config group with its options in
    conf/, as Hydra's own $APP_CONFIG_GROUPS lists them, but only the groups of one command (conf/ holds the
    collection's and the trainer's)."""
    return "\n".join(f"{g}: {', '.join(sorted(p.stem for p in (CONFIG_DIR / g).glob('*.yaml')))}" for g in groups)


OmegaConf.register_new_resolver("groups_help", groups_help, replace=True)
