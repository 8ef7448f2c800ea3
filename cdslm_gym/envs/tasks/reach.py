"""``cdslm_gym/Reach-v0``: reach a target point drawn from the seed, the body following the
tip through the port. The reference is the exact tip-following of a planned path from the
port to the target (:class:`ReachPlan`); the agent sees the target, not the plan."""

from __future__ import annotations

import math

import numpy as np
from gymnasium.utils import EzPickle
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from cdslm_gym.core.paths import Path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import as_float_array, check_int, check_real
from cdslm_gym.envs.base import CDSLMEnv
from cdslm_gym.envs.config import PHYSICS_VERSIONS, check_bool, document_versions
from cdslm_gym.envs.physics import Physics
from cdslm_gym.envs.task import (
    ObservationEntry,
    Task,
    path_observation_entries,
    register,
    safety_terms,
)
from cdslm_gym.tipfollow import ReferenceTable, TipFollower

__all__ = ["REACH_REWARD_NAMES", "ReachPlan", "UnreachableTarget", "draw_target",
           "plan_reach", "Reach", "ReachEnv"]

# the reach reward terms, in the order they are summed
REACH_REWARD_NAMES = ("reward_distance", "reward_approach", "reward_success",
                      "reward_collision", "reward_limit", "reward_ctrl")

_X = np.array([1.0, 0.0, 0.0])


class ReachPlan(Path):
    """The planned path from the port (the origin) to ``target``: the cubic ``P(t)``,
    ``t`` in ``[0, T]`` with ``T = |target|`` (m), ``P(0) = 0``, ``P'(0) = +x`` (the arm
    leaves the port along the feed axis), ``P(T) = target`` and ``P''(T) = 0`` (scipy's
    ``CubicSpline`` with those end conditions): of all curves with these ends the one of
    least bending ``integral |P''|^2 dt``. Then ``run_out`` m straight on along its end
    tangent (C2 at the target, where ``P''`` is 0), so that the reference and the
    lookahead are defined a little past the target.

    Args:
        target: ``(3,)`` m, with ``x > 0``.
        run_out: m beyond the target, in [0.01, 1].
        resolution: dense-polyline spacing (m).

    Attributes: ``target`` ((3,) m), ``target_arc`` (m, the target's arc length: where
    the plan proper ends), ``run_out`` (m).
    """

    def __init__(self, target, *, run_out: float = 0.05, resolution: float = 2.5e-4):
        target = as_float_array("target", target)
        if target.shape != (3,) or not target[0] > 0.0:
            raise ValueError(f"target must be a point (3,) m ahead of the port (x > 0), got "
                             f"{target.tolist()}")
        self.run_out = check_real("run_out", run_out, low=0.01, high=1.0)
        self.target = target
        chord = float(np.linalg.norm(target))
        self._plan_spline = CubicSpline([0.0, chord], np.stack([np.zeros(3), target]), axis=0,
                                  bc_type=((1, _X), (2, np.zeros(3))))
        self._t_target = chord
        self._end_velocity = self._plan_spline(chord, 1)  # dP/dt at the target
        t_end = chord + self.run_out / float(np.linalg.norm(self._end_velocity))
        super().__init__((0.0, t_end), resolution=resolution, name="reach plan")
        self.target_arc = float(self.arc_of_param(chord))

    def _eval(self, t):
        past = np.maximum(t - self._t_target, 0.0)[:, None]
        return self._plan_spline(np.minimum(t, self._t_target)) + past * self._end_velocity

    def _deriv(self, t):
        on = (t <= self._t_target)[:, None]
        return np.where(on, self._plan_spline(np.minimum(t, self._t_target), 1), self._end_velocity)

    def _deriv2(self, t):
        on = (t <= self._t_target)[:, None]
        return np.where(on, self._plan_spline(np.minimum(t, self._t_target), 2), 0.0)


class UnreachableTarget(ValueError):
    """The exact tip-following of a target's plan fails a check; ``reason`` says which."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def draw_target(rng: np.random.Generator, x_range: tuple[float, float],
                angle: float) -> np.ndarray:
    """A target ``(3,)`` m in the cone of half-angle ``angle`` (rad) about +x: ``x``
    uniform in ``x_range`` (m), then uniform over the cone's disc at that ``x`` (radius
    ``x tan(angle)``). Three draws from ``rng``."""
    x = rng.uniform(*x_range)
    rho = x * math.tan(angle) * math.sqrt(rng.uniform())
    phi = rng.uniform(0.0, 2.0 * math.pi)
    return np.array([x, rho * math.cos(phi), rho * math.sin(phi)])


def _tip_reach(plan: ReachPlan, robot: RobotConfig) -> tuple[TipFollower, float]:
    """The exact follower of ``plan`` and the feed (m) at which its tip reaches the target:
    the tip's arc is the target's (scipy's ``brentq``, to 1e-12 m of feed; the tip's arc
    grows with the feed and is never below it).

    Raises:
        UnreachableTarget: not within the arm's length (``reason`` ``"too far"``).
    """
    follower = TipFollower(plan, robot, check_limits=False)
    goal = plan.target_arc
    hi = min(goal, robot.total_length)

    def arc_short(feed):  # the tip's arc short of the target's, m
        return follower.solve(feed).arc - goal

    if arc_short(hi) < 0.0:
        raise UnreachableTarget("too far", f"the target {plan.target.tolist()} m is "
                                           f"{goal:.4f} m along its plan, beyond the arm")
    return follower, float(brentq(arc_short, 0.0, hi, xtol=1e-12))


def _snap(plan: ReachPlan, max_feed: float, robot: RobotConfig, feed_step: float,
          run_out: float) -> tuple[ReachPlan, TipFollower, float]:
    """The plan to ``c plan.target`` whose max feed is the whole number of ``feed_step``
    nearest to ``max_feed`` (m), its follower and that max feed: the secant method on the
    scale ``c`` (the max feed grows about as ``c``), to 1e-10 m of feed (two or three
    plans).

    Raises:
        UnreachableTarget: the scaled target out of reach, or no convergence (``"snap"``).
    """
    want = max(1, round(max_feed / feed_step)) * feed_step
    target = plan.target
    c_prev, err_prev = 1.0, max_feed - want
    c = want / max_feed
    for _ in range(8):
        plan = ReachPlan(c * target, run_out=run_out)
        follower, got = _tip_reach(plan, robot)
        err = got - want
        if abs(err) <= 1e-10:
            return plan, follower, want
        c, c_prev, err_prev = c - err * (c - c_prev) / (err - err_prev), c, err
    raise UnreachableTarget("snap", f"no scale of the target {target.tolist()} m gives a max "
                                    f"feed of {want} m")


def plan_reach(target, robot: RobotConfig, *, max_joint_angle: float, run_out: float = 0.05,
               reference_resolution: float = 5e-4, feed_step: float | None = None
               ) -> tuple[ReachPlan, float, ReferenceTable]:
    """The plan to ``target`` ((3,) m), checked by its exact tip-following: ``(plan,
    max_feed, reference)``. ``max_feed`` (m) is the feed at which the exact follower's tip
    is at the target (to ~1e-12 m); ``reference`` is the exact tip-following tabulated to
    ``max_feed`` on the ``reference_resolution`` grid
    (:class:`~cdslm_gym.tipfollow.ReferenceTable`), every joint within
    ``max_joint_angle`` (rad) at every grid feed.

    With ``feed_step`` (m), the target is first scaled about the port, along its ray, so
    that ``max_feed`` is a whole number k of feed steps (k the nearest to the drawn
    target's; the plan to ``c target`` is ``c`` times the plan to ``target``, the scale
    ``c`` found by the secant method): the target moves by less than half a feed step of tip
    travel. Then every step of a controller that feeds at ``feed_step`` is a full one, and
    the body it replays meets its records exactly at every step (a shorter last step would
    replay between records, ~5 um off the exact body), as in the paper's 125 steps of
    6 mm; ``plan.target`` is the target used.

    Raises:
        UnreachableTarget: the tip does not reach the target within the arm's length
            (``reason`` ``"too far"``), or a joint leaves ``max_joint_angle``
            (``"joint angle"``), or the scaling failed (``"snap"``).
    """
    plan = ReachPlan(target, run_out=run_out)
    follower, max_feed = _tip_reach(plan, robot)
    if feed_step is not None:
        plan, follower, max_feed = _snap(plan, max_feed, robot, feed_step, run_out)
    table = ReferenceTable(plan, robot, max_feed=max_feed, resolution=reference_resolution,
                           follower=follower)
    largest = float(np.abs(table.joint_angles).max())
    if largest > max_joint_angle:
        raise UnreachableTarget("joint angle", f"following the plan to {plan.target.tolist()} "
                                               f"m bends a joint {math.degrees(largest):.1f} "
                                               f"deg, beyond max_joint_angle")
    return plan, max_feed, table


class Reach(Task):
    """Reach a target point: the world is free water and a plan from the port to a target
    drawn from the episode's generator (see :class:`ReachEnv` for the arguments)."""

    reward_names = REACH_REWARD_NAMES

    def __init__(self, env, *, path=None, random_path: bool = False,
                 max_feed: float | None = None, success_tolerance: float = 0.01,
                 terminate_on_collision: bool = True, target_x_range=(0.25, 0.7),
                 target_angle: float = math.radians(45.0), target_tolerance: float = 0.005,
                 max_joint_angle: float = math.radians(50.0), max_tries: int = 100,
                 run_out: float = 0.05, terminate_on_success: bool = True,
                 observe_plan: bool = False, distance_weight: float = 0.1,
                 distance_scale: float = 0.1, approach_weight: float = 1.0,
                 success_weight: float = 10.0):
        super().__init__(env)
        if path is not None or random_path or max_feed is not None:
            raise ValueError("Reach plans its own path and max feed: path, random_path and "
                             "max_feed must be left out")
        robot = env.robot
        self.random_path = True  # a new plan every episode
        self.terminate_on_collision = check_bool("terminate_on_collision",
                                                 terminate_on_collision)
        self.terminate_on_success = check_bool("terminate_on_success", terminate_on_success)
        self.observe_plan = check_bool("observe_plan", observe_plan)
        x_range = tuple(float(v) for v in as_float_array("target_x_range", target_x_range))
        if len(x_range) != 2:
            raise ValueError(f"target_x_range must be (low, high) m, got {target_x_range!r}")
        lo = check_real("target_x_range[0]", x_range[0], low=0.05, high=robot.total_length)
        hi = check_real("target_x_range[1]", x_range[1], low=lo, high=robot.total_length)
        self.target_x_range = (lo, hi)
        self.target_angle = check_real("target_angle", target_angle, low=0.0,
                                       high=math.radians(60.0))
        self.target_tolerance = self.success_tolerance = check_real(
            "target_tolerance", target_tolerance, low=0.0, high=0.1, low_open=True)
        self.max_joint_angle = check_real("max_joint_angle", max_joint_angle, low=0.0,
                                          high=robot.joint_limit, low_open=True)
        self.max_tries = check_int("max_tries", max_tries, low=1, high=10_000)
        self.run_out = check_real("run_out", run_out, low=0.01, high=1.0)
        weight = dict(low=0.0, high=1e6)
        self.distance_weight = check_real("distance_weight", distance_weight, **weight)
        self.distance_scale = check_real("distance_scale", distance_scale, low=0.0, high=10.0,
                                         low_open=True)
        self.approach_weight = check_real("approach_weight", approach_weight, **weight)
        self.success_weight = check_real("success_weight", success_weight, **weight)
        w = env.reward_config.weights
        self._coef = (-self.distance_weight / self.distance_scale,
                      self.approach_weight / env.action_config.feed_step, self.success_weight,
                      -w["collision"], -w["limit"], -w["ctrl"])
        self._layout()
        self.target: np.ndarray | None = None
        self._measured = None  # the StepMetrics the target's vector was computed for
        self._prev_distance = 0.0
        self._bonus_paid = False

    def _layout(self) -> None:
        """The observation's entries, and which of them are copied from the physics' path
        observation (``Physics.obs``): index arrays from it (``_src``) into ours (``_dst``)."""
        path_entries = path_observation_entries(self.env)
        where, start = {}, 0
        for e in path_entries:
            where[e.name] = (e, start)
            start += e.size
        own = {"target": ObservationEntry("target", 3, "m", -10.0, 10.0),
               "target_distance": ObservationEntry("target_distance", 1, "m", 0.0, 10.0)}
        names = ["terminal_angles", "terminal_velocities", "feed", "target", "target_distance",
                 "clearance", "cable_slack"] + (["lookahead"] if self.observe_plan else [])
        entries, src, dst, self.slices, at = [], [], [], {}, 0
        for name in names:
            e = own[name] if name in own else where[name][0]
            entries.append(e)
            self.slices[name] = slice(at, at + e.size)
            if name not in own:
                src.append(np.arange(e.size) + where[name][1])
                dst.append(np.arange(e.size) + at)
            at += e.size
        self._entries = tuple(entries)
        self._src, self._dst = np.concatenate(src), np.concatenate(dst)
        self._dim = at

    # ------------------------------------------------------------------ the world
    def draw_world(self, rng: np.random.Generator
                   ) -> tuple[np.ndarray, ReachPlan, float, ReferenceTable]:
        """``(target, plan, max_feed, reference)`` of the next episode: targets drawn from
        ``rng`` (:func:`draw_target`) until one's plan passes :func:`plan_reach`'s checks,
        at most ``max_tries`` times.

        Raises:
            RuntimeError: no target passed in ``max_tries`` draws.
        """
        env, reasons = self.env, {}
        for _ in range(self.max_tries):
            target = draw_target(rng, self.target_x_range, self.target_angle)
            try:
                return (target, *plan_reach(
                    target, env.robot, max_joint_angle=self.max_joint_angle,
                    run_out=self.run_out,
                    reference_resolution=env.physics_config.reference_resolution,
                    feed_step=env.action_config.feed_step))
            except UnreachableTarget as exc:
                reasons[exc.reason] = reasons.get(exc.reason, 0) + 1
        raise RuntimeError(f"Reach found no reachable target in max_tries={self.max_tries} "
                           f"draws (rejections: {reasons}); raise max_joint_angle or "
                           f"max_tries, or narrow target_x_range / target_angle")

    def initialize_episode(self, physics: Physics, rng: np.random.Generator) -> None:
        _, plan, max_feed, reference = self.draw_world(rng)
        self.target = plan.target
        physics.load(plan, None, max_feed, reference)
        self._measured = None
        self._prev_distance = self.target_distance(physics)
        self._bonus_paid = False

    # ------------------------------------------------------------------ the target, measured
    def _target_state(self, physics: Physics) -> tuple[np.ndarray, float]:
        """The target in the tip frame ((3,) m) and its distance from the tip (m), computed
        once per state (the physics' metrics are new each step)."""
        m = physics.metrics
        if m is not self._measured:
            d = self.target - m.key_points[-1]
            self._rel = m.tip_rotation.T @ d
            self._distance = float(np.linalg.norm(d))
            self._measured = m
        return self._rel, self._distance

    def target_in_tip_frame(self, physics: Physics) -> np.ndarray:
        """The target minus the tip, in the tip frame (x along the terminal link), (3,) m."""
        return self._target_state(physics)[0].copy()

    def target_distance(self, physics: Physics) -> float:
        """``|target - tip|`` (m)."""
        return self._target_state(physics)[1]

    # ------------------------------------------------------------------ the task's parts
    def observation_entries(self) -> tuple[ObservationEntry, ...]:
        return self._entries

    def get_observation(self, physics: Physics) -> np.ndarray:
        rel, distance = self._target_state(physics)
        obs = np.empty(self._dim, dtype=np.float32)
        obs[self._dst] = physics.obs[self._src]
        obs[self.slices["target"]] = rel
        obs[self.slices["target_distance"]] = distance
        return obs

    def reward_terms(self, distance, approach, success, collision, limit_hits, pulling_slack,
                     action_sq) -> dict:
        """The reward terms (the env's Rewards) from their inputs: the distance to the
        target and its decrease this step (m), the success bonus due (0/1), collision
        (0/1), joint-limit hits, excess pulling-cable slack (m) and |action|^2."""
        dist, appr, bonus, collide, limit, ctrl = self._coef
        return {
            "reward_distance": dist * distance,
            "reward_approach": appr * approach,
            "reward_success": bonus * success,
            **safety_terms(collide, limit, ctrl, collision, limit_hits, pulling_slack,
                           action_sq),
        }

    def get_reward(self, physics: Physics, arc_advance: float, action_sq: float,
                   limit_hits: int) -> tuple[float, dict]:
        m = physics.metrics
        distance = self._target_state(physics)[1]
        success = distance <= self.target_tolerance and not m.collision
        bonus = success and not self._bonus_paid
        self._bonus_paid = self._bonus_paid or success
        terms = self.reward_terms(distance, self._prev_distance - distance, float(bonus),
                                  float(m.collision), limit_hits, m.pulling_slack, action_sq)
        self._prev_distance = distance
        return sum(terms.values()), terms

    def get_termination(self, physics: Physics) -> tuple[bool, bool]:
        m = physics.metrics
        success = bool(self._target_state(physics)[1] <= self.target_tolerance
                       and not m.collision)
        at_end = physics.feed >= physics.max_feed - 1e-12
        return bool(at_end or (success and self.terminate_on_success)
                    or (m.collision and self.terminate_on_collision)), success

    def extra_info(self, physics: Physics) -> dict:
        return {"target": self.target.copy(), "target_distance": self._target_state(physics)[1]}


@document_versions()
class ReachEnv(CDSLMEnv):
    """``cdslm_gym/Reach-v0``: reach a target point with the tip, the body following the
    tip through the port (Sect. 3's replay, as in every env of this package).

    At every reset a target is drawn from the env's generator in the cone of half-angle
    ``target_angle`` about +x, ``x`` uniform in ``target_x_range`` and then uniform over the
    cone's disc at that ``x`` (:func:`draw_target`), and planned: the least-bending cubic
    from the port, leaving along +x, to the target, running on ``run_out`` m straight past
    it (:class:`ReachPlan`). The plan is kept when its exact tip-following keeps every
    joint within ``max_joint_angle`` and reaches the target within the arm's length;
    otherwise a new target is drawn, at most ``max_tries`` times (:func:`plan_reach`). The
    plan is the env's ``path``: its exact tip-following is the reference of ``info``'s
    ``reference_tip_error`` and ``body_deviation``, and what
    :class:`~cdslm_gym.envs.baseline.YardstickPolicy` follows; ``max_feed`` is the feed at
    which that follower's tip is at the target. The agent is free to take any other way.

    ## Action Space
    ``Box(-1, 1, (3,), float32)`` (``action_mode="terminal"``), as
    :class:`~cdslm_gym.envs.CDSLMEnv`:

    | index | action | unit |
    |-------|--------|------|
    | 0 | feed advance ``(a + 1) / 2 * feed_step`` (``a * feed_step`` with retraction) | m |
    | 1, 2 | terminal theta_(2n-1), theta_(2n) increments ``a * max_joint_step`` | rad |

    ``action_mode="full"``: ``Box(-1, 1, (1 + 2n,))``, the feed and increments of all 2n
    joints (no replay).

    ## Observation Space
    ``Box(low, high, (15,), float32)``, ``(15 + 3 * n_lookahead,)`` with
    ``observe_plan=True``; slices by name in ``observation_structure`` (vectors in the tip
    frame: x along the terminal link):

    | slice | size | unit |
    |-------|------|------|
    | terminal_angles | 2 | rad |
    | terminal_velocities | 2 | rad/s (kinematic: commanded change / control period) |
    | feed | 1 | m |
    | target | 3 | m, target minus tip |
    | target_distance | 1 | m, ``|target - tip|`` |
    | clearance | 2 | m, tip and body to the nearest obstacle (free water: clearance_radius) |
    | cable_slack | 4 | m, the terminal section's cables |
    | lookahead | 3*n_lookahead | m, plan points ahead of the tip's foot (``observe_plan``) |

    ## Rewards
    ``reward = reward_distance + reward_approach + reward_success + reward_collision +
    reward_limit + reward_ctrl`` with ``d_t = |target - tip|`` after step t:

    * ``reward_distance = -distance_weight * d_t / distance_scale``
    * ``reward_approach = approach_weight * (d_(t-1) - d_t) / feed_step``
    * ``reward_success = success_weight`` at the first step with ``d_t <= target_tolerance``
      and no collision, else 0
    * ``reward_collision = -collision_weight * collision``
    * ``reward_limit = -limit_weight * (limit_clipped + excess slack / 1 mm)`` (as
      :class:`~cdslm_gym.envs.CDSLMEnv`)
    * ``reward_ctrl = -ctrl_weight * |action|^2``

    Each term is also in ``info`` and they sum exactly to the reward.

    ## Info
    :class:`~cdslm_gym.envs.CDSLMEnv`'s (``tip_error`` is the tip's distance to the plan)
    and ``target`` ((3,) m, world), ``target_distance`` (m); ``is_success`` is True when
    ``target_distance <= target_tolerance`` and nothing collided.

    ## Episode End
    Terminated on success (``terminate_on_success``), when the feed reaches ``max_feed``
    (the plan's: ``is_success`` then as above), on collision (``terminate_on_collision``)
    or on a physics divergence (as :class:`~cdslm_gym.envs.CDSLMEnv`). Truncated by
    ``max_episode_steps`` (300).

    ## Arguments
    The task's:

    | argument | default | meaning |
    |----------|---------|---------|
    | target_x_range | (0.25, 0.7) | m, the target's x range, within [0.05, n L] |
    | target_angle | 45 deg | rad, the cone's half-angle about +x, in [0, 60 deg] |
    | target_tolerance | 0.005 | m, tip-target distance that counts as success, in (0, 0.1] |
    | max_joint_angle | 50 deg | rad, largest joint angle of the plan's exact tip-following |
    | max_tries | 100 | targets drawn per reset before ``RuntimeError`` |
    | run_out | 0.05 | m of plan past the target, in [0.01, 1] |
    | terminate_on_success | True | end the episode on success |
    | observe_plan | False | add the plan's lookahead to the observation |
    | distance_weight | 0.1 | weight of reward_distance |
    | distance_scale | 0.1 | m, distance scale of reward_distance |
    | approach_weight | 1.0 | weight of reward_approach |
    | success_weight | 10.0 | reward_success |

    Every other keyword of :class:`~cdslm_gym.envs.CDSLMEnv` (robot, backend, the action,
    observation and physics settings, collision_weight=10.0, limit_weight=0.1,
    ctrl_weight=0.01, terminate_on_collision=True, rendering); tip_weight, body_weight,
    progress_weight and their scales are not used. ``path``, ``random_path``, ``max_feed``
    and ``success_tolerance`` are refused (the plan sets them; see target_tolerance).

    """

    task_class = Reach

    def __init__(self, *, target_x_range=(0.25, 0.7), target_angle: float = math.radians(45.0),
                 target_tolerance: float = 0.005, max_joint_angle: float = math.radians(50.0),
                 max_tries: int = 100, run_out: float = 0.05, terminate_on_success: bool = True,
                 observe_plan: bool = False, distance_weight: float = 0.1,
                 distance_scale: float = 0.1, approach_weight: float = 1.0,
                 success_weight: float = 10.0, **kwargs):
        refused = sorted(set(kwargs) & {"path", "random_path", "max_feed", "success_tolerance"})
        if refused:
            raise TypeError(f"ReachEnv plans its own path and max feed: {refused} cannot be "
                            f"given (the success tolerance is target_tolerance)")
        task_kwargs = dict(target_x_range=tuple(target_x_range), target_angle=target_angle,
                           target_tolerance=target_tolerance, max_joint_angle=max_joint_angle,
                           max_tries=max_tries, run_out=run_out,
                           terminate_on_success=terminate_on_success, observe_plan=observe_plan,
                           distance_weight=distance_weight, distance_scale=distance_scale,
                           approach_weight=approach_weight, success_weight=success_weight)
        super().__init__(task_kwargs=task_kwargs, **kwargs)
        EzPickle.__init__(self, **task_kwargs, **kwargs)

    @property
    def target(self) -> np.ndarray | None:
        """The episode's target ((3,) m, world; None before the first reset)."""
        return self.task.target

    @property
    def target_distance(self) -> float:
        """``|target - tip|`` (m) in the current state."""
        return self.task.target_distance(self.physics)


for _version, _physics in PHYSICS_VERSIONS.items():  # v0, v1: cdslm_gym.envs.config
    register(f"cdslm_gym/Reach-{_version}", "cdslm_gym.envs.tasks.reach:ReachEnv",
             kwargs=dict(_physics), backends=("mujoco", "kinematic"), max_episode_steps=300)
