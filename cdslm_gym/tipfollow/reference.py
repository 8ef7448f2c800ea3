"""The exact tip-following configuration tabulated on a feed grid (:class:`ReferenceTable`),
the reference of the environments' rewards.
"""

from __future__ import annotations

import math

import numpy as np

from cdslm_gym.core.kinematics import key_points
from cdslm_gym.core.paths import Path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import check_real
from cdslm_gym.tipfollow.follower import TipFollower, feed_key
from cdslm_gym.tipfollow.record_kernels import reference_deviation

__all__ = ["ReferenceTable"]


class ReferenceTable:
    """The exact tip-following configuration tabulated on a feed grid, for rewards.

    At feeds ``0, d, 2 d, ..`` up to ``max_feed`` (``d = L / m`` for an integer m, so that
    ``f - L`` falls on the grid and each record is one sphere-path solve) the table holds
    the key points, the joint angles and the tip's arc length of
    ``TipFollower(path, robot, method=method)``. :meth:`at` interpolates linearly in feed;
    between grid feeds the interpolated tip leaves the path by at most about
    ``d^2 kappa / 8`` (0.1 um for d = 0.5 mm, kappa = 10 /m).

    Each grid feed's record needs only the one a link length before it, also on the grid,
    so the table costs one solve per grid feed; the joint angles of a grid feed are the
    records ``(n - k) L`` before it, gathered (the same records
    :meth:`TipFollower.joint_angles` replays).

    Args:
        path, robot: as :class:`TipFollower`.
        max_feed: m, in (0, n L].
        resolution: target grid spacing (m); rounded so that L / d is an integer.
        method: the tip-following solver ("exact" by default).
        follower: a :class:`TipFollower` of this path, robot and method whose records to
            reuse (and extend); default a new one. A course builds its reference, its
            check and the environment's table from one follower.
    """

    def __init__(self, path, robot: RobotConfig | None = None, *, max_feed: float,
                 resolution: float = 5e-4, method: str = "exact",
                 follower: TipFollower | None = None):
        if follower is None:
            follower = TipFollower(path, robot, method=method)
        elif not isinstance(follower, TipFollower):
            raise TypeError(f"follower must be a TipFollower or None, got "
                            f"{type(follower).__name__}")
        elif follower.method != method or (robot is not None and follower.robot != robot) \
                or (follower.path is not path and isinstance(path, Path)):
            raise ValueError(f"follower must follow this path with this robot and method "
                             f"{method!r}, got one with method {follower.method!r}")
        self.follower = follower
        self.robot = self.follower.robot
        self.path = self.follower.path
        L = self.robot.link_length
        n = self.robot.n_sections
        self.max_feed = check_real("max_feed", max_feed, low=0.0, high=self.robot.total_length,
                                   low_open=True)
        resolution = check_real("resolution", resolution, low=1e-6, high=L)
        m = max(1, int(round(L / resolution)))
        self.spacing = L / m
        n_grid = int(math.ceil(self.max_feed / self.spacing - 1e-9))
        self.feeds = np.arange(n_grid + 1) * self.spacing
        self.feeds[-1] = min(self.feeds[-1], self.robot.total_length)
        feeds = self.feeds.tolist()
        # in increasing feed: each solve finds the record a link length before it in place
        recs = self.follower.solve_many(feeds)
        term = np.array([r.angles for r in recs])  # (N+1, 2)
        keys = np.array([feed_key(f) for f in feeds], dtype=np.int64)
        back = (n - 1 - np.arange(n)) * self.follower.link_key  # (n,) key offset of section k
        rows = np.arange(len(feeds))[:, None] - (n - 1 - np.arange(n))[None] * m  # (N+1, n)
        want = keys[:, None] - back[None]  # the record keys joint_angles(f) replays
        on_grid = rows >= 0
        same = np.where(on_grid, keys[np.maximum(rows, 0)] == want, want <= 0)
        q = np.where((on_grid & (want > 0))[..., None], term[np.maximum(rows, 0)], 0.0)
        q = q.reshape(len(feeds), 2 * n)
        off = np.flatnonzero(~same.all(axis=1))
        for i in off.tolist():  # keys off the grid's
            q[i] = self.follower.joint_angles(feeds[i])
        self.joint_angles = q
        # the body follows the tip: K_j at feed f is the record's tip (n + 1 - j) L before
        # (on the feed line before feed 0), the same chain of records forward kinematics
        # of the replayed angles walks (equal to it to ~1e-15 m)
        tips = np.array([r.tip for r in recs])  # (N+1, 3)
        lag = n - np.arange(n + 1)  # K_1 .. K_(n+1): link lengths behind the tip
        rows_k = np.arange(len(feeds))[:, None] - lag[None] * m
        kp = np.where((rows_k >= 0)[..., None], tips[np.maximum(rows_k, 0)], 0.0)
        kp[..., 0] = np.where(rows_k >= 0, kp[..., 0], self.feeds[:, None] - lag[None] * L)
        if off.size:
            kp[off] = key_points(q[off], self.robot, feed=self.feeds[off])
        self.key_points = kp
        self.tip_arcs = np.array([max(r.arc, 0.0) for r in recs])
        self.tip_arcs[0] = 0.0
        self._tip_errors: np.ndarray | None = None
        self._kernel_tables: tuple | None = None
        self._arc_table: np.ndarray | None = None

    @classmethod
    def from_arrays(cls, path, robot: RobotConfig | None = None, *, max_feed: float,
                    spacing: float, feeds, joint_angles, key_points, tip_arcs,
                    tip_errors=None, method: str = "exact") -> ReferenceTable:
        """A table from the arrays of one made before (an on-disk course,
        :mod:`cdslm_gym.courses.cache`): the same grid, angles, key points and arcs, not
        solved again. Its :attr:`follower` is a fresh ``TipFollower(path, robot,
        method=method)`` (it solves what is asked of it on demand).

        Raises:
            ValueError: arrays whose shapes disagree with the grid or the robot.
        """
        self = cls.__new__(cls)
        self.follower = TipFollower(path, robot, method=method)
        self.robot, self.path = self.follower.robot, self.follower.path
        n = self.robot.n_sections
        self.max_feed = check_real("max_feed", max_feed, low=0.0,
                                   high=self.robot.total_length, low_open=True)
        self.spacing = check_real("spacing", spacing, low=1e-6, high=self.robot.link_length)
        self.feeds = np.asarray(feeds, dtype=np.float64)
        rows = self.feeds.shape[0] if self.feeds.ndim == 1 else -1
        shapes = {"joint_angles": (rows, 2 * n), "key_points": (rows, n + 1, 3),
                  "tip_arcs": (rows,), "tip_errors": (rows,)}
        given = {"joint_angles": joint_angles, "key_points": key_points,
                 "tip_arcs": tip_arcs, "tip_errors": tip_errors}
        for name, value in given.items():
            if value is None and name == "tip_errors":
                continue
            a = np.asarray(value, dtype=np.float64)
            if rows < 2 or a.shape != shapes[name]:
                raise ValueError(f"{name} must have shape {shapes[name]} (feeds: "
                                 f"{self.feeds.shape}), got {a.shape}")
            given[name] = a
        self.joint_angles, self.key_points = given["joint_angles"], given["key_points"]
        self.tip_arcs = given["tip_arcs"]
        self._tip_errors = given["tip_errors"]
        self._kernel_tables = None
        self._arc_table = None
        return self

    @property
    def tip_errors(self) -> np.ndarray:
        """Distance (m) of each grid feed's reference tip from the path, ``(N+1,)``: the
        reference's own tracking error (~1e-10 m for ``"exact"``), computed on first use.
        Each tip's foot is at its own arc (to ~1e-10 m), so the local search from there
        (:meth:`~cdslm_gym.core.paths.Path.closest_near_many`) is the global distance, 100x
        cheaper than :meth:`~cdslm_gym.core.paths.Path.distance`."""
        if self._tip_errors is None:
            self._tip_errors = self.path.closest_near_many(self.key_points[:, -1],
                                                           self.tip_arcs)[0]
        return self._tip_errors

    @tip_errors.setter
    def tip_errors(self, value) -> None:
        # kept for the environment's older ``ref.tip_errors = ..`` of the same quantity
        self._tip_errors = np.asarray(value, dtype=np.float64)
        self._kernel_tables = None

    @property
    def goal_arc(self) -> float:
        """Arc length (m) of the reference tip at ``max_feed``."""
        return float(self.tip_arcs[-1])

    @property
    def kernel_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The arguments of :func:`~cdslm_gym.tipfollow.record_kernels.reference_deviation`
        (the environments' per-step interpolation): key points ``(N+1, n+1, 3)`` m, their
        differences between grid feeds ``(N, n+1, 3)`` m, :attr:`tip_errors` ``(N+1,)`` m
        (contiguous float64) and the last grid feed (m); built on first use."""
        if self._kernel_tables is None:
            self._kernel_tables = (
                np.ascontiguousarray(self.key_points), np.diff(self.key_points, axis=0),
                np.ascontiguousarray(self.tip_errors, dtype=np.float64), float(self.feeds[-1]))
        return self._kernel_tables

    def at(self, feed: float) -> tuple[np.ndarray, float]:
        """Key points ``(n+1, 3)`` m and tip arc (m) of the reference at ``feed`` (m,
        clamped to the table's range), by the environments' interpolation kernel
        (:func:`~cdslm_gym.tipfollow.record_kernels.reference_deviation`, with the tip arcs
        in place of the tip errors)."""
        feed = check_real("feed", feed)
        kp, dkp, _, last = self.kernel_tables
        if self._arc_table is None:
            self._arc_table = np.ascontiguousarray(self.tip_arcs, dtype=np.float64)
        out = np.empty(kp.shape[1:])
        arc, _, _ = reference_deviation(kp, dkp, self._arc_table, self.spacing, last, feed,
                                        out, out)
        return out, float(arc)
