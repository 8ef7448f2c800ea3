"""The scripted baseline: the paper's tip-following as a policy with SB3's ``predict``.

:class:`YardstickPolicy` drives any registered env: the feed advances by the env's
nominal step (less where the terminal joints could not follow in one step), and the
terminal section is commanded to the tip-following solver's angles at the next feed.
With SB3's ``PolicyPredictor`` protocol it is scored by ``evaluate_policy`` exactly as a
trained agent is.
"""

from __future__ import annotations

import numpy as np

from cdslm_gym.core.paths import Path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.tipfollow import METHODS, PathTooShortError, TipFollower


def feed_limit(path: Path, robot: RobotConfig, upto: float | None = None) -> float:
    """Largest feed (m), up to ``upto`` (default the arm's whole length), at which the
    exact tip-following of ``robot`` stays on ``path``: ``upto`` where the path serves it,
    else the feed at which the path runs out, by bisection (30 halvings of ``upto``).
    Where the joints would go is not asked (``check_limits=False``): a path whose far
    end would bend a joint past its limit still has its length, and the feeds an episode
    uses are checked by its reference."""
    tf = TipFollower(path, robot, check_limits=False)
    hi = robot.total_length if upto is None else float(upto)
    try:
        tf.solve(hi)
        return hi
    except PathTooShortError:
        pass
    lo = 0.0
    for _ in range(30):  # bisection on the feed at which the path runs out
        mid = 0.5 * (lo + hi)
        try:  # records solved before a failure stay valid: one follower serves all
            tf.solve(mid)
            lo = mid
        except PathTooShortError:
            hi = mid
    return lo


def baseline_follower(physics, method: str = "exact", *, spacing: float = 1e-3) -> TipFollower:
    """A fresh tip-following of ``physics.path`` (a :class:`~cdslm_gym.envs.physics.Physics`)
    for :func:`baseline_action` (``check_limits=False``: the step holds the joints at their
    limits itself); what :class:`YardstickPolicy` and the course design's baseline run
    (:meth:`ObstacleCourse.baseline_states
    <cdslm_gym.envs.tasks.obstacle_course.ObstacleCourse.baseline_states>`) both follow."""
    return TipFollower(physics.path, physics.robot, method=method, spacing=spacing,
                       check_limits=False)


def baseline_action(physics, follower: TipFollower, *, feed: float | None = None,
                    q: np.ndarray | None = None) -> np.ndarray:
    """The action (float64) that makes ``physics`` follow ``follower``'s tip-following
    (Sect. 3; a :class:`~cdslm_gym.tipfollow.TipFollower` of its path) from the current
    state: the feed advances by ``feed_step`` (halved, up to 30 times, where the
    commanded joints cannot reach the follower's angles at the new feed within
    ``max_joint_step``), and the commanded joints (the terminal pair, or all 2n) move to
    those angles (clipped to the step). ``feed`` (m) and ``q`` ((2n,) rad): a commanded
    state to take the action from instead of ``physics.feed`` and ``physics.q`` (a
    planner's look-ahead, :mod:`cdslm_gym.envs.mpc`)."""
    act = physics.action
    step, max_dq = act.feed_step, act.max_joint_step
    feed = physics.feed if feed is None else feed
    target_feed = min(feed + step, physics.max_feed)
    q_now = physics.q if q is None else q
    frac = 1.0
    for _ in range(30):  # slow the feed down where one step cannot reach the angles
        f = feed + frac * (target_feed - feed)
        if act.plain_mode == "terminal":
            dq = follower.solve(f).angles - q_now[-2:]
        else:
            dq = follower.joint_angles(f) - q_now
        if np.all(np.abs(dq) <= max_dq + 1e-12) or frac < 1e-6:
            break
        frac *= 0.5
    df = f - feed
    a_feed = df / step if act.allow_retraction else 2.0 * df / step - 1.0
    return np.concatenate([[a_feed], np.clip(dq / max_dq, -1.0, 1.0)])

__all__ = ["YardstickPolicy", "baseline_follower", "baseline_action", "feed_limit"]


class YardstickPolicy:
    """Tip-following (Sect. 3) as a policy.

    Args:
        env: the env it drives: a Gymnasium env (wrapped or not) or an SB3 ``DummyVecEnv``
            (its sub-envs are read directly, so a ``SubprocVecEnv`` cannot be used).
        method: any solver of :data:`cdslm_gym.tipfollow.METHODS` but ``"optimization"``
            (the yardstick of Fig. 8 by default is ``"yardstick"``; ``"exact"`` is the
            continuous one).
        spacing: yardstick discrete spacing (m).

    The policy reads the env's state (feed, commanded terminal angles, path), not the
    observation: it is the analytic reference, not a learned map.
    """

    def __init__(self, env, *, method: str = "exact", spacing: float = 1e-3):
        followers = tuple(m for m in METHODS if m != "optimization")
        if method not in followers:
            raise ValueError(f"method must be one of {followers}, got {method!r}")
        self.method = method
        self.spacing = spacing
        if hasattr(env, "envs"):  # DummyVecEnv
            self._envs = [e.unwrapped for e in env.envs]
        elif hasattr(env, "num_envs") and not hasattr(env, "unwrapped"):
            raise TypeError("YardstickPolicy reads its envs' state directly: use a Gymnasium "
                            "env or an SB3 DummyVecEnv, not a subprocess vector env")
        else:
            self._envs = [env.unwrapped]
        self._followers: dict[int, tuple[int, TipFollower]] = {}

    def _follower(self, i: int, env) -> TipFollower:
        key = id(env.path)
        cached = self._followers.get(i)
        if cached is None or cached[0] != key:
            cached = (key, env.baseline_follower(self.method, spacing=self.spacing))
            self._followers[i] = cached
        return cached[1]

    def action(self, env) -> np.ndarray:
        """The action (float64) for one unwrapped env in its current state
        (:meth:`CDSLMEnv.baseline_action <cdslm_gym.envs.CDSLMEnv.baseline_action>` with
        this policy's follower of the env's path)."""
        tf = self._follower(self._envs.index(env) if env in self._envs else 0, env)
        return env.baseline_action(tf)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's ``predict``: actions for the env(s) this policy drives; ``(action, state)``.

        Actions are float64 (the envs accept them) so that the exact baseline's commands are
        not rounded to float32 on their way to the joints."""
        obs = np.asarray(observation)
        actions = np.stack([self.action(e) for e in self._envs])
        return (actions[0] if obs.ndim == 1 else actions), state
