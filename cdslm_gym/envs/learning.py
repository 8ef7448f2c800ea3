"""The env's learning features (issue #14), joined to :class:`~cdslm_gym.envs.CDSLMEnv`
as a mixin: the residual modes' step (:mod:`cdslm_gym.envs.residual`), the body
observation appended to the task's (``observe_body``), the earlier steps' observations
(``observe_history``) and the physics' randomization per reset
(:mod:`cdslm_gym.envs.randomization`). Each is off by default and then costs the
default step one attribute test.
"""

from __future__ import annotations

import mujoco
import numpy as np

from cdslm_gym.envs.randomization import PhysicsRandomizer, as_randomization
from cdslm_gym.envs.residual import ResidualCommand

__all__ = ["LearningFeatures"]


class LearningFeatures:
    """The env's residual step, body observation and randomization (the env's Action
    Space, Observation Space and Randomization sections)."""

    def _init_learning(self, randomize) -> None:
        """After the argument groups: the randomizer (None: off) and the residual command
        (None: a plain mode)."""
        self.randomization = as_randomization(randomize)
        self._randomizer = (PhysicsRandomizer(self.randomization, self.physics_config)
                            if self.randomization.active else None)
        act = self.action_config
        self._residual = (ResidualCommand(act.residual_scale, act.residual_base,
                                          n_joints=self.robot.n_joints, robot=self.robot)
                          if act.residual else None)
        self._body_obs = None  # the last finite state's body observation (observe_body)
        self._history = None if self.observe_history == 0 else []  # newest first

    def _stacked(self, obs: np.ndarray, fresh: bool = False) -> np.ndarray:
        """``observe_history`` = h > 0: ``obs`` followed by the h observations before it,
        the most recent first (at reset, ``fresh``: h copies of the reset observation, as
        Gymnasium's ``FrameStackObservation(padding_type="reset")``)."""
        frame = np.array(obs, dtype=np.float32)  # a copy: the kernels reuse their buffers
        h = self.observe_history
        self._history = [frame] * (h + 1) if fresh else [frame] + self._history[:h]
        return np.concatenate(self._history)

    def _residual_command(self, a: np.ndarray):
        """The physics stepped in a residual mode: the command is the exact baseline's
        action plus the correction (:class:`~cdslm_gym.envs.residual.ResidualCommand`).
        Returns ``((baseline action, residual), |a|^2, clipped, limit hits)`` for
        :meth:`step`, which puts the two terms in ``info`` (``baseline_action``,
        ``residual``); ``reward_ctrl`` and ``action_clipped`` are the agent's action's
        (the correction), plus the command's clipped entries."""
        command, base, residual, action_sq, res_clipped = self._residual.command(self.physics, a)
        _, clipped, limit_hits = self.physics.step(command)
        return (base, residual), action_sq, clipped + res_clipped, limit_hits

    def _observation(self) -> np.ndarray:
        """The task's observation, with ``observe_body`` the body's entries after it."""
        obs = self.task.get_observation(self.physics)
        if not self.observe_body:
            return obs
        self._body_obs = self.physics.body_observation()
        return np.concatenate([obs, self._body_obs])

    def _randomize(self, options: dict | None) -> dict | None:
        """The episode's physics draw (``randomize``), applied to its model; None where
        randomization is off (``options={"randomize": False}`` at reset: the nominal
        model this episode)."""
        rnd = self._randomizer
        if rnd is None:
            return None
        if options is not None and not options.get("randomize", True):
            sim = self.physics.sim
            rnd.restore(sim)
            mujoco.mj_forward(sim.model, sim.data)
            return None
        physics = self.physics
        return rnd.apply(physics.sim, physics.tip_body, self.np_random)
