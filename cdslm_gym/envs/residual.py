"""Residual control on the exact baseline (``action_mode="residual_terminal"`` or
``"residual_full"``): the agent's action is a correction added to the action the exact
tip-following baseline would take (:func:`~cdslm_gym.envs.baseline.baseline_action`, Sect.
3) in the plain mode (``"terminal"`` or ``"full"``). With ``residual_base="integral"``
(``"residual_full"`` only) the base is the closed-loop integral peer's action instead
(:class:`~cdslm_gym.envs.peers.IntegralPeer`: the exact baseline plus an integral term on
each joint's measured error), so that the agent learns only what joint-space feedback
misses; with ``residual_base="retimed"`` the retimed peer's
(:class:`~cdslm_gym.envs.peers.RetimedPeer`: the baseline's step shortened for the
drive); with ``residual_base="aimed"`` the aimed peer's
(:class:`~cdslm_gym.envs.peers.AimedPeer`: the integral peer with the free sections
re-aimed from the measured sections in the guide tube); with ``residual_base="tube"`` the
tube peer's (:class:`~cdslm_gym.envs.peers.TubePeer`: the integral peer that also holds
the sections in the guide tube straight; ``command_tube=True``); with ``residual_base="tip"``
the tip peer's (:class:`~cdslm_gym.envs.peers.TipPeer`: the tube peer with its setpoints
shifted by an integral of the tip's error; ``command_tube=True``); with
``residual_base="retimed_tip"`` the retimed-tip peer's
(:class:`~cdslm_gym.envs.peers.RetimedTipPeer`: the retimed peer's commands shifted by an
integral of the tip's error). The analytic command and the
learned correction stay two named terms, ``info["baseline_action"]`` and
``info["residual"]``, whose sum is the command, so that a zero correction is the baseline
to the bit and both can be logged apart.
"""

from __future__ import annotations

import numpy as np

from cdslm_gym.envs.baseline import baseline_action, baseline_follower
from cdslm_gym.envs.config import SETPOINT_BASES
from cdslm_gym.envs.peers import (
    AIMED_BETA,
    AIMED_KI,
    RETIMED_LEAD,
    TUBE_KI,
    AimedTerm,
    IntegralTerm,
    RetimedTerm,
    RetimedTipTerm,
    TipTubeTerm,
    closed_loop_action,
    closed_loop_step,
)

__all__ = ["ResidualCommand"]


class ResidualCommand:
    """The residual modes' command, owned by the env: an exact follower of the episode's
    path (made at reset, :func:`~cdslm_gym.envs.baseline.baseline_follower`, the same as
    :class:`~cdslm_gym.envs.baseline.YardstickPolicy`'s default) and the correction's
    scale.

    Args:
        scale: the :class:`~cdslm_gym.envs.config.ActionConfig`'s ``residual_scale``: the
            fraction of the plain action's range (+-1) a +-1 correction spans.
        base: ``"exact"`` (the open-loop baseline), ``"integral"`` (the integral peer,
            gain ``ki``, per step), ``"retimed"`` (the retimed peer, its default lead) or
            ``"aimed"`` (the aimed peer, its default gain and smoothing), ``"tube"`` (the
            tube peer, its default gains), ``"tip"`` (the tip peer, its default gains) or
            ``"retimed_tip"`` (the retimed-tip peer, its defaults).
        n_joints: 2n (``"integral"``).
        robot: the arm (``"retimed"``, ``"aimed"``, ``"tip"``, ``"retimed_tip"``).
        setpoint: ``residual_setpoint`` (``"integral"``, ``"tube"`` or ``"tip"``): the joint entries
            of the correction shift the setpoint the integral term tracks, by
            ``scale * clip(a, -1, 1) * max_joint_step`` rad, instead of being added to
            the command (:class:`~cdslm_gym.envs.config.ActionConfig`).
        max_joint_step: rad per plain action unit (``setpoint``).
    """

    def __init__(self, scale: float, base: str = "exact", *, n_joints: int = 0,
                 ki: float = 0.2, robot=None, setpoint: bool = False,
                 max_joint_step: float = 0.0):
        self.scale = float(scale)
        self.base = base
        if setpoint and base not in SETPOINT_BASES:
            raise ValueError(f"setpoint=True needs a base of {SETPOINT_BASES}, got {base!r}")
        self.setpoint = bool(setpoint)
        self.max_joint_step = float(max_joint_step)
        self.follower = None
        self._path = None
        def follower():  # the term reads the current path's follower
            return self.follower

        # the closed-loop base's correction (None: the open-loop exact baseline)
        self._term = (IntegralTerm(n_joints, ki, follower) if base == "integral"
                      else RetimedTerm(RETIMED_LEAD, follower, robot.n_sections)
                      if base == "retimed"
                      else AimedTerm(robot, AIMED_KI, AIMED_BETA, follower) if base == "aimed"
                      else IntegralTerm(n_joints, TUBE_KI, follower, TUBE_KI) if base == "tube"
                      else TipTubeTerm(robot, follower) if base == "tip"
                      else RetimedTipTerm(robot, follower) if base == "retimed_tip"
                      else None)

    def reset(self, physics) -> None:
        """A follower of ``physics.path`` (kept while the path is the same object)."""
        if self.follower is None or physics.path is not self._path:
            self.follower = baseline_follower(physics)
            self._path = physics.path
        if self._term is not None:
            self._term.reset()

    def base_action(self, physics, offset: np.ndarray | None = None) -> np.ndarray:
        """The base's plain action in the current state; with ``offset`` ((2n,) rad, the
        ``setpoint`` mode's) the integral term tracks the reference plus ``offset`` and
        the peer commands the reference plus ``offset`` plus the term."""
        if self._term is None:
            return baseline_action(physics, self.follower)
        if physics.feed == 0.0:  # as the peer: a fresh term at the tube's exit
            self._term.reset()
        if offset is None:
            return closed_loop_action(physics, self.follower, self._term)
        term = self._term
        return closed_loop_action(physics, self.follower,
                                  lambda ph, f, ref: term(ph, f, ref, offset) + offset)

    @property
    def previewable(self) -> bool:
        """Whether :meth:`preview` serves this base: one without a state (``"exact"``) or
        with the integral term alone (``"integral"``), without the setpoint mode."""
        return self.base in ("exact", "integral") and not self.setpoint

    def preview(self, physics) -> tuple[np.ndarray, np.ndarray | None]:
        """The base's plain action in the current state as :meth:`command` will take it,
        without advancing the base's state (a planner's look, :mod:`cdslm_gym.envs.mpc`):
        ``(action, correction)``, the correction the closed-loop base adds to the
        reference this step ((2n,) rad, after the term's update) or None (the exact
        base).

        Raises:
            ValueError: a base that is not :attr:`previewable`."""
        if not self.previewable:
            raise ValueError(f"only the 'exact' and 'integral' bases (without "
                             f"residual_setpoint) can be previewed, got {self.base!r}"
                             + (" with residual_setpoint" if self.setpoint else ""))
        term = self._term
        if term is None:
            return baseline_action(physics, self.follower), None
        saved = term.integral.copy(), term.tube_integral.copy()
        try:
            if physics.feed == 0.0:  # as base_action: a fresh term at the tube's exit
                term.reset()
            return closed_loop_step(physics, self.follower, term)
        finally:
            term.integral[:], term.tube_integral[:] = saved

    def command(self, physics, action: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                             np.ndarray, float, int]:
        """``(command, baseline, residual, |clipped action|^2, clipped entries)`` for the
        agent's ``action`` (float64, finite, the action space's shape) in the current
        state: ``baseline`` is the exact baseline's plain action, ``residual =
        scale * clip(action, -1, 1)`` (the feed's entry 0 on the step where the base's
        feed reaches ``max_feed``, so that the episode ends with the path) and ``command
        = baseline + residual`` (float64, in
        plain action units; the step clips it to [-1, 1] as any plain action). With
        ``setpoint`` the joint entries shift the base's setpoint: ``baseline`` is then the
        peer's action with that setpoint, and ``residual`` holds the feed's entry only.

        Raises:
            ValueError: the action is not finite.
        """
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action.tolist()}")
        clipped_action = np.clip(action, -1.0, 1.0)
        clipped = int(np.count_nonzero(clipped_action != action))
        residual = self.scale * clipped_action
        if self.setpoint:  # the joint entries move the peer's setpoint, not its command
            joints = residual[1:]
            offset = joints * self.max_joint_step if np.any(joints) else None
            base = self.base_action(physics, offset)
            residual = np.concatenate([residual[:1], np.zeros_like(joints)])
        else:
            base = self.base_action(physics)
        if _reaches_the_end(physics, base[0]):
            residual[0] = 0.0  # the path's last step: the episode ends where the base's does
        return base + residual, base, residual, float(clipped_action @ clipped_action), clipped


def _reaches_the_end(physics, base_feed: float) -> bool:
    """Whether the base's feed action reaches ``max_feed`` this step. There the feed takes
    no correction: the base's feed steps are the remaining length, so a slowing correction
    would leave a shorter remainder every step (the feed approaches ``max_feed`` without
    reaching it, and the episode runs to its step limit; measured on the held-out suite
    with a policy trained 100 k steps: 400 steps on 2 of 9 cases instead of 126)."""
    act = physics.action
    df = base_feed * act.feed_step if act.allow_retraction else \
        (base_feed + 1.0) / 2.0 * act.feed_step
    return physics.feed + df >= physics.max_feed - 1e-12
