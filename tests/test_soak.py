"""Soak tests (issue #17): long runs of random actions that must stay finite, raise
nothing and not leak memory.

* physics: ``CDSLM_SOAK_STEPS`` (default 1,000,000) env steps of uniform random actions
  in the mujoco backend, TipFollow with a random path per episode, the ``"default"``
  domain randomization (a fresh draw of current, payload, density, cable stiffness,
  damping, friction and pretension per reset) on top of a nominal current of
  (0.2, 0.1, 0) m/s, resetting at every episode end; v1 (tensioned drive, an env step of
  0.16 s = 20 MuJoCo steps of 8 ms) and v0 (pair drive, 20 ms = 5 steps of 4 ms);
* courses: ``CDSLM_SOAK_RESETS`` (default 2,000) resets of ObstacleCourse-v1, a fresh
  course at each (``num_courses=None``), with :data:`COURSE_STEPS` random steps each.

Every observation and reward must be finite; a diverged step (``info["diverged"]``) must
end its episode (``terminate_on_divergence``) and is counted, at most
:data:`DIVERGED_FRACTION` of the episodes begun (resets); the resident memory (``VmRSS``) after a
warm-up (JIT, first models and caches) may grow by at most :data:`RSS_GROWTH_MB` to the
end. The figures are printed. Marked ``slow`` (deselected by pyproject's addopts)::

    python -m pytest -m slow tests/test_soak.py
    CDSLM_SOAK_STEPS=20000 CDSLM_SOAK_RESETS=50 python -m pytest -m slow tests/test_soak.py
"""

from __future__ import annotations

import os
import resource
import time
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import pytest

import cdslm_gym  # noqa: F401  (registers the ids)

#: largest allowed growth of the resident memory from the end of the warm-up, MB
RSS_GROWTH_MB = 10.0
#: largest allowed share of episodes that end in a physics divergence
DIVERGED_FRACTION = 1e-3
#: env steps before the first memory reading (at most half the run)
WARMUP_STEPS = 10_000
#: resets before the first memory reading of the course soak (at most half the run)
WARMUP_RESETS = 100
#: random steps after each reset of the course soak
COURSE_STEPS = 5
#: the nominal current of the physics soak (m/s); randomization adds its draw to it
CURRENT = (0.2, 0.1, 0.0)


def _count(name: str, default: int) -> int:
    """A positive count from the environment variable ``name``, else ``default``."""
    text = os.environ.get(name, "")
    if not text:
        return default
    value = int(text.replace("_", ""))
    if value < 2:
        raise ValueError(f"{name} must be an integer >= 2, got {text!r}")
    return value


def _rss_mb() -> float:
    """Resident memory of this process now, MB (``VmRSS``; where ``/proc`` is missing,
    the peak ``ru_maxrss``, which bounds the growth from above)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@dataclass
class _Tally:
    """Random steps of one env, each checked: finite observation and reward, a diverged
    step terminated; counts of steps, episodes and divergences; memory readings."""

    env: gym.Env
    steps: int = 0
    resets: int = 0
    episodes: int = 0
    diverged: int = 0
    rss: list = field(default_factory=list)
    start: float = field(default_factory=time.perf_counter)

    def reset(self, seed: int | None = None) -> None:
        obs, _ = self.env.reset(seed=seed)
        self.resets += 1
        assert np.all(np.isfinite(obs)), f"non-finite reset observation, reset {self.resets}"

    def step(self) -> bool:
        """One random step, checked; True where the episode ended."""
        obs, reward, terminated, truncated, info = self.env.step(self.env.action_space.sample())
        self.steps += 1
        where = f"at step {self.steps} (episode {self.episodes})"
        assert np.all(np.isfinite(obs)), f"non-finite observation {where}: {obs}"
        assert np.isfinite(reward), f"non-finite reward {where}: {reward}"
        if info["diverged"]:
            self.diverged += 1
            assert terminated, f"a diverged step not terminated {where}"
        if terminated or truncated:
            self.episodes += 1
            return True
        return False

    def sample(self, capsys, done: str) -> None:
        """A memory reading, and a progress line (outside pytest's capture)."""
        self.rss.append(_rss_mb())
        with capsys.disabled():
            print(f"[soak]   {done}: {self.steps} steps, "
                  f"{time.perf_counter() - self.start:.0f} s, "
                  f"RSS {self.rss[-1]:.1f} MB", flush=True)

    def report(self, capsys, title: str, **extra) -> None:
        """Print the figures (outside pytest's capture) and check memory and divergences."""
        seconds = time.perf_counter() - self.start
        growth = self.rss[-1] - self.rss[0]
        text = (f"\n[soak] {title}: {self.steps} steps, {self.resets} resets, "
                f"{self.episodes} episodes ended, "
                f"{seconds:.0f} s, {self.steps / seconds:.0f} steps/s, diverged "
                f"{self.diverged}, RSS {self.rss[0]:.1f} -> {self.rss[-1]:.1f} MB "
                f"({growth:+.2f} MB, peak {max(self.rss):.1f})"
                + "".join(f", {k} {v}" for k, v in extra.items()))
        with capsys.disabled():
            print(text, flush=True)
        assert growth < RSS_GROWTH_MB, f"memory grew by {growth:.2f} MB: {text}"
        allowed = DIVERGED_FRACTION * self.resets
        assert self.diverged <= allowed, f"{self.diverged} diverged episodes: {text}"


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["cdslm_gym/TipFollow-v1", "cdslm_gym/TipFollow-v0"])
def test_physics_soak(env_id, capsys):
    """``CDSLM_SOAK_STEPS`` random steps with randomization, a current and random paths."""
    total = _count("CDSLM_SOAK_STEPS", 1_000_000)
    warmup = min(WARMUP_STEPS, total // 2)
    env = gym.make(env_id, current=CURRENT, randomize="default", random_path=True)
    env.action_space.seed(0)
    tally = _Tally(env)
    tally.reset(seed=0)
    samples = np.linspace(warmup, total, 11).astype(int)  # memory readings at these steps
    while tally.steps < total:
        if tally.step():
            tally.reset()
        if tally.steps in samples:
            tally.sample(capsys, f"{tally.steps}/{total}")
    env.close()
    tally.report(capsys, f"{env_id} physics", warmup=warmup)


@pytest.mark.slow
def test_obstacle_course_soak(capsys):
    """``CDSLM_SOAK_RESETS`` resets of ObstacleCourse-v1 (a fresh course each) and a few
    random steps after each."""
    total = _count("CDSLM_SOAK_RESETS", 2_000)
    warmup = min(WARMUP_RESETS, total // 2)
    env = gym.make("cdslm_gym/ObstacleCourse-v1")
    env.action_space.seed(0)
    tally = _Tally(env)
    samples = np.linspace(warmup, total, 11).astype(int)
    reset_seconds = 0.0
    for resets in range(1, total + 1):
        begin = time.perf_counter()
        tally.reset(seed=0 if resets == 1 else None)
        reset_seconds += time.perf_counter() - begin
        for _ in range(COURSE_STEPS):
            if tally.step():
                break
        if resets in samples:
            tally.sample(capsys, f"{resets}/{total} resets")
    env.close()
    tally.report(capsys, "ObstacleCourse-v1 courses", warmup=warmup,
                 ms_per_reset=f"{1e3 * reset_seconds / total:.0f}")
