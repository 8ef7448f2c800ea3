"""Commands to MuJoCo controls, and the cables' state: the motor-cable-joint levels of Fig. 4.

The model's control vector holds the feed target (actuator ``feed``, m) and, for every
cable actuator ``cable_k_c``, the cable's rest length (m): the actuator is a position
servo on the cable's tendon with the cable's axial stiffness, pull-only
(:class:`~cdslm_gym.sim.options.RobotPhysics`). How commands become rest lengths depends on
the model's drive (its text element ``drive``):

* ``"pair"``, the paper's gear-rack unit (Fig. 2): motor i moves its rack by
  ``Delta l = D Delta theta_i / (2 I)`` (Eq. 1), shortening one cable of joint i's pair and
  lengthening the other by the same amount (Eq. 5); the model's tuple ``motor_i`` lists
  the two actuators with their rest-length change per motor radian, numeric
  ``cable_rest_straight`` the rest length at motor angle 0 (``h - pretension / stiffness``);
* ``"ideal"``: every cable is set to its exact hole-to-hole length at the commanded joint
  angles (:func:`kinematics.cable_lengths`) minus the pretension stretch, as four
  independent drives per section would; no Eq. 5 approximation, no slack;
* ``"tensioned"``: the pair unit with a preloaded spring in series with every cable
  (:mod:`cdslm_gym.sim.tensioned`); motor i's rack sets its pair's rest lengths
  ``rest0_k -+ Delta l`` (Eq. 1, per section ``rest0_k``: numeric ``cable_rest_straight``
  holds n values), joint commands go through the torque balance (here without load;
  ``CDSLMSim`` adds the load feed-forward and the motor limits).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from cdslm_gym.core import kinematics
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import as_float_array, check_real
from cdslm_gym.sim import drive_kernels
from cdslm_gym.sim.model import ModelIndex
from cdslm_gym.sim.tensioned import tensioned_consts

__all__ = [
    "CHAINS",
    "motors_to_ctrl",
    "joints_to_ctrl",
    "universal_joint_to_motor",
    "balanced_rest",
    "CableState",
    "cable_state",
]


def _robot(robot: RobotConfig | None) -> RobotConfig:
    robot = RobotConfig() if robot is None else robot
    if not isinstance(robot, RobotConfig):
        raise TypeError(f"robot must be a RobotConfig, got {type(robot).__name__}")
    return robot


def _index(model: mujoco.MjModel, robot: RobotConfig, index: ModelIndex | None) -> ModelIndex:
    if index is None:
        index = ModelIndex.from_model(model, robot, None)
    if index.n_sections != robot.n_sections:
        raise ValueError(f"the model has {index.n_sections} sections but robot.n_sections is "
                         f"{robot.n_sections}")
    return index


def _vector(name: str, value, size: int) -> np.ndarray:
    arr = as_float_array(name, value, last_dim=size, min_ndim=1)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    return arr


def _check_joint_range(theta: np.ndarray, robot: RobotConfig) -> None:
    flat = theta.reshape(-1)
    if np.abs(flat).max() > robot.joint_limit:
        i = int(np.argmax(np.abs(flat)))
        raise ValueError(f"joint_angles[{i % robot.n_joints}] must lie within +-joint_limit = "
                         f"+-{robot.joint_limit:.6f} rad, got {flat[i]:.6f} rad")


def check_joint_angles(joint_angles, robot: RobotConfig) -> np.ndarray:
    """``joint_angles`` as a float ``(2n,)`` array after checking shape, finiteness and the
    joint limits (ValueError naming the index otherwise)."""
    th = _vector("joint_angles", joint_angles, robot.n_joints)
    _check_joint_range(th, robot)
    return th


def _write(model, index, rest: np.ndarray, feed, out) -> np.ndarray:
    """Feed and ``(n, 4)`` rest lengths into the control vector, range-checked."""
    lo, hi = model.actuator_ctrlrange[index.feed_actuator]
    f = check_real("feed", feed, low=float(lo), high=float(hi))
    bad = (rest < index.cable_ctrl_low) | (rest > index.cable_ctrl_high)
    if bad.any():  # unreachable for in-range commands: a guard against MuJoCo's silent clamp
        k, c = np.unravel_index(int(np.argmax(bad)), bad.shape)
        raise ValueError(f"the rest length of cable_{k + 1}_{c}, {rest[k, c]:.6g} m, is outside "
                         f"its actuator's ctrlrange [{index.cable_ctrl_low[k, c]:.6g}, "
                         f"{index.cable_ctrl_high[k, c]:.6g}] m")
    ctrl = np.zeros(model.nu) if out is None else out
    ctrl[index.feed_actuator] = f
    ctrl[index.cable_actuators] = rest
    return ctrl


def write_rest(model: mujoco.MjModel, index: ModelIndex, rest: np.ndarray, feed,
               out: np.ndarray | None) -> np.ndarray:
    """Feed (m) and ``(n, 4)`` rest lengths (m) into the control vector ``out`` (``(nu,)``,
    or a new one), each range-checked against its actuator's ctrlrange (ValueError naming
    the cable otherwise: MuJoCo would clamp silently)."""
    return _write(model, index, rest, feed, out)


def motors_to_ctrl(model: mujoco.MjModel, motor_angles, feed, *,
                   robot: RobotConfig | None = None, index: ModelIndex | None = None,
                   out: np.ndarray | None = None) -> np.ndarray:
    """The control vector for 2n motor angles and a feed target.

    With the ``"pair"`` drive each motor sets its two cables' rest lengths by Eq. 1 and
    Eq. 5; with the ``"ideal"`` drive the motor angles are first turned into joint angles
    (:func:`kinematics.motor_to_joint`) and every cable gets its exact length.

    Args:
        model: a model from :func:`~cdslm_gym.sim.build_model`.
        motor_angles: ``(2n,)`` rad from the straight arm; motor i drives joint i's cable
            pair, a positive angle pulls cable 0 resp. 1 of its section
            (:func:`kinematics.pair_drive`). Each within +-``motor_limit(robot)``, the angle
            that sets the joint limit.
        feed: feed-in target, m, within [0, n L].
        robot: the arm the model was built for, default ``RobotConfig()``.
        index: the model's :class:`ModelIndex`, to skip the look-up by name.
        out: optional ``(nu,)`` array to fill (e.g. ``data.ctrl``).

    Returns:
        ``(nu,)`` controls.

    Raises:
        ValueError: wrong shape, non-finite or out-of-range values (nothing is clipped).
    """
    robot = _robot(robot)
    idx = _index(model, robot, index)
    ma = _vector("motor_angles", motor_angles, robot.n_joints)
    lim = idx.motor_limit
    if np.abs(ma).max() > lim:
        i = int(np.argmax(np.abs(ma)))
        raise ValueError(f"motor_angles[{i}] (motor_{i + 1}) must lie within +-{lim:.6g} rad "
                         f"(the joint limit), got {ma[i]:.6g} rad")
    if idx.drive == "ideal":
        return _write(model, idx, _exact_rest(idx, robot, kinematics.motor_to_joint(ma, robot)),
                      feed, out)
    if idx.drive == "tensioned":  # each section's own straight rest length
        rest = (idx.motor_gain @ ma).reshape(idx.n_sections, 4)
        return _write(model, idx, rest + idx.section_rest_straight[:, None], feed, out)
    return _write(model, idx, _pair_rest(idx, ma), feed, out)


def _pair_rest(idx: ModelIndex, motor_angles: np.ndarray) -> np.ndarray:
    """``(n, 4)`` rest lengths of the pair drive (Eq. 1, Eq. 5) from checked motor angles:
    each tuple ``motor_i`` gives its (pulled, released) cables and their rest-length change
    per motor radian, as the linear map ``ModelIndex.motor_gain``."""
    return (idx.motor_gain @ motor_angles + idx.rest_straight).reshape(idx.n_sections, 4)


def _exact_rest(idx: ModelIndex, robot: RobotConfig, theta: np.ndarray) -> np.ndarray:
    """``(n, 4)`` rest lengths of the ideal drive: exact cable lengths minus the pretension
    stretch."""
    return kinematics.cable_lengths(theta, robot) - idx.pretension_offset


def _checked_rest(model, idx: ModelIndex, robot: RobotConfig, theta: np.ndarray,
                  chain: str) -> np.ndarray:
    """``(n, 4)`` rest lengths that command checked joint angles ``theta`` (2n,) rad: the
    ideal drive's exact lengths, the tensioned drive's torque balance without load, or the
    pair drive's through the ``chain``'s motors."""
    if idx.drive == "ideal":
        return _exact_rest(idx, robot, theta)
    if idx.drive == "tensioned":
        return balanced_rest(model, idx, robot, theta)
    return _pair_rest(idx, kinematics.joint_to_motor(theta, robot) if chain == "paper"
                      else _universal_motor(theta, robot))


def ctrl_from_checked_joints(model: mujoco.MjModel, idx: ModelIndex, robot: RobotConfig,
                             theta: np.ndarray, feed, chain: str, out) -> np.ndarray:
    """:func:`joints_to_ctrl` for ``theta`` already checked (shape, finite, range) and a
    valid ``chain``: the fast path of ``CDSLMSim.set_joint_targets``."""
    return _write(model, idx, _checked_rest(model, idx, robot, theta, chain), feed, out)


def write_checked_joints(idx: ModelIndex, robot: RobotConfig, theta: np.ndarray, feed: float,
                         chain: str, ctrl: np.ndarray, model=None) -> None:
    """Write the controls for checked joint angles ``theta`` (2n,) rad and feed (m) into
    ``ctrl`` without the range guard of :func:`ctrl_from_checked_joints` (which cannot fire
    for checked input): the per-step path of the environments."""
    ctrl[idx.feed_actuator] = feed
    ctrl[idx.cable_actuators] = _checked_rest(model, idx, robot, theta, chain)


def balanced_rest(model: mujoco.MjModel, idx: ModelIndex, robot: RobotConfig,
                  theta: np.ndarray, tau: np.ndarray | None = None) -> np.ndarray:
    """``(n, 4)`` rest lengths (m) of the tensioned drive for checked joint angles
    ``theta`` (2n,) rad: the torque balance of
    :func:`~cdslm_gym.sim.drive_kernels.tensioned_chain` against the static joint load
    ``tau`` (2n,) N m (default none), no motor limits, nothing saturated (the range guard
    of the caller refuses a rack beyond its travel)."""
    consts = tensioned_consts(model, idx, robot)
    theta = np.ascontiguousarray(theta, dtype=np.float64)
    load = np.zeros(theta.size) if tau is None else np.ascontiguousarray(tau, dtype=np.float64)
    rest, rack = np.empty(2 * theta.size), np.zeros(theta.size)
    drive_kernels.tensioned_chain(theta, load, consts, rack, False, False, rest, rack,
                                  np.zeros(len(drive_kernels.LIMIT_NAMES), dtype=np.int64))
    return rest.reshape(idx.n_sections, 4)


def universal_joint_to_motor(joint_angles, robot: RobotConfig | None = None) -> np.ndarray:
    """Motor angles (rad) for the pair drive that make each pair's pulling cable exactly as
    long as the universal joint needs: :func:`kinematics.joint_to_motor` generalised from
    one rotation (Eq. 2-4) to both rotations of a section at once.

    Eq. 2-4 hold for one rotation alone; with both angles of a section non-zero the
    hole-to-hole length of each cable (:func:`kinematics.cable_lengths`) differs from them
    (e.g. at 45 deg, 45 deg the pulling cables need 18.3 mm of shortening, Eq. 2-4 give
    21.4 mm, which stretches them by 3.1 mm). Here motor i's rack displacement is
    ``sign(theta_i) * (h - L_inner)``, ``L_inner`` the exact length of the cable on the
    inside of the bend (cable 0/1 for positive, 2/3 for negative angles). For one rotation
    alone it equals :func:`kinematics.joint_to_motor`.

    Args:
        joint_angles: ``(..., 2n)`` rad within +-joint_limit.

    Returns:
        ``(..., 2n)`` rad.
    """
    robot = _robot(robot)
    th = as_float_array("joint_angles", joint_angles, last_dim=robot.n_joints, min_ndim=1)
    _check_joint_range(th, robot)
    return _universal_motor(th, robot)


def _universal_motor(th: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """:func:`universal_joint_to_motor` for checked ``(..., 2n)`` angles: the inner cable's
    length in the closed form of :func:`kinematics.section_cable_lengths` (with |sin|, the
    inner cable of either sign), compiled (:func:`cdslm_gym.sim.drive_kernels.universal_motor`)."""
    rows = np.ascontiguousarray(th, dtype=np.float64).reshape(-1, th.shape[-1])
    out = np.empty_like(rows)
    drive_kernels.universal_motor_many(rows, robot.disc_spacing, robot.cable_radius,
                                  2.0 * robot.reduction / robot.gear_diameter, out)
    return out.reshape(th.shape)


#: Inverse chains joint -> motor of the pair drive.
CHAINS = ("paper", "universal")


def joints_to_ctrl(model: mujoco.MjModel, joint_angles, feed, *,
                   robot: RobotConfig | None = None, index: ModelIndex | None = None,
                   chain: str = "paper", out: np.ndarray | None = None) -> np.ndarray:
    """The control vector that commands the joints to ``joint_angles`` and the feed target.

    ``"pair"`` drive: through motor angles, by the inverse chain joint -> cable -> motor,
    ``chain="paper"`` :func:`kinematics.joint_to_motor` (Eq. 2-4 per rotation, Eq. 1) or
    ``chain="universal"`` :func:`universal_joint_to_motor`; then :func:`motors_to_ctrl`.
    ``"ideal"`` drive: every cable at its exact length for ``joint_angles`` (``chain`` is
    not used). ``"tensioned"`` drive: the torque balance without load
    (:func:`balanced_rest`; ``chain`` is not used).

    Args:
        joint_angles: ``(2n,)`` rad within +-joint_limit.
        feed: m.
        robot, index, out: as :func:`motors_to_ctrl`.

    Returns:
        ``(nu,)`` controls.
    """
    robot = _robot(robot)
    idx = _index(model, robot, index)
    th = check_joint_angles(joint_angles, robot)
    check_chain(chain)
    return ctrl_from_checked_joints(model, idx, robot, th, feed, chain, out)


def check_chain(chain) -> str:
    """``chain`` if it names an inverse chain (``"paper"``, ``"universal"``), else ValueError."""
    if chain not in CHAINS:
        raise ValueError(f"chain must be one of {CHAINS}, got {chain!r}")
    return chain


@dataclass(frozen=True)
class CableState:
    """State of every cable, each ``(n, 4)`` indexed ``[k - 1, c]`` (c as CABLE_ANGLES).

    Attributes:
        length: hole-to-hole length across the joint (tendon length), m.
        rest_length: rest length set by the drive (the actuator's control), m.
        tension: N, >= 0 (minus the pull-only actuator force).
        slack: how much longer than its path the cable is, ``max(rest - length, 0)``, m.
            With the pair drive the outer cable of a bent joint goes slack by about
            :func:`kinematics.pair_slack` (Eq. 5 holds only approximately), and the pair on
            the other axis of a universal joint bent about one axis by ``h (1 - cos(theta/2))``.
    """

    length: np.ndarray
    rest_length: np.ndarray
    tension: np.ndarray
    slack: np.ndarray


def cable_state(model: mujoco.MjModel, data: mujoco.MjData, *, index: ModelIndex) -> CableState:
    """Lengths, rest lengths, tensions and slack of all cables (after ``mj_forward`` or a step)."""
    length = data.ten_length[index.cable_tendons]
    rest = data.ctrl[index.cable_actuators]
    return CableState(length=length, rest_length=rest,
                      tension=np.maximum(-data.actuator_force[index.cable_actuators], 0.0),
                      slack=np.maximum(rest - length, 0.0))
