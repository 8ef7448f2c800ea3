"""The env's arguments in four small groups (frozen dataclasses, validated on creation):
:class:`RewardConfig`, :class:`PhysicsConfig`, :class:`ObservationConfig` and
:class:`ActionConfig`. :class:`~cdslm_gym.envs.CDSLMEnv` takes them as its flat keyword
arguments (which fill them) or as groups (``reward=RewardConfig(...)`` or a dict);
:func:`split_groups` maps the one onto the other.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import check_int, check_real

__all__ = ["RewardConfig", "PhysicsConfig", "ObservationConfig", "ActionConfig", "GROUPS",
           "ACTION_MODES", "split_groups", "check_bool"]

#: The action modes: the plain ones and their residual forms on the exact baseline.
ACTION_MODES = ("terminal", "full", "residual_terminal", "residual_full")


def check_bool(name: str, value) -> bool:
    """``value`` as a bool after checking that it is one (``True``/``False`` or a numpy
    bool). Anything else, the strings ``"False"`` and ``"no"`` and the ints 0 and 1
    included, raises: ``bool("False")`` is True, so a quoted YAML value would silently
    turn the option on.

    Raises:
        TypeError: ``value`` is not a bool, naming ``name`` and the value.
    """
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise TypeError(f"{name} must be a bool (True or False), got {value!r} "
                    f"({type(value).__name__})")


def _choice(name: str, value, allowed: tuple) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")


@dataclass(frozen=True)
class RewardConfig:
    """Weights and scales of the reward terms (see the env's Rewards).

    | field | default | unit | range |
    |-------|---------|------|-------|
    | tip_weight | 0.2 | - | [0, 1e6] |
    | body_weight | 0.1 | - | [0, 1e6] |
    | progress_weight | 1.0 | - | [0, 1e6] |
    | collision_weight | 10.0 | - | [0, 1e6] |
    | limit_weight | 0.1 | - | [0, 1e6] |
    | ctrl_weight | 0.01 | - | [0, 1e6] |
    | tip_scale | 0.01 | m | (0, 10] |
    | body_scale | 0.01 | m | (0, 10] |
    | progress_tolerance | 0.02 | m | (0, 10] |
    """

    tip_weight: float = 0.2
    body_weight: float = 0.1
    progress_weight: float = 1.0
    collision_weight: float = 10.0
    limit_weight: float = 0.1
    ctrl_weight: float = 0.01
    tip_scale: float = 0.01
    body_scale: float = 0.01
    progress_tolerance: float = 0.02

    def __post_init__(self):
        for f in fields(self):
            if f.name.endswith("_weight"):
                value = check_real(f.name, getattr(self, f.name), low=0.0, high=1e6)
            else:
                value = check_real(f.name, getattr(self, f.name), low=0.0, high=10.0,
                                   low_open=True)
            object.__setattr__(self, f.name, value)

    @property
    def weights(self) -> dict[str, float]:
        """``{"tip": tip_weight, ...}``, the six weights by term."""
        return {f.name[:-7]: getattr(self, f.name) for f in fields(self)
                if f.name.endswith("_weight")}


@dataclass(frozen=True)
class PhysicsConfig:
    """How a state follows from a command.

    | field | default | allowed |
    |-------|---------|---------|
    | backend | ``"mujoco"`` | ``"mujoco"`` (cables, motors, water) or ``"kinematic"`` |
    | water | True | physics in water (mujoco backend), a bool |
    | current | (0, 0, 0) | (3,) m/s water current, each in [-10, 10] (mujoco backend, in water) |
    | drive | ``"pair"`` | ``"pair"`` (a motor per cable pair, Fig. 2) or ``"ideal"`` |
    | command_chain | ``"universal"`` | ``"universal"`` or ``"paper"`` (Eq. 2-4 per angle) |
    | reference_resolution | 5e-4 | m, feed grid of the reference, [1e-5, link length] |
    """

    backend: str = "mujoco"
    water: bool = True
    current: tuple = (0.0, 0.0, 0.0)
    drive: str = "pair"
    command_chain: str = "universal"
    reference_resolution: float = 5e-4

    def __post_init__(self):
        if self.backend not in ("mujoco", "kinematic"):
            raise ValueError(f"backend must be 'mujoco' or 'kinematic', got {self.backend!r}")
        if self.drive not in ("pair", "ideal"):
            raise ValueError(f"drive must be 'pair' or 'ideal', got {self.drive!r}")
        if self.command_chain not in ("paper", "universal"):
            raise ValueError(f"command_chain must be 'paper' or 'universal', got "
                             f"{self.command_chain!r}")
        current = tuple(float(check_real(f"current[{i}]", c, low=-10, high=10))
                        for i, c in enumerate(self.current))
        if len(current) != 3:
            raise ValueError(f"current must have 3 components, got {self.current!r}")
        water = check_bool("water", self.water)
        if not water and any(current):
            raise ValueError(f"current={self.current!r} has no effect without water "
                             f"(water=False): leave current at (0, 0, 0) or set water=True")
        object.__setattr__(self, "current", current)
        object.__setattr__(self, "water", water)
        object.__setattr__(self, "reference_resolution", check_real(
            "reference_resolution", self.reference_resolution, low=1e-5, high=1.0))

    def check(self, robot: RobotConfig) -> None:
        """The checks that need the robot: the reference grid within a link."""
        check_real("reference_resolution", self.reference_resolution, low=1e-5,
                   high=robot.link_length)


@dataclass(frozen=True)
class ObservationConfig:
    """What the observation sees of the path and the scene.

    | field | default | unit | range |
    |-------|---------|------|-------|
    | n_lookahead | 5 | - | [0, 100], path points ahead of the tip's foot point |
    | lookahead_spacing | 0.02 | m | (0, 1], arc between them |
    | clearance_radius | 0.05 | m | (0, 10], clearances are capped there |
    | observe_body | False | - | append the whole body's entries (the env's Body Observation) |
    """

    n_lookahead: int = 5
    lookahead_spacing: float = 0.02
    clearance_radius: float = 0.05
    observe_body: bool = False

    def __post_init__(self):
        object.__setattr__(self, "n_lookahead",
                           check_int("n_lookahead", self.n_lookahead, low=0, high=100))
        object.__setattr__(self, "lookahead_spacing", check_real(
            "lookahead_spacing", self.lookahead_spacing, low=0.0, high=1.0, low_open=True))
        object.__setattr__(self, "clearance_radius", check_real(
            "clearance_radius", self.clearance_radius, low=0.0, high=10.0, low_open=True))
        object.__setattr__(self, "observe_body", check_bool("observe_body", self.observe_body))


@dataclass(frozen=True)
class ActionConfig:
    """How an action in [-1, 1] becomes a command.

    | field | default | unit | range |
    |-------|---------|------|-------|
    | feed_step | 0.006 | m per step at full action (the paper's s) | (0, link length] |
    | max_joint_step | 8 deg | rad per step | (0, joint limit] |
    | allow_retraction | False | - | a bool: the feed in [-feed_step, feed_step] |
    | action_mode | ``"terminal"`` | - | one of :data:`ACTION_MODES` (below) |
    | residual_scale | 0.25 | - | (0, 2], a residual mode's +-1 correction in plain units |

    ``action_mode``: ``"terminal"`` (the feed and the terminal pair, the body replayed),
    ``"full"`` (the feed and all 2n joints), or their residual forms
    ``"residual_terminal"`` and ``"residual_full"``: the action is a correction added to
    the exact baseline's action in the plain mode (:mod:`cdslm_gym.envs.residual`),
    ``command = baseline_action + residual_scale * clip(action, -1, 1)``, so that a
    correction of +-1 spans ``residual_scale`` of the plain action's range (+-1): the
    feed by ``residual_scale * feed_step / 2`` m (``residual_scale * feed_step`` with
    retraction), a joint by ``residual_scale * max_joint_step`` rad.
    """

    feed_step: float = 0.006
    max_joint_step: float = math.radians(8.0)
    allow_retraction: bool = False
    action_mode: str = "terminal"
    residual_scale: float = 0.25

    def __post_init__(self):
        _choice("action_mode", self.action_mode, ACTION_MODES)
        object.__setattr__(self, "residual_scale", check_real(
            "residual_scale", self.residual_scale, low=0.0, high=2.0, low_open=True))
        if not self.residual and self.residual_scale != 0.25:  # an argument without effect
            raise ValueError(f"residual_scale = {self.residual_scale} has no effect with "
                             f"action_mode={self.action_mode!r}; use a residual mode "
                             f"('residual_terminal' or 'residual_full') or leave it at 0.25")
        object.__setattr__(self, "feed_step", check_real(
            "feed_step", self.feed_step, low=0.0, low_open=True))
        object.__setattr__(self, "max_joint_step", check_real(
            "max_joint_step", self.max_joint_step, low=0.0, low_open=True))
        object.__setattr__(self, "allow_retraction",
                           check_bool("allow_retraction", self.allow_retraction))

    @property
    def plain_mode(self) -> str:
        """The mode the command is applied in: ``"terminal"`` or ``"full"``."""
        return self.action_mode.removeprefix("residual_")

    @property
    def residual(self) -> bool:
        """The action is a correction to the exact baseline's (a residual mode)."""
        return self.action_mode.startswith("residual_")

    def check(self, robot: RobotConfig) -> None:
        """The checks that need the robot: a step within a link and the joint limit."""
        check_real("feed_step", self.feed_step, low=0.0, high=robot.link_length,
                   low_open=True)
        check_real("max_joint_step", self.max_joint_step, low=0.0, high=robot.joint_limit,
                   low_open=True)


# the groups by the env's keyword that takes them whole
GROUPS = {"reward": RewardConfig, "physics": PhysicsConfig, "observation": ObservationConfig,
          "action": ActionConfig}


def split_groups(flat: dict, groups: dict) -> dict:
    """The four groups from the env's flat keyword arguments ``flat`` (every field of
    every group; their defaults are the dataclasses') and the groups given whole,
    ``groups`` (``{"reward": RewardConfig | dict | None, ...}``). A group given whole
    takes the place of its flat arguments, which must then be left at their defaults.

    Raises:
        TypeError: a group is neither its dataclass, a dict nor None.
        ValueError: a flat argument differs from its default beside its group.
    """
    out = {}
    for key, cls in GROUPS.items():
        given = groups.get(key)
        names = [f.name for f in fields(cls)]
        from_flat = cls(**{n: flat[n] for n in names})
        if given is None:
            out[key] = from_flat
            continue
        if isinstance(given, dict):
            given = cls(**given)
        elif not isinstance(given, cls):
            raise TypeError(f"{key} must be a {cls.__name__}, a dict of its fields or None, "
                            f"got {type(given).__name__}")
        default, mine = asdict(cls()), asdict(from_flat)
        clash = [n for n in names if mine[n] != default[n]]
        if clash:
            raise ValueError(f"{key}= was given with its fields {clash} also given flat; "
                             f"pass each once")
        out[key] = given
    return out
