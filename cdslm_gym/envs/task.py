"""Tasks (as dm_control's ``base.Task``): what an episode is about. A task owns its world
(``initialize_episode``: the path, scene, max feed and reference it loads into the
:class:`~cdslm_gym.envs.physics.Physics`), its observation (ordered, named entries with
units and bounds), its reward terms (one tuple of names, computed in one place) and its
episode end. :class:`PathTask` is the path-following task both registered envs share;
:func:`register` files a task's Gymnasium id beside its code.

Adding a task is one file in ``cdslm_gym/envs/tasks/``: a :class:`Task` subclass, its env
class (``class ReachEnv(CDSLMEnv): task_class = Reach``, with its own keyword arguments
passed on as ``task_kwargs``) and one ``register("cdslm_gym/Reach-v0",
"cdslm_gym.envs.tasks.reach:ReachEnv")`` line; then its module name in
``cdslm_gym/envs/tasks/__init__.py``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cdslm_gym.core.paths import Path, as_path, spiral_path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import as_float_array, check_real
from cdslm_gym.envs.config import ObservationConfig, RewardConfig, check_bool
from cdslm_gym.envs.physics import Physics

__all__ = ["Task", "PathTask", "ObservationEntry", "REWARD_NAMES", "total_reward",
           "register", "TASK_SPECS", "TASK_IDS", "path_observation_entries",
           "body_observation_entries", "safety_terms",
           "check_path_size", "check_max_feed", "MAX_COORDINATE", "MAX_LENGTH_FACTOR"]

# the largest path an env takes: coordinates within MAX_COORDINATE m of the port and a
# length within MAX_LENGTH_FACTOR arm lengths (the arm reaches n L; the tables of a path
# grow with its length, 4000 entries per metre)
MAX_COORDINATE = 100.0
MAX_LENGTH_FACTOR = 100.0

# the path-following reward terms, in the order they are summed
REWARD_NAMES = ("reward_tip", "reward_body", "reward_progress", "reward_collision",
                "reward_limit", "reward_ctrl")


def safety_terms(collide, limit, ctrl, collision, limit_hits, pulling_slack,
                 action_sq) -> dict:
    """The reward terms every task shares, from their coefficients (``collide = -
    collision_weight``, ``limit = -limit_weight``, ``ctrl = -ctrl_weight``) and inputs,
    floats or ``(m,)`` arrays alike: collision (0/1), joint-limit hits, excess
    pulling-cable slack (m, counted per 1 mm) and |action|^2. :meth:`PathTask.reward_terms`
    writes the same three inline, on the path envs' step (0.4 us per step faster, measured;
    ``tests/test_task_reach.py`` checks they agree)."""
    return {"reward_collision": collide * collision,
            "reward_limit": limit * (limit_hits + pulling_slack / 1e-3),
            "reward_ctrl": ctrl * action_sq}


def total_reward(terms: dict):
    """The reward: the sum of the ``reward_*`` terms (floats or arrays), in their order."""
    return terms["reward_tip"] + terms["reward_body"] + terms["reward_progress"] + \
        terms["reward_collision"] + terms["reward_limit"] + terms["reward_ctrl"]


class ObservationEntry(NamedTuple):
    """One named entry of an observation: ``size`` values of ``unit`` within
    ``[low, high]``."""

    name: str
    size: int
    unit: str
    low: float
    high: float


def path_observation_entries(env) -> tuple[ObservationEntry, ...]:
    """The path observation's entries for ``env`` (its robot and observation config), in
    the order of :func:`~cdslm_gym.envs.step_kernels.observation`'s layout, which is
    ``Physics.obs``. Bounds are physical limits, wide enough that no state leaves them:
    joints within their limit, velocities below 1000 rad/s, positions within 10 m of the
    tip. :class:`PathTask`'s observation; other tasks take entries from it by name."""
    obs: ObservationConfig = env.observation_config
    lim, span = env.robot.joint_limit, 10.0
    return (ObservationEntry("terminal_angles", 2, "rad", -lim, lim),
            ObservationEntry("terminal_velocities", 2, "rad/s", -1e3, 1e3),
            ObservationEntry("feed", 1, "m", 0.0, env.robot.total_length),
            ObservationEntry("progress", 1, "-", 0.0, 1.0),
            ObservationEntry("lookahead", 3 * obs.n_lookahead, "m", -span, span),
            ObservationEntry("tip_error", 3, "m", -span, span),
            ObservationEntry("reference_tip", 3, "m", -span, span),
            ObservationEntry("clearance", 2, "m", -1.0, obs.clearance_radius),
            ObservationEntry("cable_slack", 4, "m", 0.0, 1.0))


def body_observation_entries(env) -> tuple[ObservationEntry, ...]:
    """The body observation's entries (``observe_body=True``, appended after the task's;
    :meth:`Physics.body_observation <cdslm_gym.envs.physics.Physics.body_observation>`'s
    layout): measured joint angles (within +-pi: MuJoCo's soft joint limits let them pass
    +-joint_limit a little), commanded ones (held at +-joint_limit), the key points'
    deviations from the reference (within 10 m) and every cable's slack."""
    r = env.robot
    n = r.n_sections
    return (ObservationEntry("body_joint_angles", 2 * n, "rad", -math.pi, math.pi),
            ObservationEntry("body_joint_commands", 2 * n, "rad", -r.joint_limit,
                             r.joint_limit),
            ObservationEntry("body_key_point_deviation", 3 * (n + 1), "m", -10.0, 10.0),
            ObservationEntry("body_cable_slack", 4 * n, "m", 0.0, 1.0))


# Gymnasium registrations, filed by the tasks' modules (cdslm_gym.envs.register_envs):
# every id, and the tasks' plain ids (their first backend's)
TASK_SPECS: dict[str, dict] = {}
TASK_IDS: list[str] = []


def register(env_id: str, entry_point: str, *, backends: tuple[str, ...] = ("mujoco",),
             **spec) -> None:
    """File ``env_id`` and one id per further backend (Gymnasium's ``register``
    arguments: ``entry_point`` and e.g. ``kwargs``, ``max_episode_steps``,
    ``vector_entry_point``); registered with Gymnasium by
    :func:`cdslm_gym.envs.register_envs`. Call it in the task's module.

    ``env_id`` (``"cdslm_gym/Name-v0"``) is the first backend's (``backend`` left at the
    env's default, ``"mujoco"``); each other backend ``b`` gets
    ``"cdslm_gym/Name<B>-v0"`` (``"cdslm_gym/TipFollowKinematic-v0"``) with
    ``backend=b`` in its ``kwargs``, for clients that take an env id only (CleanRL's
    ``--env-id``, TorchRL's ``GymEnv``, whose own ``backend`` argument names the gym
    library and would swallow ours)."""
    if not backends or backends[0] != "mujoco":
        raise ValueError(f"backends must start with the env's default 'mujoco', got "
                         f"{backends!r}")
    TASK_SPECS[env_id] = {"id": env_id, "entry_point": entry_point, **spec}
    TASK_IDS.append(env_id)
    name, version = env_id.rsplit("-", 1)
    for backend in backends[1:]:
        kw = {**spec.get("kwargs", {}), "backend": backend}
        bid = f"{name}{backend.capitalize()}-{version}"
        TASK_SPECS[bid] = {"id": bid, "entry_point": entry_point, **spec, "kwargs": kw}


def check_path_size(path, robot: RobotConfig):
    """``path`` (a ``Path`` or ``(m, 3)`` waypoints, as given) after checking that it is
    of a size the arm can use: every coordinate within ``MAX_COORDINATE`` = 100 m of the
    port and its length (for waypoints: of their polyline) at most ``MAX_LENGTH_FACTOR`` =
    100 times the arm's length n L. Checked before anything is built from it (a path of
    1e6 m would need tens of GiB of tables).

    Raises:
        ValueError: waypoints not finite ``(m, 3)``, or the path too large (naming its
            extent or length and the limit).
    """
    if isinstance(path, Path):
        pts, length = path.vertices, path.length
    else:
        pts = as_float_array("path", path, last_dim=3, min_ndim=2)
        if pts.ndim != 2:
            raise ValueError(f"path waypoints must have shape (m, 3), got {pts.shape}")
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    extent = float(np.max(np.abs(pts))) if pts.size else 0.0
    if extent > MAX_COORDINATE:
        raise ValueError(f"path has a coordinate of {extent:.6g} m, beyond the "
                         f"{MAX_COORDINATE:g} m this env takes (the arm reaches "
                         f"{robot.total_length:g} m)")
    limit = MAX_LENGTH_FACTOR * robot.total_length
    if length > limit:
        raise ValueError(f"path length {length:.6g} m exceeds {MAX_LENGTH_FACTOR:g} times "
                         f"the arm's length n L = {robot.total_length:g} m ({limit:g} m)")
    return path


def check_max_feed(max_feed, robot: RobotConfig) -> float | None:
    """``max_feed`` (m, or None: as far as the arm and path allow) within the arm's length
    ``n_sections * link_length``; the message names both, since the registered
    ``cdslm_gym/TipFollow-v0`` default (0.75 m, the paper's 7-section experiment) is
    longer than an arm of one to four sections."""
    if max_feed is None:
        return None
    limit = robot.total_length
    if not isinstance(max_feed, bool) and isinstance(max_feed, int | float | np.number) \
            and max_feed > limit:
        raise ValueError(
            f"max_feed must be <= the arm's length n_sections * link_length = "
            f"{robot.n_sections} * {robot.link_length:g} = {limit:g} m, got {max_feed!r} m "
            f"(cdslm_gym/TipFollow-v0 registers max_feed=0.75 m, the paper's experiment "
            f"with 7 sections); pass max_feed=None (as far as the arm and path allow) or "
            f"at most {limit:g} m")
    return check_real("max_feed", max_feed, low=0.0, high=limit, low_open=True)


class Task:
    """What an episode is about. Subclasses set ``reward_names`` and implement the
    methods below; the env calls them in this order each episode: ``initialize_episode``
    at reset, then per step ``get_reward``, ``get_termination``, ``get_observation``.

    Args:
        env: the env (its robot, groups of arguments and ``np_random``), read at
            ``initialize_episode``.
    """

    reward_names: tuple[str, ...] = ()

    def __init__(self, env):
        self.env = env

    def initialize_episode(self, physics: Physics, rng: np.random.Generator) -> None:
        """Draw the episode's world from ``rng`` and ``physics.load`` it."""
        raise NotImplementedError

    def observation_entries(self) -> tuple[ObservationEntry, ...]:
        """The observation's named entries, in order."""
        raise NotImplementedError

    def get_observation(self, physics: Physics) -> np.ndarray:
        """The observation (float32, the entries concatenated)."""
        raise NotImplementedError

    def get_reward(self, physics: Physics, arc_advance: float, action_sq: float,
                   limit_hits: int) -> tuple[float, dict]:
        """``(reward, terms)``: the reward and its terms by ``reward_names``."""
        raise NotImplementedError

    def get_termination(self, physics: Physics) -> tuple[bool, bool]:
        """``(terminated, is_success)`` in the current state."""
        raise NotImplementedError

    def extra_info(self, physics: Physics) -> dict:
        """The task's own ``info`` entries in the current state, added to the env's (at
        reset and every step); none by default."""
        return {}


class PathTask(Task):
    """Follow the world's path with the tip, the body on the exact tip-following's
    reference (the env's Rewards, Observation Space and Episode End). The world comes
    from :meth:`make_world` (subclasses)."""

    reward_names = REWARD_NAMES

    def __init__(self, env, *, path=None, random_path: bool = False,
                 max_feed: float | None = None, success_tolerance: float = 0.01,
                 terminate_on_collision: bool = True):
        super().__init__(env)
        self.random_path = check_bool("random_path", random_path)
        self.terminate_on_collision = check_bool("terminate_on_collision",
                                                 terminate_on_collision)
        if path is not None and self.random_path:
            raise ValueError("path= has no effect with random_path=True (a new path is "
                             "drawn at every reset): pass one or the other")
        self.max_feed = check_max_feed(max_feed, env.robot)
        self.success_tolerance = check_real("success_tolerance", success_tolerance, low=0.0,
                                            high=10.0, low_open=True)
        self.fixed_path: Path | None = None if self.random_path else (
            spiral_path() if path is None else as_path(check_path_size(path, env.robot)))
        if self.fixed_path is not None:
            check_path_size(self.fixed_path, env.robot)  # the spline of the waypoints
        self.set_reward(env.reward_config, env.action_config.feed_step)

    def set_reward(self, reward: RewardConfig, feed_step: float) -> None:
        """The reward's coefficients, once (``feed_step`` m scales the progress)."""
        self.reward = reward
        w = reward.weights
        self._coef = (-w["tip"] / reward.tip_scale, -w["body"] / reward.body_scale,
                      w["progress"] / feed_step, reward.progress_tolerance,
                      -w["collision"], -w["limit"], -w["ctrl"])

    def make_world(self, rng: np.random.Generator):
        """``(path, scene, max_feed, reference)`` of the next episode (reference None:
        the physics builds it)."""
        raise NotImplementedError

    def initialize_episode(self, physics: Physics, rng: np.random.Generator) -> None:
        physics.load(*self.make_world(rng))

    def observation_entries(self) -> tuple[ObservationEntry, ...]:
        return path_observation_entries(self.env)

    def get_observation(self, physics: Physics) -> np.ndarray:
        return physics.obs  # the path observation, measured with the state

    def reward_terms(self, tip_error, mean_body_deviation, arc_advance, collision, limit_hits,
                     pulling_slack, action_sq, exp=np.exp) -> dict:
        """The reward terms (the env's Rewards) from their inputs, floats or ``(m,)``
        arrays alike (``exp``: ``math.exp`` for floats): tip error, mean key-point
        deviation and the foot point's arc advance (m), collision (0/1), joint-limit hits,
        excess pulling-cable slack (m) and |action|^2."""
        tip, body, progress, tol, collide, limit, ctrl = self._coef
        return {
            "reward_tip": tip * tip_error,
            "reward_body": body * mean_body_deviation,
            "reward_progress": progress * arc_advance
            * exp(-0.5 * (tip_error / tol) ** 2),
            "reward_collision": collide * collision,
            "reward_limit": limit * (limit_hits + pulling_slack / 1e-3),
            "reward_ctrl": ctrl * action_sq,
        }

    def get_reward(self, physics: Physics, arc_advance: float, action_sq: float,
                   limit_hits: int) -> tuple[float, dict]:
        m = physics.metrics
        terms = self.reward_terms(m.tip_error, m.mean_body_deviation, arc_advance,
                                  float(m.collision), limit_hits, m.pulling_slack, action_sq,
                                  math.exp)
        return total_reward(terms), terms

    def get_termination(self, physics: Physics) -> tuple[bool, bool]:
        m = physics.metrics
        at_end = physics.feed >= physics.max_feed - 1e-12
        success = bool(at_end and not m.collision and m.tip_error <= self.success_tolerance)
        return bool(at_end or (m.collision and self.terminate_on_collision)), success
