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

from cdslm_gym.envs.config import check_bool
from cdslm_gym.envs.randomization import PhysicsRandomizer, as_randomization
from cdslm_gym.envs.residual import ResidualCommand

__all__ = ["LearningFeatures"]


class LearningFeatures:
    """The env's residual step, body observation and randomization (the env's Action
    Space, Observation Space and Randomization sections)."""

    def _init_learning(self, randomize, relative_reward: bool = False) -> None:
        """After the argument groups: the randomizer (None: off), the residual command
        (None: a plain mode) and the relative reward's state."""
        self.randomization = as_randomization(randomize)
        self._randomizer = (PhysicsRandomizer(self.randomization, self.physics_config)
                            if self.randomization.active else None)
        act = self.action_config
        self._residual = (ResidualCommand(act.residual_scale, act.residual_base,
                                          n_joints=self.robot.n_joints, robot=self.robot,
                                          setpoint=act.residual_setpoint,
                                          max_joint_step=act.max_joint_step)
                          if act.residual else None)
        self._body_obs = None  # the last finite state's body observation (observe_body)
        # the task's observation alone, or with entries appended (_observation)
        self._extended_obs = (self.observe_body or self.observe_feed_remaining
                              or self.observe_section_exits)
        # the cap (m) of the feed entries (observe_feed_remaining, observe_section_exits)
        self._feed_entry_cap = 2.0 * act.feed_step
        self._history = None if self.observe_history == 0 else []  # newest first
        self.relative_reward = check_bool("relative_reward", relative_reward)
        if self.relative_reward and self._residual is None:
            raise ValueError(f"relative_reward=True needs a residual action mode (the base "
                             f"whose reward it subtracts): pass action_mode="
                             f"'residual_terminal' or 'residual_full', got "
                             f"{act.action_mode!r}")
        self._shadow = None  # the second env that runs the base alone (relative_reward)
        self._seed_stream = None  # the generator the episodes' seeds come from
        self._base_rewards: list[float] = []
        self._episode_step = 0

    # ------------------------------------------------------------------ relative reward
    def _relative_reset(self, seed, options) -> None:
        """``relative_reward``: the episode's seed drawn from the env's stream (reset with
        a seed: a new stream), the env's generator made from it, and the base run alone
        on the second env reset with that seed to the episode's end: its rewards by step
        (the same world and physics draw, the same state at every step)."""
        if seed is not None or self._seed_stream is None:
            self._seed_stream = self.np_random
        episode_seed = self.episode_seed = int(self._seed_stream.integers(2**63 - 1))
        self.np_random = np.random.Generator(np.random.PCG64(
            np.random.SeedSequence(episode_seed)))  # as Gymnasium's seeding makes it
        shadow = self._shadow
        if shadow is None:
            kwargs = dict(self._ezpickle_kwargs, relative_reward=False, render_mode=None)
            shadow = self._shadow = type(self)(*self._ezpickle_args, **kwargs)
        shadow.reset(seed=episode_seed, options=options)
        spec = getattr(self, "spec", None)
        limit = getattr(spec, "max_episode_steps", None) or 100_000
        zero = np.zeros(shadow.action_space.shape)
        rewards = []
        for _ in range(limit):
            _, reward, terminated, _, _ = shadow.step(zero)
            rewards.append(float(reward))
            if terminated:
                break
        self._base_rewards = rewards
        self._episode_step = 0

    def _relative_step(self, out: tuple) -> tuple:
        """The step's return with the base's reward of the same step subtracted (0 past
        the base's episode end) and in ``info["base_reward"]``."""
        obs, reward, terminated, truncated, info = out
        k = self._episode_step
        base = self._base_rewards[k] if k < len(self._base_rewards) else 0.0
        self._episode_step = k + 1
        info["base_reward"] = base
        return obs, reward - base, terminated, truncated, info

    def _stacked(self, obs: np.ndarray, fresh: bool = False) -> np.ndarray:
        """``observe_history`` = h > 0: ``obs`` followed by the h observations before it,
        the most recent first (at reset, ``fresh``: h copies of the reset observation, as
        Gymnasium's ``FrameStackObservation(padding_type="reset")``)."""
        frame = np.array(obs, dtype=np.float32)  # a copy: the kernels reuse their buffers
        h = self.observe_history
        self._history = [frame] * (h + 1) if fresh else [frame] + self._history[:h]
        return np.concatenate(self._history)

    @property
    def residual_command(self):
        """The residual modes' :class:`~cdslm_gym.envs.residual.ResidualCommand` (its
        base, follower and scale; :meth:`~cdslm_gym.envs.residual.ResidualCommand.preview`
        for a planner), or None in a plain mode."""
        return self._residual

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
        """The task's observation, with ``observe_body`` the body's entries after it and
        with ``observe_feed_remaining`` the feed left to the episode's end last."""
        obs = self.task.get_observation(self.physics)
        if not self._extended_obs:
            return obs
        if self.observe_body:
            self._body_obs = self.physics.body_observation()
        return self._appended(obs)

    def _appended(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` (the task's observation) with the optional entries after it, in the
        order of the observation's structure: the body's (``_body_obs``, the last one
        measured), the feed left, the section exits'."""
        parts = [obs]
        if self.observe_body:
            parts.append(self._body_obs)
        if self.observe_feed_remaining:
            parts.append(self._feed_remaining())
        if self.observe_section_exits:
            parts.append(self._section_exits())
        return np.concatenate(parts)

    def _feed_remaining(self) -> np.ndarray:
        """``observe_feed_remaining``'s entry: ``min(max_feed - feed, 2 feed_step)`` (m),
        (1,) float32."""
        physics = self.physics
        left = min(max(physics.max_feed - physics.feed, 0.0), self._feed_entry_cap)
        return np.array([left], dtype=np.float32)

    def _section_exits(self) -> np.ndarray:
        """``observe_section_exits``' entries: the feed (m) to the next multiple of the
        link length ``j L`` (j = 1..n-1) and since the last one, each capped at two feed
        steps, (2,) float32 (a feed within 1e-9 m of a multiple is at it)."""
        cap = self._feed_entry_cap
        link, n = self.robot.link_length, self.robot.n_sections
        f = self.physics.feed
        to_next = since = cap
        for j in range(1, n):  # the multiples j L in order: the last passed, the next
            m = j * link
            if m >= f - 1e-9:
                to_next = min(max(m - f, 0.0), cap)
                if m <= f + 1e-9:  # at the exit itself
                    since = 0.0
                break
            since = min(f - m, cap)
        return np.array([to_next, since], dtype=np.float32)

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
