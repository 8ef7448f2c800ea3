"""Named evaluation suites: scenes that training never draws (DESIGN.md, "Learning and
evaluation": a claim holds on paths and courses never trained on).

``SUITES["heldout"]`` holds named cases for every registered id, each one episode of a
fixed world:

* ``cdslm_gym/TipFollow-v0``: fixed paths of shapes the training configs do not use (a
  helix, a sine, an arc with a lead-in, a tilted line, two :class:`SplinePath` s through
  fixed waypoints; not the spiral, which is what ``configs/tipfollow_spiral*.yaml`` train
  on) and three :func:`~cdslm_gym.courses.random_smooth_path` draws from reset seeds of
  the reserved range;
* ``cdslm_gym/ObstacleCourse-v0``: one course of each kind (pipe, plates, forest), course
  ``k`` of the reserved range (``num_courses=1, start_course=k``: the course is
  ``make_obstacle_course(numpy.random.default_rng(k), kind=...)`` whatever the reset seed);
* ``cdslm_gym/Reach-v0``: five targets drawn from reset seeds of the reserved range.

**The reserved range.** Seeds in ``[RESERVED_SEED_START, RESERVED_SEED_STOP)`` =
``[10_000_000, 11_000_000)`` are for evaluation only. Nothing on the training side
reaches them by default: ``agents.train`` seeds its envs ``seed + rank`` and its eval env
``seed + 10_000`` (default seed 0), later episodes draw from those envs' generators (never
a fresh integer seed), course pools are courses ``start_course .. start_course +
num_courses - 1`` (0..199 in ``configs/``), and ``agents.evaluate`` resets with ``seed,
seed + 1, ...`` from 0. Keep a training ``--seed`` below ``RESERVED_SEED_START -
10_000 - n_envs`` and a pool's ``start_course + num_courses`` below
``RESERVED_SEED_START`` and the suite stays disjoint from training
(``tests/test_eval_suite.py`` checks the configs and defaults).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from cdslm_gym.core.paths import (
    Path,
    SplinePath,
    arc_path,
    helix_path,
    line_path,
    sine_path,
)

__all__ = ["RESERVED_SEED_START", "RESERVED_SEED_STOP", "EvalCase", "SUITES", "suite_cases",
           "task_of",
           "is_reserved"]

#: First seed of the range reserved for evaluation (reset seeds and course indices).
RESERVED_SEED_START = 10_000_000
#: One past the last reserved seed.
RESERVED_SEED_STOP = 11_000_000

_X = np.array([1.0, 0.0, 0.0])


def is_reserved(seed: int) -> bool:
    """Whether ``seed`` lies in the evaluation-only range."""
    return RESERVED_SEED_START <= int(seed) < RESERVED_SEED_STOP


@dataclass(frozen=True)
class EvalCase:
    """One named episode of an evaluation suite.

    Args:
        name: the case's name in the reports.
        env_id: the registered id it runs on.
        seed: the reset seed (in the reserved range).
        path: a builder of the fixed path (TipFollow; None: the env's world from the seed).
        env_kwargs: keyword arguments on top of the evaluation's env (YAML values).
    """

    name: str
    env_id: str
    seed: int
    path: Callable[[], Path] | None = field(default=None, repr=False)
    env_kwargs: Mapping = field(default_factory=dict)

    def overrides(self) -> dict:
        """Keyword arguments for ``gymnasium.make`` on top of the env's: ``env_kwargs``,
        and with a fixed path ``path`` (built here) and ``random_path=False``. A path case
        (fixed or random) also turns off a training run's set of random paths
        (``num_paths``) and their shape (``path_options``): those are the training
        distribution, never the suite's."""
        out = dict(self.env_kwargs)
        if self.path is not None:
            out.update(path=self.path(), random_path=False)
        if self.path is not None or out.get("random_path"):
            out.update(num_paths=None, start_path=0, path_memory=None, path_options=None)
        return out

    def describe(self) -> str:
        """One line for the reports."""
        what = []
        if self.path is not None:
            what.append(f"path {self.path().name!r}")
        what += [f"{k}={v}" for k, v in self.env_kwargs.items()]
        return f"{self.name}: reset seed {self.seed}" + (f", {', '.join(what)}" if what else "")


def _spline(name: str, waypoints) -> Callable[[], Path]:
    """A builder of a C2 spline through ``waypoints`` (m) leaving the port along +x."""
    def build():
        return SplinePath(np.asarray(waypoints, dtype=float),
                          bc_type=((1, _X), (2, np.zeros(3))), name=name)
    return build


_TIP = "cdslm_gym/TipFollow-v0"
_COURSE = "cdslm_gym/ObstacleCourse-v0"
_REACH = "cdslm_gym/Reach-v0"
_S = RESERVED_SEED_START


def _heldout() -> tuple[EvalCase, ...]:
    """The cases of ``SUITES["heldout"]`` (module docstring); every fixed path starts at
    the origin and its exact baseline reaches the env's max feed in the kinematic
    backend (``tests/test_eval_suite.py``)."""
    fixed = (
        ("helix", lambda: helix_path(radius=0.12, pitch=0.9, turns=1.0)),
        ("sine", lambda: sine_path(amplitude=0.04, wavelength=0.6, length=1.1)),
        ("arc", lambda: arc_path(radius=0.5, angle=math.pi / 2, lead_in=0.1)),
        ("tilted-line", lambda: line_path(direction=(1.0, 0.2, -0.1), length=1.0)),
        ("spline-s", _spline("spline-s", [[0, 0, 0], [0.2, 0.0, 0.0], [0.4, 0.08, 0.03],
                                          [0.6, 0.05, 0.12], [0.8, -0.03, 0.14],
                                          [1.0, -0.06, 0.08]])),
        ("spline-hook", _spline("spline-hook", [[0, 0, 0], [0.25, 0.0, 0.0],
                                                [0.45, -0.05, -0.06], [0.62, -0.16, -0.06],
                                                [0.8, -0.22, 0.04], [0.98, -0.2, 0.14]])),
    )
    cases = [EvalCase(name, _TIP, _S + i, path=build) for i, (name, build) in enumerate(fixed)]
    cases += [EvalCase(f"random-{_S + 100 + i}", _TIP, _S + 100 + i,
                       env_kwargs={"random_path": True}) for i in range(3)]
    cases += [EvalCase(f"{kind}-{_S + 200 + i}", _COURSE, _S + 200 + i,
                       env_kwargs={"num_courses": 1, "start_course": _S + 200 + i,
                                   "course_kind": kind})
              for i, kind in enumerate(("pipe", "plates", "forest"))]
    cases += [EvalCase(f"target-{_S + 300 + i}", _REACH, _S + 300 + i) for i in range(5)]
    return tuple(cases)


#: The named suites: name -> cases (all env ids together; :func:`suite_cases` picks one).
SUITES: dict[str, tuple[EvalCase, ...]] = {"heldout": _heldout()}


def task_of(env_id: str) -> str:
    """The task an id runs, the same for all its versions and backends:
    ``"cdslm_gym/TipFollowKinematic-v1"`` -> ``"cdslm_gym/TipFollow"``."""
    return re.sub(r"(Kinematic)?-v\d+$", "", env_id)


def suite_cases(suite: str, env_id: str | None = None) -> tuple[EvalCase, ...]:
    """The cases of ``suite`` (a key of :data:`SUITES`), those of ``env_id`` only if given
    (a ``"module:"`` prefix ignored; every version and per-backend id of a task, e.g.
    ``cdslm_gym/TipFollowKinematic-v1``, runs its task's cases).

    Raises:
        ValueError: an unknown suite, or one without cases for ``env_id``.
    """
    if suite not in SUITES:
        raise ValueError(f"suite must be one of {sorted(SUITES)}, got {suite!r}")
    cases = SUITES[suite]
    if env_id is None:
        return cases
    bare = env_id.split(":", 1)[1] if ":" in env_id else env_id
    # every version and per-backend id of a task runs the task's cases
    mine = tuple(c for c in cases if task_of(c.env_id) == task_of(bare))
    if not mine:
        raise ValueError(f"suite {suite!r} has no cases for {bare!r}; it covers "
                         f"{sorted({c.env_id for c in cases})}")
    return mine
