"""``cdslm_gym/TipFollow-v0``: follow a path (the paper's spiral, Eq. 12, any path, or a
random smooth path per seed) in free water."""

from __future__ import annotations

import numpy as np

from cdslm_gym.envs.base import CDSLMEnv
from cdslm_gym.envs.config import PHYSICS_VERSIONS
from cdslm_gym.envs.task import PathTask, register

__all__ = ["TipFollow", "TipFollowEnv"]


class TipFollow(PathTask):
    """The path-following task in free water: the env's ``path`` (default the paper's
    spiral), or with ``random_path`` a random smooth path drawn from the seed, which is
    drawn to serve feeds up to ``0.75 n L`` (:func:`~cdslm_gym.courses.random_smooth_path`'s
    default): that is the episode's max feed unless ``max_feed`` is given."""

    def make_world(self, rng: np.random.Generator):
        max_feed = self.max_feed
        if self.random_path:
            from cdslm_gym.courses import random_smooth_path
            from cdslm_gym.courses.paths import course_max_feed

            path = random_smooth_path(rng, robot=self.env.robot)
            if max_feed is None:  # the feeds the path was drawn (and checked) for
                max_feed = course_max_feed(None, self.env.robot)
        else:
            path = self.fixed_path
        return path, None, max_feed, None


class TipFollowEnv(CDSLMEnv):
    """``cdslm_gym/TipFollow-v0``: follow a reference path (default the paper's spiral,
    Eq. 12; or any ``path=``, waypoints, or ``random_path=True``) in free water. See
    :class:`~cdslm_gym.envs.CDSLMEnv` for spaces, rewards, arguments and the Version
    History (v0, v1)."""

    task_class = TipFollow


# max_feed 0.75 m: the paper's Sect. 4 experiment (125 steps of 6 mm).
# the vector entry point batches the kinematic backend (cdslm_gym.envs.vector)
# one id per version of the physics defaults (v0 pair drive at 20 ms, v1 tensioned at 0.16 s)
for _version, _physics in PHYSICS_VERSIONS.items():
    register(f"cdslm_gym/TipFollow-{_version}", "cdslm_gym.envs.tasks.tip_follow:TipFollowEnv",
             backends=("mujoco", "kinematic"),
             vector_entry_point="cdslm_gym.envs.vector:make_vector_env",
             kwargs={"max_feed": 0.75, **_physics}, max_episode_steps=400)
