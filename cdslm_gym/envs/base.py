"""The Gymnasium env: a :class:`~cdslm_gym.envs.physics.Physics` (the arm's state and
its derived quantities) joined with a :class:`~cdslm_gym.envs.task.Task` (the world, the
observation, the reward and the episode end), with spaces from the task, ``EzPickle`` and
rendering. The registered envs are in :mod:`cdslm_gym.envs.tasks`.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import check_int
from cdslm_gym.envs import baseline as _baseline
from cdslm_gym.envs.config import check_bool, document_versions, split_groups
from cdslm_gym.envs.learning import LearningFeatures
from cdslm_gym.envs.physics import Physics, StepMetrics
from cdslm_gym.envs.task import (
    REWARD_NAMES,
    ObservationEntry,
    body_observation_entries,
    total_reward,
)
from cdslm_gym.tipfollow import TipFollower

# TipFollowEnv and ObstacleCourseEnv are also importable from here (module __getattr__)
__all__ = ["CDSLMEnv", "StepMetrics", "total_reward", "real_array"]


def _robot_from(robot) -> RobotConfig:
    if robot is None:
        return RobotConfig()
    if isinstance(robot, RobotConfig):
        return robot
    if isinstance(robot, dict):
        return RobotConfig(**robot)
    raise TypeError(f"robot must be a RobotConfig, a dict of its fields or None, "
                    f"got {type(robot).__name__}")


def real_array(name: str, value, shape: tuple) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` after checking that it holds real
    numbers (booleans, integers, floats; a complex array raises rather than lose its
    imaginary part with numpy's ``ComplexWarning``).

    Raises:
        TypeError: not real numbers (complex, strings, objects that are not numbers).
        ValueError: not of ``shape`` (or ragged).
    """
    if isinstance(value, np.ndarray):
        raw = value
    else:
        try:
            raw = np.asarray(value)
        except ValueError:  # ragged nesting
            raise ValueError(f"{name} must be an array of shape {shape}, got {value!r}") \
                from None
    if raw.dtype.kind not in "biufO":
        raise TypeError(f"{name} must be an array of real numbers, got dtype {raw.dtype} "
                        f"({value!r})")
    try:
        a = raw.astype(np.float64, copy=False)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of real numbers, got {value!r}") from None
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    return a


def __getattr__(name):
    # the registered envs live with their tasks (which import this module)
    if name in ("TipFollowEnv", "ObstacleCourseEnv"):
        from cdslm_gym.envs import tasks

        return getattr(tasks.tip_follow if name == "TipFollowEnv" else tasks.obstacle_course,
                       name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@document_versions()
class CDSLMEnv(LearningFeatures, gym.Env, EzPickle):
    """Tip-following with the cable-driven snake-like manipulator (Xue & Fan 2022).

    The arm (7 sections of 150 mm, universal joints limited to +-60 deg) enters the work
    space through a port at the origin. Each step the agent sets how far the feed-in
    mechanism advances and how the terminal section's two joints move; the following
    sections replay the terminal section's recorded joint variables by feed position
    (Sect. 3, "like the snake game"), so the body follows wherever the tip went.

    ## Action Space
    ``Box(-1, 1, (3,), float32)`` (``action_mode="terminal"``):

    | index | action | maps to | unit |
    |-------|--------|---------|------|
    | 0 | feed advance | ``(a + 1) / 2 * feed_step`` (``a * feed_step`` with retraction) | m |
    | 1 | terminal theta_(2n-1) increment | ``a * max_joint_step`` | rad |
    | 2 | terminal theta_(2n) increment | ``a * max_joint_step`` | rad |

    ``action_mode="full"``: ``Box(-1, 1, (1 + 2n,))``, the feed and increments of all 2n
    joints (no replay). Out-of-range actions are clipped and counted in
    ``info["action_clipped"]``; NaN or inf raises ``ValueError``, a complex (or non-numeric)
    action ``TypeError``, and nothing steps. A joint command beyond
    +-joint_limit is held at the limit and counted in ``info["limit_clipped"]``.

    Residual modes: the action ``r`` is a correction to the exact tip-following
    baseline's plain action ``b`` (:func:`~cdslm_gym.envs.baseline.baseline_action` with
    an exact follower of the episode's path, made by the env at reset), the command
    ``b + residual_scale * clip(r, -1, 1)`` applied as a plain action (clipped to +-1):

    | action_mode | space | entries |
    |-------------|-------|---------|
    | ``"residual_terminal"`` | ``Box(-1, 1, (3,))`` | corrections of ``"terminal"``'s |
    | ``"residual_full"`` | ``Box(-1, 1, (1 + 2n,))`` | corrections of ``"full"``'s |

    A +-1 correction moves the feed by ``residual_scale * feed_step / 2`` m
    (``residual_scale * feed_step`` with retraction) and a joint by ``residual_scale *
    max_joint_step`` rad. With ``residual_base="integral"`` (``"residual_full"`` only)
    ``b`` is the closed-loop integral peer's action (:class:`~cdslm_gym.envs.peers.
    IntegralPeer`: the exact baseline plus an integral term, gain 0.2 per step, on each
    joint's measured error) and a zero correction is that peer to the bit; with
    ``residual_base="retimed"`` the retimed peer's (:class:`~cdslm_gym.envs.peers.
    RetimedPeer`: the baseline's step shortened for the drive, section by section), with
    ``residual_base="aimed"`` the aimed peer's (:class:`~cdslm_gym.envs.peers.AimedPeer`:
    the integral peer with the free sections re-aimed from the measured sections in the
    guide tube), likewise, and with ``residual_base="tube"`` the tube peer's
    (:class:`~cdslm_gym.envs.peers.TubePeer`, which needs ``command_tube`` on: the
    full modes then command the sections still in the guide tube too, which bend within
    its clearance; physics only); the tip and retimed-tip peers' likewise
    (:data:`~cdslm_gym.envs.config.RESIDUAL_BASES`).

    A zero correction is the baseline to the bit (:class:`~cdslm_gym.envs.baseline.
    YardstickPolicy` in the plain mode). ``info["baseline_action"]`` and
    ``info["residual"]`` (the scaled correction, plain action units) are the two terms;
    ``reward_ctrl`` is on the agent's action ``r`` (its distance from the baseline), and
    ``action_clipped`` counts ``r``'s clipped entries and the command's. The baseline
    costs one exact tip-following solve per step (about 30-40 us).

    ## Observation Space
    ``Box(low, high, (18 + 3 * n_lookahead,), float32)`` with the physical bounds of each
    entry; slices by name in ``observation_structure`` (vectors in the tip frame: x along
    the terminal link):

    | slice | size | unit |
    |-------|------|------|
    | terminal_angles | 2 | rad |
    | terminal_velocities | 2 | rad/s (kinematic: commanded change / control period) |
    | feed | 1 | m |
    | progress | 1 | - (0..1 along the path to the goal) |
    | lookahead | 3*n_lookahead | m, path points ahead of the tip's foot point |
    | tip_error | 3 | m, foot point minus tip |
    | reference_tip | 3 | m, reference tip minus tip |
    | clearance | 2 | m, tip and body to the nearest obstacle (capped at clearance_radius) |
    | cable_slack | 4 | m, the terminal section's cables |

    With ``observe_body`` set, the observation ends with the whole body
    (:meth:`Physics.body_observation <cdslm_gym.envs.physics.Physics.body_observation>`),
    ``11 n + 3`` entries:

    | slice | size | unit | bounds |
    |-------|------|------|--------|
    | body_joint_angles | 2n | rad, measured (``data.qpos``; kinematic: commanded) | +-pi |
    | body_joint_commands | 2n | rad, commanded | +-joint_limit |
    | body_key_point_deviation | 3(n+1) | m, K_j - K_j^ref (world), j = 1..n+1 | +-10 |
    | body_cable_slack | 4n | m, every cable (see below) | [0, 1] |

    The slack is section by section, cables as ``cable_slack``'s: with the mujoco backend
    ``max(ctrl - ten_length, 0)`` (rest length less length), in the kinematic backend the
    geometric slack of the commanded angles.

    With ``observe_feed_remaining`` set, one entry follows (after the body's, if any):

    | slice | size | unit | bounds |
    |-------|------|------|--------|
    | feed_remaining | 1 | m, ``min(max_feed - feed, 2 * feed_step)`` | [0, 2 feed_step] |

    the feed left to the episode's end, capped at two steps: constant until the last two
    steps, then a sharp sign of them (an episode of ObstacleCourse ends with a partial
    step, 1.5 mm of 6, on which the arm stops within one control period: a transient
    that a memoryless policy can only meet if it sees the step coming; the feed and
    progress entries change too little there for a network to tell it apart). It is what
    Pardo et al. (2018, "Time Limits in Reinforcement Learning") add for a time limit.

    With ``observe_section_exits`` set, two entries follow (after those above):

    | slice | size | unit | bounds |
    |-------|------|------|--------|
    | feed_to_section_exit | 1 | m, to the next j L (j = 1..n-1), capped | [0, 2 feed_step] |
    | feed_since_section_exit | 1 | m, since the last j L, capped | [0, 2 feed_step] |

    At a feed of j L the next section's joint leaves the guide tube and the exact
    tip-following starts to bend it (the record replayed into it, Sect. 3): the reference's
    joint rates change at once there, and the two steps that follow hold about 40 % of a
    good controller's squared tip error (``python -m agents.anatomy``). Before the first
    such feed, ``feed_since_section_exit`` is at its cap; after the last, so is
    ``feed_to_section_exit``.

    With ``observe_history=k`` (0 to 16) the observation above (one frame) is followed by
    the frames of the k steps before, the most recent first (at reset, k copies of the
    reset frame, as Gymnasium's ``FrameStackObservation(padding_type="reset")``), their
    entries named ``{name}[t-1]`` .. ``{name}[t-k]`` in ``observation_structure``: what a
    memoryless policy needs to see a load's trend (RL Zoo's ``frame_stack``, inside the env
    so that training, evaluation and the shipped policies see the same observation).

    ## Rewards
    ``reward = reward_tip + reward_body + reward_progress + reward_collision + reward_limit
    + reward_ctrl`` with

    * ``reward_tip = -tip_weight * tip_error / tip_scale``
    * ``reward_body = -body_weight * mean_j |K_j - K_j^ref| / body_scale`` (the reference
      is the exact tip-following configuration at the same feed)
    * ``reward_progress = progress_weight * (arc_t - arc_(t-1)) / feed_step
      * exp(-(tip_error / progress_tolerance)^2 / 2)`` (arc of the tip's foot point on the
      path): progress counts in full on the path and fades off it, so that neither
      stalling nor racing ahead off the path pays
    * ``reward_collision = -collision_weight * collision``
    * ``reward_limit = -limit_weight * (limit_clipped + excess slack / 1 mm)``, the excess
      slack being the terminal section's pulling cables' slack beyond what the geometry of
      the commanded angles leaves (always 0 in the kinematic backend)
    * ``reward_ctrl = -ctrl_weight * |action|^2``

    Each term is also in ``info`` and they sum exactly to the reward.

    With ``relative_reward`` on (residual modes only; off by default), each step's reward is
    the plain one less ``info["base_reward"]``, the residual base's own reward at the same
    step of the same episode (same world, same physics draw), from a run of the base alone
    (a zero correction) on a second env at each reset. A zero correction then earns 0 at
    every step, to the bit, and a correction earns what it changes: a control variate that
    takes out the level that each path and physics draw set (so PPO's advantages carry less
    noise), at the cost of one more episode of the base per episode. The ``reward_*`` terms
    stay the absolute ones. Each episode's world and draw come from a seed drawn from the
    env's stream, ``info["episode_seed"]`` at reset (a plain env reset with it meets the
    same episode; the episodes differ from those of ``relative_reward=False``). On the aimed
    peer's residual it did not help (docs/results.md: 1.20x the peer against 1.01x).

    ## Info
    ``tip_error`` (m, distance of the tip to the path), ``tip_position`` ((3,) m, world),
    ``reference_tip_error`` (m, the
    exact baseline's at the same feed), ``progress``, ``collision``, ``clearance`` (m),
    ``feed`` (m), ``body_deviation`` (m, largest distance of a key point from the
    reference's), ``is_success``, ``action_clipped``,
    ``limit_clipped``, ``diverged`` and the ``reward_*`` terms. With ``drive="tensioned"``
    in the mujoco backend (none in the kinematic one, which has no drive) also
    ``cable_tensions`` ((n, 4) N, a copy; > 0 while taut), ``drive_limits`` (commands since
    reset that met each motor / cable limit: speed, travel, torque, slack, tension),
    ``feed_limited`` (steps of the episode scaled down to the racks' rate) and
    ``feed_scale`` (this step's scale in [0, 1]): with ``drive_options["motor_speed"]``
    (rad/s) a rack moves at most ``motor_speed D / (2 I)`` (Eq. 1) per control period, and
    a step whose command (the replayed body included) would move one faster has its feed
    advance and joint increments scaled down together to the largest that stays within it.

    ## Randomization
    ``randomize`` (mujoco backend; :mod:`cdslm_gym.envs.randomization`): None (off, the
    default), ``"default"`` (current up to 0.3 m/s, tip payload up to 0.2 kg, water
    density +-3 %, cable stiffness +-20 %, joint damping +-50 %, joint friction up to
    0.05 N m, cable pretension +-50 %), a
    :class:`~cdslm_gym.envs.randomization.RandomizationConfig` or a dict of its fields.
    At every reset, after the task's world, one draw from the env's generator is applied
    to the episode's ``MjModel`` in place (the nominal values restored first), and is in
    ``info["physics_draw"]`` (SI units); the same seed gives the same draw.
    ``reset(options={"randomize": False})`` runs an episode on the nominal model. The
    kinematic backend refuses a non-zero range; current and density need ``water``.

    ## Episode End
    Terminated when the feed reaches ``max_feed`` (``is_success`` if then the tip is within
    ``success_tolerance`` of the path and nothing collided), on collision
    (``terminate_on_collision``) or on a physics divergence (``terminate_on_divergence``;
    otherwise it raises; the diverged step returns the last finite state's observation and
    metrics, ``info["diverged"]`` True). Truncated by ``max_episode_steps``. A step after
    ``terminated`` goes on (the physics moves and the reward is paid) with one
    ``gymnasium.logger.warn`` per episode, as Gymnasium's CartPole does: call ``reset``.

    ## Arguments
    The world and the episode (the task's):

    | argument | default | meaning |
    |----------|---------|---------|
    | path | spiral (Eq. 12) | a ``Path`` or ``(m, 3)`` waypoints from the origin |
    | random_path | False | draw a random smooth path from the seed at every reset instead |
    | robot | ``RobotConfig()`` | a ``RobotConfig`` or a dict of its fields |
    | max_feed | None | m; None: as far as the arm and path allow (random_path: 0.75 n L) |
    | success_tolerance | 0.01 | m, tip error at the end that counts as success |
    | terminate_on_collision | True | end the episode on a collision |
    | terminate_on_divergence | True | end it on a physics divergence (else raise) |

    Action (``action=``, :class:`~cdslm_gym.envs.config.ActionConfig`):

    | argument | default | meaning |
    |----------|---------|---------|
    | feed_step | 0.006 | m per step at full action (the paper's s) |
    | max_joint_step | 8 deg | rad per step (the spiral's exact following needs 5.3 deg) |
    | allow_retraction | False | the feed action spans [-feed_step, feed_step] |
    | action_mode | ``"terminal"`` | or ``"full"``, ``"residual_terminal"``, ``"residual_full"`` |
    | residual_scale | 0.25 | the residual modes' correction scale, (0, 2] |
    | residual_base | ``"exact"`` | or a peer of RESIDUAL_BASES (residual_full) |
    | command_tube | False | the full modes command the sections in the guide tube too |
    | residual_setpoint | False | joint corrections move the peer's setpoint (integral, tube, tip) |

    Observation (``observation=``, :class:`~cdslm_gym.envs.config.ObservationConfig`):

    | argument | default | meaning |
    |----------|---------|---------|
    | n_lookahead | 5 | path points ahead of the tip's foot point |
    | lookahead_spacing | 0.02 | m between them |
    | clearance_radius | 0.05 | m, clearances are capped there |
    | observe_body | False | append the body observation |
    | observe_history | 0 | append the last k steps' observations, most recent first |
    | observe_feed_remaining | False | append the feed left to the end, capped at two steps |
    | observe_section_exits | False | append the feed to and since a section's exit, capped |

    Reward (``reward=``, :class:`~cdslm_gym.envs.config.RewardConfig`): tip_weight=0.2,
    body_weight=0.1, progress_weight=1.0, collision_weight=10.0, limit_weight=0.1,
    ctrl_weight=0.01, tip_scale=0.01 (m), body_scale=0.01 (m), progress_tolerance=0.02 (m).

    Physics (``physics=``, :class:`~cdslm_gym.envs.config.PhysicsConfig`):

    | argument | default | meaning |
    |----------|---------|---------|
    | backend | ``"mujoco"`` | or ``"kinematic"`` |
    | water | True | physics in water |
    | current | (0, 0, 0) | (3,) m/s water current (mujoco) |
    | drive | ``"pair"`` | the paper's drive unit (Fig. 2), ``"ideal"`` or ``"tensioned"`` |
    | drive_options | None | dict: ``pretension``, ``spring_stiffness``, ``motor_speed``, ... |
    | timestep | 0.004 | s, MuJoCo's step |
    | control_period | 0.02 | s per env step (whole time steps), or ``"paper"``: 0.16 s |
    | command_chain | ``"universal"`` | ``"universal"`` or ``"paper"`` (Eq. 2-4) |

    ``drive="pair"``: one motor pulls one cable of a pair and lets the other out as much;
    ``"ideal"``: every cable set to its exact length. ``command_chain``, how joint targets
    become motor angles for the pair drive: ``"universal"`` keeps the pulling cable exact
    for both angles of a universal joint, ``"paper"`` is Eq. 2-4 for each angle alone.
    | reference_resolution | 5e-4 | m |

    ``randomize`` (None): the physics' domain randomization (## Randomization).

    A group given whole (a dataclass or a dict of its fields) takes the place of its flat
    arguments, which must then stay at their defaults. Every bool argument takes ``True``
    or ``False`` (or a numpy bool) only: a string such as ``"False"`` (quoted YAML) raises
    ``TypeError``. An argument that has no effect raises ``ValueError``: ``path`` beside a
    random path (``random_path`` on); ``current`` other than (0, 0, 0) without water, or
    ``current`` or ``water`` off in the kinematic backend (except where the task steps the
    physics model, as ObstacleCourse's ``course_physics``). A path with a coordinate beyond 100 m
    or longer than 100 n L raises ``ValueError`` before anything is built from it.
    Rendering: render_mode (``"rgb_array"``, ``"depth_array"`` or ``"human"``), width,
    height, camera.

    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 25}
    task_class = None  # a Task subclass; None: TipFollow

    def __init__(self, path=None, *, random_path: bool = False, backend: str = "mujoco",
                 robot=None, max_feed: float | None = None, feed_step: float = 0.006,
                 max_joint_step: float = math.radians(8.0), allow_retraction: bool = False,
                 action_mode: str = "terminal", residual_scale: float = 0.25,
                 residual_base: str = "exact", command_tube: bool = False,
                 residual_setpoint: bool = False, n_lookahead: int = 5,
                 lookahead_spacing: float = 0.02, tip_weight: float = 0.2,
                 body_weight: float = 0.1, progress_weight: float = 1.0,
                 collision_weight: float = 10.0, limit_weight: float = 0.1,
                 ctrl_weight: float = 0.01, tip_scale: float = 0.01, body_scale: float = 0.01,
                 progress_tolerance: float = 0.02,
                 terminate_on_collision: bool = True, terminate_on_divergence: bool = True,
                 clearance_radius: float = 0.05, observe_body: bool = False,
                 observe_history: int = 0, observe_feed_remaining: bool = False,
                 observe_section_exits: bool = False,
                 water: bool = True, current=(0.0, 0.0, 0.0),
                 drive: str = "pair", command_chain: str = "universal",
                 drive_options: dict | None = None, timestep: float = 0.004,
                 control_period: float | str = 0.02, success_tolerance: float = 0.01,
                 reference_resolution: float = 5e-4, render_mode: str | None = None,
                 width: int = 480, height: int = 480, camera: str = "overview",
                 reward=None, physics=None, observation=None, action=None,
                 randomize=None, relative_reward: bool = False,
                 task_kwargs: dict | None = None):
        flat = {k: v for k, v in locals().items() if k not in ("self", "__class__")}
        EzPickle.__init__(self, **{k: v for k, v in flat.items() if k != "task_kwargs"})
        self.robot = _robot_from(robot)
        groups = split_groups(flat, {"reward": reward, "physics": physics,
                                     "observation": observation, "action": action})
        self.reward_config, self.physics_config = groups["reward"], groups["physics"]
        self.observation_config, self.action_config = groups["observation"], groups["action"]
        self.physics_config.check(self.robot)
        self.action_config.check(self.robot)
        for group in groups.values():  # each setting also read as the env's attribute
            self.__dict__.update(vars(group))
        self.weights = self.reward_config.weights
        self._init_learning(randomize, relative_reward)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.terminate_on_divergence = check_bool("terminate_on_divergence",
                                                  terminate_on_divergence)
        self.render_mode = render_mode
        self.width = check_int("width", width, low=16, high=4096)
        self.height = check_int("height", height, low=16, high=4096)
        self.camera = camera
        task_class = self.task_class
        if task_class is None:
            from cdslm_gym.envs.tasks.tip_follow import TipFollow as task_class
        self.task = task_class(self, path=path, random_path=random_path, max_feed=max_feed,
                               success_tolerance=success_tolerance,
                               terminate_on_collision=terminate_on_collision,
                               **(task_kwargs or {}))
        self._check_backend_options()
        self.physics = Physics(self.robot, self.physics_config, self.action_config,
                               self.observation_config,
                               cache_size=getattr(self.task, "cache_size", 1))
        self._spaces()
        self._viewer = None
        self._state_ready = False
        self._terminated = self._warned_terminated = False

    def _check_backend_options(self) -> None:
        """Refuse the water options where nothing reads them: the kinematic backend
        simulates no water, unless the task also steps the physics model (an obstacle
        course designed around the baseline's body, ``course_physics=True``). The
        defaults (``water=True``, no current) pass."""
        cfg = self.physics_config
        if cfg.backend != "kinematic" or getattr(self.task, "uses_physics_model", False):
            return
        if any(cfg.current):
            raise ValueError(f"current={cfg.current!r} has no effect with "
                             f"backend='kinematic' (no water is simulated): leave it at "
                             f"(0, 0, 0) or use backend='mujoco'")
        if not cfg.water:
            raise ValueError("water=False has no effect with backend='kinematic' (no water "
                             "is simulated): leave water at its default or use "
                             "backend='mujoco'")

    def _spaces(self) -> None:
        """The action space, and the observation space and ``observation_structure`` (a
        slice per name) from the task's entries."""
        n = self.robot.n_sections
        act_dim = 3 if self.action_config.plain_mode == "terminal" else 1 + 2 * n
        self.action_space = spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
        self.observation_structure: dict[str, slice] = {}
        low, high = [], []
        start = 0
        entries = self.task.observation_entries()
        if self.observe_body:
            entries = entries + body_observation_entries(self)
        cap = self._feed_entry_cap
        if self.observe_feed_remaining:
            entries = entries + (ObservationEntry("feed_remaining", 1, "m", 0.0, cap),)
        if self.observe_section_exits:
            entries = entries + (ObservationEntry("feed_to_section_exit", 1, "m", 0.0, cap),
                                 ObservationEntry("feed_since_section_exit", 1, "m", 0.0,
                                                  cap))
        for entry in entries:
            self.observation_structure[entry.name] = slice(start, start + entry.size)
            start += entry.size
            low += [entry.low] * entry.size
            high += [entry.high] * entry.size
        for k in range(1, self.observe_history + 1):  # the earlier steps' frames
            for entry in entries:
                self.observation_structure[f"{entry.name}[t-{k}]"] = slice(
                    start, start + entry.size)
                start += entry.size
        low, high = low * (self.observe_history + 1), high * (self.observe_history + 1)
        self.observation_space = spaces.Box(np.array(low, np.float32),
                                            np.array(high, np.float32), (start,), np.float32)

    # ------------------------------------------------------------------ the state, read
    @property
    def sim(self):
        """The :class:`~cdslm_gym.sim.CDSLMSim` behind this env (built on first use)."""
        return self.physics.sim

    @property
    def metrics(self) -> StepMetrics:
        """The derived quantities of the current state (key points, errors, clearance)."""
        return self.physics.metrics

    @property
    def model(self):
        """The ``mujoco.MjModel`` (as Gymnasium's ``MujocoEnv`` exposes it)."""
        return self.sim.model

    @property
    def data(self):
        """The ``mujoco.MjData``."""
        return self.sim.data

    @property
    def path(self):
        """The episode's path (:class:`~cdslm_gym.core.paths.Path`)."""
        return self.physics.path

    @property
    def scene(self):
        """The episode's scene (None: free water)."""
        return self.physics.scene

    @property
    def reference(self):
        """The reward's reference (:class:`~cdslm_gym.tipfollow.ReferenceTable`)."""
        return self.physics.reference

    @property
    def max_feed(self) -> float | None:
        """The episode's max feed (m)."""
        return self.physics.max_feed

    @property
    def record(self):
        """The terminal section's feed record (:class:`~cdslm_gym.tipfollow.FeedRecord`)."""
        return self.physics.record

    @property
    def control_period(self) -> float:
        """s per step (the physics model's in the mujoco backend)."""
        return self.physics.control_period

    @property
    def random_path(self) -> bool:
        return self.task.random_path

    @property
    def success_tolerance(self) -> float:
        return self.task.success_tolerance

    @property
    def terminate_on_collision(self) -> bool:
        return self.task.terminate_on_collision

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.relative_reward:  # the episode's own generator, and the base's run in it
            self._relative_reset(seed, options)
        physics = self.physics
        self.task.initialize_episode(physics, self.np_random)
        draw = self._randomize(options)
        if self._residual is not None:
            self._residual.reset(physics)
        self._state_ready = True
        self._terminated = self._warned_terminated = False
        obs = self._observation()
        if self._history is not None:
            obs = self._stacked(obs, fresh=True)
        info = self._info(physics.metrics, dict.fromkeys(self.task.reward_names, 0.0), 0, 0)
        if draw is not None:
            info["physics_draw"] = draw
        if self.relative_reward:  # reset(seed=episode_seed) of a plain env: this episode
            info["episode_seed"] = self.episode_seed
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if not self._state_ready:
            raise RuntimeError("call reset() before step()")
        a = self._action_array(action)
        if self._terminated and not self._warned_terminated:
            self._warn_terminated()
        physics, task = self.physics, self.task
        if self._residual is None:
            action_sq, clipped, limit_hits = physics.step(a)
        else:  # the baseline's command plus the correction (envs/learning.py)
            base, action_sq, clipped, limit_hits = self._residual_command(a)
        if physics.diverged:
            out = self._diverged_step(action_sq, clipped, limit_hits)
        else:
            m = physics.metrics
            reward, terms = task.get_reward(physics, m.foot_arc - physics.prev_foot_arc,
                                            action_sq, limit_hits)
            terminated, success = task.get_termination(physics)
            self._terminated = self._terminated or terminated
            obs = self._observation() if self._extended_obs else task.get_observation(physics)
            if self._history is not None:
                obs = self._stacked(obs)
            info = self._info(m, terms, clipped, limit_hits)
            info["is_success"] = success
            if self.render_mode == "human":
                self.render()
            out = obs, reward, terminated, False, info
        if self._residual is not None:
            out[4]["baseline_action"], out[4]["residual"] = base
        if self.relative_reward:
            out = self._relative_step(out)
        return out

    def _diverged_step(self, action_sq: float, clipped: int, limit_hits: int):
        """The step's return when the physics diverged (``terminate_on_divergence``; else
        it raises): terminated, ``info["diverged"]`` True, the last finite state's
        observation, metrics and reward terms, no progress; the same until reset."""
        physics = self.physics
        if not self.terminate_on_divergence:
            raise physics.divergence
        reward, terms = self.task.get_reward(physics, 0.0, action_sq, limit_hits)
        info = self._info(physics.metrics, terms, clipped, limit_hits)
        self._terminated = True
        obs = self.task.get_observation(physics).copy()
        if self._extended_obs:  # the body's: the last finite state's (the data may hold NaN)
            obs = self._appended(obs)
        if self._history is not None:
            obs = self._stacked(obs)
        return obs, reward, True, False, info

    def _warn_terminated(self) -> None:
        """Once per episode, as Gymnasium's CartPole (``steps_beyond_terminated``) and its
        passive checker do: a step after the episode ended goes on, but says so."""
        self._warned_terminated = True
        gym.logger.warn("You are calling 'step()' even though this environment has already "
                        "returned terminated = True. You should always call 'reset()' once you "
                        "receive 'terminated = True' -- any further steps are undefined behavior.")

    def _action_array(self, action) -> np.ndarray:
        """The action as float64 (:func:`real_array`; finiteness: the command kernel)."""
        return real_array("action", action, self.action_space.shape)

    def _info(self, m: StepMetrics, terms: dict, clipped: int, limit_hits: int) -> dict:
        info = {
            "tip_error": m.tip_error,
            "tip_position": m.key_points[-1].copy(),
            "reference_tip_error": m.reference_tip_error,
            "progress": m.progress,
            "collision": m.collision,
            "clearance": m.clearance_body,
            "feed": self.physics.feed,
            "body_deviation": m.body_deviation,
            "action_clipped": clipped,
            "limit_clipped": limit_hits,
            "diverged": self.physics.diverged,
            "is_success": False,
        }
        info.update(terms)
        info.update(self.physics.drive_info())  # the tensioned drive's (else none)
        info.update(self.task.extra_info(self.physics))  # the task's own entries
        return info

    # ------------------------------------------------------------------ the task's parts
    def reward_terms(self, tip_error, mean_body_deviation, arc_advance, collision, limit_hits,
                     pulling_slack, action_sq, exp=np.exp) -> dict:
        """:meth:`PathTask.reward_terms <cdslm_gym.envs.task.PathTask.reward_terms>`."""
        return self.task.reward_terms(tip_error, mean_body_deviation, arc_advance, collision,
                                      limit_hits, pulling_slack, action_sq, exp)

    @staticmethod
    def _reward_names():
        return REWARD_NAMES

    def geometric_slack_many(self, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
        """:meth:`Physics.geometric_slack_many
        <cdslm_gym.envs.physics.Physics.geometric_slack_many>`."""
        return self.physics.geometric_slack_many(t1, t2)

    def baseline_follower(self, method: str = "exact", *, spacing: float = 1e-3) -> TipFollower:
        """:func:`cdslm_gym.envs.baseline.baseline_follower` of this env's physics."""
        return _baseline.baseline_follower(self.physics, method, spacing=spacing)

    def baseline_action(self, follower) -> np.ndarray:
        """:func:`cdslm_gym.envs.baseline.baseline_action` of this env's physics: the
        action (float64) :class:`~cdslm_gym.envs.baseline.YardstickPolicy` returns."""
        return _baseline.baseline_action(self.physics, follower)

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to "
                            "gymnasium.make")
            return None
        sim = self.sim
        pts = self.path.vertices[:: max(1, len(self.path.vertices) // 400)]
        if self.render_mode == "rgb_array":
            return sim.render(self.camera, width=self.width, height=self.height, path=pts)
        if self.render_mode == "depth_array":
            import mujoco

            r = mujoco.Renderer(sim.model, self.height, self.width)
            try:
                r.enable_depth_rendering()
                r.update_scene(sim.data, camera=self.camera)
                return r.render()
            finally:
                r.close()
        import mujoco.viewer

        if self._viewer is None:
            self._viewer = mujoco.viewer.launch_passive(sim.model, sim.data)
        self._viewer.sync()
        return None

    def close(self):
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        if self._shadow is not None:
            self._shadow.close()
            self._shadow = None
        self.physics.close()
        close = getattr(self.task, "close", None)
        if close is not None:
            close()
