"""The env's arguments in four small groups (frozen dataclasses, validated on creation):
:class:`RewardConfig`, :class:`PhysicsConfig`, :class:`ObservationConfig` and
:class:`ActionConfig`. :class:`~cdslm_gym.envs.CDSLMEnv` takes them as its flat keyword
arguments (which fill them) or as groups (``reward=RewardConfig(...)`` or a dict);
:func:`split_groups` maps the one onto the other.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

import numpy as np

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.sim.options import DRIVES, PAPER_CONTROL_PERIOD, RobotPhysics, SolverOptions
from cdslm_gym.sim.simulator import substeps_for

__all__ = ["RewardConfig", "PhysicsConfig", "ObservationConfig", "ActionConfig", "GROUPS",
           "ACTION_MODES", "RESIDUAL_BASES", "split_groups", "check_bool", "check_ranges",
           "DRIVE_OPTIONS",
           "PHYSICS_VERSIONS", "VERSION_HISTORY", "document_versions"]

#: The action modes: the plain ones and their residual forms on the exact baseline.
ACTION_MODES = ("terminal", "full", "residual_terminal", "residual_full")
#: What a residual mode's correction is added to: the open-loop exact baseline or one of
#: the closed-loop peers (:mod:`cdslm_gym.envs.residual`).
RESIDUAL_BASES = ("exact", "integral", "retimed", "aimed", "tube", "tip", "retimed_tip")
#: The residual bases whose integral term tracks a setpoint (``residual_setpoint``).
SETPOINT_BASES = ("integral", "tube", "tip")
#: The residual bases that command the sections in the guide tube (``command_tube``).
TUBE_BASES = ("tube", "tip")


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


def check_ranges(config, ranges: Mapping[str, tuple[float, bool]], prefix: str = "") -> None:
    """Check the named fields of a frozen dataclass, each a real in [0, high] (in (0, high]
    where ``low_open``), and store each as the float :func:`check_real` returns.

    ``ranges``: field name -> (high, low_open); the error names ``prefix + name``.
    """
    for name, (high, low_open) in ranges.items():
        value = check_real(prefix + name, getattr(config, name), low=0.0, high=high,
                           low_open=low_open)
        object.__setattr__(config, name, value)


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

    def __post_init__(self):  # weights in [0, 1e6], scales and tolerances in (0, 10]
        check_ranges(self, {f.name: (1e6, False) if f.name.endswith("_weight") else (10.0, True)
                            for f in fields(self)})

    @property
    def weights(self) -> dict[str, float]:
        """``{"tip": tip_weight, ...}``, the six weights by term."""
        return {f.name[:-7]: getattr(self, f.name) for f in fields(self)
                if f.name.endswith("_weight")}


#: The drive's options (``PhysicsConfig.drive_options``): the fields of
#: :class:`~cdslm_gym.sim.RobotPhysics` of the tensioned drive; ``pretension`` is every
#: drive's (None: 50 N pair / ideal, 300 N tensioned).
DRIVE_OPTIONS = ("pretension", "spring_stiffness", "cable_diameter", "cable_modulus",
                 "sheath_length", "motor_speed", "motor_torque", "feedforward")
_ALL_DRIVES = ("pretension",)

#: The physics defaults of each registered version (the ``kwargs`` every task's ids add,
#: ``cdslm_gym/<Task>-<version>``): v0 is the first release's (pair drive, 20 ms period,
#: 4 ms step); v1 the tensioned drive with its load feed-forward at the paper's control
#: period with an 8 ms MuJoCo step (issue #13; the figures in the envs' Version History).
PHYSICS_VERSIONS: dict[str, dict] = {
    "v0": {},
    "v1": {"drive": "tensioned", "control_period": "paper", "timestep": 0.008},
}

#: The envs' Version History (one text for every task's env class; :func:`document_versions`
#: appends it to each class docstring at import, with the class's own note on v1).
VERSION_HISTORY = """## Version History
* v1: ``drive="tensioned"``, ``control_period="paper"``, ``timestep`` 0.008 (issue
  #13): the paper's pair unit with a 300 N preloaded spring in series with every
  cable and the load feed-forward, commanded every 0.16 s (the paper's period) with
  an 8 ms MuJoCo step. The exact baseline's TipFollow spiral tip error (``cdslm-gym
  physics``): RMSE 0.71 mm, max 1.65 mm, against 58.2 / 115.2 mm for v0's untensioned
  pair at 20 ms (whose slack cables give its joints play) and 2.62 / 6.31 mm for the
  ideal drive at 160 ms; 8 ms gives the same RMSE as 4 ms (max 1.44 mm) at half the
  MuJoCo steps. What is left is lag (0.91 of 0.91 mm RMS of the tip's deviation;
  gravity 0.07, static deflection 0.05, backlash 0: no cable went slack). ``info``
  adds ``cable_tensions``, ``drive_limits``, ``feed_limited`` and ``feed_scale``;
  every result differs from v0's.{v1_note}
* v0: initial release (``drive="pair"``, 20 ms period, 4 ms step)."""


def document_versions(v1_note: str = ""):
    """A class decorator: append :data:`VERSION_HISTORY` (and ``v1_note``, a sentence
    added to the v1 entry) to the class docstring, indented as the docstring is."""
    def add(cls):
        if cls.__doc__ is None:  # python -OO
            return cls
        history = VERSION_HISTORY.format(v1_note=f"\n  {v1_note}" if v1_note else "")
        indent = "    "
        cls.__doc__ = (cls.__doc__.rstrip() + "\n\n" + indent
                       + history.replace("\n", "\n" + indent) + "\n" + indent)
        return cls
    return add


@dataclass(frozen=True)
class PhysicsConfig:
    """How a state follows from a command.

    | field | default | allowed |
    |-------|---------|---------|
    | backend | ``"mujoco"`` | ``"mujoco"`` (cables, motors, water) or ``"kinematic"`` |
    | water | True | physics in water (mujoco backend), a bool |
    | current | (0, 0, 0) | (3,) m/s water current, each in [-10, 10] (mujoco backend, in water) |
    | drive | ``"pair"`` | ``"pair"`` (a motor per pair, Fig. 2), ``"ideal"``, ``"tensioned"`` |
    | drive_options | None | a dict of :data:`DRIVE_OPTIONS` (``RobotPhysics``'s fields) |
    | command_chain | ``"universal"`` | ``"universal"`` or ``"paper"`` (Eq. 2-4 per angle) |
    | reference_resolution | 5e-4 | m, feed grid of the reference, [1e-5, link length] |
    | timestep | 0.004 | s, MuJoCo's time step, (0, 0.05] |
    | control_period | 0.02 | s per env step, whole time steps, or ``"paper"`` (0.16 s) |

    ``drive="tensioned"`` is the paper's pair unit with a preloaded spring in series with
    every cable (:class:`~cdslm_gym.sim.RobotPhysics`); ``drive_options`` sets its
    parameters by name, e.g. ``{"pretension": 200.0, "motor_speed": 523.6,
    "feedforward": False}`` (``pretension`` also for ``"pair"`` and ``"ideal"``; the
    others only for ``"tensioned"``: ValueError otherwise). The control period is given in
    seconds, not MuJoCo steps, so that it stays the same when the time step changes
    (``control_substeps``, the steps per period, follows from both; the paper's 0.16 s is
    40 steps of 4 ms or 20 of 8 ms). The kinematic backend takes the control period (its
    joint rates are the commanded change per period) and ignores the rest of the drive.
    """

    backend: str = "mujoco"
    water: bool = True
    current: tuple = (0.0, 0.0, 0.0)
    drive: str = "pair"
    command_chain: str = "universal"
    reference_resolution: float = 5e-4
    drive_options: dict | None = None
    timestep: float = 0.004
    control_period: float | str = 0.02

    def __post_init__(self):
        if self.backend not in ("mujoco", "kinematic"):
            raise ValueError(f"backend must be 'mujoco' or 'kinematic', got {self.backend!r}")
        if self.drive not in DRIVES:
            raise ValueError(f"drive must be one of {DRIVES}, got {self.drive!r}")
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
        object.__setattr__(self, "drive_options", self._checked_options())
        object.__setattr__(self, "timestep", check_real(
            "timestep", self.timestep, low=0.0, high=0.05, low_open=True))
        period = self.control_period
        if isinstance(period, str):
            if period != "paper":
                raise ValueError(f"control_period must be a time in s or 'paper' "
                                 f"({PAPER_CONTROL_PERIOD} s), got {period!r}")
            period = PAPER_CONTROL_PERIOD
        period = check_real("control_period", period, low=0.0, high=60.0, low_open=True)
        try:
            substeps_for(period, self.timestep)  # a whole number of time steps
        except ValueError:
            raise ValueError(f"control_period must be a whole number of time steps of "
                             f"timestep = {self.timestep} s, got {period} s "
                             f"({period / self.timestep:.6g} steps)") from None
        object.__setattr__(self, "control_period", period)

    def _checked_options(self) -> dict | None:
        """``drive_options`` checked: a dict of :data:`DRIVE_OPTIONS` this drive takes,
        each value as ``RobotPhysics`` checks it (its ValueError / TypeError)."""
        opts = self.drive_options
        if opts is None:
            return None
        if not isinstance(opts, Mapping):
            raise TypeError(f"drive_options must be a dict of {DRIVE_OPTIONS} or None, got "
                            f"{type(opts).__name__}")
        unknown = sorted(set(opts) - set(DRIVE_OPTIONS))
        if unknown:
            raise ValueError(f"drive_options has unknown keys {unknown}; allowed: "
                             f"{DRIVE_OPTIONS}")
        if self.drive != "tensioned":
            idle = sorted(set(opts) - set(_ALL_DRIVES))
            if idle:
                raise ValueError(f"drive_options {idle} act on the tensioned drive only, "
                                 f"drive is {self.drive!r}; set drive='tensioned' or leave "
                                 f"them out")
        opts = dict(opts)
        RobotPhysics(drive=self.drive, **opts)  # each value checked there
        return opts

    @property
    def control_substeps(self) -> int:
        """MuJoCo steps per env step, ``control_period / timestep`` (5 at the defaults,
        20 for v1's 0.16 s at 8 ms)."""
        return substeps_for(self.control_period, self.timestep)

    def robot_physics(self) -> RobotPhysics:
        """The :class:`~cdslm_gym.sim.RobotPhysics` of this drive and its options."""
        return RobotPhysics(drive=self.drive, **(self.drive_options or {}))

    def solver_options(self) -> SolverOptions:
        """The :class:`~cdslm_gym.sim.SolverOptions` of this time step and period."""
        return SolverOptions(timestep=self.timestep, n_substeps=self.control_substeps)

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
    | observe_history | 0 | - | [0, 16], earlier steps' observations appended (most recent first) |
    | observe_feed_remaining | False | - | append the feed left to the end (two steps at most) |
    | observe_section_exits | False | - | append the feed to and since a section's exit (capped) |
    """

    n_lookahead: int = 5
    lookahead_spacing: float = 0.02
    clearance_radius: float = 0.05
    observe_body: bool = False
    observe_history: int = 0
    observe_feed_remaining: bool = False
    observe_section_exits: bool = False

    def __post_init__(self):
        object.__setattr__(self, "n_lookahead",
                           check_int("n_lookahead", self.n_lookahead, low=0, high=100))
        object.__setattr__(self, "lookahead_spacing", check_real(
            "lookahead_spacing", self.lookahead_spacing, low=0.0, high=1.0, low_open=True))
        object.__setattr__(self, "clearance_radius", check_real(
            "clearance_radius", self.clearance_radius, low=0.0, high=10.0, low_open=True))
        object.__setattr__(self, "observe_body", check_bool("observe_body", self.observe_body))
        object.__setattr__(self, "observe_history", check_int(
            "observe_history", self.observe_history, low=0, high=16))
        object.__setattr__(self, "observe_feed_remaining", check_bool(
            "observe_feed_remaining", self.observe_feed_remaining))
        object.__setattr__(self, "observe_section_exits", check_bool(
            "observe_section_exits", self.observe_section_exits))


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
    | residual_base | ``"exact"`` | - | one of :data:`RESIDUAL_BASES` (below) |
    | command_tube | False | - | a bool: ``"full"`` modes command the sections in the tube |
    | residual_setpoint | False | - | a bool: the joint corrections shift the peer's setpoint |

    ``action_mode``: ``"terminal"`` (the feed and the terminal pair, the body replayed),
    ``"full"`` (the feed and all 2n joints), or their residual forms
    ``"residual_terminal"`` and ``"residual_full"``: the action is a correction added to
    the exact baseline's action in the plain mode (:mod:`cdslm_gym.envs.residual`),
    ``command = baseline_action + residual_scale * clip(action, -1, 1)``, so that a
    correction of +-1 spans ``residual_scale`` of the plain action's range (+-1): the
    feed by ``residual_scale * feed_step / 2`` m (``residual_scale * feed_step`` with
    retraction), a joint by ``residual_scale * max_joint_step`` rad. ``residual_base``:
    ``"exact"`` adds the correction to the open-loop exact baseline's action,
    ``"integral"`` to the closed-loop integral peer's (:class:`~cdslm_gym.envs.peers.
    IntegralPeer`, ``ki`` 0.2), ``"retimed"`` to the retimed peer's
    (:class:`~cdslm_gym.envs.peers.RetimedPeer`, its default lead per section), ``"aimed"`` to the
    aimed peer's (:class:`~cdslm_gym.envs.peers.AimedPeer`, ``ki`` 0.2, ``beta`` 0.3);
    ``"tube"`` to the tube peer's (:class:`~cdslm_gym.envs.peers.TubePeer`: the integral
    peer whose integral term also holds the sections in the guide tube straight; it needs
    ``command_tube``), ``"tip"`` to the tip peer's (:class:`~cdslm_gym.envs.peers.TipPeer`:
    the tube peer with its setpoints shifted by an integral of the tip's error; it needs
    ``command_tube``), ``"retimed_tip"`` to the retimed-tip peer's
    (:class:`~cdslm_gym.envs.peers.RetimedTipPeer`: the retimed peer's commands shifted by
    an integral of the tip's error); the peers command every joint: ``"residual_full"`` only.

    ``residual_setpoint`` (``residual_base`` ``"integral"``, ``"tube"`` or ``"tip"``): the joint
    entries of the correction move the setpoint the peer's integral term tracks instead of
    being added to the peer's command: the peer commands ``theta_ref + delta + I`` with
    ``I += ki (theta_ref + delta - theta_measured)``, ``delta = residual_scale *
    clip(a_joints, -1, 1) * max_joint_step`` rad, so that a correction held on a joint
    stays (added to the command, the integral term undoes it within about ten control
    periods: docs/results.md); the feed entry is added as in the other residual modes.

    ``command_tube``: in ``"full"`` and ``"residual_full"``, the joint commands of the
    sections still in the guide tube are applied instead of held at zero. The tube holds
    those sections only within its clearance (``GUIDE_CLEARANCE``), in which a load the
    drive does not balance bends them (0.3-0.7 deg under the randomized physics, each such
    tilt swinging the whole free arm); with ``command_tube`` a controller can command
    them back. Physics only: the kinematic backend's tube has no clearance, and holds its
    sections straight whatever the command. The terminal modes replay the body and
    command no section in the tube: ``command_tube`` raises ``ValueError`` there.
    """

    feed_step: float = 0.006
    max_joint_step: float = math.radians(8.0)
    allow_retraction: bool = False
    action_mode: str = "terminal"
    residual_scale: float = 0.25
    residual_base: str = "exact"
    command_tube: bool = False
    residual_setpoint: bool = False

    def __post_init__(self):
        _choice("action_mode", self.action_mode, ACTION_MODES)
        _choice("residual_base", self.residual_base, RESIDUAL_BASES)
        if self.residual_base != "exact" and self.action_mode != "residual_full":
            raise ValueError(f"residual_base = {self.residual_base!r} needs "
                             f"action_mode='residual_full' (the peer commands "
                             f"every joint), got action_mode={self.action_mode!r}")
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
        object.__setattr__(self, "command_tube", check_bool("command_tube", self.command_tube))
        if self.command_tube and self.plain_mode != "full":
            raise ValueError(f"command_tube=True needs action_mode 'full' or 'residual_full' "
                             f"(the terminal modes replay the body and command no section "
                             f"in the guide tube), got action_mode={self.action_mode!r}")
        if self.residual_base in TUBE_BASES and not self.command_tube:
            raise ValueError(f"residual_base={self.residual_base!r} needs command_tube=True "
                             f"(the {self.residual_base} peer commands the sections in the "
                             f"guide tube)")
        object.__setattr__(self, "residual_setpoint",
                           check_bool("residual_setpoint", self.residual_setpoint))
        if self.residual_setpoint and self.residual_base not in SETPOINT_BASES:
            raise ValueError(f"residual_setpoint=True needs residual_base one of "
                             f"{SETPOINT_BASES} (a peer whose integral term tracks a "
                             f"setpoint), got residual_base={self.residual_base!r}")

    @property
    def plain_mode(self) -> str:
        """The mode the command is applied in: ``"terminal"`` or ``"full"``."""
        return self.action_mode.removeprefix("residual_")

    def plain(self) -> ActionConfig:
        """These settings as a scripted baseline commands them: the same steps and
        retraction in :attr:`plain_mode`, everything else at its default (no correction,
        the sections in the guide tube held straight)."""
        return ActionConfig(feed_step=self.feed_step, max_joint_step=self.max_joint_step,
                            allow_retraction=self.allow_retraction,
                            action_mode=self.plain_mode)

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
