"""Tests of the tensioned cable drive (``RobotPhysics(drive="tensioned")``, issue #13): the
joint stiffness and the preload-limited torque against their closed forms, no backlash, the
torque-balance chain against a finite-difference oracle, the load feed-forward, the
motors' limits, the control period, the geometry, and stability under random commands."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from cdslm_gym.core import kinematics as K
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.sim import (
    PAPER_CONTROL_PERIOD,
    CDSLMSim,
    ModelIndex,
    RobotPhysics,
    Scene,
    WaterOptions,
    balanced_rest,
    build_model,
    joints_to_ctrl,
    motors_to_ctrl,
    preload_torque,
    rack_travel,
    stiffness_at_zero,
    substeps_for,
)
from cdslm_gym.sim import drive_kernels as DK
from cdslm_gym.sim.tensioned import tensioned_consts

R = RobotConfig()
R1 = RobotConfig(n_sections=1)
LIM = R.joint_limit
TENSIONED = RobotPhysics(drive="tensioned")
#: sign of each cable's length change per rack displacement, and which motor drives it
SIGMA, MOTOR = np.array([1.0, 1.0, -1.0, -1.0]), np.array([0, 1, 0, 1])


# ------------------------------------------------------------------------ the oracle
def fd_jacobian(theta, robot, eps=1e-6):
    """``(n, 4, 2)`` dL/dtheta of the exact cable lengths by central differences."""
    th = np.asarray(theta, dtype=np.float64)
    jac = np.empty((robot.n_sections, 4, 2))
    for j in range(2):
        up, down = th.copy(), th.copy()
        up[j::2] += eps
        down[j::2] -= eps
        jac[:, :, j] = (K.cable_lengths(up, robot) - K.cable_lengths(down, robot)) / (2 * eps)
    return jac


def oracle_balance(theta, tau, robot, k, t0):
    """``(n, 4)`` rest lengths of the torque balance in numpy: the exact lengths, their
    Jacobian by differences, the 2x2 system solved by ``numpy.linalg``."""
    n, h = robot.n_sections, robot.disc_spacing
    lengths, jac = K.cable_lengths(theta, robot), fd_jacobian(theta, robot)
    select = np.zeros((4, 2))
    select[np.arange(4), MOTOR] = SIGMA
    matrix = k[:, None, None] * np.einsum("ncj,cm->njm", jac, select)
    b = np.einsum("nc,ncj->nj", t0 + k[:, None] * (lengths - h), jac)
    d = np.linalg.solve(matrix, (-b - np.reshape(tau, (n, 2)))[..., None])[..., 0]
    return (h - t0 / k)[:, None] - SIGMA * d[:, MOTOR]


def energy_hessian(rest, theta, k, robot, eps=1e-5):
    """The 2 x 2 stiffness (N m/rad) of a section held by pull-only springs of rest
    lengths ``rest`` (4,) and stiffness ``k`` at ``theta`` (2,): the Hessian of
    ``sum k/2 max(L - rest, 0)^2`` by central differences."""
    one = dataclasses.replace(robot, n_sections=1)

    def energy(t):
        stretch = np.maximum(K.cable_lengths(t, one)[0] - rest, 0.0)
        return 0.5 * k * float(np.sum(stretch ** 2))

    th, hess = np.asarray(theta, dtype=np.float64), np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * eps, np.eye(2)[j] * eps
            hess[i, j] = (energy(th + ei + ej) - energy(th + ei - ej) - energy(th - ei + ej)
                          + energy(th - ei - ej)) / (4 * eps * eps)
    return hess


def test_cable_jacobian_kernel_equals_differences_of_the_exact_lengths():
    rng = np.random.default_rng(0)
    for _ in range(200):
        t1, t2 = rng.uniform(-LIM, LIM, 2)
        out = DK.cable_jacobian4(t1, t2, R.disc_spacing, R.cable_radius)
        np.testing.assert_allclose(out[:4], K.cable_lengths(np.array([t1, t2]), R1)[0],
                                   rtol=0, atol=1e-15)
        np.testing.assert_allclose(np.reshape(out[4:], (4, 2)),
                                   fd_jacobian([t1, t2], R1)[0], rtol=0, atol=1e-9)


def test_balance_kernel_equals_the_numpy_oracle_and_balances_the_load():
    model = build_model(R, physics=TENSIONED)
    index = ModelIndex.from_model(model, R, None)
    consts = tensioned_consts(model, index, R)
    k, t0 = index.section_stiffness, TENSIONED.pretension
    assert consts.preload == pytest.approx(t0, rel=1e-12)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(100):
        theta, tau = rng.uniform(-0.8, 0.8, 14), rng.normal(0.0, 2.0, 14)
        rest = balanced_rest(model, index, R, theta, tau)
        expected = oracle_balance(theta, tau, R, k, t0)
        worst = max(worst, float(np.abs(rest - expected).max()))
        # the tensions of these rest lengths hold the load: sum_c T_c dL_c/dtheta_j = -tau_j
        tension = k[:, None] * (K.cable_lengths(theta, R) - rest)
        moment = np.einsum("nc,ncj->nj", tension, fd_jacobian(theta, R)).reshape(-1)
        np.testing.assert_allclose(moment, -tau, rtol=0, atol=1e-6)
    print(f"\nbalance kernel vs numpy oracle: {worst:.1e} m")
    assert worst < 1e-10


def test_kernel_counts_and_stops_at_the_limits():
    """Rate limit and travel stop the racks where they must and count once per command."""
    model = build_model(R1, physics=TENSIONED)
    index = ModelIndex.from_model(model, R1, None)
    c = tensioned_consts(model, index, R1, motor_speed=10.0, motor_torque=1e-3,
                         control_period=0.02)
    per_rad = float(K.motor_to_cable(1.0, R1))
    assert c.max_step == pytest.approx(10.0 * per_rad * 0.02)
    theta, tau = np.array([0.6, 0.0]), np.array([40.0, 0.0])
    rest, rack, counts = np.empty(4), np.zeros(2), np.zeros(5, dtype=np.int64)
    DK.tensioned_chain(theta, tau, c, rack.copy(), True, True, rest, rack, counts)
    assert abs(rack[0]) == pytest.approx(c.max_step) and counts[0] == 1  # speed
    assert counts[2] == 1  # torque: 1 mN m cannot hold 40 N m
    free = np.zeros(2)
    counts[:] = 0
    DK.tensioned_chain(theta, np.array([400.0, 0.0]), c, free.copy(), False, True, rest, free,
                       counts)
    assert abs(free[0]) == pytest.approx(c.travel[0]) and counts[1] == 1  # travel
    assert counts[3] == 1  # 400 N m: the released cable would push


# ------------------------------------------------------------------------- stiffness
def _one_section(physics=TENSIONED, **kw):
    sim = CDSLMSim(R1, water=None, physics=physics, **kw)
    sim.model.opt.gravity[:] = 0.0
    return sim


def _hold(sim, theta, torque, periods=320):
    """Joint deflection (rad) and tensions after holding ``theta`` under an external
    ``torque`` (2,) N m for ``periods`` control periods (1.6 s at 5 ms)."""
    theta = np.asarray(theta, dtype=np.float64)
    sim.reset(R1.total_length, theta)
    sim.data.qfrc_applied[sim.index.joint_dof] = torque
    sim.step(periods)
    assert np.abs(sim.data.qvel).max() < 1e-6  # settled
    return sim.joint_angles() - theta, sim.cable_tensions()[0]


def test_straight_joint_stiffness_and_preload_torque_are_the_closed_forms():
    """K_theta = 2 k r^2 - T0 h; both tensions positive up to tau_p = T0 (2r - T0 h/(k r)),
    one cable slack beyond it."""
    sim = _one_section()
    k, t0 = float(sim.index.section_stiffness[0]), TENSIONED.pretension
    stiff, tau_p = stiffness_at_zero(k, t0, R1), preload_torque(k, t0, R1)
    assert stiff == pytest.approx(energy_hessian(sim.data.ctrl[sim.index.cable_actuators[0]],
                                                 [0, 0], k, R1)[0, 0], rel=1e-5)
    figures = []
    for frac in (0.1, 0.5, 0.9):
        tau = frac * tau_p
        dq, tension = _hold(sim, [0.0, 0.0], [tau, 0.0])
        figures.append((tau, dq[0], tau / stiff, tension.min()))
        # small angles: linear; at 0.9 tau_p (0.19 rad) the geometry adds < 1 %
        assert dq[0] == pytest.approx(tau / stiff, rel=0.002 if frac < 0.2 else 0.01)
        assert tension.min() > 0.0
    _, tension = _hold(sim, [0.0, 0.0], [1.2 * tau_p, 0.0])
    assert tension.min() == 0.0  # a cable went slack
    print(f"\ntensioned, k = {k:.0f} N/m, T0 = {t0:.0f} N: K_theta {stiff:.2f} N m/rad, "
          f"tau_p {tau_p:.2f} N m;" + "".join(
              f"\n  tau {t:6.2f} N m: {m * 1e3:8.3f} mrad (closed {c * 1e3:8.3f}), "
              f"lowest tension {low:6.1f} N" for t, m, c, low in figures))


@pytest.mark.parametrize("theta", [(0.5, 0.0), (0.4, 0.3), (-0.6, 0.45)])
def test_bent_joint_deflects_as_its_two_by_two_stiffness_predicts(theta):
    sim = _one_section()
    k = float(sim.index.section_stiffness[0])
    sim.reset(R1.total_length, np.array(theta))
    hess = energy_hessian(sim.data.ctrl[sim.index.cable_actuators[0]], theta, k, R1)
    tau = np.array([0.3, -0.2])  # a few mrad: the linear range
    dq, tension = _hold(sim, theta, tau)
    expected = np.linalg.solve(hess, tau)
    assert tension.min() > 0.0
    np.testing.assert_allclose(dq, expected, rtol=0, atol=0.01 * np.abs(expected).max())
    # the axes are coupled: a torque about one moves both
    assert abs(hess[0, 1]) > 0.01 * hess[0, 0] or theta[1] == 0.0


def test_no_backlash_band():
    """The same +-0.2 N m disturbance at theta = 0.8 rad walks the untensioned pair's joint
    across its backlash (tens to hundreds of mrad) and moves the tensioned one by what its
    stiffness predicts."""
    theta = [0.8, 0.0]
    taus = (-0.2, 0.0, 0.2)
    pair = _one_section(RobotPhysics(), chain="universal")
    untensioned = [_hold(pair, theta, [t, 0.0])[0][0] for t in taus]
    sim = _one_section()
    sim.reset(R1.total_length, np.array(theta))
    hess = energy_hessian(sim.data.ctrl[sim.index.cable_actuators[0]], theta,
                          float(sim.index.section_stiffness[0]), R1)
    tensioned = [_hold(sim, theta, [t, 0.0])[0][0] for t in taus]
    print(f"\nbacklash band at 0.8 rad, tau -0.2/0/+0.2 N m: untensioned "
          f"{np.round(np.array(untensioned) * 1e3, 2)} mrad, tensioned "
          f"{np.round(np.array(tensioned) * 1e3, 3)} mrad")
    assert max(untensioned) - min(untensioned) > 0.05
    assert abs(tensioned[1]) < 1e-9
    predicted = np.linalg.solve(hess, [0.2, 0.0])[0]
    assert tensioned[2] == pytest.approx(predicted, rel=0.01)
    assert tensioned[0] == pytest.approx(-predicted, rel=0.01)


# ------------------------------------------------------------------- feed-forward, sim
def test_feedforward_holds_the_arm_against_weight_and_buoyancy():
    """With the load feed-forward every joint of the loaded arm settles at its command
    (the balance is exact); without it the springs give by the load over the stiffness."""
    theta = np.random.default_rng(3).uniform(-0.4, 0.4, 14)
    errs = {}
    for ff in (True, False):
        sim = CDSLMSim(R, physics=dataclasses.replace(TENSIONED, feedforward=ff))
        sim.reset(R.total_length, theta)
        sim.step(100)
        errs[ff] = float(np.abs(sim.joint_angles() - theta).max())
        assert sim.drive_limits() == dict.fromkeys(DK.LIMIT_NAMES, 0)
    print(f"\nsettled joint error with feed-forward {errs[True]:.1e} rad, without "
          f"{errs[False] * 1e3:.1f} mrad")
    assert errs[True] < 1e-6 and errs[False] > 1e-3


def test_tensions_out_and_commands():
    sim = CDSLMSim(R, physics=TENSIONED)
    sim.reset(0.8, np.r_[np.zeros(6), np.full(8, 0.3)])
    sim.step(5)
    tension = sim.cable_tensions()
    assert tension.shape == (7, 4)
    np.testing.assert_array_equal(tension, sim.cables().tension)
    out = np.empty((7, 4))
    assert sim.cable_tensions(out=out) is out
    # the fast path writes what the checked one writes (both from the same rack state)
    theta = np.r_[np.zeros(6), np.random.default_rng(4).uniform(-0.5, 0.5, 8)]
    state = sim.save_state()
    sim.set_joint_targets(theta, 0.8)
    expected = sim.data.ctrl.copy()
    sim.restore(state)
    sim.command_checked(theta, 0.8)
    np.testing.assert_array_equal(sim.data.ctrl, expected)
    # motors: Eq. 1 about each section's straight rest length
    motors = np.random.default_rng(5).uniform(-100.0, 100.0, 14)
    ctrl = motors_to_ctrl(sim.model, motors, 0.8, index=sim.index)
    rest = ctrl[sim.index.cable_actuators]
    dl = K.motor_to_cable(motors, R).reshape(7, 2)
    np.testing.assert_allclose(rest[:, :2], sim.index.section_rest_straight[:, None] - dl,
                               atol=1e-15)
    np.testing.assert_allclose(rest[:, 2:], sim.index.section_rest_straight[:, None] + dl,
                               atol=1e-15)
    sim.set_motors(motors, 0.8)
    np.testing.assert_allclose(sim.rack_displacements(), dl.reshape(-1), atol=1e-15)
    # joints_to_ctrl: the balance without load
    np.testing.assert_allclose(joints_to_ctrl(sim.model, theta, 0.8, index=sim.index)
                               [sim.index.cable_actuators],
                               balanced_rest(sim.model, sim.index, R, theta), atol=0)
    with pytest.raises(ValueError, match="tensioned"):
        CDSLMSim(R).rack_displacements()


def test_motor_limits_are_counted_not_silent():
    per_rad = float(K.motor_to_cable(1.0, R))
    physics = dataclasses.replace(TENSIONED, motor_speed=200.0)
    sim = CDSLMSim(R, physics=physics)
    sim.reset(R.total_length)
    theta, start = np.full(14, 0.5), sim.rack_displacements()
    sim.command_checked(theta, R.total_length)
    step = 200.0 * per_rad * sim.control_period
    assert np.abs(sim.rack_displacements() - start).max() == pytest.approx(step)
    assert sim.drive_limits()["speed"] == 1
    for _ in range(60):  # 1.2 s: the racks get there (8 mm at 0.43 mm per period)
        sim.command_checked(theta, R.total_length)
        sim.step()
    before = sim.drive_limits()["speed"]
    sim.command_checked(theta, R.total_length)
    assert sim.drive_limits()["speed"] == before
    # combined bends beyond ~45/45 deg: one motor per pair cannot keep both cables taut
    sim = CDSLMSim(R, physics=TENSIONED)
    sim.reset(R.total_length)
    sim.command_checked(np.full(14, 0.95), R.total_length)
    assert sim.drive_limits()["slack"] == 1
    sim.reset(R.total_length)
    assert sim.drive_limits()["slack"] == 0
    # the rack travel covers the joint limit about one axis, with the feed-forward
    travel = rack_travel(R, TENSIONED)
    for sign in (1.0, -1.0):
        sim.set_joint_targets(np.tile([sign * LIM, 0.0], 7), R.total_length)
        assert np.all(np.abs(sim.rack_displacements()).reshape(7, 2)[:, 0] < travel)


def test_physics_options_are_validated():
    for field, value in (("spring_stiffness", 0.0), ("cable_diameter", -1e-3),
                         ("cable_modulus", 0.0), ("sheath_length", -0.1),
                         ("motor_speed", 0.0), ("motor_torque", -1.0)):
        with pytest.raises(ValueError, match=f"RobotPhysics.{field}"):
            RobotPhysics(drive="tensioned", **{field: value})
    with pytest.raises(TypeError, match="RobotPhysics.feedforward"):
        RobotPhysics(feedforward=1)
    with pytest.raises(ValueError, match="RobotPhysics.drive"):
        RobotPhysics(drive="taut")
    assert RobotPhysics().pretension == 50.0 and TENSIONED.pretension == 300.0
    k = TENSIONED.section_stiffness(R)
    assert k[0] == pytest.approx(56.8e3, rel=1e-3) and k[-1] == pytest.approx(49.2e3, rel=1e-3)
    with pytest.raises(ValueError, match="control_substeps"):
        CDSLMSim(R1, control_substeps=0)
    with pytest.raises(ValueError, match="period"):
        substeps_for(0.0101)


# ---------------------------------------------------------------------- control period
def test_control_period_parameter_reaches_the_same_steady_state():
    """The same ramp of commands (0 to theta in 1.6 s), sent every 20 ms and every 160 ms
    (the paper's period), then held: both settle at the command (the arm's slowest mode
    in water takes seconds to die out with the soft drive)."""
    assert substeps_for(PAPER_CONTROL_PERIOD) == 40
    target = np.random.default_rng(6).uniform(-0.5, 0.5, 14)
    final = {}
    for substeps in (5, 40):
        sim = CDSLMSim(R, physics=TENSIONED, control_substeps=substeps)
        assert sim.control_period == pytest.approx(substeps * 0.004)
        sim.reset(R.total_length)
        ramp = round(1.6 / sim.control_period)
        for i in range(ramp + round(6.4 / sim.control_period)):
            sim.command_checked(target * min(1.0, (i + 1) / ramp), R.total_length)
            sim.step()
        final[substeps] = sim.joint_angles()
    print(f"\nafter the ramp and 6.4 s: |20 ms - 160 ms| "
          f"{np.abs(final[5] - final[40]).max():.1e} rad, |160 ms - command| "
          f"{np.abs(final[40] - target).max():.1e} rad")
    np.testing.assert_allclose(final[5], final[40], rtol=0, atol=1e-4)
    np.testing.assert_allclose(final[40], target, rtol=0, atol=1e-4)


# ---------------------------------------------------------------- geometry, stability
def test_tensioned_model_keeps_the_geometry():
    """Sites equal the D-H key points and tendon lengths the exact lengths (Eq. 2-4 for one
    rotation); the home keyframe commands each section's straight rest length."""
    model = build_model(R, physics=TENSIONED)
    index = ModelIndex.from_model(model, R, Scene())
    rng = np.random.default_rng(8)
    data = mujoco.MjData(model)
    for _ in range(20):
        theta, feed = rng.uniform(-LIM, LIM, 14), rng.uniform(0.0, R.total_length)
        data.qpos[index.feed_qpos], data.qpos[index.joint_qpos] = feed, theta
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(data.site_xpos[index.key_sites],
                                   K.key_points(theta, R, feed=feed), atol=1e-9)
        np.testing.assert_allclose(data.ten_length[index.cable_tendons],
                                   K.cable_lengths(theta, R), atol=1e-9)
    theta = np.zeros(14)
    theta[6] = 0.5
    data.qpos[index.joint_qpos] = theta
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.ten_length[index.cable_tendons[3, 0]],
                               R.disc_spacing + K.cable_length_change(-0.5, R), atol=1e-9)
    home = model.key("home").ctrl[index.cable_actuators]
    np.testing.assert_array_equal(home, np.repeat(index.section_rest_straight[:, None], 4, 1))
    np.testing.assert_allclose(index.section_stiffness, TENSIONED.section_stiffness(R))


def test_random_commands_raise_no_mujoco_warning():
    """Menagerie's model test: pseudorandom commands, in water with a current, at both
    control periods; no MuJoCo warning, every state finite, no tension above the limit."""
    for substeps in (5, 40):
        sim = CDSLMSim(R, water=WaterOptions(current=(0.3, -0.2, 0.1)), physics=TENSIONED,
                       control_substeps=substeps)
        rng = np.random.default_rng(9)
        sim.reset(0.0)
        for i in range(4000 // substeps):
            if i % max(1, 40 // substeps) == 0:
                feed = rng.uniform(0.0, R.total_length)
                theta = rng.uniform(-0.75, 0.75, 14) * np.repeat(sim.free_sections(feed), 2)
            sim.command_checked(theta, feed)
            sim.step()
        assert all(w.number == 0 for w in sim.data.warning)
        assert np.all(np.isfinite(sim.data.qpos)) and np.all(np.isfinite(sim.data.qvel))
        assert sim.cable_tensions().max() <= TENSIONED.max_tension + 1e-9
        assert sim.drive_limits()["travel"] == 0
