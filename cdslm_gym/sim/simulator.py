""":class:`CDSLMSim`, the MuJoCo simulation of the arm: reset, command, step, read out.

One object holds the model and its data and reads every quantity by the element's name
(looked up once, :class:`~cdslm_gym.sim.model.ModelIndex`). Divergence (NaN or inf in the
state, or a MuJoCo bad-qacc/qpos/qvel/ctrl warning) raises :class:`SimulationDiverged`; MuJoCo's
automatic reset is switched off so a diverged state is never silently replaced.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.sim import drive_kernels
from cdslm_gym.sim.distance import DistanceQuery
from cdslm_gym.sim.drive import (
    CableState,
    cable_state,
    check_chain,
    check_joint_angles,
    ctrl_from_checked_joints,
    motors_to_ctrl,
    write_checked_joints,
    write_rest,
)
from cdslm_gym.sim.model import ModelIndex, build_model, guide_exit, motor_limit
from cdslm_gym.sim.options import (
    DEFAULT_WATER,
    PAPER_CONTROL_PERIOD,
    RobotPhysics,
    SolverOptions,
    WaterOptions,
)
from cdslm_gym.sim.render import add_path
from cdslm_gym.sim.robot_spec import PORT_TOLERANCE
from cdslm_gym.sim.scene import Scene
from cdslm_gym.sim.tensioned import LIMIT_NAMES, TensionedCommand

__all__ = ["CDSLMSim", "SimulationDiverged", "Contact", "Clearance", "substeps_for",
           "PAPER_CONTROL_PERIOD"]


#: MuJoCo warnings that fail a step: bad (NaN, inf or huge) acceleration, position,
#: velocity, and controls written to ``data.ctrl`` by hand (the setters raise before that).
#: Per thread, the lock a batched vector env's worker holds while it runs Python (None
#: elsewhere): :meth:`CDSLMSim.step` releases it around ``mj_step`` only, so that the
#: workers' Python parts run one at a time and each one's MuJoCo steps overlap another's
#: Python (:class:`~cdslm_gym.envs.vector_physics.PhysicsVectorEnv`).
STEP_BATON = threading.local()

_WATCHED_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                     mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADCTRL)
_WATCHED_INDEX = np.array([int(w) for w in _WATCHED_WARNINGS])
#: What :meth:`CDSLMSim.save_state` keeps.
_SAVED_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def substeps_for(period: float, timestep: float = SolverOptions().timestep) -> int:
    """MuJoCo steps per control period for a period (s) at a time step (s): ``period /
    timestep``, which must be a whole number to 1e-9 (``substeps_for(PAPER_CONTROL_PERIOD)``
    is 40 at the default 4 ms)."""
    period = check_real("period", period, low=0.0, high=3600.0, low_open=True)
    timestep = check_real("timestep", timestep, low=0.0, high=0.05, low_open=True)
    n = round(period / timestep)
    if n < 1 or abs(n * timestep - period) > 1e-9 * max(period, 1.0):
        raise ValueError(f"period must be a whole number of time steps of {timestep} s, "
                         f"got {period} s ({period / timestep:.6g} steps)")
    return int(n)


class SimulationDiverged(RuntimeError):
    """The simulation produced a non-finite state or a MuJoCo bad-state warning.

    Attributes:
        time: simulation time at detection, s.
        reason: what was detected.
    """

    def __init__(self, reason: str, *, time: float) -> None:
        super().__init__(f"simulation diverged at t = {time:.6g} s: {reason}; "
                         "call reset() to continue")
        self.reason = reason
        self.time = time


@dataclass(frozen=True)
class Contact:
    """One contact between the arm and the world.

    Attributes:
        link: robot body touching (``link_k``, ``cross_k`` or ``carriage``).
        robot_geom: the robot geom's name.
        obstacle: the obstacle's name, ``"floor"`` or ``"guide"``.
        obstacle_geom: the world geom's name.
        position: ``(3,)`` contact point, world, m.
        normal: ``(3,)`` unit normal from the obstacle towards the arm.
        distance: signed distance of the geoms, m (negative: penetration).
        normal_force: normal force, N (>= 0).
        force: ``(3,)`` total contact force on the arm (normal and friction), world, N.
    """

    link: str
    robot_geom: str
    obstacle: str
    obstacle_geom: str
    position: np.ndarray
    normal: np.ndarray
    distance: float
    normal_force: float
    force: np.ndarray


@dataclass(frozen=True)
class Clearance:
    """Smallest distance between the arm and the obstacles (and floor).

    Attributes:
        distance: m; negative is penetration; ``distmax`` when nothing is nearer.
        robot_geom, obstacle, obstacle_geom: names of the nearest pair, None if none.
        robot_point, obstacle_point: ``(3,)`` nearest points, world, m; None if none.
    """

    distance: float
    robot_geom: str | None
    obstacle: str | None
    obstacle_geom: str | None
    robot_point: np.ndarray | None
    obstacle_point: np.ndarray | None


def _universal_controls_args(idx: ModelIndex, robot: RobotConfig) -> tuple:
    """The constant arguments of :func:`drive_kernels.universal_controls` for a model's
    ``idx`` (``(h, r, 2 I / D, motor, gain, rest, cables, feed actuator)``, then the motor
    angles' buffer): each cable actuator's one motor and gain, read off the rows of
    ``idx.motor_gain`` (Eq. 1, Eq. 5), each of which holds one nonzero entry (a cable
    belongs to one motor's pair)."""
    g = np.asarray(idx.motor_gain, dtype=np.float64)
    nonzero = g != 0.0
    if not np.all(nonzero.sum(axis=1) == 1):
        raise ValueError("ModelIndex.motor_gain must hold one nonzero entry per cable row, "
                         f"got {nonzero.sum(axis=1).tolist()}")
    motor = np.argmax(nonzero, axis=1).astype(np.int64)
    gain = np.ascontiguousarray(g[np.arange(g.shape[0]), motor])
    cables = np.ascontiguousarray(np.asarray(idx.cable_actuators).ravel(), dtype=np.int64)
    consts = (float(robot.disc_spacing), float(robot.cable_radius),
              2.0 * robot.reduction / robot.gear_diameter, motor, gain,
              float(idx.rest_straight), cables, int(idx.feed_actuator))
    return consts, np.empty(g.shape[1])


class CDSLMSim:
    """The arm in MuJoCo, as :func:`~cdslm_gym.sim.build_model` makes it.

    Args:
        robot: default ``RobotConfig()``.
        scene: default ``Scene()``.
        water: default ``WaterOptions()``; ``None`` for a dry arm.
        physics: default ``RobotPhysics()``.
        solver: default ``SolverOptions()`` (control period ``timestep * n_substeps``).
        chain: inverse chain of :meth:`set_joint_targets` for the pair drive, ``"paper"``
            (:func:`kinematics.joint_to_motor`) or ``"universal"``
            (:func:`~cdslm_gym.sim.drive.universal_joint_to_motor`); the tensioned drive
            has its own (:mod:`~cdslm_gym.sim.tensioned`).
        control_substeps: MuJoCo steps per control period (one :meth:`step`, one
            command), int in [1, 10000]; default None: ``solver.n_substeps`` (5, 20 ms).
            The paper's 0.16 s: ``substeps_for(PAPER_CONTROL_PERIOD, solver.timestep)``.
        model: this model, compiled earlier by :func:`~cdslm_gym.sim.model.build_model` from
            the same robot, scene, water, physics and solver (e.g. read back from a course
            cache's MJB file), instead of building it; default None: built here. Where it
            is given, the start configuration is not checked against the obstacles again
            (``build_model`` checked it when it compiled the model).

    Attributes:
        model, data: the ``mujoco.MjModel`` and ``mujoco.MjData``.
        index: the :class:`ModelIndex` used for every read.
        motor_limit: largest motor angle magnitude, rad (sets the joint limit).
        trajectory: None (default), or a list to which :meth:`step` appends a copy of
            ``data.qpos`` after every MuJoCo step (the same steps, taken one at a time).

    Example::

        sim = CDSLMSim()
        sim.reset(feed=0.5)
        sim.set_joint_targets(theta, feed=0.5)
        sim.step()                 # one control period
        sim.key_points()           # (n+1, 3)
    """

    def __init__(self, robot: RobotConfig | None = None, scene: Scene | None = None, *,
                 water: WaterOptions | None = DEFAULT_WATER,
                 physics: RobotPhysics | None = None,
                 solver: SolverOptions | None = None, chain: str = "paper",
                 control_substeps: int | None = None, model: mujoco.MjModel | None = None
                 ) -> None:
        self.chain = check_chain(chain)
        self.robot = RobotConfig() if robot is None else robot
        self.scene = Scene() if scene is None else scene
        self.water = water
        self.physics = RobotPhysics() if physics is None else physics
        self.solver = SolverOptions() if solver is None else solver
        if control_substeps is not None:
            self.solver = replace(self.solver, n_substeps=check_int(
                "control_substeps", control_substeps, low=1, high=10000))
        compiled_here = model is None
        if compiled_here:
            model = build_model(self.robot, self.scene, water=water, physics=self.physics,
                                solver=self.solver)
        elif not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel or None, got "
                            f"{type(model).__name__}")
        elif model.opt.timestep != self.solver.timestep:
            raise ValueError(f"model's timestep {model.opt.timestep} s is not the solver's "
                             f"{self.solver.timestep} s: it was built with other settings")
        self.model = model
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
        self.data = mujoco.MjData(self.model)
        self.index = ModelIndex.from_model(self.model, self.robot, self.scene)
        self._distance = None  # the DistanceQuery of clearance(), made on first use
        self.motor_limit = motor_limit(self.robot)
        self._section_offsets = np.arange(self.robot.n_sections, dtype=np.float64)
        self._renderer: mujoco.Renderer | None = None
        self._diverged = False
        self._warnings = self._warning_counts()
        self._state_views = None
        self._pair_map = None
        self._tensioned = (TensionedCommand(self.model, self.index, self.robot, self.physics,
                                            self.control_period)
                           if self.index.drive == "tensioned" else None)
        self._tension_view = None
        self.trajectory: list | None = None
        # build_model checked the start configuration against the scene's obstacles; a
        # model compiled earlier was checked then (the same model, the same check)
        self.reset(check_overlap=compiled_here)

    # ------------------------------------------------------------------ timing
    @property
    def timestep(self) -> float:
        """MuJoCo time step, s."""
        return float(self.model.opt.timestep)

    @property
    def n_substeps(self) -> int:
        """MuJoCo steps per control period."""
        return self.solver.n_substeps

    @property
    def control_period(self) -> float:
        """Duration of :meth:`step`, s."""
        return self.timestep * self.n_substeps

    @property
    def time(self) -> float:
        """Simulation time, s."""
        return float(self.data.time)

    # ------------------------------------------------------------------ state
    def free_sections(self, feed: float | None = None) -> np.ndarray:
        """``(n,)`` bool: at feed ``feed`` (m, default the current one) section k's joint
        centre K_k has passed the guide exit at x = -L (to ``PORT_TOLERANCE``), so its link
        has begun to leave the entry port and the section may bend; the others are still in
        the guide tube (:func:`~cdslm_gym.sim.model.guide_exit`)."""
        f = self.feed() if feed is None else check_real("feed", feed)
        return self._x_joints(f) > guide_exit(self.robot) - PORT_TOLERANCE

    def _x_joints(self, feed: float) -> np.ndarray:
        """``(n,)`` x of the joint centres K_1..K_n at ``feed`` (m)."""
        r = self.robot
        return feed - r.total_length + r.link_length * self._section_offsets

    def reset(self, feed: float = 0.0, joint_angles=None, *, check_overlap: bool = True) -> None:
        """Put the arm at rest in a configuration, commanded to hold it.

        Resets MuJoCo's data, sets qpos (feed, theta), zero velocities and the controls that
        command this configuration (as :meth:`set_joint_targets`), runs ``mj_forward``, and
        clears the divergence flag and warnings.

        Args:
            feed: m, within [0, n L].
            joint_angles: ``(2n,)`` rad within +-joint_limit, default straight; sections still
                in the guide tube (:meth:`free_sections`) must be straight.
            check_overlap: check that no obstacle overlaps the arm (skip only for a
                configuration already checked on this model).

        Raises:
            ValueError: out-of-range input, a bent section in the guide tube, or an obstacle
                overlapping the arm in that configuration.
        """
        r = self.robot
        f = check_real("feed", feed, low=0.0, high=r.total_length)
        th = np.zeros(r.n_joints) if joint_angles is None else check_joint_angles(
            joint_angles, r)
        inside = ~self.free_sections(f)
        bent = inside & np.any(th.reshape(-1, 2) != 0.0, axis=1)
        if np.any(bent):
            k = int(np.argmax(bent)) + 1
            raise ValueError(f"section {k} is still in the guide tube at feed {f} m; its "
                             f"joint angles must be 0, got {th[2 * k - 2:2 * k].tolist()} rad")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self.index.feed_qpos] = f
        d.qpos[self.index.joint_qpos] = th
        if self._tensioned is None:
            ctrl_from_checked_joints(m, self.index, r, th, f, self.chain, d.ctrl)
        else:  # the same chain as every command, feed-forward included; no rate limit
            self._write_tensioned(th, f, rate_limit=False)
            self._tensioned.sync(d.ctrl)
        mujoco.mj_forward(m, d)
        if check_overlap:
            self.index.check_no_overlap(m, d, what=f"the reset configuration (feed {f} m)",
                                        include_guide=False)
        self._diverged = False
        self._warnings = self._warning_counts()

    def save_state(self) -> np.ndarray:
        """The state to come back to with :meth:`restore`: MuJoCo's integration state
        (``mjSTATE_INTEGRATION``: time, qpos, qvel, actuator activations, warm start,
        controls, applied forces), ``(k,)`` float64."""
        state = np.empty(mujoco.mj_stateSize(self.model, _SAVED_STATE))
        mujoco.mj_getState(self.model, self.data, state, _SAVED_STATE)
        return state

    def restore(self, state: np.ndarray) -> None:
        """Go back to a state of :meth:`save_state` of this model: ``mj_resetData``,
        ``mj_setState``, ``mj_forward``, and the divergence flag and warnings cleared as
        :meth:`reset` clears them. A state saved right after :meth:`reset` gives the same
        data as that reset, to the bit, without its checks (for a configuration already
        checked: the environments' start)."""
        m, d = self.model, self.data
        size = mujoco.mj_stateSize(m, _SAVED_STATE)
        if not (isinstance(state, np.ndarray) and state.dtype == np.float64 and
                state.shape == (size,)):
            raise ValueError(f"state must be a float64 ({size},) array from save_state() of "
                             f"this model, got {type(state).__name__} "
                             f"{getattr(state, 'shape', '')}")
        mujoco.mj_resetData(m, d)
        mujoco.mj_setState(m, d, state, _SAVED_STATE)
        mujoco.mj_forward(m, d)
        if self._tensioned is not None:
            self._tensioned.sync(d.ctrl)
        self._diverged = False
        self._warnings = self._warning_counts()

    # ------------------------------------------------------------------ commands
    def set_motors(self, motor_angles, feed: float) -> None:
        """Command the 2n motor angles (rad, Eq. 1) and the feed target (m).

        See :func:`~cdslm_gym.sim.drive.motors_to_ctrl`; out-of-range values raise.
        """
        motors_to_ctrl(self.model, motor_angles, feed, robot=self.robot, index=self.index,
                       out=self.data.ctrl)
        if self._tensioned is not None:
            self._tensioned.sync(self.data.ctrl)

    def set_joint_targets(self, joint_angles, feed: float, *, in_guide: str = "zero") -> np.ndarray:
        """Command joint angles through the inverse chain (``kinematics.joint_to_motor``, or
        the chain given to the constructor) and the feed target.

        Sections whose joint is still in the guide tube at the target feed
        (:meth:`free_sections`) cannot bend; ``in_guide`` says what to do with their
        targets: ``"zero"`` (default) commands them straight, ``"raise"`` raises
        ``ValueError`` if any of them is non-zero.

        Args:
            joint_angles: ``(2n,)`` rad within +-joint_limit.
            feed: m, within [0, n L].

        Returns:
            ``(n,)`` bool, the sections commanded straight because they are in the guide.
        """
        r = self.robot
        th = check_joint_angles(joint_angles, r)
        f = check_real("feed", feed, low=0.0, high=r.total_length)
        if in_guide not in ("zero", "raise"):
            raise ValueError(f"in_guide must be 'zero' or 'raise', got {in_guide!r}")
        inside = ~self.free_sections(f)
        if inside.any():
            sec = th.reshape(-1, 2)
            if in_guide == "raise" and np.any(sec[inside] != 0.0):
                k = int(np.argmax(inside & np.any(sec != 0.0, axis=1))) + 1
                raise ValueError(f"section {k} is in the guide tube at feed {f} m; its joint "
                                 f"angles must be 0, got {sec[k - 1].tolist()} rad")
            th = np.where(np.repeat(inside, 2), 0.0, th)
        if self._tensioned is None:
            ctrl_from_checked_joints(self.model, self.index, r, th, f, self.chain,
                                     self.data.ctrl)
        else:
            self._write_tensioned(th, f, rate_limit=True)
        return inside

    def _write_tensioned(self, theta: np.ndarray, feed: float, *, rate_limit: bool) -> None:
        """The tensioned chain's rest lengths through the range guard: a rack beyond its
        travel refuses the command (ValueError) and leaves the last one in place."""
        ten = self._tensioned
        rack, counts = ten.rack.copy(), ten.counts.copy()
        rest = ten.rest_lengths(theta, feed, rate_limit=rate_limit, saturate=False)
        try:
            ctrl_rest = rest.reshape(self.robot.n_sections, 4)
            write_rest(self.model, self.index, ctrl_rest, feed, self.data.ctrl)
        except ValueError:
            ten.rack[:], ten.counts[:] = rack, counts
            raise

    def command_checked(self, joint_angles: np.ndarray, feed: float) -> None:
        """:meth:`set_joint_targets` without its checks, for a caller that guarantees them:
        ``joint_angles`` a float ``(2n,)`` array within +-joint_limit and zero for the
        sections in the guide tube, ``feed`` within [0, n L] (the environments' per-step
        path, whose actions are checked and clamped before this). With the tensioned
        drive a rack beyond its travel stops there and the command is counted
        (:meth:`drive_limits`) instead of refused."""
        idx = self.index
        if self._tensioned is not None:  # balance, feed-forward, limits (counted)
            self._tensioned.write(joint_angles, feed, self.data.ctrl)
            return
        if idx.drive != "pair" or self.chain != "universal":
            write_checked_joints(idx, self.robot, joint_angles, feed, self.chain,
                                 self.data.ctrl)
            return
        if self._pair_map is None:
            self._pair_map = _universal_controls_args(idx, self.robot)
        drive_kernels.universal_controls(joint_angles, *self._pair_map[0], feed,
                                         self._pair_map[1], self.data.ctrl)

    # ------------------------------------------------------------------ stepping
    def _warning_counts(self) -> np.ndarray:
        """The counts of the watched MuJoCo warnings, ``(k,)`` int64 (a copy)."""
        return self.data.warning.number[_WATCHED_INDEX].astype(np.int64)

    def step(self, n_periods: int = 1) -> None:
        """Advance ``n_periods`` control periods (``n_substeps`` MuJoCo steps each).

        Raises:
            SimulationDiverged: NaN/inf in qpos, qvel or qacc, or a new MuJoCo
                BADQACC/BADQPOS/BADQVEL/BADCTRL warning; also on every call after that
                until :meth:`reset`.
        """
        if n_periods != 1:
            n_periods = check_int("n_periods", n_periods, low=1)
        if self._diverged:
            raise SimulationDiverged("an earlier step diverged", time=self.time)
        m, d = self.model, self.data
        baton = getattr(STEP_BATON, "lock", None)
        for _ in range(n_periods):
            if baton is not None and self.trajectory is None:
                baton.release()  # the MuJoCo steps beside another worker's Python
                try:
                    mujoco.mj_step(m, d, self.solver.n_substeps)
                finally:
                    baton.acquire()
            elif self.trajectory is None:
                mujoco.mj_step(m, d, self.solver.n_substeps)
            else:
                for _ in range(self.solver.n_substeps):
                    mujoco.mj_step(m, d)
                    self.trajectory.append(d.qpos.copy())
            self._check()

    def _check(self) -> None:
        views = self._state_views
        if views is None or views[0] is not self.data:  # views of the data's arrays
            d = self.data
            views = self._state_views = (d, (d.qpos, d.qvel, d.qacc, d.warning.number,
                                             _WATCHED_INDEX))
        if drive_kernels.step_ok(*views[1], self._warnings):
            return
        self._diverged = True
        counts = self._warning_counts()
        names = [w.name for w, a, b in zip(_WATCHED_WARNINGS, counts.tolist(),
                                           self._warnings.tolist(), strict=True) if a != b]
        if names:
            raise SimulationDiverged(f"MuJoCo warning {', '.join(names)}", time=self.time)
        raise SimulationDiverged("non-finite qpos, qvel or qacc", time=self.time)

    # ------------------------------------------------------------------ read-out
    def feed(self) -> float:
        """Feed-in position, m."""
        return float(self.data.qpos[self.index.feed_qpos])

    def joint_angles(self) -> np.ndarray:
        """``(2n,)`` theta_1..theta_2n, rad."""
        return self.data.qpos[self.index.joint_qpos].copy()

    def joint_velocities(self) -> np.ndarray:
        """``(2n,)`` rad/s."""
        return self.data.qvel[self.index.joint_dof].copy()

    def key_points(self) -> np.ndarray:
        """``(n+1, 3)`` K1..K(n+1) from the sites of those names, world, m."""
        return self.data.site_xpos[self.index.key_sites].copy()

    def cable_tensions(self, out: np.ndarray | None = None) -> np.ndarray:
        """``(n, 4)`` tension of every cable, N (``[k - 1, c]``), after a step or
        ``mj_forward``: minus the pull-only actuators' force, >= 0 (no copy of the state
        beyond the result; ``out`` an optional ``(n, 4)`` float64 array to fill)."""
        view = self._tension_view
        if view is None or view[0] is not self.data:
            cables = np.asarray(self.index.cable_actuators)
            flat = cables.ravel()
            force = self.data.actuator_force
            rows = (force[int(flat[0]):int(flat[-1]) + 1].reshape(cables.shape)
                    if np.all(np.diff(flat) == 1) else None)
            view = self._tension_view = (self.data, rows, cables)
        rows = view[1] if view[1] is not None else self.data.actuator_force[view[2]]
        return np.negative(rows, out=out)

    def rack_displacements(self) -> np.ndarray:
        """``(2n,)`` m: motor i's rack displacement of the last command (Eq. 1: times
        ``2 I / D`` for the motor angle), the tensioned drive only (ValueError else)."""
        if self._tensioned is None:
            raise ValueError(f"rack_displacements needs the tensioned drive, the model's "
                             f"is {self.index.drive!r}")
        return self._tensioned.rack.copy()

    def drive_limits(self) -> dict[str, int]:
        """How many commands since :meth:`reset` met each motor or cable limit of the
        tensioned drive (:data:`~cdslm_gym.sim.drive_kernels.LIMIT_NAMES`): ``"speed"``
        (rate-limited to ``motor_speed``), ``"travel"`` (a rack stopped at its travel,
        :meth:`command_checked` only), ``"torque"`` (a motor needs more than
        ``motor_torque``), ``"slack"`` (the balance needs a negative tension: a cable
        goes slack), ``"tension"`` (above ``max_tension``). All zero for the other
        drives, which have no such limits."""
        if self._tensioned is None:
            return dict.fromkeys(LIMIT_NAMES, 0)
        return self._tensioned.limits()

    def cables(self) -> CableState:
        """Lengths, rest lengths, tensions and slack of all cables, ``(n, 4)`` each."""
        return cable_state(self.model, self.data, index=self.index)

    def contacts(self) -> list[Contact]:
        """Contacts between the arm and the world (obstacles, floor, guide tube)."""
        m, d = self.model, self.data
        robot = set(self.index.robot_geoms.tolist())
        owner = dict(zip(self.index.world_geoms.tolist(), self.index.world_geom_owner,
                         strict=True))
        out = []
        f6 = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            g1, g2 = int(con.geom[0]), int(con.geom[1])
            if g1 in robot:
                rg, wg, sign = g1, g2, -1.0  # MuJoCo's normal points from geom1 to geom2
            elif g2 in robot:
                rg, wg, sign = g2, g1, 1.0
            else:
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            frame = con.frame.reshape(3, 3)
            force_on_geom2 = frame.T @ f6[:3]
            out.append(Contact(
                link=m.body(m.geom_bodyid[rg]).name, robot_geom=m.geom(rg).name,
                obstacle=owner.get(wg, "guide"), obstacle_geom=m.geom(wg).name,
                position=con.pos.copy(), normal=sign * frame[0].copy(),
                distance=float(con.dist), normal_force=float(f6[0]),
                force=sign * force_on_geom2))
        return out

    def clearance(self, distmax: float = 1.0) -> Clearance:
        """Smallest distance between any robot geom and any obstacle or floor geom
        (``mujoco.mj_geomDistance``; the guide tube is not an obstacle).

        Args:
            distmax: search radius, m (> 0); the result is ``distmax`` if nothing is nearer.
        """
        distmax = check_real("distmax", distmax, low=0.0, high=1e3, low_open=True)
        m, d, ix = self.model, self.data, self.index
        if self._distance is None:  # built once per model: the static geoms' boxes, groups
            self._distance = DistanceQuery.for_scene(m, ix, self.scene)
        dist, rg, wg, ft = self._distance.min_distance(d, distmax)
        if rg < 0:
            return Clearance(dist, None, None, None, None, None)
        owner = ix.world_geom_owner[int(np.flatnonzero(ix.world_geoms == wg)[0])]
        return Clearance(dist, m.geom(rg).name, owner, m.geom(wg).name, ft[:3].copy(),
                         ft[3:].copy())

    # ------------------------------------------------------------------ rendering
    def render(self, camera: str = "side", *, width: int = 640, height: int = 480,
               path=None, path_radius: float = 0.002) -> np.ndarray:
        """An RGB image ``(height, width, 3)`` uint8 from a named camera (``side``, ``top``,
        ``overview``, ``tip``), optionally with a reference ``path`` ``(m, 3)`` drawn in
        (:func:`~cdslm_gym.sim.render.add_path`). Needs an OpenGL context (``MUJOCO_GL``)."""
        if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            raise ValueError(f"camera must name a camera of the model, got {camera!r}")
        r = self._renderer
        if r is None or (r.width, r.height) != (width, height):
            if r is not None:
                r.close()
            r = self._renderer = mujoco.Renderer(self.model, height, width, max_geom=20000)
        r.update_scene(self.data, camera=camera)
        if path is not None:
            add_path(r.scene, path, radius=path_radius)
        return r.render()

    def close(self) -> None:
        """Release the renderer, if one was made."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
