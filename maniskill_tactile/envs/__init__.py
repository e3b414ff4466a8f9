"""Tasks registered with ManiSkill's `register_env` on import."""

from maniskill_tactile.envs.grasp_stability import TactileGraspStabilityEnv  # noqa: F401
