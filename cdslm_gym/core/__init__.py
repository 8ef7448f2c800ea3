"""Layer 1, the manipulator itself: its description (:mod:`~cdslm_gym.core.robot`), the
paper's multilevel mapping (:mod:`~cdslm_gym.core.kinematics`: Eq. 1-6, 10-11) and reference
paths with arc-length parametrisation (:mod:`~cdslm_gym.core.paths`). Depends on nothing
else in the package."""

from cdslm_gym.core.robot import RobotConfig

__all__ = ["RobotConfig"]
