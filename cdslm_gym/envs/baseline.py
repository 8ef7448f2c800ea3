"""The scripted baseline: the paper's tip-following as a policy with SB3's ``predict``.

:class:`YardstickPolicy` drives any registered env: the feed advances by the env's
nominal step (less where the terminal joints could not follow in one step), and the
terminal section is commanded to the tip-following solver's angles at the next feed.
With SB3's ``PolicyPredictor`` protocol it is scored by ``evaluate_policy`` exactly as a
trained agent is.
"""

from __future__ import annotations

import numpy as np

from cdslm_gym.tipfollow import METHODS, TipFollower

__all__ = ["YardstickPolicy"]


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
