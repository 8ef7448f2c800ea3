"""The tensioned pair drive (``RobotPhysics(drive="tensioned")``): its command chain (torque
balance with the load feed-forward), the motors' limits and its closed forms.

The drive is the paper's gear-rack pair unit (Fig. 2, Eq. 1: one motor per antagonistic
pair, the rack shortens one cable and lets the other out by ``d``) with a tension spring
of stiffness ``k_s`` and preload ``T0`` in series with every cable. Spring and cable are
one pull-only axial element of stiffness ``k = 1 / (1 / k_s + 1 / k_cable)``
(:meth:`~cdslm_gym.sim.options.RobotPhysics.section_stiffness`), MuJoCo's position actuator
on the cable's tendon with ``kp = k`` and control = rest length, straight-arm rest
``h - T0 / k``, force range ``[-max_tension, 0]`` (tendon stiffness would push as well).

Command chain. Eq. 5 (inner cable exact, the outer let out by as much) leaves the outer
cable of a taut pair over-stretched; instead each section's two rack displacements make
the tensions ``T_c = T0 + k (L_c - h) + k sigma_c d_m(c)`` balance the joints' static load
``tau`` (2 equations, 2 unknowns, :func:`~cdslm_gym.sim.drive_kernels.tensioned_chain`):
``sum_c T_c dL_c/dtheta_j = -tau_j``. The load feed-forward ``tau`` is the bias force at
the commanded configuration, weight minus buoyancy, ``(1 - gravcomp) mj_rne`` on a scratch
``MjData`` with zero velocity, for every section (those in the guide tube too: its bore
has 1 mm of clearance), once per command.

Closed forms (both cables of every pair taut, the balanced command, no load), for a
section of cable radius r and disc spacing h:

* joint stiffness at theta = 0: ``K_theta = 2 k r^2 - T0 h`` (N m/rad): the pair's
  ``k (dL/dtheta)^2 = k r^2`` twice, less the four tensions times ``L'' = -h/4`` (every
  cable of a straight section shortens as ``h cos(theta/2)`` to second order);
* at a bent state the 2 x 2 Hessian of the springs' energy,
  ``K = sum_c k J_c J_c^T + T_c d^2L_c/dtheta^2`` (the tests evaluate it by differences);
* the preload-limited torque, where the released cable's tension reaches 0 at
  theta ~ 0: ``tau_p = T0 K_theta / (k r) = T0 (2 r - T0 h / (k r))`` (:func:`preload_torque`).
  Beyond it the joint has one cable and the stiffness ``k r^2 - ...``: the pair no longer
  holds both ways;
* motor limits (Eq. 1, rack ``d = D Delta theta_motor / (2 I)``): rack travel
  :func:`~cdslm_gym.sim.model.rack_travel`, rack speed ``motor_speed D / (2 I)``, motor
  torque ``|T_pulled - T_released| D / (2 I)``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from cdslm_gym.core import kinematics
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.sim.drive_kernels import LIMIT_NAMES, TensionedConsts, tensioned_chain
from cdslm_gym.sim.index import ModelIndex
from cdslm_gym.sim.options import RobotPhysics

__all__ = ["TensionedCommand", "stiffness_at_zero", "preload_torque", "tensioned_consts",
           "LIMIT_NAMES"]


def stiffness_at_zero(k: float, preload: float, robot: RobotConfig) -> float:
    """``K_theta = 2 k r^2 - T0 h``, N m/rad: a straight tensioned section's stiffness
    about either axis (``k`` N/m, ``preload`` T0 N)."""
    return 2.0 * k * robot.cable_radius ** 2 - preload * robot.disc_spacing


def preload_torque(k: float, preload: float, robot: RobotConfig) -> float:
    """``tau_p = T0 (2 r - T0 h / (k r))``, N m: the static torque on a straight tensioned
    joint at which its released cable goes slack."""
    r = robot.cable_radius
    return preload * (2.0 * r - preload * robot.disc_spacing / (k * r))


def tensioned_consts(model: mujoco.MjModel, index: ModelIndex, robot: RobotConfig, *,
                     motor_speed: float | None = None, motor_torque: float | None = None,
                     control_period: float = math.inf) -> TensionedConsts:
    """The chain's constants, read from a ``"tensioned"`` model (its cable actuators'
    stiffness, straight rest lengths, ctrlrange and force range), the motors' top speed
    (rad/s) and torque (N m; None: no limit) and the control period (s)."""
    per_rad = float(kinematics.motor_to_cable(1.0, robot))  # Eq. 1, m of rack per motor rad
    k = np.ascontiguousarray(index.section_stiffness, dtype=np.float64)
    rest0 = np.ascontiguousarray(index.section_rest_straight, dtype=np.float64)
    return TensionedConsts(
        h=robot.disc_spacing, r=robot.cable_radius, stiffness=k,
        preload=float(k[0] * (robot.disc_spacing - rest0[0])),
        rest_straight=rest0,
        travel=np.ascontiguousarray(index.cable_ctrl_high[:, 0] - rest0),
        max_step=math.inf if motor_speed is None else motor_speed * per_rad * control_period,
        max_pull=math.inf if motor_torque is None else motor_torque / per_rad,
        max_tension=float(-model.actuator_forcerange[index.cable_actuators[0, 0], 0]))


class TensionedCommand:
    """The tensioned pair's command chain for one simulator: load feed-forward, torque
    balance, rack-speed limit, and the counts of commands that met a limit.

    Args:
        model: the model (drive ``"tensioned"``).
        index: its :class:`ModelIndex`.
        robot, physics: what it was built from.
        control_period: s, the period between two commands (the rack-speed limit per
            command is ``motor_speed D / (2 I)`` times it).

    Attributes:
        consts: the :class:`~cdslm_gym.sim.drive_kernels.TensionedConsts`.
        rack: ``(2n,)`` m, the last command's rack displacements (motor i's, Eq. 1).
        counts: ``(5,)`` int64, commands since :meth:`reset` that met each limit of
            :data:`LIMIT_NAMES` ("speed", "travel", "torque", "slack", "tension").
    """

    def __init__(self, model: mujoco.MjModel, index: ModelIndex, robot: RobotConfig,
                 physics: RobotPhysics, control_period: float) -> None:
        self.model, self.index = model, index
        self.feedforward = physics.feedforward
        self.consts = tensioned_consts(model, index, robot, motor_speed=physics.motor_speed,
                                       motor_torque=physics.motor_torque,
                                       control_period=control_period)
        self.rack = np.zeros(robot.n_joints)
        self.counts = np.zeros(len(LIMIT_NAMES), dtype=np.int64)
        self._scratch = mujoco.MjData(model)
        self._bias = np.zeros(model.nv)
        self._tau = np.zeros(robot.n_joints)
        self._no_load = np.zeros(robot.n_joints)
        self._rest = np.empty(4 * robot.n_sections)
        # buoyancy is gravcomp, the same on every robot body (WaterOptions): the load is
        # (1 - gravcomp) times the weight's bias force
        self._weight = 1.0 - float(model.body_gravcomp[model.body("link_1").id])
        cables = np.asarray(index.cable_actuators).ravel()
        self._cables = (slice(int(cables[0]), int(cables[-1]) + 1)
                        if np.all(np.diff(cables) == 1) else cables)

    def static_load(self, theta: np.ndarray, feed: float) -> np.ndarray:
        """``(2n,)`` N m: the joints' bias force at rest in the configuration (``feed`` m,
        ``theta`` rad), weight minus buoyancy (equal to ``qfrc_bias - qfrc_gravcomp``
        after ``mj_forward``), by ``mj_kinematics``, ``mj_comPos``, ``mj_rne``. A view of
        a buffer, overwritten by the next call."""
        m, d, ix = self.model, self._scratch, self.index
        d.qpos[ix.feed_qpos] = feed
        d.qpos[ix.joint_qpos] = theta
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_rne(m, d, 0, self._bias)
        np.multiply(self._bias[ix.joint_dof], self._weight, out=self._tau)
        return self._tau

    def rest_lengths(self, theta: np.ndarray, feed: float, *, rate_limit: bool = True,
                     saturate: bool = True) -> np.ndarray:
        """``(4n,)`` rest lengths (m) for checked joint angles ``theta`` (2n,) rad at feed
        (m): feed-forward (if on), balance, limits; updates :attr:`rack` and
        :attr:`counts`. A buffer, overwritten by the next call."""
        tau = self.static_load(theta, feed) if self.feedforward else self._no_load
        tensioned_chain(theta, tau, self.consts, self.rack, rate_limit, saturate,
                        self._rest, self.rack, self.counts)
        return self._rest

    def write(self, theta: np.ndarray, feed: float, ctrl: np.ndarray, *,
              rate_limit: bool = True) -> None:
        """Command checked ``theta`` (2n,) rad and feed (m) into ``ctrl``: the per-step
        path (a rack beyond its travel stops there and is counted)."""
        rest = self.rest_lengths(theta, feed, rate_limit=rate_limit)
        ctrl[self.index.feed_actuator] = feed
        ctrl[self._cables] = rest

    def sync(self, ctrl: np.ndarray) -> None:
        """Take the rack displacements from the controls ``ctrl`` (after a reset, a
        restore or motor commands: the next command's rate limit starts there) and zero
        the counts."""
        rest = ctrl[self._cables].reshape(-1, 4)
        self.rack[0::2] = self.consts.rest_straight - rest[:, 0]
        self.rack[1::2] = self.consts.rest_straight - rest[:, 1]
        self.counts[:] = 0

    def limits(self) -> dict[str, int]:
        """The counts by name, ``{"speed": ..., "travel": ..., ...}`` (commands)."""
        return dict(zip(LIMIT_NAMES, self.counts.tolist(), strict=True))
