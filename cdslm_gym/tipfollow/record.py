"""Record and replay of the terminal section's joint variables by feed position, for any
command (an agent, a baseline): the "snake game" of Sect. 3 behind the environments' body.
"""

from __future__ import annotations

import math

import numpy as np

from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.tipfollow import record_kernels
from cdslm_gym.tipfollow.follower import FEED_QUANTUM

__all__ = ["FeedRecord"]


# ---------------------------------------------------------------------------------------------
# Record and replay for any terminal-section command (the environments' body)
# ---------------------------------------------------------------------------------------------


class FeedRecord:
    """The terminal section's joint variables recorded by feed position, and their replay.

    This is the "snake game" of Sect. 3 for commands that come from anywhere (an agent, a
    baseline): :meth:`write` stores the terminal section's two angles at a feed; section k
    at feed f replays the record at ``f - (n - k) L``, linearly interpolated between
    recorded feeds, zero on the feed line (feed <= 0). Writing at a feed below the last
    one (a retraction) drops the record beyond it: the terminal section writes new history.

    Args:
        robot: the arm.
    """

    def __init__(self, robot: RobotConfig | None = None):
        self.robot = as_robot(robot)
        self.reset()

    def reset(self) -> None:
        """Forget everything: the arm is straight, feed 0."""
        self._feeds = np.zeros(64)
        self._angles = np.zeros((64, 2))
        self._n = 1
        self._out = np.empty(self.robot.n_joints)

    def __len__(self) -> int:
        return self._n

    @property
    def feeds(self) -> np.ndarray:
        """Recorded feeds (m), increasing."""
        return self._feeds[:self._n].copy()

    @property
    def angles(self) -> np.ndarray:
        """Recorded terminal angles, ``(m, 2)`` rad."""
        return self._angles[:self._n].copy()

    def write(self, feed: float, angles) -> None:
        """Record the terminal section's ``angles`` (2,) rad at ``feed`` (m, >= 0)."""
        a0, a1 = float(angles[0]), float(angles[1])
        feed = float(feed)
        if not (math.isfinite(feed) and math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"feed and angles must be finite, got {feed}, {(a0, a1)}")
        if feed < 0.0:
            raise ValueError(f"feed must be >= 0, got {feed}")
        feeds, angles, n = self.kernel_buffers()
        self.set_count(record_kernels.record_write(feeds, angles, n, feed, a0, a1, FEED_QUANTUM))

    def kernel_buffers(self) -> tuple[np.ndarray, np.ndarray, int]:
        """``(feeds (K,), angles (K, 2), count)``: the record's arrays, with room for one
        more record, for a compiled writer
        (:func:`~cdslm_gym.tipfollow.record_kernels.record_write`, as in
        the env's :func:`cdslm_gym.envs.step_kernels.command`), which gives the new count to
        :meth:`set_count`."""
        if self._n >= self._feeds.size:  # room for one more: double it
            self._feeds = np.concatenate([self._feeds, np.zeros(self._feeds.size)])
            self._angles = np.concatenate([self._angles, np.zeros_like(self._angles)])
        return self._feeds, self._angles, self._n

    def set_count(self, n: int) -> None:
        """The record's count after a compiled write into :meth:`kernel_buffers`."""
        self._n = n

    def at(self, feed: float) -> tuple[float, float]:
        """The recorded terminal angles at ``feed`` (interpolated; zero for feed <= 0)."""
        out = np.empty(2)
        record_kernels.record_replay(self._feeds, self._angles, self._n, float(feed), 1, 0.0, 0.0,
                               out)
        return float(out[0]), float(out[1])

    def replay(self, feed: float, *, guide_tolerance: float = 0.0) -> np.ndarray:
        """All 2n joint angles at ``feed``: section k from the record at ``feed - (n-k) L``,
        zero where that feed is at most ``guide_tolerance`` (m; the section is still on the
        feed line). ``(2n,)`` rad, a new array."""
        r = self.robot
        record_kernels.record_replay(self._feeds, self._angles, self._n, float(feed), r.n_sections,
                               r.link_length, guide_tolerance, self._out)
        return self._out.copy()
