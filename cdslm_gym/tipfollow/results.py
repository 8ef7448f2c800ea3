"""A tip-following run and its metrics: :func:`follow_path` (Sect. 3-4), :func:`follow_feeds`
for an existing follower, :class:`TipFollowResult`, the one home of the tip error and body
deviation (:func:`extended_path_distance`, :func:`body_deviation`), and the optimization
peer (SQP over all joints, in the manner of Palmer et al. 2014).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from cdslm_gym.core.kinematics import cable_lengths, dh_frames, key_points
from cdslm_gym.core.paths import Path, as_path
from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.tipfollow.follower import FEED_QUANTUM, METHODS, PathTooShortError, TipFollower

__all__ = [
    "TipFollowResult",
    "follow_path",
    "follow_feeds",
    "extended_path_distance",
    "body_deviation",
]


# ---------------------------------------------------------------------------------------------
# Metrics: one home for tip error and body deviation
# ---------------------------------------------------------------------------------------------


def extended_path_distance(path: Path, points) -> np.ndarray:
    """Distance (m) from points ``(..., 3)`` to the feed line ``{(x, 0, 0): x <= 0}`` joined
    with the path: where the body of a tip-following arm belongs."""
    p = np.asarray(points, dtype=np.float64)
    radial = np.hypot(p[..., 1], p[..., 2])
    to_ray = np.where(p[..., 0] <= 0.0, radial, np.linalg.norm(p, axis=-1))
    return np.minimum(path.distance(p), to_ray)


def body_deviation(path: Path, points, *, samples: int = 9) -> np.ndarray:
    """Largest distance between any link and the extended path (feed line + path).

    Args:
        points: key points ``(..., n+1, 3)`` m.
        samples: points per link, ends included.

    Returns:
        ``(...)`` m.
    """
    samples = check_int("samples", samples, low=2, high=1000)
    k = np.asarray(points, dtype=np.float64)
    u = np.linspace(0.0, 1.0, samples)[:, None]
    a, b = k[..., :-1, None, :], k[..., 1:, None, :]
    pts = a + u * (b - a)
    d = extended_path_distance(path, pts)
    return d.reshape(d.shape[:-2] + (-1,)).max(axis=-1)


# ---------------------------------------------------------------------------------------------
# follow_path
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TipFollowResult:
    """A tip-following run. Row 0 of every per-feed array is the start (feed 0).

    Attributes:
        method: the solver.
        step: feed step s (m).
        feeds: ``(n_steps+1,)`` m.
        key_points: ``(n_steps+1, n+1, 3)`` m, K1..K(n+1) by forward kinematics.
        joint_angles: ``(n_steps+1, 2n)`` rad, the angles that reproduce ``key_points``.
        targets: ``(n_steps+1, 3)`` m, the point the terminal link was aimed at.
        chord_error: ``(n_steps+1,)`` m, ``| |target - K_n| - L |``.
        tip_error: ``(n_steps+1,)`` m, distance of the tip to the continuous path.
        body_deviation: ``(n_steps+1,)`` m, largest distance of any link to the path
            (the feed line behind the port counts as path).
        step_time: ``(n_steps,)`` s, wall time of each step's solve (and replay).
        finder_time: ``(n_steps,)`` s, the part of it spent finding the target point on the
            path (Table 2 of the paper times this; for "optimization", the whole SQP).
        limit_violations: ``(n_steps+1, 2n)`` bool, joints outside +-joint_limit.
        cable_lengths: ``(n_steps+1, n, 4)`` m, every cable's hole-to-hole length.
    """

    method: str
    step: float
    robot: RobotConfig
    path: Path = field(repr=False)
    feeds: np.ndarray = field(repr=False)
    key_points: np.ndarray = field(repr=False)
    joint_angles: np.ndarray = field(repr=False)
    targets: np.ndarray = field(repr=False)
    chord_error: np.ndarray = field(repr=False)
    tip_error: np.ndarray = field(repr=False)
    body_deviation: np.ndarray = field(repr=False)
    step_time: np.ndarray = field(repr=False)
    finder_time: np.ndarray = field(repr=False)
    limit_violations: np.ndarray = field(repr=False)
    cable_lengths: np.ndarray = field(repr=False)

    @property
    def n_steps(self) -> int:
        return len(self.step_time)

    @property
    def within_limits(self) -> bool:
        """True when no joint left +-joint_limit."""
        return not bool(self.limit_violations.any())

    @property
    def tip_rmse(self) -> float:
        """Root-mean-square tip error over the steps 1..n_steps (m)."""
        return float(np.sqrt(np.mean(self.tip_error[1:] ** 2)))

    @property
    def tip_max(self) -> float:
        return float(self.tip_error.max())

    def summary(self) -> dict:
        """Scalar metrics (SI units) for tables and JSON."""
        return {
            "method": self.method,
            "n_steps": self.n_steps,
            "step_m": self.step,
            "tip_rmse_m": self.tip_rmse,
            "tip_max_m": self.tip_max,
            "tip_mean_m": float(self.tip_error[1:].mean()),
            "chord_error_max_m": float(self.chord_error.max()),
            "body_deviation_max_m": float(self.body_deviation.max()),
            "step_time_mean_s": float(self.step_time.mean()),
            "step_time_median_s": float(np.median(self.step_time)),
            "finder_time_mean_s": float(self.finder_time.mean()),
            "within_limits": self.within_limits,
        }


def follow_path(path, robot: RobotConfig | None = None, *, step: float = 0.006,
                n_steps: int | None = None, method: str = "exact", spacing: float = 1e-3,
                tol: float = 1e-9, check_limits: bool = True) -> TipFollowResult:
    """Feed the arm along ``path`` in ``n_steps`` steps of ``step`` metres (Sect. 3-4).

    Args:
        path: a :class:`~cdslm_gym.core.paths.Path` starting at the origin, or ``(m, 3)`` waypoints.
        robot: the arm; default ``RobotConfig()`` (the paper's).
        step: feed step s (m), in (0, L].
        n_steps: number of feed steps; ``n_steps * step`` must not exceed ``n L`` (the
            base would enter the port) nor the path's length. Default: as many as the arm
            allows (``floor(n L / step)``), stopping early without error where the path ends.
        method: one of :data:`METHODS`.
        spacing: yardstick discrete spacing (m).
        tol: chord tolerance of ``"exact"`` and ``"bisection"`` (m).
        check_limits: raise ``ValueError`` at the first joint outside +-joint_limit; with
            False the violations are reported in the result.

    Returns:
        :class:`TipFollowResult`.

    Raises:
        ValueError: a bad argument, or a path shorter than one ``step`` (naming both).
    """
    path = as_path(path)
    robot = as_robot(robot)
    step = check_real("step", step, low=0.0, high=robot.link_length, low_open=True)
    auto = n_steps is None
    max_steps = int(math.floor(robot.total_length / step + 1e-9))
    if auto:
        n_steps = max_steps
    n_steps = check_int("n_steps", n_steps, low=1)
    if n_steps > max_steps:
        raise ValueError(
            f"n_steps * step must not exceed the arm's length n L = {robot.total_length} m "
            f"(the base would enter the port): n_steps must be <= {max_steps} for "
            f"step = {step} m, got {n_steps}")
    if not auto and n_steps * step > path.length + 1e-12:
        raise ValueError(
            f"the path is shorter ({path.length:.6f} m) than the requested feed n_steps * step "
            f"= {n_steps * step:.6f} m")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if path.length < step:  # not one step to take: no result, no metrics
        raise ValueError(f"path length {path.length:.6g} m is shorter than one feed step "
                         f"step = {step:g} m: use a longer path or a smaller step")
    if method == "optimization":
        if np.linalg.norm(path.start) > 1e-9:
            raise ValueError(
                f"path must start at the entry port (the origin), got start "
                f"{path.start.tolist()} m; use path.shifted(-path.start)")
        feeds, angles, times, targets = _follow_optimization(path, robot, step, n_steps, auto,
                                                            tol)
        finder = times
    else:
        tf = TipFollower(path, robot, method=method, spacing=spacing, tol=tol,
                         check_limits=check_limits)
        feeds, angles, times, targets = [0.0], [np.zeros(robot.n_joints)], [], [np.zeros(3)]
        finder = []
        for i in range(1, n_steps + 1):
            f = i * step
            f0 = tf.finder_time
            t0 = time.perf_counter()
            try:
                tf.solve(f)
                q = tf.joint_angles(f)
            except PathTooShortError:
                if auto:
                    break
                raise
            times.append(time.perf_counter() - t0)
            finder.append(tf.finder_time - f0)
            feeds.append(f)
            angles.append(q)
            targets.append(tf.solve(f).target)
        if len(feeds) == 1:  # the path ends before the tip's first step
            raise ValueError(f"path length {path.length:.6g} m does not serve one feed step "
                             f"step = {step:g} m (the tip runs off its end): use a longer "
                             f"path or a smaller step")
    return _make_result(method, step, robot, path, feeds, angles, times, finder, targets)


def _make_result(method, step, robot, path, feeds, angles, times, finder,
                 targets) -> TipFollowResult:
    """The :class:`TipFollowResult` of a run: forward kinematics and the metrics."""
    feeds = np.asarray(feeds)
    angles = np.asarray(angles)
    kp = key_points(angles, robot, feed=feeds)
    targets = np.asarray(targets)
    chord = np.abs(np.linalg.norm(targets - kp[:, -2], axis=-1) - robot.link_length)
    chord[0] = 0.0
    tip_error = path.distance(kp[:, -1])
    return TipFollowResult(
        method=method, step=step, robot=robot, path=path, feeds=feeds, key_points=kp,
        joint_angles=angles, targets=targets, chord_error=chord, tip_error=tip_error,
        body_deviation=body_deviation(path, kp), step_time=np.asarray(times),
        finder_time=np.asarray(finder),
        limit_violations=np.abs(angles) > robot.joint_limit + 1e-12,
        cable_lengths=cable_lengths(angles, robot))


def follow_feeds(follower: TipFollower, feeds, *, step: float) -> TipFollowResult:
    """:func:`follow_path`'s result for an existing follower at given feeds: the records
    the follower already holds are reused, the others solved (and kept).

    Args:
        follower: a :class:`TipFollower` (not ``"optimization"``).
        feeds: ``(F,)`` m, increasing from 0, within [0, n L].
        step: the nominal feed step (m) recorded in the result (``TipFollowResult.step``).

    Returns:
        :class:`TipFollowResult` whose ``step_time`` and ``finder_time`` are the time this
        call spent per feed (a record the follower held costs only its look-up).

    Raises:
        PathTooShortError: the path ends before the last feed.
        ValueError: bad feeds, or a joint beyond its limit with ``check_limits``.
    """
    if not isinstance(follower, TipFollower):
        raise TypeError(f"follower must be a TipFollower, got {type(follower).__name__}")
    f = np.asarray(feeds, dtype=np.float64)
    if f.ndim != 1 or f.size < 2 or f[0] != 0.0 or np.any(np.diff(f) <= 0.0) \
            or f[-1] > follower.max_feed + FEED_QUANTUM:
        raise ValueError(f"feeds must increase from 0 to at most n L = {follower.max_feed} m "
                         f"(at least 2 of them), got {f.size} feeds from "
                         f"{f[:1].tolist()} to {f[-1:].tolist()}")
    step = check_real("step", step, low=0.0, high=follower.robot.link_length, low_open=True)
    robot = follower.robot
    angles, times, finder, targets = [np.zeros(robot.n_joints)], [], [], [np.zeros(3)]
    for x in f[1:].tolist():
        f0 = follower.finder_time
        t0 = time.perf_counter()
        rec = follower.solve(x)
        q = follower.joint_angles(x)
        times.append(time.perf_counter() - t0)
        finder.append(follower.finder_time - f0)
        angles.append(q)
        targets.append(rec.target)
    return _make_result(follower.method, step, robot, follower.path, f, angles, times, finder,
                        targets)


def _key_point_jacobian(theta: np.ndarray, robot: RobotConfig, feed: float):
    """Key points ``(n+1, 3)`` and their Jacobian ``(n+1, 3, 2n)`` w.r.t. the joint angles."""
    frames = dh_frames(theta, robot, feed=feed)
    origins = frames[:, :3, 3]
    axes = frames[:, :3, 2]  # joint i turns about z of frame i-1
    kp = origins[::2]
    n_j = robot.n_joints
    jac = np.zeros((kp.shape[0], 3, n_j))
    for k in range(1, kp.shape[0]):
        i = np.arange(2 * k)  # joints before K(k+1)
        jac[k, :, : 2 * k] = np.cross(axes[i], kp[k] - origins[i]).T
    return kp, jac


def _follow_optimization(path: Path, robot: RobotConfig, step: float, n_steps: int,
                         auto: bool, tol: float):
    """Palmer et al. (2014)-style SQP: at each feed, SLSQP over all 2n joint variables
    minimises the sum of squared distances of the key points to the extended path, warm
    started from the previous step, with the joint limits as bounds. It stops when the
    objective changes by less than ``(tol / 10)^2`` (m^2)."""
    n_j = robot.n_joints
    lim = robot.joint_limit
    bounds = [(-lim, lim)] * n_j
    theta = np.zeros(n_j)
    feeds, angles, times, targets = [0.0], [theta.copy()], [], [np.zeros(3)]

    def objective(x, feed):
        kp, jac = _key_point_jacobian(x, robot, feed)
        d_path, arc = path.closest(kp)
        foot = path.point_at(arc)
        on_ray = np.where(kp[:, :1] <= 0.0, kp * [1.0, 0.0, 0.0], 0.0)
        d_ray = np.linalg.norm(kp - on_ray, axis=1)
        near = np.where((d_ray < d_path)[:, None], on_ray, foot)
        r = kp - near
        return float(np.sum(r * r)), 2.0 * np.einsum("kc,kcj->j", r, jac)

    for i in range(1, n_steps + 1):
        f = i * step
        t0 = time.perf_counter()
        res = minimize(objective, theta, args=(f,), jac=True, method="SLSQP", bounds=bounds,
                       options={"ftol": (0.1 * tol) ** 2, "maxiter": 500})
        times.append(time.perf_counter() - t0)
        theta = res.x
        feeds.append(f)
        angles.append(theta.copy())
        kp = key_points(theta, robot, feed=f)
        _, arc = path.closest(kp[-1])
        if auto and arc >= path.length - 1e-9:
            break
        targets.append(path.point_at(arc))
    return feeds, angles, times, targets[: len(feeds)]
