"""Render the animated GIFs of the env pages (run by hand; the docs build only reads them).

Each registered env is run for one episode with the exact tip-following baseline
(``YardstickPolicy(env, method="exact")``) in the physics, rendered with
``render_mode="rgb_array"`` and subsampled to a small looping GIF under ``docs/_static/``::

    MUJOCO_GL=egl python docs/make_media.py            # every env of ENVS
    MUJOCO_GL=egl python docs/make_media.py --frames 48 --size 240 --png

Commit the GIFs it writes; ``--png`` also writes each GIF's middle frame as a PNG (to check
by eye that the arm is in view; not committed).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

import cdslm_gym  # noqa: E402, F401  (registers the ids)

try:  # the baseline's home after the restructuring; cdslm_gym.baselines before it
    from cdslm_gym.envs.baseline import YardstickPolicy
except ImportError:  # pragma: no cover
    from cdslm_gym.baselines import YardstickPolicy

STATIC = Path(__file__).resolve().parent / "_static"

# env id -> (GIF name, make kwargs, reset seed); ObstacleCourse's seed 1001 is the cylinder
# forest of the README's course table (the arm is easier to see than inside seed 1000's pipe).
ENVS = {
    "cdslm_gym/TipFollow-v0": ("tipfollow.gif", {}, 0),
    "cdslm_gym/ObstacleCourse-v0": ("obstaclecourse.gif", {}, 1001),
    "cdslm_gym/Reach-v0": ("reach.gif", {}, 0),
}


def episode_frames(env_id: str, kwargs: dict, seed: int, *, size: int) -> list[np.ndarray]:
    """One episode of the exact baseline in the physics, every step rendered."""
    env = gym.make(env_id, backend="mujoco", render_mode="rgb_array", width=size,
                   height=size, **kwargs)
    policy = YardstickPolicy(env, method="exact")
    obs, _ = env.reset(seed=seed)
    frames = [env.render()]
    done = False
    while not done:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        frames.append(env.render())
        done = terminated or truncated
    env.close()
    return frames


def write_gif(frames: list[np.ndarray], out: Path, *, n_frames: int, duration_ms: int) -> int:
    """Subsample ``frames`` to ``n_frames`` (first and last kept) and write a looping GIF
    with one shared palette; returns its size in bytes."""
    idx = np.unique(np.linspace(0, len(frames) - 1, n_frames).round().astype(int))
    images = [Image.fromarray(frames[i]) for i in idx]
    palette = images[len(images) // 2].quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    quantized = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    durations = [duration_ms] * len(quantized)
    durations[-1] = 1500  # hold the last frame before the loop restarts
    quantized[0].save(out, save_all=True, append_images=quantized[1:], duration=durations,
                      loop=0, optimize=True, disposal=1)
    return out.stat().st_size


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=48, help="frames per GIF (default 48)")
    parser.add_argument("--size", type=int, default=240, help="width = height in pixels")
    parser.add_argument("--duration", type=int, default=80, help="ms per frame (default 80)")
    parser.add_argument("--png", action="store_true", help="also write each middle frame")
    parser.add_argument("ids", nargs="*", help="env ids (default: every registered one)")
    args = parser.parse_args(argv)
    ids = args.ids or [i for i in ENVS if i in gym.registry]
    for env_id in ids:
        name, kwargs, seed = ENVS[env_id]
        frames = episode_frames(env_id, kwargs, seed, size=args.size)
        out = STATIC / name
        size = write_gif(frames, out, n_frames=args.frames, duration_ms=args.duration)
        print(f"{env_id}: {len(frames)} steps -> {out.name}, {size / 1024:.0f} KiB")
        if args.png:
            Image.fromarray(frames[len(frames) // 2]).save(out.with_suffix(".png"))


if __name__ == "__main__":
    main()
