"""DIGIT-style tactile sensing: config (``config``), pure torch model (``model``), SAPIEN glue (``sensor``)."""

from maniskill_tactile.tactile.config import TactileSensorConfig

__all__ = ["TactileSensorConfig"]
