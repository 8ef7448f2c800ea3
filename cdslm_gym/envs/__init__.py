"""Registered Gymnasium environments (registered on ``import cdslm_gym``), one task
module each in :mod:`cdslm_gym.envs.tasks`:

* ``cdslm_gym/TipFollow-v0`` - :class:`TipFollowEnv`, the paper's spiral by default;
* ``cdslm_gym/ObstacleCourse-v0`` - :class:`ObstacleCourseEnv`, a confined scene per seed;
* ``cdslm_gym/Reach-v0`` - :class:`~cdslm_gym.envs.tasks.reach.ReachEnv`, a target per seed.

These (``ENV_IDS``) take ``backend=`` (default ``"mujoco"``); each also has an id of the
kinematic backend, ``cdslm_gym/TipFollowKinematic-v0``, ``ObstacleCourseKinematic-v0``
and ``ReachKinematic-v0`` (``backend="kinematic"`` in the registered kwargs), for clients
that take an id only (CleanRL's ``--env-id``; TorchRL's ``GymEnv``, whose own ``backend``
argument is the gym library). ``ALL_ENV_IDS`` lists both kinds, of every version: each
task has ``-v0`` (the pair drive at 20 ms, ``ENV_IDS``) and ``-v1`` (the tensioned drive
with feed-forward at the paper's 0.16 s, ``V1_ENV_IDS``; see the envs' Version History).

The layers: :class:`~cdslm_gym.envs.physics.Physics` (state and derived quantities),
:class:`~cdslm_gym.envs.task.Task` (world, observation, reward, episode end) and
:class:`CDSLMEnv` (the Gymnasium env joining them); the argument groups in
:mod:`cdslm_gym.envs.config`.
"""

from gymnasium.envs.registration import register, registry

from cdslm_gym.envs.base import CDSLMEnv, StepMetrics
from cdslm_gym.envs.config import ActionConfig, ObservationConfig, PhysicsConfig, RewardConfig
from cdslm_gym.envs.peers import (
    PEERS,
    AimedPeer,
    CompensatedPeer,
    IntegralPeer,
    PeerPolicy,
    RetimedPeer,
    RetimedTipPeer,
    TipPeer,
    TubePeer,
    make_peer,
)
from cdslm_gym.envs.physics import Physics
from cdslm_gym.envs.suites import RESERVED_SEED_START, SUITES, EvalCase, suite_cases
from cdslm_gym.envs.task import TASK_IDS, TASK_SPECS, PathTask, Task
from cdslm_gym.envs.tasks.obstacle_course import ObstacleCourse, ObstacleCourseEnv
from cdslm_gym.envs.tasks.reach import Reach, ReachEnv
from cdslm_gym.envs.tasks.tip_follow import TipFollow, TipFollowEnv

__all__ = ["CDSLMEnv", "TipFollowEnv", "ObstacleCourseEnv", "StepMetrics", "ENV_IDS",
           "ALL_ENV_IDS", "V1_ENV_IDS",
           "register_envs", "Physics", "Task", "PathTask", "TipFollow", "ObstacleCourse",
           "Reach", "ReachEnv",
           "RewardConfig", "PhysicsConfig", "ObservationConfig", "ActionConfig",
           "PEERS", "PeerPolicy", "IntegralPeer", "CompensatedPeer", "RetimedPeer", "AimedPeer",
           "TubePeer", "TipPeer", "RetimedTipPeer", "make_peer",
           "SUITES", "EvalCase", "suite_cases", "RESERVED_SEED_START"]

# one per task, the mujoco backend by default, v0 (the ids agents' configs cover)
ENV_IDS = tuple(i for i in TASK_IDS if i.endswith("-v0"))
V1_ENV_IDS = tuple(i for i in TASK_IDS if i.endswith("-v1"))  # the tensioned drive at 0.16 s
ALL_ENV_IDS = tuple(TASK_SPECS)  # every version and the per-backend ids


def register_envs() -> None:
    """Register the tasks' environments with Gymnasium (idempotent)."""
    for env_id, spec in TASK_SPECS.items():
        if env_id not in registry:
            register(**spec)
