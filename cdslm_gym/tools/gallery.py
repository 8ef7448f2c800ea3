"""A picture of obstacle courses: ``cdslm-gym courses``.

Each panel is one ``cdslm_gym/ObstacleCourse-v0`` course (the course of that reset seed),
rendered (``render_mode="rgb_array"``, the overview camera, with the reference path in
red) once the exact baseline (:class:`~cdslm_gym.envs.baseline.YardstickPolicy`) has fed a
given fraction of the course in. The same seeds give the same courses as
``agents.evaluate --seed``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from cdslm_gym.core.validation import check_int, check_real

__all__ = ["CourseFrame", "course_frames", "course_gallery"]


@dataclass(frozen=True)
class CourseFrame:
    """One rendered course: its reset ``seed``, ``kind``, number of obstacles, the feed
    (m) of the frame and the course's ``max_feed`` (m), the smallest robot-obstacle
    clearance (m) the baseline kept up to that feed, and the ``image``
    ``(height, width, 3)`` uint8."""

    seed: int
    kind: str
    n_obstacles: int
    feed: float
    max_feed: float
    min_clearance: float
    image: np.ndarray


def course_frames(seeds, *, backend: str = "mujoco", at: float = 0.6, width: int = 480,
                  height: int = 360, **env_kwargs) -> list[CourseFrame]:
    """Render the course of every reset seed in ``seeds`` (1..9 ints >= 0) with the exact
    baseline fed in to ``at`` (0, 1] of its ``max_feed``, in ``backend`` (``"mujoco"`` or
    ``"kinematic"``); ``env_kwargs`` go to ``gymnasium.make`` (e.g. ``course_kind``)."""
    import gymnasium as gym

    import cdslm_gym  # noqa: F401  (registers the ids)
    from cdslm_gym.envs.baseline import YardstickPolicy

    seeds = list(seeds)
    if not 1 <= len(seeds) <= 9:
        raise ValueError(f"seeds must hold 1 to 9 seeds, got {len(seeds)}")
    seeds = [check_int(f"seeds[{i}]", s, low=0) for i, s in enumerate(seeds)]
    at = check_real("at", at, low=0.0, high=1.0, low_open=True)
    # the env checks backend, width and height as it is made, before any course is built
    env = gym.make("cdslm_gym/ObstacleCourse-v0", backend=backend, render_mode="rgb_array",
                   width=width, height=height, **env_kwargs).unwrapped
    policy = YardstickPolicy(env)
    frames = []
    try:
        for seed in seeds:
            _, info = env.reset(seed=seed)
            clearance = info["clearance"]
            while info["feed"] < at * env.max_feed - 1e-12:
                *_, terminated, _, info = env.step(policy.action(env))
                clearance = min(clearance, info["clearance"])
                if terminated:
                    break
            frames.append(CourseFrame(seed, env.course.kind, len(env.course.scene.obstacles),
                                      float(info["feed"]), float(env.max_feed),
                                      float(clearance), env.render()))
    finally:
        env.close()
    return frames


def course_gallery(seeds, out, *, columns: int = 3, **kwargs) -> list[CourseFrame]:
    """:func:`course_frames` of ``seeds`` in one PNG figure at ``out``, ``columns`` panels a
    row, each titled with its kind, seed and obstacles; returns the frames."""
    from cdslm_gym.tools.plotting import pyplot

    columns = check_int("columns", columns, low=1, high=9)
    frames = course_frames(seeds, **kwargs)
    plt = pyplot()
    rows = -(-len(frames) // columns)
    cols = min(columns, len(frames))
    h, w = frames[0].image.shape[:2]
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 4.0 * rows * h / w + 0.4),
                             squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, fr in zip(axes.ravel(), frames, strict=False):
        ax.imshow(fr.image)
        ax.set_title(f"{fr.kind}, seed {fr.seed}: {fr.n_obstacles} obstacle"
                     f"{'s' if fr.n_obstacles != 1 else ''}", fontsize=10)
    fig.tight_layout()
    out = FsPath(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return frames
