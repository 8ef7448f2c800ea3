"""Environment configurations as YAML (``configs/*.yaml``), loaded by one function.

A file holds ``env_id`` and ``env_kwargs`` (any keyword of the env class), and may hold
``robot`` (fields of :class:`~cdslm_gym.core.robot.RobotConfig`) and ``path`` (a path spec)::

    env_id: cdslm_gym/TipFollow-v0
    env_kwargs: {backend: kinematic, max_feed: 0.75}
    path: {type: spiral, t_max: 2.5}        # or {type: waypoints, points: [[0,0,0], ...]}

``env_kwargs`` takes the env's flat keywords or its argument groups, one mapping each
(:mod:`cdslm_gym.envs.config`), which map to them one to one::

    env_kwargs:
      physics: {backend: kinematic, drive: pair}     # PhysicsConfig
      action: {feed_step: 0.006}                     # ActionConfig
      reward: {tip_weight: 0.2}                      # RewardConfig
      observation: {n_lookahead: 5}                  # ObservationConfig
      randomize: {current: 0.3, payload: 0.2}        # RandomizationConfig, or a preset:
                                                     # randomize: default
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import yaml

from cdslm_gym.core import paths as P

__all__ = ["EnvConfig", "load_env_config", "path_from_spec"]

_PATHS = {
    "spiral": P.spiral_path,
    "helix": P.helix_path,
    "line": P.line_path,
    "arc": P.arc_path,
    "sine": P.sine_path,
}


def path_from_spec(spec: dict) -> P.Path:
    """A path from ``{"type": "spiral" | "helix" | "line" | "arc" | "sine" | "waypoints" |
    "polyline", ...}``: the constructor's keyword arguments, or ``points`` for waypoints
    and polylines."""
    if not isinstance(spec, dict) or "type" not in spec:
        raise ValueError(f"a path spec must be a dict with a 'type', got {spec!r}")
    spec = dict(spec)
    kind = spec.pop("type")
    if kind in _PATHS:
        return _PATHS[kind](**spec)
    if kind in ("waypoints", "polyline"):
        if "points" not in spec:
            raise ValueError(f"a {kind!r} path spec needs 'points'")
        cls = P.SplinePath if kind == "waypoints" else P.PolylinePath
        return cls(spec.pop("points"), **spec)
    raise ValueError(f"path type must be one of {sorted([*_PATHS, 'waypoints', 'polyline'])}, "
                     f"got {kind!r}")


@dataclass(frozen=True)
class EnvConfig:
    """A loaded configuration: ``gymnasium.make(cfg.env_id, **cfg.kwargs)``."""

    env_id: str
    kwargs: dict = field(default_factory=dict)
    source: str | None = None
    document: dict = field(default_factory=dict)  # the file as parsed (path as its spec)

    def make(self, **overrides):
        """The env, with ``overrides`` on top of the file's kwargs."""
        import gymnasium as gym

        import cdslm_gym  # noqa: F401 - registers the ids

        return gym.make(self.env_id, **{**self.kwargs, **overrides})


def load_env_config(source: str | os.PathLike | dict) -> EnvConfig:
    """Load a YAML file (or an already parsed dict) into an :class:`EnvConfig`."""
    if isinstance(source, dict):
        doc, name = source, None
    else:
        name = os.fspath(source)
        if not os.path.isfile(name):
            raise ValueError(f"config file {name!r} does not exist")
        with open(name) as fh:
            doc = yaml.safe_load(fh)
    if not isinstance(doc, dict) or "env_id" not in doc:
        raise ValueError(f"config {name or doc!r} must be a mapping with an 'env_id'")
    unknown = set(doc) - {"env_id", "env_kwargs", "robot", "path", "description"}
    if unknown:
        raise ValueError(f"config {name!r} has unknown keys {sorted(unknown)}; allowed: "
                         "env_id, env_kwargs, robot, path, description")
    kwargs = dict(doc.get("env_kwargs") or {})
    if "robot" in doc:
        kwargs["robot"] = dict(doc["robot"])
    if "path" in doc:
        kwargs["path"] = path_from_spec(doc["path"])
    return EnvConfig(str(doc["env_id"]), kwargs, name, dict(doc))
