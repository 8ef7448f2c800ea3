"""A model-predictive search over joint corrections that plans on the simulator's own
state: a *privileged* controller (it reads what no observation offers: every joint's
position and velocity in the drive's play, the cables' state, the water's), for two uses.

* :class:`~cdslm_gym.envs.peers.MPCPeer` (``agents.evaluate --model peer:mpc``): a ceiling
  of what a correction on the integral peer (or the exact baseline) can do in this physics
  when the whole state is known. It is not one of the scripted peers a learned policy is
  compared with (:data:`agents.methods.DEFAULT_PEERS`, each of which uses only what the
  observation offers); it tells how much of a peer's error is left for any controller to
  find.
* :class:`~cdslm_gym.envs.teacher.MPCTeacher`: the teacher of ``agents.distill --teacher
  mpc``, which labels every state a learner visits with the search's correction (DAgger).

**The search** (:class:`MPCSearch`). At each step the base's action ``a_b`` (the integral
peer's, :class:`~cdslm_gym.envs.peers.IntegralPeer`, or the exact baseline's,
:func:`~cdslm_gym.envs.baseline.baseline_action`; ``action_mode="full"``) takes a
correction ``d`` on its 2n joint entries (plain action units, within ``+-limit``; the feed
stays the base's). A candidate ``d`` is scored by running it ``horizon`` control periods
ahead on the env's own ``MjData`` (saved with :meth:`~cdslm_gym.sim.CDSLMSim.save_state`
and restored after each candidate, to the bit): period ``h`` commands the base's action
from the look-ahead's commanded state plus the same ``d`` (the integral base's term held
at this step's value: :func:`~cdslm_gym.envs.peers.held_ahead`), through the env's own
command kernel (:func:`~cdslm_gym.envs.step_kernels.command`: the step's clip, the joint
limits, the sections in the guide tube straight), and adds the squared distance of the tip
from the exact follower's tip at that period's feed. The candidates are drawn by the
cross-entropy method: ``iterations`` rounds of ``candidates`` normal draws around a mean
(the last step's best times ``decay``, at first 0) with spread ``sigma``, refitted to the
best eighth; the least cost found, the zero correction (the base itself) included, wins.
The draws come from a generator restarted from ``seed`` at each episode, so a run is
repeatable.

Measured on TipFollow-v0 (the untensioned pair drive, 20 ms; round 2, session 20), the
peer at its defaults (the integral base, horizon 2, 24 candidates, 2 iterations, sigma
0.15, limit 0.25): the held-out suite at **4.62 mm** tip RMSE pooled (``python -m
agents.evaluate --model peer:mpc --env cdslm_gym/TipFollow-v0 --suite heldout``), 0.28x
the open-loop baseline's 16.43 and 0.48x the integral peer's 9.62; the paper's spiral at
12.2 mm (the integral peer 23.6, the baseline 58.2); eight training episodes (reset seeds
200-207) at 6.15 mm (the integral peer 14.3). Limit 0.5: 5.68 and the spiral 10.2. On the
exact base (limit 0.5) the training episodes come to 5.08 mm but the spiral to 26.4: the
integral term holds what the short look-ahead cannot plan for. A first version of the
search (the exact base, no limit) gave 9.16 / 5.88 / 7.09 mm at horizon 1 / 2 / 4 on
reset seeds 200-203: the drive's play makes a held correction's cost rough beyond a
few periods, and 48 draws do not search it. The cost is the tip's alone: obstacles are
not seen (TipFollow only).

Cost: ``candidates * iterations + 1`` look-aheads of ``horizon`` control periods a step
(98 periods at the defaults; about 11 ms a step for v0 here, 1.4 s an episode of 125
steps).
"""

from __future__ import annotations

import numpy as np

from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.envs import step_kernels
from cdslm_gym.envs.baseline import baseline_action
from cdslm_gym.sim import SimulationDiverged

__all__ = ["MPCSearch", "check_mpc_env"]


def check_mpc_env(u) -> None:
    """Raise a ValueError unless the unwrapped env ``u`` can host the search: the mujoco
    backend, a plain or residual mode that commands every joint, no obstacles."""
    if getattr(u, "backend", None) != "mujoco":
        raise ValueError("the MPC search plans on the simulator: make its env with "
                         f"backend='mujoco', got {getattr(u, 'backend', None)!r}")
    plain = getattr(getattr(u, "action_config", None), "plain_mode", None)
    if plain != "full":
        raise ValueError("the MPC search corrects every joint: make its env with "
                         "action_mode='full' or 'residual_full', got "
                         f"{getattr(u, 'action_mode', None)!r}")
    if getattr(u.physics, "has_obstacles", False) or u.spec is not None and \
            "ObstacleCourse" in u.spec.id:
        raise ValueError("the MPC search's cost is the tip's alone and does not see "
                         "obstacles: use it on TipFollow")


class MPCSearch:
    """The search of the module docstring.

    Args:
        horizon: control periods each candidate is run ahead, 1 to 50.
        candidates: draws per iteration, 2 to 4096.
        iterations: cross-entropy rounds per step, 0 to 100 (0: the baseline alone).
        sigma: the draws' first spread, plain action units, in (0, 2].
        limit: the largest correction on a joint entry, plain action units, in (0, 2].
        decay: the share of the last step's best correction the next step's draws are
            centred on, in [0, 1].
        seed: the draws' seed, restarted at each :meth:`reset`.
    """

    def __init__(self, *, horizon: int = 2, candidates: int = 24, iterations: int = 2,
                 sigma: float = 0.15, limit: float = 0.25, decay: float = 0.5,
                 seed: int = 0):
        self.horizon = check_int("horizon", horizon, low=1, high=50)
        self.candidates = check_int("candidates", candidates, low=2, high=4096)
        self.iterations = check_int("iterations", iterations, low=0, high=100)
        self.sigma = check_real("sigma", sigma, low=0.0, high=2.0, low_open=True)
        self.limit = check_real("limit", limit, low=0.0, high=2.0, low_open=True)
        self.decay = check_real("decay", decay, low=0.0, high=1.0)
        self.seed = check_int("seed", seed, low=0)
        self._rng = np.random.default_rng(self.seed)
        self._mean = None
        self._refs: dict[float, np.ndarray] = {}

    @property
    def periods_per_step(self) -> int:
        """Simulator control periods the search runs ahead per step: ``horizon`` for each
        of its ``candidates * iterations`` draws and for the base itself."""
        return self.horizon * (self.candidates * self.iterations + 1)

    def reset(self) -> None:
        """A new episode: the draws' generator restarted, no last correction."""
        self._rng = np.random.default_rng(self.seed)
        self._mean = None
        self._refs = {}

    def _ref_tip(self, follower, feed: float) -> np.ndarray:
        tip = self._refs.get(feed)
        if tip is None:
            tip = self._refs[feed] = follower.key_points(feed)[-1]
        return tip

    def cost(self, physics, follower, base: np.ndarray, ahead, d: np.ndarray,
             state: np.ndarray) -> float:
        """The look-ahead's cost (m^2) of correction ``d`` ((2n,) plain units) on the
        base's action ``base`` from the saved simulator ``state``, the later periods'
        base actions from ``ahead(feed, q)`` (the commanded state the look-ahead has
        reached); the simulator is left in the look-ahead's last state (the caller
        restores it)."""
        sim = physics.sim
        sim.restore(state)
        feeds, angles, n_rec = physics.record.kernel_buffers()
        lim, counts = physics.command_limits, np.zeros(3, dtype=np.int64)
        feed, q = physics.feed, physics.q
        total = 0.0
        for h in range(self.horizon):
            a = base.copy() if h == 0 else ahead(feed, q)
            a[1:] += d
            q_next = np.empty(q.size)
            feed, _ = step_kernels.command(a, feed, q, lim, feeds, angles, n_rec, q_next,
                                           counts)
            q = q_next
            sim.command_checked(q, feed)
            try:
                sim.step()
            except SimulationDiverged:
                return float("inf")
            e = sim.data.site_xpos[sim.index.key_sites[-1]] - self._ref_tip(follower, feed)
            total += float(e @ e)
        return total

    def correction(self, physics, follower, base: np.ndarray, ahead=None) -> np.ndarray:
        """The correction ((2n,) plain action units) of the least look-ahead cost for the
        base's action ``base`` in ``physics``' current state (``follower``: the exact
        follower of its path, whose tip the cost measures from); ``ahead(feed, q)``: the
        base's action from a look-ahead's commanded state (default: the exact
        baseline's, :func:`~cdslm_gym.envs.baseline.baseline_action`). The simulator is
        back in its state on return, to the bit."""
        if ahead is None:
            def ahead(feed, q):
                return baseline_action(physics, follower, feed=feed, q=q)
        sim = physics.sim
        state = sim.save_state()
        n = physics.q.size
        try:
            best_d = np.zeros(n)
            best_c = self.cost(physics, follower, base, ahead, best_d, state)
            mean = np.zeros(n) if self._mean is None else self._mean
            sig = np.full(n, self.sigma)
            n_elite = max(2, self.candidates // 8)
            for _ in range(self.iterations):
                draws = mean + sig * self._rng.standard_normal((self.candidates, n))
                np.clip(draws, -self.limit, self.limit, out=draws)
                costs = np.array([self.cost(physics, follower, base, ahead, d, state)
                                  for d in draws])
                elite = np.argsort(costs, kind="stable")[:n_elite]
                if costs[elite[0]] < best_c:
                    best_c, best_d = float(costs[elite[0]]), draws[elite[0]].copy()
                mean = draws[elite].mean(axis=0)
                sig = np.maximum(draws[elite].std(axis=0), 0.02 * self.sigma)
        finally:
            sim.restore(state)
        self._mean = best_d * self.decay
        return best_d
