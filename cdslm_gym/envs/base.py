"""The registered environments: an agent commands the feed-in and the terminal section,
the body follows the tip by record and replay, and the exact tip-following is the
reward's reference.

Two backends share everything except the step: ``"mujoco"`` (the physics model of
:mod:`cdslm_gym.sim`: cables, motors, water) and ``"kinematic"`` (the commanded
configuration is the configuration, placed by MuJoCo's forward kinematics with ``qpos`` set
directly; clearance and collisions still come from MuJoCo's geom distances,
``mj_geomDistance``, on the same model).
"""

from __future__ import annotations

import math
import weakref
from typing import NamedTuple

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from cdslm_gym.core.kinematics import cable_coefficients
from cdslm_gym.core.paths import Path, as_path, spiral_path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.envs import step_kernels
from cdslm_gym.sim import SimulationDiverged, drive_kernels
from cdslm_gym.sim.distance import DistanceQuery, new_hints
from cdslm_gym.tipfollow import FEED_QUANTUM, FeedRecord, ReferenceTable, TipFollower

__all__ = ["CDSLMEnv", "TipFollowEnv", "ObstacleCourseEnv", "StepMetrics", "total_reward"]


def total_reward(terms: dict):
    """The reward: the sum of the ``reward_*`` terms (floats or arrays), in their order."""
    return terms["reward_tip"] + terms["reward_body"] + terms["reward_progress"] + \
        terms["reward_collision"] + terms["reward_limit"] + terms["reward_ctrl"]


def _robot_from(robot) -> RobotConfig:
    if robot is None:
        return RobotConfig()
    if isinstance(robot, RobotConfig):
        return robot
    if isinstance(robot, dict):
        return RobotConfig(**robot)
    raise TypeError(f"robot must be a RobotConfig, a dict of its fields or None, "
                    f"got {type(robot).__name__}")


def _as_slice(index) -> slice | np.ndarray:
    """An index array as the equivalent slice where its entries are consecutive (a view,
    cheaper than fancy indexing), else the array."""
    idx = np.asarray(index).ravel()
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


class StepMetrics(NamedTuple):
    """The derived quantities of one state, computed in one place and read by the
    observation, the reward and ``info`` alike (immutable; a NamedTuple, which is built
    five times faster than a frozen dataclass, once per step)."""

    key_points: np.ndarray  # (n+1, 3) m
    tip_rotation: np.ndarray  # (3, 3)
    tip_error: float  # m
    foot_arc: float  # m
    reference_key_points: np.ndarray  # (n+1, 3) m
    reference_tip_error: float  # m
    body_deviation: float  # m, largest |K_j - K_j^ref|
    mean_body_deviation: float  # m
    clearance_tip: float  # m
    clearance_body: float  # m
    collision: bool
    cable_slack: list  # (4,) m, the terminal section's cables
    pulling_slack: float  # m, terminal pulling-cable slack beyond the geometric slack
    progress: float  # foot arc / the reference's goal arc, in [0, 1]


class CDSLMEnv(gym.Env, EzPickle):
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
    ``info["action_clipped"]``; NaN or inf raises ``ValueError``. A joint command beyond
    +-joint_limit is held at the limit and counted in ``info["limit_clipped"]``.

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

    ## Info
    ``tip_error`` (m, distance of the tip to the path), ``tip_position`` ((3,) m, world),
    ``reference_tip_error`` (m, the
    exact baseline's at the same feed), ``progress``, ``collision``, ``clearance`` (m),
    ``feed`` (m), ``body_deviation`` (m, largest distance of a key point from the
    reference's), ``is_success``, ``action_clipped``,
    ``limit_clipped``, ``diverged`` and the ``reward_*`` terms.

    ## Episode End
    Terminated when the feed reaches ``max_feed`` (``is_success`` if then the tip is within
    ``success_tolerance`` of the path and nothing collided), on collision
    (``terminate_on_collision``) or on a physics divergence (``terminate_on_divergence``;
    otherwise it raises; the diverged step returns the last finite state's observation and
    metrics, ``info["diverged"]`` True). Truncated by ``max_episode_steps``.

    ## Arguments
    path: a :class:`~cdslm_gym.core.paths.Path` or ``(m, 3)`` waypoints starting at the origin;
        default the paper's spiral (Eq. 12). random_path: draw a random smooth path from
        the seed at every reset instead. backend: ``"mujoco"`` or ``"kinematic"``.
        robot: ``RobotConfig`` or a dict of its fields. max_feed: m (default as far as the
        arm and path allow). feed_step: m per step at full action (default 6 mm, the
        paper's s). max_joint_step: rad per step (default 8 deg; the exact
        tip-following on the spiral needs 5.3 deg at 6 mm per step). allow_retraction.
        action_mode: ``"terminal"`` or ``"full"``. n_lookahead, lookahead_spacing (m).
        Reward weights and scales (defaults): tip_weight=0.2, body_weight=0.1,
        progress_weight=1.0, collision_weight=10.0, limit_weight=0.1, ctrl_weight=0.01,
        tip_scale=0.01, body_scale=0.01, progress_tolerance=0.02 (m). terminate_on_collision=True,
        terminate_on_divergence=True. clearance_radius=0.05 (m). water: physics in water.
        current: (3,) m/s water current (mujoco). drive: ``"pair"`` (the paper's drive unit:
        one motor pulls one cable of a pair and lets the other out as much, Fig. 2) or
        ``"ideal"`` (every cable set to its exact length). command_chain: how joint targets
        become motor angles for the pair drive: ``"universal"`` (default; keeps the pulling
        cable exact for both angles of a universal joint) or ``"paper"`` (Eq. 2-4 for each
        angle alone). reference_resolution: m.
        success_tolerance: m, tip error at the end that counts as success (default 10 mm).
        render_mode: ``"rgb_array"``, ``"depth_array"`` or ``"human"``; width, height, camera.

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 25}

    def __init__(self, path=None, *, random_path: bool = False, backend: str = "mujoco",
                 robot=None, max_feed: float | None = None, feed_step: float = 0.006,
                 max_joint_step: float = math.radians(8.0), allow_retraction: bool = False,
                 action_mode: str = "terminal", n_lookahead: int = 5,
                 lookahead_spacing: float = 0.02, tip_weight: float = 0.2,
                 body_weight: float = 0.1, progress_weight: float = 1.0,
                 collision_weight: float = 10.0, limit_weight: float = 0.1,
                 ctrl_weight: float = 0.01, tip_scale: float = 0.01, body_scale: float = 0.01,
                 progress_tolerance: float = 0.02,
                 terminate_on_collision: bool = True, terminate_on_divergence: bool = True,
                 clearance_radius: float = 0.05, water: bool = True, current=(0.0, 0.0, 0.0),
                 drive: str = "pair", command_chain: str = "universal",
                 success_tolerance: float = 0.01,
                 reference_resolution: float = 5e-4, render_mode: str | None = None,
                 width: int = 480, height: int = 480, camera: str = "overview"):
        EzPickle.__init__(self, **{k: v for k, v in locals().items()
                                   if k not in ("self", "__class__")})
        self.robot = _robot_from(robot)
        if backend not in ("mujoco", "kinematic"):
            raise ValueError(f"backend must be 'mujoco' or 'kinematic', got {backend!r}")
        if action_mode not in ("terminal", "full"):
            raise ValueError(f"action_mode must be 'terminal' or 'full', got {action_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.backend = backend
        self.action_mode = action_mode
        self.random_path = bool(random_path)
        self._fixed_path: Path | None = None if path is None and random_path else (
            spiral_path() if path is None else as_path(path))
        L = self.robot.link_length
        self.max_feed_arg = None if max_feed is None else check_real(
            "max_feed", max_feed, low=0.0, high=self.robot.total_length, low_open=True)
        self.feed_step = check_real("feed_step", feed_step, low=0.0, high=L, low_open=True)
        self.max_joint_step = check_real("max_joint_step", max_joint_step, low=0.0,
                                         high=self.robot.joint_limit, low_open=True)
        self.allow_retraction = bool(allow_retraction)
        self.n_lookahead = check_int("n_lookahead", n_lookahead, low=0, high=100)
        self.lookahead_spacing = check_real("lookahead_spacing", lookahead_spacing, low=0.0,
                                            high=1.0, low_open=True)
        self.weights = {name: check_real(f"{name}_weight", w, low=0.0, high=1e6) for name, w in (
            ("tip", tip_weight), ("body", body_weight), ("progress", progress_weight),
            ("collision", collision_weight), ("limit", limit_weight), ("ctrl", ctrl_weight))}
        self.tip_scale = check_real("tip_scale", tip_scale, low=0.0, high=10.0, low_open=True)
        self.body_scale = check_real("body_scale", body_scale, low=0.0, high=10.0,
                                     low_open=True)
        self.progress_tolerance = check_real("progress_tolerance", progress_tolerance, low=0.0,
                                             high=10.0, low_open=True)
        self.terminate_on_collision = bool(terminate_on_collision)
        self.terminate_on_divergence = bool(terminate_on_divergence)
        self.clearance_radius = check_real("clearance_radius", clearance_radius, low=0.0,
                                           high=10.0, low_open=True)
        self.water = bool(water)
        if drive not in ("pair", "ideal"):
            raise ValueError(f"drive must be 'pair' or 'ideal', got {drive!r}")
        if command_chain not in ("paper", "universal"):
            raise ValueError(f"command_chain must be 'paper' or 'universal', got "
                             f"{command_chain!r}")
        self.drive, self.command_chain = drive, command_chain
        self._universal = command_chain == "universal"
        self.success_tolerance = check_real("success_tolerance", success_tolerance, low=0.0,
                                            high=10.0, low_open=True)
        self.current = tuple(float(check_real(f"current[{i}]", c, low=-10, high=10))
                             for i, c in enumerate(current))
        if len(self.current) != 3:
            raise ValueError(f"current must have 3 components, got {current!r}")
        self.reference_resolution = check_real("reference_resolution", reference_resolution,
                                               low=1e-5, high=L)
        self.render_mode = render_mode
        self.width = check_int("width", width, low=16, high=4096)
        self.height = check_int("height", height, low=16, high=4096)
        self.camera = camera

        n = self.robot.n_sections
        act_dim = 3 if action_mode == "terminal" else 1 + 2 * n
        self.action_space = spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
        sizes = [("terminal_angles", 2), ("terminal_velocities", 2), ("feed", 1),
                 ("progress", 1), ("lookahead", 3 * self.n_lookahead), ("tip_error", 3),
                 ("reference_tip", 3), ("clearance", 2), ("cable_slack", 4)]
        # Bounds are physical limits, wide enough that no state leaves them: joints within
        # their limit, velocities below 1000 rad/s, positions within 10 m of the tip.
        span = 10.0
        bounds = {"terminal_angles": (-self.robot.joint_limit, self.robot.joint_limit),
                  "terminal_velocities": (-1e3, 1e3), "feed": (0.0, self.robot.total_length),
                  "progress": (0.0, 1.0), "lookahead": (-span, span),
                  "tip_error": (-span, span), "reference_tip": (-span, span),
                  "clearance": (-1.0, self.clearance_radius), "cable_slack": (0.0, 1.0)}
        self.observation_structure: dict[str, slice] = {}
        low, high = [], []
        start = 0
        for name, size in sizes:
            self.observation_structure[name] = slice(start, start + size)
            start += size
            low += [bounds[name][0]] * size
            high += [bounds[name][1]] * size
        self.observation_space = spaces.Box(np.array(low, np.float32),
                                            np.array(high, np.float32), (start,), np.float32)

        self.control_period = 0.02  # s, replaced by the physics model's in mujoco mode
        self._sim = None
        self._sim_cache: list = []  # (scene, sim), most recently used last
        self._sim_cache_size = 1
        self.path: Path | None = None
        self.scene = None
        self.reference: ReferenceTable | None = None
        self._ref_cache: dict = {}
        self.record = FeedRecord(self.robot)
        # Eq. 2-4 in closed form, L(theta)^2 = A + B cos(theta) + C sin(theta)
        self._cab_a, self._cab_b, self._cab_c = cable_coefficients(self.robot)
        self._slack_consts = (self.robot.disc_spacing, self.robot.cable_radius,
                              self.drive == "ideal", self._universal, self._cab_a, self._cab_b,
                              self._cab_c)
        self._measure_out = np.empty(len(step_kernels.MEASURE_OUT))
        self._counts = np.zeros(3, dtype=np.int64)  # step_kernels.command's
        self._viewer = None
        self._state_ready = False
        # the lookahead points are every stride-th row of an equal-arc table (~0.25 mm)
        self._look_stride = max(1, round(self.lookahead_spacing / 2.5e-4))
        self._obs_dim = self.observation_space.shape[0]
        # derived once per model / reference and kept with it (weakly: freed with it)
        self._views: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._ref_tables: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._look_cache: list = []  # (path, lookahead table)

    # ------------------------------------------------------------------ world
    def _make_world(self, rng: np.random.Generator):
        """The path, scene and max feed of the next episode (overridden by subclasses)."""
        if self.random_path:
            from cdslm_gym.courses import random_smooth_path

            path = random_smooth_path(rng, robot=self.robot)
        else:
            path = self._fixed_path
        return path, None, self.max_feed_arg

    def _sim_for(self, scene):
        """The MuJoCo model of this scene: built once per scene and kept for the last
        ``_sim_cache_size`` scenes (one, or ObstacleCourse's ``num_courses``)."""
        from cdslm_gym.sim import CDSLMSim, RobotPhysics, Scene, WaterOptions

        cache = self._sim_cache
        for i, (held, sim) in enumerate(cache):
            if held is scene:
                cache.append(cache.pop(i))  # most recently used last
                self._sim = sim
                return sim
        water = WaterOptions(current=self.current) if (self.water and
                                                        self.backend == "mujoco") else None
        sim = CDSLMSim(self.robot, Scene() if scene is None else scene, water=water,
                       physics=RobotPhysics(drive=self.drive), chain=self.command_chain)
        cache.append((scene, sim))
        while len(cache) > self._sim_cache_size:
            _, old = cache.pop(0)
            if old is not sim:
                old.close()
        self._sim = sim
        return sim

    @property
    def sim(self):
        """The :class:`~cdslm_gym.sim.CDSLMSim` behind this env (built on first use)."""
        if self._sim is None:
            self._sim_for(self.scene)
        return self._sim

    @property
    def metrics(self) -> StepMetrics:
        """The derived quantities of the current state (key points, errors, clearance)."""
        return self._metrics

    @property
    def model(self):
        """The ``mujoco.MjModel`` (as Gymnasium's ``MujocoEnv`` exposes it)."""
        return self.sim.model

    @property
    def data(self):
        """The ``mujoco.MjData``."""
        return self.sim.data

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        path, scene, max_feed = self._make_world(self.np_random)
        if np.linalg.norm(path.start) > 1e-9:
            raise ValueError(f"path must start at the entry port (the origin), got start "
                             f"{path.start.tolist()} m; use path.shifted(-path.start)")
        self.path, self.scene = path, scene
        self._look_table = self._lookahead_table(path)
        self._path_arcs, self._path_vertices = path.vertex_arcs, path.vertices
        self._near_tables = path.near_tables()
        key = (id(path), max_feed)
        ref = self._ref_cache.get(key)
        if ref is None:
            ref = self._world_reference(path, max_feed)
        if ref is None:
            limit = self.robot.total_length if max_feed is None else max_feed
            limit = min(limit, self._feed_limit(path))
            ref = ReferenceTable(path, self.robot, max_feed=limit,
                                 resolution=self.reference_resolution)
            self._ref_cache = {key: ref}  # keep one: random paths would pile up
        if getattr(ref, "tip_errors", None) is None:
            # each reference tip's foot is at its own arc (to ~1e-10 m): the local search
            # from there is the global distance, 100x cheaper than Path.distance
            ref.tip_errors = path.closest_near_many(ref.key_points[:, -1], ref.tip_arcs)[0]
        tables = self._ref_tables.get(ref)
        if tables is None:  # the per-step interpolation tables, once per reference
            tables = self._ref_tables[ref] = (
                np.ascontiguousarray(ref.key_points), np.diff(ref.key_points, axis=0),
                np.ascontiguousarray(ref.tip_errors, dtype=np.float64), float(ref.feeds[-1]))
        self._ref_kp, self._ref_dkp, self._ref_tip_error_array, self._ref_last_feed = tables
        self.reference = ref
        self.max_feed = ref.max_feed
        _, inv_ds, stride, last = self._look_table
        h, r, ideal, universal, cab_a, cab_b, cab_c = self._slack_consts
        consts = {"ref_spacing": ref.spacing, "ref_last_feed": self._ref_last_feed,
                  "disc_spacing": h, "cable_radius": r, "ideal": ideal, "universal": universal,
                  "cab_a": cab_a, "cab_b": cab_b, "cab_c": cab_c, "look_inv_ds": inv_ds,
                  "look_stride": stride, "look_last": last,
                  "lookahead_spacing": self.lookahead_spacing, "n_lookahead": self.n_lookahead,
                  "goal_arc": ref.goal_arc, "foot_window": 0.02}
        self._measure_consts = np.array([consts[k] for k in step_kernels.MEASURE_CONSTS],
                                        dtype=np.float64)
        self.record.reset()
        self._feed = 0.0
        self._q = np.zeros(self.robot.n_joints)
        self._q_list = self._q.tolist()
        self._qdot = [0.0, 0.0]  # the terminal section's joint velocities, rad/s
        self._foot_arc = 0.0
        self._diverged = False
        sim = self._sim_for(scene)
        self._has_obstacles = bool(scene is not None and scene.obstacles)
        view = self._views.get(sim)
        if view is not None:  # the start state of this model, saved at its first reset
            sim.restore(view["start"])
        else:  # the model's indices and its start, once per model
            # every episode starts at feed 0, straight: the configuration build_model
            # checked against the scene (and the guide tube) when it built this model
            sim.reset(0.0, self._q, check_overlap=False)
            ix = sim.index
            tip_body = sim.model.body(f"link_{self.robot.n_sections}").id
            is_tip = np.array([b == f"link_{self.robot.n_sections}"
                               for b in ix.robot_geom_link])
            view = self._views[sim] = {
                "tip_body": tip_body,
                "terminal_dof": _as_slice(ix.joint_dof[-2:]),
                "tip_xmat": sim.data.xmat[tip_body].reshape(3, 3),  # a view
                # views of the data's arrays the step reads (they live as long as the data)
                "arrays": (sim.data.site_xpos, sim.data.ctrl, sim.data.ten_length),
                "key_index": np.asarray(ix.key_sites, dtype=np.int64),
                # the terminal section's cable actuators and tendons (slack = rest - length)
                "cables": np.concatenate([ix.cable_actuators[-1],
                                          ix.cable_tendons[-1]]).astype(np.int64),
                "feed_qpos": int(ix.feed_qpos), "joint_qpos": _as_slice(ix.joint_qpos),
                "tip_rows": np.flatnonzero(is_tip), "body_rows": np.flatnonzero(~is_tip),
                "distance": None, "hints": new_hints(), "start": sim.save_state()}
        self._view = view
        self._tip_body = view["tip_body"]
        self._terminal_dof = view["terminal_dof"]
        self._tip_xmat, self._feed_qpos = view["tip_xmat"], view["feed_qpos"]
        self._joint_qpos = view["joint_qpos"]
        if self.backend == "mujoco":
            self.control_period = sim.control_period
        self._metrics = self._measure()
        self._state_ready = True
        obs = self._obs
        info = self._info(self._metrics, {k: 0.0 for k in self._reward_names()}, 0, 0)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _lookahead_table(self, path: Path):
        """The path at equal arc spacing ``ds = lookahead_spacing / stride`` (about
        0.25 mm), so that the foot and lookahead points are rows ``i, i + stride, ..`` of one
        table, linearly interpolated: ``(table (M, 3), 1 / ds, stride, last index below the
        path's end)``. Kept for as many recent paths as models are kept."""
        cache = self._look_cache
        for held, value in cache:
            if held is path:
                return value
        stride = self._look_stride
        ds = self.lookahead_spacing / stride
        arcs = np.arange(0.0, path.length, ds)
        value = (path.point_at(arcs), 1.0 / ds, stride, arcs.size - 1)
        cache.append((path, value))
        del cache[:-self._sim_cache_size]  # as many as the models kept
        return value

    def _world_reference(self, path: Path, max_feed: float | None) -> ReferenceTable | None:
        """A reference table the world came with (None: the env builds one, to the feed
        limit of the path)."""
        return None

    def _feed_limit(self, path: Path) -> float:
        """Largest feed at which the exact tip-following stays on ``path``."""
        from cdslm_gym.tipfollow import PathTooShortError, TipFollower

        tf = TipFollower(path, self.robot)
        hi = self.robot.total_length
        try:
            tf.solve(hi)
            return hi
        except PathTooShortError:
            pass
        lo = 0.0
        for _ in range(30):  # bisection on the feed at which the path runs out
            mid = 0.5 * (lo + hi)
            try:  # records solved before a failure stay valid: one follower serves all
                tf.solve(mid)
                lo = mid
            except PathTooShortError:
                hi = mid
        return lo

    @staticmethod
    def _reward_names():
        return ("reward_tip", "reward_body", "reward_progress", "reward_collision",
                "reward_limit", "reward_ctrl")

    def step(self, action):
        if not self._state_ready:
            raise RuntimeError("call reset() before step()")
        a = self._action_array(action)
        # the feed and the commanded joints (the terminal pair, or all 2n), held at their
        # limits; the body replayed from the record (or, with all 2n commanded, the
        # sections in the guide tube straight): one compiled call
        feeds, angles, n_rec = self.record.kernel_buffers()
        q_arr = np.empty(self.robot.n_joints)
        counts = self._counts
        feed, action_sq = step_kernels.command(
            a, self._feed, self._q, self.feed_step, self.allow_retraction, self.max_feed,
            self.max_joint_step, self.robot.joint_limit, self.action_mode == "terminal",
            feeds, angles, n_rec, FEED_QUANTUM, self.robot.n_sections,
            self.robot.link_length, q_arr, counts)
        clipped, limit_hits, n_rec = counts.tolist()
        if clipped < 0:
            raise ValueError(f"action must be finite, got {a.tolist()}")
        self.record.set_count(n_rec)
        q = q_arr.tolist()
        prev_arc = self._metrics.foot_arc
        q_prev = self._q_list
        if self.backend == "mujoco":
            sim = self._sim
            sim.command_checked(q_arr, feed)
            try:
                sim.step()
            except SimulationDiverged:
                if not self.terminate_on_divergence:
                    raise
                return self._diverged_step(action_sq, clipped, limit_hits)
            self._qdot = sim.data.qvel[self._terminal_dof].tolist()
        else:
            dt = self.control_period
            self._qdot = [(q[-2] - q_prev[-2]) / dt, (q[-1] - q_prev[-1]) / dt]
        self._feed, self._q, self._q_list = feed, q_arr, q
        if self.backend == "kinematic":
            self._set_qpos()
        m = self._metrics = self._measure()
        terms = self._rewards(m, prev_arc, action_sq, limit_hits)
        reward = total_reward(terms)
        at_end = feed >= self.max_feed - 1e-12
        success = bool(at_end and not m.collision and m.tip_error <= self.success_tolerance)
        terminated = bool(at_end or (m.collision and self.terminate_on_collision))
        obs = self._obs
        info = self._info(m, terms, clipped, limit_hits)
        info["is_success"] = success
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

    def _diverged_step(self, action_sq: float, clipped: int, limit_hits: int):
        """The step's return when the physics diverged (``terminate_on_divergence``):
        terminated, ``info["diverged"]`` True, and the observation, metrics and reward
        terms of the last finite state (the physics' new one may hold NaN), with no
        progress; every step after it returns the same until reset (the simulator refuses
        to go on)."""
        self._diverged = True
        m = self._metrics
        terms = self._rewards(m, m.foot_arc, action_sq, limit_hits)
        reward = total_reward(terms)
        info = self._info(m, terms, clipped, limit_hits)
        return self._obs.copy(), reward, True, False, info

    def baseline_follower(self, method: str = "exact", *, spacing: float = 1e-3) -> TipFollower:
        """A fresh tip-following of this env's path for :meth:`baseline_action`
        (``check_limits=False``: the env holds the joints at their limits itself); what
        :class:`~cdslm_gym.envs.baseline.YardstickPolicy` and the course design's baseline run
        (:meth:`ObstacleCourseEnv.baseline_states`) both follow."""
        return TipFollower(self.path, self.robot, method=method, spacing=spacing,
                           check_limits=False)

    def baseline_action(self, follower) -> np.ndarray:
        """The action (float64) that makes this env follow ``follower``'s tip-following
        (a :class:`~cdslm_gym.tipfollow.TipFollower` of this env's path) from the current
        state: the feed advances by ``feed_step`` (halved, up to 30 times, where the
        commanded joints cannot reach the follower's angles at the new feed within
        ``max_joint_step``), and the commanded joints (the terminal pair, or all 2n) move
        to those angles (clipped to the step). What
        :class:`~cdslm_gym.envs.baseline.YardstickPolicy` returns."""
        step, max_dq = self.feed_step, self.max_joint_step
        feed = self._feed
        target_feed = min(feed + step, self.max_feed)
        q_now = self._q
        frac = 1.0
        for _ in range(30):  # slow the feed down where one step cannot reach the angles
            f = feed + frac * (target_feed - feed)
            if self.action_mode == "terminal":
                dq = follower.solve(f).angles - q_now[-2:]
            else:
                dq = follower.joint_angles(f) - q_now
            if np.all(np.abs(dq) <= max_dq + 1e-12) or frac < 1e-6:
                break
            frac *= 0.5
        df = f - feed
        a_feed = df / step if self.allow_retraction else 2.0 * df / step - 1.0
        return np.concatenate([[a_feed], np.clip(dq / max_dq, -1.0, 1.0)])

    # ------------------------------------------------------------------ internals
    def _action_array(self, action) -> np.ndarray:
        """The action as a float64 array, after checking its shape (its finiteness is
        checked by :func:`cdslm_gym.envs.step_kernels.command`)."""
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be an array of shape {self.action_space.shape}, "
                             f"got {action!r}") from None
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        return a

    def _set_qpos(self):
        """Kinematic backend: the commanded configuration is the configuration. MuJoCo's
        forward kinematics places the bodies, geoms and sites; clearance and collisions come
        from the geom distances (:meth:`_clearance`), so MuJoCo's contact list is not built
        (``mujoco.mj_collision`` on ``env.unwrapped.data`` builds it on demand)."""
        d = self._sim.data
        d.qpos[self._feed_qpos] = self._feed
        d.qpos[self._joint_qpos] = self._q
        mujoco.mj_kinematics(self._sim.model, d)

    def _measure(self) -> StepMetrics:
        """The state's :class:`StepMetrics`, and its observation into ``self._obs`` (a new
        array), in one compiled call (:func:`cdslm_gym.envs.step_kernels.measure`) after the
        clearance (:meth:`_clearance`)."""
        clear_tip = clear_body = self.clearance_radius
        collision = False
        if self._has_obstacles:
            clear_tip, clear_body, collision = self._clearance()
        view = self._view
        site_xpos, ctrl, ten_length = view["arrays"]
        n1 = self.robot.n_sections + 1
        kp, rot, ref_kp = np.empty((n1, 3)), np.empty((3, 3)), np.empty((n1, 3))
        out = self._measure_out
        self._obs = obs = np.empty(self._obs_dim, dtype=np.float32)
        q = self._q_list
        qd = self._qdot
        # the tip is finite: a diverged physics step never gets here
        step_kernels.measure(site_xpos, view["key_index"], self._tip_xmat, *self._near_tables,
                         self._ref_kp, self._ref_dkp, self._ref_tip_error_array,
                         self._look_table[0], self._path_arcs, self._path_vertices,
                         self._measure_consts, self._feed, q[-2], q[-1], qd[0], qd[1],
                         self._foot_arc, clear_tip, clear_body, self.backend == "mujoco",
                         ctrl, ten_length, view["cables"], kp, rot, ref_kp, out, obs)
        # in the order of step_kernels.MEASURE_OUT
        (tip_err, arc, ref_err, max_dev, mean_dev, pulling, progress, s0, s1, s2,
         s3) = out.tolist()
        self._foot_arc = arc
        return StepMetrics(kp, rot, tip_err, arc, ref_kp, ref_err, max_dev, mean_dev,
                           clear_tip, clear_body, collision, [s0, s1, s2, s3], pulling,
                           progress)

    def geometric_slack_many(self, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
        """Slack (m) of the terminal section's four cables, ``(m, 4)``, for ``(m,)`` arrays
        of its angles ``t1``, ``t2`` (rad), as this env's drive and command chain leave it:
        rest length minus hole-to-hole length (:func:`kinematics.section_cable_lengths`),
        >= 0. The ideal drive sets every cable exactly (no slack); the pair drive shortens
        the pulling cable of each pair by ``d`` and lets the other out by as much, ``d``
        exact for the pulling cable of the universal joint (``command_chain="universal"``)
        or Eq. 2-4 for each angle alone (``"paper"``). For the vector env; the single env's
        step computes the same in :func:`cdslm_gym.envs.step_kernels.measure` (both
        :func:`cdslm_gym.sim.drive_kernels.geometric_slack`)."""
        t1 = np.ascontiguousarray(t1, dtype=np.float64)
        t2 = np.ascontiguousarray(t2, dtype=np.float64)
        out = np.empty(t1.shape + (4,))
        drive_kernels.geometric_slack_many(t1, t2, *self._slack_consts, out)
        return out

    def _clearance(self):
        """Tip and body clearance (m, capped at clearance_radius) and collision, from MuJoCo's
        geom distances (``mj_geomDistance`` by :class:`~cdslm_gym.sim.distance.DistanceQuery`,
        the same as ``ModelIndex.min_distance``): the terminal link's geoms first, then the
        others, which only need searching below the tip's figure. Both lists of candidate
        pairs come from one bounding pass; each search first measures its nearest pair of
        the last step, then the pairs whose lower bound is below the best so far
        (:meth:`DistanceQuery.nearest_two
        <cdslm_gym.sim.distance.DistanceQuery.nearest_two>`; a pipe segment's staves and a
        plate are bounded as a whole first)."""
        sim, view = self._sim, self._view
        q = view["distance"]
        if q is None:  # once per model
            q = view["distance"] = DistanceQuery.for_scene(sim.model, sim.index, self.scene)
        cap = self.clearance_radius
        tip, rest = q.nearest_two(sim.data, view["tip_rows"], view["body_rows"], cap,
                                  view["hints"])
        body = min(tip, rest)
        return min(tip, cap), min(body, cap), body < 0.0

    def _rewards(self, m: StepMetrics, prev_arc: float, action_sq: float, limit_hits: int):
        return self.reward_terms(m.tip_error, m.mean_body_deviation, m.foot_arc - prev_arc,
                                 float(m.collision), limit_hits, m.pulling_slack, action_sq,
                                 math.exp)

    def reward_terms(self, tip_error, mean_body_deviation, arc_advance, collision, limit_hits,
                     pulling_slack, action_sq, exp=np.exp) -> dict:
        """The reward terms (see Rewards) from their inputs, floats or ``(m,)`` arrays alike
        (``exp``: ``math.exp`` for floats): tip error, mean key-point deviation and the foot
        point's arc advance (m), collision (0/1), joint-limit hits, excess pulling-cable
        slack (m) and |action|^2."""
        w = self.weights
        return {
            "reward_tip": -w["tip"] / self.tip_scale * tip_error,
            "reward_body": -w["body"] / self.body_scale * mean_body_deviation,
            "reward_progress": w["progress"] / self.feed_step * arc_advance
            * exp(-0.5 * (tip_error / self.progress_tolerance) ** 2),
            "reward_collision": -w["collision"] * collision,
            "reward_limit": -w["limit"] * (limit_hits + pulling_slack / 1e-3),
            "reward_ctrl": -w["ctrl"] * action_sq,
        }

    def _info(self, m: StepMetrics, terms: dict, clipped: int, limit_hits: int) -> dict:
        info = {
            "tip_error": m.tip_error,
            "tip_position": m.key_points[-1].copy(),
            "reference_tip_error": m.reference_tip_error,
            "progress": m.progress,
            "collision": m.collision,
            "clearance": m.clearance_body,
            "feed": self._feed,
            "body_deviation": m.body_deviation,
            "action_clipped": clipped,
            "limit_clipped": limit_hits,
            "diverged": self._diverged,
            "is_success": False,
        }
        info.update(terms)
        return info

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
        for _, sim in self._sim_cache:
            sim.close()


class TipFollowEnv(CDSLMEnv):
    """``cdslm_gym/TipFollow-v0``: follow a reference path (default the paper's spiral,
    Eq. 12; or any ``path=``, waypoints, or ``random_path=True``) in free water. See
    :class:`CDSLMEnv` for spaces, rewards and arguments."""


class ObstacleCourseEnv(CDSLMEnv):
    """``cdslm_gym/ObstacleCourse-v0``: a reference path through a confined scene (a pipe
    bend, plates with holes, or a cylinder forest) generated from the seed, with a tube
    around the reference body kept free of obstacles (``clearance`` m). See
    :class:`CDSLMEnv` for spaces, rewards and arguments.

    The tube is around two bodies: the kinematic reference, and the exact baseline's body
    in this env's physics (``course_physics=True``, the default), which the paper's pair
    drive lets sag off the reference through joint backlash (a key point up to 136 mm off
    it, over 20 new courses). Each course is designed around both
    (:meth:`baseline_states`), and MuJoCo checks both, so the exact baseline clears every
    course in both backends, and both backends see the same course for the same seed and
    arguments. The physics settings it uses are this env's (water, current, drive,
    command_chain, feed_step, max_joint_step), in either backend. With
    ``course_physics=False`` the tube is around the kinematic reference only (a fresh
    course is then made in about half the time), and in the physics with the pair drive
    the baseline collides on most new courses (19 of 20 measured).

    Extra arguments: course_kind (None: drawn from the seed, or ``"pipe"``, ``"plates"``,
    ``"forest"``), course_clearance (m), course_physics (bool). num_courses: None (default)
    draws a new course at every reset; an int N trains on a fixed set instead, as
    Procgen's ``num_levels``: each reset picks course ``k = start_course + j``, j uniform in
    [0, N) from the env's generator, course k being
    ``make_obstacle_course(numpy.random.default_rng(k), ...)`` (the same k, the same course
    in any env with the same arguments), generated once and kept with its MuJoCo model;
    ``start_course`` >= 0. Evaluate on unseen courses with another ``start_course``.
    """

    def __init__(self, *, course_kind: str | None = None, course_clearance: float = 0.01,
                 course_physics: bool = True, num_courses: int | None = None,
                 start_course: int = 0, **kwargs):
        kwargs.setdefault("random_path", True)
        super().__init__(**kwargs)
        EzPickle.__init__(self, course_kind=course_kind, course_clearance=course_clearance,
                          course_physics=course_physics, num_courses=num_courses,
                          start_course=start_course, **kwargs)
        if not isinstance(course_physics, bool):
            raise TypeError(f"course_physics must be a bool, got {course_physics!r}")
        self.course_physics = course_physics
        self._kwargs = kwargs
        self._baseline_run: _BaselineRun | None = None
        self.course_kind = course_kind
        self.course_clearance = check_real("course_clearance", course_clearance, low=0.0,
                                           high=0.1, low_open=True)
        self.num_courses = None if num_courses is None else check_int(
            "num_courses", num_courses, low=1, high=100_000)
        self.start_course = check_int("start_course", start_course, low=0)
        if self.num_courses is not None:
            self._sim_cache_size = self.num_courses
        self._courses: dict[int, object] = {}
        self.course = None
        self.course_index: int | None = None

    def _make_world(self, rng: np.random.Generator):
        from cdslm_gym.courses import make_obstacle_course

        def make(course_rng):
            return make_obstacle_course(
                course_rng, robot=self.robot, kind=self.course_kind,
                clearance=self.course_clearance,
                also_clear=self.baseline_states if self.course_physics else None)

        if self.num_courses is None:
            self.course = make(rng)
            self.course_index = None
        else:
            k = self.start_course + int(rng.integers(self.num_courses))
            course = self._courses.get(k)
            if course is None:
                course = self._courses[k] = make(np.random.default_rng(k))
            self.course, self.course_index = course, k
        return self.course.path, self.course.scene, self.course.max_feed

    def baseline_states(self, path: Path, reference: ReferenceTable,
                        max_feed: float) -> tuple[np.ndarray, np.ndarray]:
        """The exact baseline's states in this env's physics, along ``path`` to
        ``max_feed`` (m) with no obstacles: ``(feeds (M,) m, joint angles (M, 2n) rad)``,
        the start and then every MuJoCo step (``CDSLMSim.trajectory``).

        The baseline is :class:`~cdslm_gym.envs.baseline.YardstickPolicy`'s exact one
        (:meth:`baseline_action`, a fresh exact follower), stepped by this env's own step
        on a second, obstacle-free env of the ``"mujoco"`` backend with this env's
        arguments (kept). ``reference`` is the reward reference of that run. Where no
        robot geom comes near an obstacle MuJoCo makes no contact with it, so the same
        baseline with the course's obstacles passes through the same states: this is what
        :func:`~cdslm_gym.courses.make_obstacle_course` designs the course around
        (``also_clear``).

        Raises:
            ValueError: the physics diverged, or the baseline did not reach ``max_feed``.
        """
        run = self._baseline_run
        if run is None:
            run = self._baseline_run = _BaselineRun(**self._baseline_kwargs())
        return run.states(path, reference, max_feed)

    def _baseline_kwargs(self) -> dict:
        """This env's arguments for the baseline's physics run: all but the rendering and
        the path source, which the run replaces."""
        drop = ("render_mode", "width", "height", "camera", "random_path", "path",
                "backend", "max_feed", "terminate_on_divergence")
        kwargs = {k: v for k, v in self._kwargs.items() if k not in drop}
        kwargs["robot"] = self.robot
        return kwargs

    def close(self):
        super().close()
        if self._baseline_run is not None:
            self._baseline_run.close()

    def _world_reference(self, path, max_feed):
        """The course's own table (the follower that designed and checked it), where it is
        the one this env would build: same path, max_feed and grid. The course's follower
        reached ``max_feed``, so the path's feed limit is no lower."""
        c = self.course
        table = None if c is None else c.reference_table
        if table is None or table.path is not path or max_feed != c.max_feed:
            return None
        m = max(1, int(round(self.robot.link_length / self.reference_resolution)))
        if table.robot != self.robot or table.spacing != self.robot.link_length / m or \
                table.max_feed != max_feed:
            return None
        return table


class _BaselineRun(CDSLMEnv):
    """The exact baseline in the physics on a given path, reference and max feed, with no
    obstacles (:meth:`ObstacleCourseEnv.baseline_states`): one env, reused for every
    course."""

    def __init__(self, **kwargs):
        super().__init__(backend="mujoco", **kwargs)
        self._world = None

    def _make_world(self, rng: np.random.Generator):
        path, _, max_feed = self._world
        return path, None, max_feed

    def _world_reference(self, path: Path, max_feed: float | None) -> ReferenceTable:
        return self._world[1]

    def states(self, path: Path, reference: ReferenceTable,
               max_feed: float) -> tuple[np.ndarray, np.ndarray]:
        self._world = (path, reference, max_feed)
        try:
            self.reset()
        finally:
            self._world = None
        sim = self._sim
        follower = self.baseline_follower()  # YardstickPolicy(env)'s: the same angles
        states = [sim.data.qpos.copy()]
        sim.trajectory = states
        limit = 100 * math.ceil(self.max_feed / self.feed_step) + 10
        try:
            for _ in range(limit):
                *_, terminated, _, info = self.step(self.baseline_action(follower))
                if info["diverged"]:
                    raise ValueError(f"the baseline's physics diverged at feed "
                                     f"{info['feed']:.4f} m")
                if terminated:
                    break
            else:
                raise ValueError(f"the baseline did not reach max_feed = {self.max_feed} m "
                                 f"in {limit} steps (feed {self._feed:.4f} m)")
        finally:
            sim.trajectory = None
        q = np.array(states)
        ix = sim.index
        return q[:, ix.feed_qpos], q[:, ix.joint_qpos]
