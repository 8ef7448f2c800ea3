"""Registered Gymnasium environments (registered on ``import cdslm_gym``):

* ``cdslm_gym/TipFollow-v0`` - :class:`TipFollowEnv`, the paper's spiral by default;
* ``cdslm_gym/ObstacleCourse-v0`` - :class:`ObstacleCourseEnv`, a confined scene per seed.
"""

from gymnasium.envs.registration import register, registry

from cdslm_gym.envs.base import CDSLMEnv, ObstacleCourseEnv, StepMetrics, TipFollowEnv

__all__ = ["CDSLMEnv", "TipFollowEnv", "ObstacleCourseEnv", "StepMetrics", "ENV_IDS",
           "register_envs"]

ENV_IDS = ("cdslm_gym/TipFollow-v0", "cdslm_gym/ObstacleCourse-v0")


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent)."""
    if "cdslm_gym/TipFollow-v0" not in registry:
        # max_feed 0.75 m: the paper's Sect. 4 experiment (125 steps of 6 mm).
        # the vector entry point batches the kinematic backend (cdslm_gym.envs.vector)
        register(id="cdslm_gym/TipFollow-v0", entry_point="cdslm_gym.envs.base:TipFollowEnv",
                 vector_entry_point="cdslm_gym.envs.vector:make_vector_env",
                 kwargs={"max_feed": 0.75}, max_episode_steps=400)
    if "cdslm_gym/ObstacleCourse-v0" not in registry:
        register(id="cdslm_gym/ObstacleCourse-v0",
                 entry_point="cdslm_gym.envs.base:ObstacleCourseEnv",
                 max_episode_steps=400)
