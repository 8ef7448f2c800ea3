"""cdslm_gym: the cable-driven snake-like manipulator of Xue & Fan (2022) as a
Gymnasium environment, with its kinematics and exact tip-following."""

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.envs import ENV_IDS, register_envs

register_envs()

__version__ = "0.1.0"
__all__ = ["RobotConfig", "ENV_IDS", "register_envs", "__version__"]
