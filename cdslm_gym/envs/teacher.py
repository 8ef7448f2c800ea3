"""An iterative-learning-control teacher for the residual modes: per episode, the
corrections that a learner should have made, found by replaying the episode.

The physics is deterministic, so an episode (one reset seed: its path or course and its
physics draw) can be run again and again. :class:`ILCTeacher` does that in a residual
env (``action_mode="residual_full"``, the mujoco backend): it replays a table of joint
corrections, one row per step, and after each run moves every row by the damped
least-squares step that would have carried the tip onto its foot point on the path one
step later (:func:`~cdslm_gym.envs.peers.damped_tip_step` of the tip's error after that
step, over the free joints), ``table[k] += gain * step_k / unit`` (``unit`` the radians
of one residual action unit, ``residual_scale * max_joint_step``), held within the
action's +-1. This is iterative learning control (Arimoto's P-type update, in the tip's
space); the run with the lowest tip RMSE (collision-free where any is) is the
demonstration: the observations the env gave and the actions taken. The feed's
correction stays 0: the teacher leaves the feed to the residual base.

Iteration 0 replays nothing (the base alone) or, with ``initial``, runs a policy closed
loop and takes its actions as the first table: DAgger's rule, that the learner is taught
in the states its own actions lead to (``agents.distill``).

:class:`MPCTeacher` labels states instead of episodes: in the run of a policy (the
learner's, DAgger; in the first round its own) every state gets the correction of a
model-predictive search on the simulator's state (:mod:`cdslm_gym.envs.mpc`), in the
residual env's action units, on the env's own base (the integral peer, or the open-loop
exact baseline).

The ILC update is not a controller an agent could run: row ``k`` moves by the error measured
*after* step ``k`` in an earlier run of the same episode. What it gives is a target for
supervised learning, the corrections for this episode's states; a policy fitted to many
episodes' demonstrations (``agents.distill``) acts from the observation alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.envs.mpc import MPCSearch, check_mpc_env
from cdslm_gym.envs.peers import damped_tip_step, held_ahead, tip_error_vector

__all__ = ["Demonstration", "ILCTeacher", "MPCTeacher", "TEACHERS"]


@dataclass(frozen=True)
class Demonstration:
    """One episode taught: ``observations`` ``(T, obs_dim)`` float32 and ``actions``
    ``(T, action_dim)`` float32 of the best run, the tip RMSE (m) of each run
    (``rmse[0]``: the base alone, or the initial policy) and ``env_steps``, the steps of
    all the runs together (runs can differ in length: a collision can end one early)."""

    seed: int
    observations: np.ndarray
    actions: np.ndarray
    rmse: tuple[float, ...]
    best: int
    collision: bool
    env_steps: int


class ILCTeacher:
    """The teacher of one residual env (module docstring).

    Args:
        env: a Gymnasium env (wrapped or not) made with ``action_mode="residual_full"``
            and the mujoco backend.
        iterations: runs of each episode, 1 to 1000 (1: the first run alone).
        gain: the update's gain per run, in (0, 2].
        damping: the pseudo-inverse's damping, m, in (0, 1].
    """

    def __init__(self, env, *, iterations: int = 10, gain: float = 0.2,
                 damping: float = 1e-3):
        u = env.unwrapped
        mode = getattr(u, "action_mode", None)
        if mode != "residual_full":
            raise ValueError("the teacher corrects every joint: make its env with "
                             f"action_mode='residual_full' (got {mode!r})")
        if u.backend != "mujoco":
            raise ValueError("the teacher needs backend='mujoco' (in the kinematic backend the "
                             f"joints are where commanded and nothing is left to teach), got "
                             f"backend={u.backend!r}")
        self.env = env
        self.iterations = check_int("iterations", iterations, low=1, high=1000)
        self.gain = check_real("gain", gain, low=0.0, high=2.0, low_open=True)
        self.damping = check_real("damping", damping, low=0.0, high=1.0, low_open=True)
        self.unit = u.action_config.residual_scale * u.action_config.max_joint_step

    def _run(self, seed: int, table: np.ndarray | None, predict, update: bool):
        """One run of the episode: (observations, actions, tip errors, the update's steps
        in action units (empty unless ``update``: the last run's are never used),
        collision)."""
        env, u = self.env, self.env.unwrapped
        obs, _ = env.reset(seed=seed)
        n = env.action_space.shape[0]
        observations, actions, tips, steps = [], [], [], []
        collision = done = False
        k = 0
        while not done:
            action = np.zeros(n, np.float32)
            if predict is not None:
                action[1:] = np.clip(np.asarray(predict(obs), np.float32)[1:], -1.0, 1.0)
            elif table is not None and k < len(table):
                action[1:] = table[k]
            observations.append(np.asarray(obs, np.float32))
            actions.append(action)
            obs, _, term, trunc, info = env.step(action)
            done = term or trunc
            k += 1
            if update:
                physics = u.physics
                steps.append(damped_tip_step(physics, u.robot, tip_error_vector(physics),
                                             self.damping) / self.unit)
            tips.append(info["tip_error"])
            collision = collision or bool(info.get("collision", False))
        return (np.array(observations), np.array(actions), np.array(tips), np.array(steps),
                collision)

    def rollout(self, seed: int, predict) -> tuple[np.ndarray, bool]:
        """The closed-loop run of ``predict(obs) -> action`` on the episode of reset seed
        ``seed`` (the feed's entry set to 0, as in :meth:`teach`'s first run): ``(tip
        errors (T,) m, collision)``."""
        seed = check_int("seed", seed, low=0)
        _, _, tips, _, collision = self._run(seed, None, predict, update=False)
        return tips, collision

    def teach(self, seed: int, initial=None) -> Demonstration:
        """The demonstration of the episode of reset seed ``seed``; ``initial``: a
        ``predict(obs) -> action`` run closed loop in the first run (its actions, the
        feed's set to 0, become the first table), or None (the base alone)."""
        seed = check_int("seed", seed, low=0)
        table, rmse, best, env_steps = None, [], None, 0
        for it in range(self.iterations):
            last = it == self.iterations - 1
            obs, act, tips, steps, collision = self._run(
                seed, table, initial if it == 0 else None, update=not last)
            env_steps += len(tips)
            rmse.append(float(np.sqrt(np.mean(tips ** 2))))
            key = (collision, rmse[-1])
            if best is None or key < best[0]:
                best = (key, it, obs, act, collision)
            if last:
                break
            table = act[:, 1:].astype(np.float64) if table is None else table
            m = min(len(table), len(steps))
            table = table[:m] + self.gain * steps[:m]
            np.clip(table, -1.0, 1.0, out=table)
        _, it, obs, act, collision = best
        return Demonstration(seed, obs, act, tuple(rmse), it, collision, env_steps)


class MPCTeacher:
    """The model-predictive teacher of one residual env (module docstring,
    :class:`~cdslm_gym.envs.mpc.MPCSearch`): :meth:`teach` runs an episode with the
    search's corrections (or, with ``initial``, with that policy's actions: DAgger) and
    labels every state it visits with the search's correction there, in the env's
    residual units (``correction / residual_scale``, within +-1: the search's ``limit``
    is ``residual_scale``, so every label is an action the policy can take). The search
    runs on the env's own base as the env will compute it this step
    (:meth:`~cdslm_gym.envs.residual.ResidualCommand.preview`), its later periods on the
    exact baseline's pace with the integral base's term held.

    Args:
        env: a Gymnasium env (wrapped or not) made with ``action_mode="residual_full"``,
            ``residual_base="integral"`` or ``"exact"`` and the mujoco backend, TipFollow.
        **search: :class:`~cdslm_gym.envs.mpc.MPCSearch`'s keyword arguments except
            ``limit``.
    """

    def __init__(self, env, **search):
        u = env.unwrapped
        mode = getattr(u, "action_mode", None)
        if mode != "residual_full":
            raise ValueError("the teacher corrects every joint: make its env with "
                             f"action_mode='residual_full' (got {mode!r})")
        if not u.residual_command.previewable:
            raise ValueError("the MPC teacher runs its base ahead: make its env with "
                             "residual_base='integral' or 'exact' (without "
                             f"residual_setpoint), got {u.action_config.residual_base!r}")
        check_mpc_env(u)
        if "limit" in search:
            raise ValueError("the MPC teacher's limit is the env's residual_scale; do not "
                             "pass limit")
        self.env = env
        self.scale = float(u.action_config.residual_scale)
        self.search = MPCSearch(limit=self.scale, **search)

    def _label(self, u) -> np.ndarray:
        physics, residual = u.physics, u.residual_command
        follower = residual.follower
        base, corr = residual.preview(physics)
        ahead = None if corr is None else held_ahead(physics, follower, corr)
        d = self.search.correction(physics, follower, base, ahead)
        return np.clip(d / self.scale, -1.0, 1.0)

    def _run(self, seed: int, predict, label: bool):
        """One run: (observations, labels (empty unless ``label``), tip errors, collision)."""
        env, u = self.env, self.env.unwrapped
        obs, _ = env.reset(seed=seed)
        self.search.reset()
        n = env.action_space.shape[0]
        observations, labels, tips = [], [], []
        collision = done = False
        while not done:
            taught = None
            if label:
                taught = np.zeros(n, np.float32)
                taught[1:] = self._label(u)
                labels.append(taught)
            observations.append(np.asarray(obs, np.float32))
            if predict is not None:
                action = np.zeros(n, np.float32)
                action[1:] = np.clip(np.asarray(predict(obs), np.float32)[1:], -1.0, 1.0)
            else:
                action = taught
            obs, _, term, trunc, info = env.step(action)
            done = term or trunc
            tips.append(info["tip_error"])
            collision = collision or bool(info.get("collision", False))
        return np.array(observations), np.array(labels), np.array(tips), collision

    def rollout(self, seed: int, predict) -> tuple[np.ndarray, bool]:
        """The closed-loop run of ``predict(obs) -> action`` (feed entry set to 0) on the
        episode of reset seed ``seed``: ``(tip errors (T,) m, collision)``."""
        seed = check_int("seed", seed, low=0)
        _, _, tips, collision = self._run(seed, predict, label=False)
        return tips, collision

    def teach(self, seed: int, initial=None) -> Demonstration:
        """The demonstration of the episode of reset seed ``seed``: the states of the
        run of ``initial`` (``predict(obs) -> action``; None: the teacher's own
        corrections) labelled with the teacher's. ``rmse`` holds that run's tip RMSE."""
        seed = check_int("seed", seed, low=0)
        obs, labels, tips, collision = self._run(seed, initial, label=True)
        rmse = float(np.sqrt(np.mean(tips ** 2)))
        return Demonstration(seed, obs, labels, (rmse,), 0, collision, len(tips))


#: The teachers by name (``agents.distill --teacher``).
TEACHERS = {"ilc": ILCTeacher, "mpc": MPCTeacher}
