"""The env's physics: the arm's state and every quantity derived from it, one home each
(as dm_control's ``Physics``): feed, joints, the feed record and its replay, the
backend's step, key points, tip frame, tip error and foot point, the reference deviation,
the cables' slack, clearance and the path observation. Tasks, the baseline and the
evaluation read it.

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

import mujoco
import numpy as np

from cdslm_gym.core.kinematics import cable_coefficients
from cdslm_gym.core.paths import Path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.envs import step_kernels
from cdslm_gym.envs.baseline import feed_limit  # also this module's (it was defined here)
from cdslm_gym.envs.config import ActionConfig, ObservationConfig, PhysicsConfig
from cdslm_gym.envs.step_kernels import (
    CommandLimits,
    LookaheadTable,
    MeasureConsts,
    MeasureOut,
    ModelArrays,
    NearTables,
    PathArrays,
    ReferenceArrays,
    SlackConsts,
)
from cdslm_gym.sim import SimulationDiverged, drive_kernels
from cdslm_gym.sim.distance import DistanceQuery, new_hints
from cdslm_gym.sim.tensioned import TensionedCommand
from cdslm_gym.tipfollow import FEED_QUANTUM, FeedRecord, ReferenceTable

__all__ = ["Physics", "StepMetrics", "LookaheadTable", "ReferenceArrays", "feed_limit",
           "build_reference", "path_arrays", "reference_arrays"]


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


def _as_slice(index) -> slice | np.ndarray:
    """An index array as the equivalent slice where its entries are consecutive (a view,
    cheaper than fancy indexing), else the array."""
    idx = np.asarray(index).ravel()
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


# derived once per path / reference and shared by every physics of the process (weakly:
# freed with the path or reference), so that a set of paths drawn again and again, or the
# arms of a batch on one path, build them once
_PATH_ARRAYS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_REFERENCE_ARRAYS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_TYPES: dict = {}  # one object per numba type: a world's kernels are found by identity
_TYPE_OF_KEY: dict = {}  # _type_key -> that interned numba type


def _type_key(value) -> object:
    """What numba's type of a kernel argument depends on, found in microseconds: each
    array's dtype, dimensions, layout (C / F contiguity), writability and alignment, each
    other leaf's Python type, each (named) tuple's class; numba's own ``typeof`` of a
    world's NamedTuples takes about 0.3 ms each."""
    if isinstance(value, np.ndarray):
        f = value.flags
        return (value.dtype.str, value.ndim, f.c_contiguous, f.f_contiguous, f.writeable,
                f.aligned)
    if isinstance(value, tuple):
        return (type(value), *(_type_key(v) for v in value))
    return type(value)


def _interned_type(arrays) -> object:
    """The numba type of a kernel argument, the same object for equal types (numba's
    ``typeof`` once per :func:`_type_key`)."""
    key = _type_key(arrays)
    found = _TYPE_OF_KEY.get(key)
    if found is None:
        found = step_kernels.kernel_types(step_kernels.measure, arrays)[0]
        found = _TYPE_OF_KEY[key] = _TYPES.setdefault(found, found)
    return found


def path_arrays(path: Path, stride: int, lookahead_spacing: float
                ) -> tuple[PathArrays, object]:
    """``path``'s :class:`PathArrays` for the step's kernels (its distance tables and its
    :class:`LookaheadTable`: points every ``lookahead_spacing / stride`` m of arc, whose
    every ``stride``-th row is a lookahead point) and their numba type; made once per
    path and these settings, and kept while the path lives."""
    held = _PATH_ARRAYS.get(path)
    if held is None:
        held = _PATH_ARRAYS[path] = {}
    value = held.get((stride, lookahead_spacing))
    if value is None:
        ds = lookahead_spacing / stride
        arcs = np.arange(0.0, path.length, ds)
        look = LookaheadTable(path.point_at(arcs), 1.0 / ds, stride, arcs.size - 1)
        arrays = PathArrays(NearTables(*path.near_tables()), path.vertex_arcs, path.vertices,
                            look)
        value = held[(stride, lookahead_spacing)] = arrays, _interned_type(arrays)
    return value


def reference_arrays(ref: ReferenceTable) -> tuple[ReferenceArrays, object]:
    """The per-step interpolation tables of ``ref`` (:class:`ReferenceArrays`) and their
    numba type, made once per reference (with its ``tip_errors``, where it has none) and
    kept while it lives."""
    held = _REFERENCE_ARRAYS.get(ref)
    if held is None:
        if getattr(ref, "tip_errors", None) is None:
            # each reference tip's foot is at its own arc (to ~1e-10 m): the local search
            # from there is the global distance, 100x cheaper than Path.distance
            ref.tip_errors = ref.path.closest_near_many(ref.key_points[:, -1],
                                                        ref.tip_arcs)[0]
        arrays = ReferenceArrays(
            np.ascontiguousarray(ref.key_points), np.diff(ref.key_points, axis=0),
            np.ascontiguousarray(ref.tip_errors, dtype=np.float64), float(ref.feeds[-1]),
            float(ref.spacing), float(ref.goal_arc))
        held = _REFERENCE_ARRAYS[ref] = arrays, _interned_type(arrays)
    return held


def build_reference(path: Path, robot: RobotConfig, max_feed: float | None,
                    resolution: float) -> ReferenceTable:
    """The reward's reference on ``path``: the exact tip-following's
    :class:`ReferenceTable` at ``resolution`` m up to ``max_feed`` (None: the arm's whole
    length), stopped on the grid (spacing L / m) where the path ends first.

    Raises:
        ValueError: the path ends before the first reference feed.
    """
    limit = robot.total_length if max_feed is None else max_feed
    reach = feed_limit(path, robot, limit)  # no further than the episode goes
    if reach < limit:  # the path ends first: the grid (spacing L / m) stops short
        link = robot.link_length
        spacing = link / max(1, int(round(link / resolution)))
        limit = math.floor(reach / spacing + 1e-9) * spacing
        if limit <= 0.0:
            raise ValueError(f"path (length {path.length:.6g} m) ends before the "
                             f"first reference feed {spacing:.6g} m")
    return ReferenceTable(path, robot, max_feed=limit, resolution=resolution)


class Physics:
    """The arm in a world (a path, a scene and a max feed), stepped by commands.

    Args:
        robot: the arm.
        config: backend, water, current, drive, command chain, reference resolution.
        action: how an action becomes a command (feed step, joint step, mode).
        observation: what the path observation sees (lookahead, clearance radius).
        cache_size: how many scenes keep their MuJoCo model (and path tables), >= 1.

    State (read it, do not write it): ``feed`` (m), ``q`` ((2n,) rad, commanded),
    ``qdot`` ((2,) rad/s, the terminal joints), ``metrics`` (:class:`StepMetrics`),
    ``obs`` (the path observation, float32), ``diverged``; world: ``path``, ``scene``,
    ``reference``, ``max_feed``; ``record`` (the terminal section's feed record); the
    kernels' arguments (:mod:`~cdslm_gym.envs.step_kernels`' NamedTuples):
    ``model_arrays`` (the MuJoCo data's views), ``path_arrays``
    and ``lookahead_table`` (the path's), ``reference_arrays`` (the reference's),
    ``command_limits`` (the world's), ``measure_consts`` (this physics').
    """

    def __init__(self, robot: RobotConfig, config: PhysicsConfig, action: ActionConfig,
                 observation: ObservationConfig, *, cache_size: int = 1):
        self.robot, self.config, self.action, self.observation = (robot, config, action,
                                                                  observation)
        self.backend = config.backend
        self.cache_size = cache_size
        self.control_period = config.control_period  # s; the model's in mujoco mode
        self._sim = None
        self._sim_cache: list = []  # (scene, sim), most recently used last
        self.path: Path | None = None
        self.scene = None
        self.reference: ReferenceTable | None = None
        self.max_feed: float | None = None
        self._ref_cache: dict = {}
        self.record = FeedRecord(robot)
        # Eq. 2-4 in closed form, L(theta)^2 = A + B cos(theta) + C sin(theta)
        cab_a, cab_b, cab_c = cable_coefficients(robot)
        self._slack_consts = SlackConsts(robot.disc_spacing, robot.cable_radius,
                                         # no geometric slack: every cable exact
                                         # (ideal) or kept taut by its spring (tensioned)
                                         config.drive in ("ideal", "tensioned"),
                                         config.command_chain == "universal", cab_a, cab_b,
                                         cab_c)
        self.measure_consts = MeasureConsts(self._slack_consts, observation.lookahead_spacing,
                                             observation.n_lookahead, 0.02,
                                             config.backend == "mujoco")
        self._command_fn = self._measure_fn = None  # the kernels bound to a world's types
        self._measure_fns: dict = {}  # measure's compiled functions by argument types
        self.path_arrays = self.lookahead_table = self.reference_arrays = None
        self.model_arrays = None
        self.command_limits: CommandLimits | None = None
        self._counts = np.zeros(3, dtype=np.int64)  # step_kernels.command's
        # the lookahead points are every stride-th row of an equal-arc table (~0.25 mm)
        self._look_stride = max(1, round(observation.lookahead_spacing / 2.5e-4))
        self.obs_dim = 18 + 3 * observation.n_lookahead
        self._terminal = action.plain_mode == "terminal"
        self._is_mujoco = self.backend == "mujoco"
        # derived once per model / reference and kept with it (weakly: freed with it)
        self._views: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._ref_type = None  # the numba type of the reference's arrays
        self._bound_types = None  # (model, path, reference) types of the bound kernel
        self.diverged = False
        self.divergence: SimulationDiverged | None = None
        self.has_obstacles = False
        self.prev_foot_arc = 0.0
        # the tensioned drive in the physics: its cable tensions and limits in info, and
        # with motor_speed set the step scaled down to the racks' rate (_rate_limited)
        self.reports_drive = self._is_mujoco and config.drive == "tensioned"
        self._limits_rate = self.reports_drive and \
            config.robot_physics().motor_speed is not None
        self.feed_limited = 0  # steps scaled down to the rack rate since the episode began
        self.feed_scale = 1.0  # this step's scale, in [0, 1]

    # ------------------------------------------------------------------ the model
    def holds(self, scene) -> bool:
        """Whether the model of ``scene`` is among those kept (:meth:`sim_for` would not
        build one)."""
        return any(held is scene for held, _ in self._sim_cache)

    def _water(self):
        from cdslm_gym.sim import WaterOptions

        cfg = self.config
        return WaterOptions(current=cfg.current) if (cfg.water and self._is_mujoco) else None

    def model_settings(self) -> dict:
        """Everything besides the scene that this physics' MuJoCo models are built from
        (the robot, the water of the backend, the drive's physics, the solver), as plain
        values (exact reprs): the key of a cache of compiled models
        (:func:`cdslm_gym.courses.cache.model_key`)."""
        cfg = self.config
        return {"robot": repr(self.robot), "water": repr(self._water()),
                "physics": repr(cfg.robot_physics()), "solver": repr(cfg.solver_options())}

    def compile_model(self, scene):
        """The compiled MuJoCo model of ``scene`` in this physics (what :meth:`sim_for`
        steps: :func:`~cdslm_gym.sim.model.build_model` of the robot, the scene, the
        backend's water, the drive's physics and the solver; MuJoCo's autoreset off)."""
        import mujoco

        from cdslm_gym.sim.model import build_model

        cfg = self.config
        model = build_model(self.robot, scene, water=self._water(), physics=cfg.robot_physics(),
                            solver=cfg.solver_options())
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
        return model

    def sim_for(self, scene, model=None):
        """The MuJoCo model of this scene (:class:`~cdslm_gym.sim.CDSLMSim`): built once
        per scene and kept for the last ``cache_size`` scenes. ``model``: the scene's
        compiled model to use instead of building it (read from a cache of models built
        with the same :meth:`model_settings`; ignored where the scene's is kept)."""
        from cdslm_gym.sim import CDSLMSim, Scene

        cache = self._sim_cache
        for i, (held, sim) in enumerate(cache):
            if held is scene:
                cache.append(cache.pop(i))  # most recently used last
                self._sim = sim
                return sim
        cfg = self.config
        world = Scene() if scene is None else scene
        sim = CDSLMSim(self.robot, world, water=self._water(), physics=cfg.robot_physics(),
                       solver=cfg.solver_options(), chain=cfg.command_chain,
                       model=self.compile_model(world) if model is None else model)
        cache.append((scene, sim))
        while len(cache) > self.cache_size:
            _, old = cache.pop(0)
            if old is not sim:
                old.close()
        self._sim = sim
        return sim

    @property
    def sim(self):
        """The :class:`~cdslm_gym.sim.CDSLMSim` of the current scene (built on first use)."""
        if self._sim is None:
            self.sim_for(self.scene)
        return self._sim

    @property
    def tip_body(self) -> int:
        """The MuJoCo body id of the terminal link."""
        return self._view["tip_body"]

    # ------------------------------------------------------------------ the world
    def load(self, path: Path, scene=None, max_feed: float | None = None,
             reference: ReferenceTable | None = None, model=None, distance=None) -> None:
        """A new episode in a world: ``path`` (starting at the port), ``scene`` (None:
        free water), ``max_feed`` (m; None: as far as the arm and path allow) and the
        reward's ``reference`` (None: built here, kept for the last world); the arm
        straight at feed 0, measured. ``model``: the scene's compiled model, as
        :meth:`sim_for`'s; ``distance``: the clearance query's geometry for that model
        (:meth:`distance_geometry` of an earlier load of it; used where the model's
        query is not made yet)."""
        path_type = self.load_tables(path, max_feed, reference)
        self.scene = scene
        self.record.reset()
        self.feed = 0.0
        self.q = np.zeros(self.robot.n_joints)
        self._q_list = self.q.tolist()
        self.qdot = [0.0, 0.0]  # the terminal section's joint velocities, rad/s
        self._foot_arc = 0.0
        self.diverged = False
        self.feed_limited, self.feed_scale = 0, 1.0
        sim = self.sim_for(scene, model)
        self.has_obstacles = bool(scene is not None and scene.obstacles)
        self._view = self._model_view(sim)
        if distance is not None and self._view["distance"] is None:
            self._view["distance"] = self._distance_from(sim, distance)
        self.model_arrays = self._view["kernel"]
        if self._is_mujoco:
            self.control_period = sim.control_period
        self._bind_kernels(path_type)
        self.metrics = self._measure()

    def load_tables(self, path: Path, max_feed: float | None = None,
                    reference: ReferenceTable | None = None) -> object:
        """The world's tables without the episode's state (what :meth:`load` does first,
        and all a batch reads of an arm's world): ``path``, ``path_arrays``,
        ``reference`` (``reference_arrays``), ``max_feed`` and ``command_limits``, as
        :meth:`load` describes them. Returns the path arrays' numba type."""
        if np.linalg.norm(path.start) > 1e-9:
            raise ValueError(f"path must start at the entry port (the origin), got start "
                             f"{path.start.tolist()} m; use path.shifted(-path.start)")
        self.path = path
        self.path_arrays, path_type = self._path_tables(path)
        self.lookahead_table = self.path_arrays.look
        ref = self._reference(path, max_feed, reference)
        self.reference = ref
        self.max_feed = ref.max_feed
        act, robot = self.action, self.robot
        self.command_limits = CommandLimits(act.feed_step, act.allow_retraction, self.max_feed,
                                     act.max_joint_step, robot.joint_limit, self._terminal,
                                     FEED_QUANTUM, robot.n_sections, robot.link_length,
                                     # the kinematic backend's tube has no clearance
                                     not (act.command_tube and self._is_mujoco))
        return path_type

    def _bind_kernels(self, path_type) -> None:
        """The step's two kernels compiled for this world's argument types
        (:func:`step_kernels.compiled_for`: numba's dispatch would type each NamedTuple
        argument per call, about 1 us each); the step passes exactly these types. The
        structures' numba types (0.1-0.5 ms each to find) are kept with them, per model,
        path and reference."""
        if self._command_fn is None:  # the same types for every world
            feeds, angles, n_rec = self.record.kernel_buffers()
            self._command_fn = step_kernels.compiled_for(
                step_kernels.command, np.zeros(3), 0.0, self.q, self.command_limits,
                feeds, angles, n_rec, np.empty(self.robot.n_joints), self._counts)
            self._measure_types = step_kernels.kernel_types(
                step_kernels.measure, self.measure_consts, 0.0, self._measure_out_arrays())
        types = (self._view["kernel_type"], path_type, self._ref_type)
        last = self._bound_types
        if last is not None and all(a is b for a, b in zip(types, last, strict=True)):
            return  # the last world's types (a set of paths, a pool of courses): its kernel
        self._bound_types = types
        consts, scalar, out = self._measure_types
        sig = types + (consts,) + (scalar,) * 8 + (out,)
        fn = self._measure_fns.get(sig)
        if fn is None:
            fn = self._measure_fns[sig] = step_kernels.measure.compile(sig)
        self._measure_fn = fn

    def _measure_out_arrays(self) -> MeasureOut:
        """Fresh output arrays of :func:`step_kernels.measure` (the metrics keep them)."""
        n1 = self.robot.n_sections + 1
        return MeasureOut(np.empty((n1, 3)), np.empty((3, 3)), np.empty((n1, 3)),
                          np.empty(self.obs_dim, dtype=np.float32))

    def _reference(self, path, max_feed, given) -> ReferenceTable:
        """The reward's reference for this world, with its tip errors and arrays."""
        key = (id(path), max_feed)
        ref = self._ref_cache.get(key)
        if ref is None:
            ref = given
        if ref is None:
            ref = build_reference(path, self.robot, max_feed, self.config.reference_resolution)
            self._ref_cache = {key: ref}  # keep one: random paths would pile up
        self.reference_arrays, self._ref_type = reference_arrays(ref)
        return ref

    def _model_view(self, sim) -> dict:
        """The model's indices and views the step reads, and its start state (restored);
        built once per model, at its first episode."""
        view = self._views.get(sim)
        if view is not None:  # the start state of this model, saved at its first reset
            sim.restore(view["start"])
            return view
        # every episode starts at feed 0, straight: the configuration build_model
        # checked against the scene (and the guide tube) when it built this model
        sim.reset(0.0, self.q, check_overlap=False)
        ix = sim.index
        tip_name = f"link_{self.robot.n_sections}"
        tip_body = sim.model.body(tip_name).id
        is_tip = np.array([b == tip_name for b in ix.robot_geom_link])
        view = self._views[sim] = {
            "tip_body": tip_body,
            "terminal_dof": _as_slice(ix.joint_dof[-2:]),
            # views of the data's arrays the step reads (they live as long as the data);
            # the terminal section's cable actuators and tendons (slack = rest - length)
            "kernel": ModelArrays(
                sim.data.site_xpos, np.asarray(ix.key_sites, dtype=np.int64),
                sim.data.xmat[tip_body].reshape(3, 3), sim.data.ctrl, sim.data.ten_length,
                np.concatenate([ix.cable_actuators[-1], ix.cable_tendons[-1]]).astype(np.int64)),
            "feed_qpos": int(ix.feed_qpos), "joint_qpos": _as_slice(ix.joint_qpos),
            "tip_rows": np.flatnonzero(is_tip), "body_rows": np.flatnonzero(~is_tip),
            "distance": None, "hints": new_hints(), "start": sim.save_state(),
            # the drive's chain, to find the rack rate of a command before giving it
            "planner": (TensionedCommand(sim.model, ix, self.robot, sim.physics,
                                         sim.control_period) if self._limits_rate else None)}
        view["kernel_type"] = _interned_type(view["kernel"])
        return view

    def _path_tables(self, path: Path) -> tuple[PathArrays, object]:
        """``path``'s :class:`PathArrays` (its :class:`LookaheadTable` at
        ``ds = lookahead_spacing / stride``) and their numba type: :func:`path_arrays`."""
        return path_arrays(path, self._look_stride, self.observation.lookahead_spacing)

    # ------------------------------------------------------------------ the step
    def step(self, a: np.ndarray) -> tuple[float, int, int]:
        """One action (float64, the action space's shape) applied and the new state
        measured: the feed and the commanded joints (the terminal pair, or all 2n) held at
        their limits, the body replayed from the record (or, with all 2n commanded, the
        sections in the guide tube straight), in one compiled call
        (:func:`step_kernels.command`); then the backend's step and the measurement.
        Returns ``(|clipped action|^2, clipped entries, joint-limit hits)``.

        Where the physics diverged, ``diverged`` is True, ``divergence`` holds the
        :class:`~cdslm_gym.sim.SimulationDiverged`, and the state, metrics and
        observation stay those of the last finite state.

        Raises:
            ValueError: the action is not finite.
        """
        feeds, angles, n_rec = self.record.kernel_buffers()
        saved = (feeds.copy(), angles.copy(), n_rec) if self._limits_rate else None
        q_arr = np.empty(self.robot.n_joints)
        counts = self._counts
        # the bound kernel reads a C-contiguous float64 array (a no-op for one)
        a = np.ascontiguousarray(a, dtype=np.float64)
        feed, action_sq = self._command_fn(a, self.feed, self.q, self.command_limits, feeds,
                                           angles, n_rec, q_arr, counts)
        clipped, limit_hits, n_rec = counts.tolist()
        if clipped < 0:
            raise ValueError(f"action must be finite, got {a.tolist()}")
        if saved is not None:
            feed, limit_hits, n_rec = self._rate_limited(a, feed, q_arr, limit_hits, n_rec,
                                                         saved)
        self.record.set_count(n_rec)
        q = q_arr.tolist()
        q_prev = self._q_list
        self.prev_foot_arc = self.metrics.foot_arc
        if self._is_mujoco:
            sim = self._sim
            sim.command_checked(q_arr, feed)
            try:
                sim.step()
            except SimulationDiverged as exc:
                self.diverged, self.divergence = True, exc
                return action_sq, clipped, limit_hits
            self.qdot = sim.data.qvel[self._view["terminal_dof"]].tolist()
            self.feed, self.q, self._q_list = feed, q_arr, q
        else:
            dt = self.control_period
            self.qdot = [(q[-2] - q_prev[-2]) / dt, (q[-1] - q_prev[-1]) / dt]
            self.feed, self.q, self._q_list = feed, q_arr, q
            self._set_qpos()
        self.metrics = self._measure()
        return action_sq, clipped, limit_hits

    def _rack_rate(self, q: np.ndarray, feed: float) -> float:
        """The largest rack displacement change (m) the tensioned drive's chain would
        give the command ``q`` (2n,) rad at ``feed`` m from the racks' present state
        (:meth:`CDSLMSim.rack_displacements <cdslm_gym.sim.CDSLMSim.rack_displacements>`),
        over the rack's largest change per control period: at most 1 where the drive
        follows it without its rate limit. The same chain, load and inputs as the
        simulator's command, so the ratio is the one its rate limit tests."""
        planner = self._view["planner"]
        consts = planner.consts
        prev = self._sim.rack_displacements()
        tau = planner.static_load(q, feed) if planner.feedforward else np.zeros(q.size)
        rest, rack = np.empty(2 * q.size), np.empty(q.size)
        drive_kernels.tensioned_chain(q, tau, consts, prev, False, False, rest, rack,
                                      np.zeros(len(drive_kernels.LIMIT_NAMES), np.int64))
        return float(np.max(np.abs(rack - prev))) / consts.max_step

    def _rate_limited(self, a: np.ndarray, feed: float, q_out: np.ndarray, limit_hits: int,
                      n_rec: int, saved: tuple) -> tuple[float, int, int]:
        """The step scaled down to the drive's rack rate (``motor_speed``): where the
        command of action ``a`` (its result ``feed``, ``q_out``) would move a rack faster
        than ``motor_speed D / (2 I)`` (Eq. 1) in one control period, the largest scale
        ``s`` in [0, 1] (to 0.1 %, by bisection from the linear estimate) of the feed
        advance and of the commanded joint increments together whose command, replayed
        body included, stays within it: the tip keeps its direction at a lower speed.
        The record is restored from ``saved`` before each try. Counted in
        ``feed_limited``, ``feed_scale`` is ``s``. Returns the new ``(feed, joint-limit
        hits, record count)``; ``q_out`` holds the scaled command."""
        ratio = self._rack_rate(q_out, feed)
        self.feed_scale = 1.0
        if ratio <= 1.0:
            return feed, limit_hits, n_rec
        vals = np.clip(a, -1.0, 1.0)
        lo, hi, s, best = 0.0, 1.0, min(1.0, 0.999 / ratio), None
        for _ in range(40):
            tried = self._scaled_command(vals, s, saved, q_out)
            if self._rack_rate(q_out, tried[0]) <= 1.0:
                lo, best = s, (tried, q_out.copy())
            else:
                hi = s
            if best is not None and hi - lo <= 1e-3 * hi:
                break
            s = 0.5 * (lo + hi)
        if best is None:  # s = 0 holds the last command (within the rate by construction)
            best = (self._scaled_command(vals, 0.0, saved, q_out), q_out.copy())
        (feed, limit_hits, n_rec), q_out[:] = best
        self.feed_limited += 1
        self.feed_scale = lo
        return feed, limit_hits, n_rec

    def _scaled_command(self, vals: np.ndarray, s: float, saved: tuple,
                        q_out: np.ndarray) -> tuple[float, int, int]:
        """:func:`step_kernels.command` of the clipped action ``vals`` with its feed
        advance and joint increments scaled by ``s``, from the record ``saved`` (its
        arrays and count before this step). Returns ``(feed, joint-limit hits, record
        count)``; the joints into ``q_out``."""
        feeds, angles, n_rec = self.record.kernel_buffers()
        feeds[:], angles[:] = saved[0], saved[1]
        scaled = vals * s
        if not self.action.allow_retraction:  # the advance (v + 1) / 2 feed_step, scaled
            scaled[0] = s * (vals[0] + 1.0) - 1.0
        counts = self._counts
        feed, _ = self._command_fn(scaled, self.feed, self.q, self.command_limits, feeds,
                                   angles, saved[2], q_out, counts)
        return feed, int(counts[1]), int(counts[2])

    def drive_info(self) -> dict:
        """The tensioned drive's read-outs for ``info`` (mujoco backend, ``drive=
        "tensioned"``; empty otherwise): ``cable_tensions`` ((n, 4) N, a copy),
        ``drive_limits`` (commands since reset that met each limit,
        :meth:`CDSLMSim.drive_limits <cdslm_gym.sim.CDSLMSim.drive_limits>`),
        ``feed_limited`` (steps of this episode scaled down to the rack rate) and
        ``feed_scale`` (this step's scale, 1 when not limited)."""
        if not self.reports_drive:
            return {}
        sim = self._sim
        return {"cable_tensions": sim.cable_tensions(), "drive_limits": sim.drive_limits(),
                "feed_limited": self.feed_limited, "feed_scale": self.feed_scale}

    def _set_qpos(self):
        """Kinematic backend: the commanded configuration is the configuration. MuJoCo's
        forward kinematics places the bodies, geoms and sites; clearance and collisions come
        from the geom distances (:meth:`clearance`), so MuJoCo's contact list is not built
        (``mujoco.mj_collision`` on ``sim.data`` builds it on demand)."""
        d = self._sim.data
        view = self._view
        d.qpos[view["feed_qpos"]] = self.feed
        d.qpos[view["joint_qpos"]] = self.q
        mujoco.mj_kinematics(self._sim.model, d)

    def _measure(self) -> StepMetrics:
        """The state's :class:`StepMetrics`, and its observation into ``self.obs`` (a new
        array), in one compiled call (:func:`cdslm_gym.envs.step_kernels.measure`) after the
        clearance (:meth:`clearance`)."""
        clear_tip = clear_body = self.observation.clearance_radius
        collision = False
        if self.has_obstacles:
            clear_tip, clear_body, collision = self.clearance()
        out = self._measure_out_arrays()
        self.obs = out.obs
        q = self._q_list
        qd = self.qdot
        # the tip is finite: a diverged physics step never gets here
        r = self._measure_fn(self.model_arrays, self.path_arrays, self.reference_arrays,
                             self.measure_consts, self.feed, q[-2], q[-1], qd[0], qd[1],
                             self._foot_arc, clear_tip, clear_body, out)
        self._foot_arc = r.foot_arc
        return StepMetrics(out.key_points, out.tip_rotation, r.tip_error, r.foot_arc,
                           out.reference_key_points, r.reference_tip_error,
                           r.body_deviation, r.mean_body_deviation, clear_tip, clear_body,
                           collision, list(r.cable_slack), r.pulling_slack, r.progress)

    def body_observation(self) -> np.ndarray:
        """The whole body's state (float32, ``observe_body``; the env's Body Observation):
        the measured joint angles (2n, rad: ``data.qpos`` at the universal joints, in the
        kinematic backend the commanded ones), the commanded ones (2n, rad, ``q``), every
        key point's deviation from the reference's (3(n+1), m, world, ``metrics.key_points
        - metrics.reference_key_points`` row by row) and every cable's slack (4n, m,
        section by section, cables as Table 1: with the mujoco backend the actuator's rest
        length less the tendon's length, ``ctrl - ten_length``, at least 0, as the
        terminal section's ``cable_slack``; in the kinematic backend the geometric slack of
        the commanded angles, :meth:`geometric_slack_many`)."""
        view, m = self._view, self.metrics
        d = self._sim.data
        if self._is_mujoco:
            ix = self._sim.index
            slack = np.maximum(d.ctrl[ix.cable_actuators] - d.ten_length[ix.cable_tendons],
                               0.0)
        else:
            slack = self.geometric_slack_many(self.q[0::2], self.q[1::2])
        return np.concatenate([d.qpos[view["joint_qpos"]], self.q,
                               (m.key_points - m.reference_key_points).ravel(),
                               slack.ravel()]).astype(np.float32)

    def geometric_slack_many(self, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
        """Slack (m) of the terminal section's four cables, ``(m, 4)``, for ``(m,)`` arrays
        of its angles ``t1``, ``t2`` (rad), as this drive and command chain leave it:
        rest length minus hole-to-hole length (:func:`kinematics.section_cable_lengths`),
        >= 0. The ideal drive sets every cable exactly (no slack); the pair drive shortens
        the pulling cable of each pair by ``d`` and lets the other out by as much, ``d``
        exact for the pulling cable of the universal joint (``command_chain="universal"``)
        or Eq. 2-4 for each angle alone (``"paper"``). The step computes the same in
        :func:`cdslm_gym.envs.step_kernels.measure` (both
        :func:`cdslm_gym.sim.drive_kernels.geometric_slack`)."""
        t1 = np.ascontiguousarray(t1, dtype=np.float64)
        t2 = np.ascontiguousarray(t2, dtype=np.float64)
        out = np.empty(t1.shape + (4,))
        drive_kernels.geometric_slack_many(t1, t2, *self._slack_consts, out)
        return out

    @staticmethod
    def _distance_from(sim, geometry) -> DistanceQuery:
        """The clearance query of ``sim``'s model from its stored ``geometry`` (a
        ``Geometry``, or a mapping of its fields' arrays); ValueError where its geoms are
        not this model's robot and world geoms."""
        from cdslm_gym.sim._distance_kernels import Geometry

        if not isinstance(geometry, Geometry):
            try:
                geometry = Geometry(**geometry)
            except TypeError as exc:
                raise ValueError(f"distance must be a Geometry or a mapping of its fields "
                                 f"{Geometry._fields}: {exc}") from None
        ix = sim.index
        if not (np.array_equal(geometry.moving, ix.robot_geoms)
                and np.array_equal(geometry.static, ix.world_geoms)):
            raise ValueError("distance's geoms are not this model's robot and world geoms: "
                             "it was made for another model")
        return DistanceQuery.from_geometry(sim.model, geometry)

    def query_geometry(self, model, scene) -> dict:
        """The clearance query's fixed arrays for ``model``, the compiled model of
        ``scene`` in this physics (:meth:`compile_model`): what :meth:`distance_geometry`
        gives once that model is loaded and measured, made without loading it."""
        from cdslm_gym.sim import Scene
        from cdslm_gym.sim.index import ModelIndex

        world = Scene() if scene is None else scene
        index = ModelIndex.from_model(model, self.robot, world)
        return DistanceQuery.for_scene(model, index, world).geometry._asdict()

    def distance_geometry(self) -> dict | None:
        """The current model's clearance query's fixed arrays (``Geometry``'s fields by
        name), once made (None before): what :meth:`load` takes back as ``distance`` for
        the same model."""
        view = getattr(self, "_view", None)
        q = None if view is None else view.get("distance")
        return None if q is None else q.geometry._asdict()

    def clearance(self) -> tuple[float, float, bool]:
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
        cap = self.observation.clearance_radius
        tip, rest = q.nearest_two(sim.data, view["tip_rows"], view["body_rows"], cap,
                                  view["hints"])
        body = min(tip, rest)
        return min(tip, cap), min(body, cap), body < 0.0

    def states_of(self, policy, limit: int) -> np.ndarray:
        """Step ``policy(self) -> action`` until the feed reaches ``max_feed``, recording
        every MuJoCo step's ``qpos`` (``CDSLMSim.trajectory``): ``(M, nq)``, the start
        first.

        Raises:
            ValueError: the physics diverged, or ``max_feed`` was not reached in ``limit``
                steps."""
        sim = self._sim
        states = [sim.data.qpos.copy()]
        sim.trajectory = states
        try:
            for _ in range(limit):
                self.step(policy(self))
                if self.diverged:
                    raise ValueError(f"the baseline's physics diverged at feed "
                                     f"{self.feed:.4f} m")
                if self.feed >= self.max_feed - 1e-12:
                    break
            else:
                raise ValueError(f"the baseline did not reach max_feed = {self.max_feed} m "
                                 f"in {limit} steps (feed {self.feed:.4f} m)")
        finally:
            sim.trajectory = None
        return np.array(states)

    def close(self):
        for _, sim in self._sim_cache:
            sim.close()
