"""Tests of the MuJoCo model (cdslm_gym.sim): geometry against the D-H kinematics, cables
against Eq. 2-4, the drive, steady state, water, stability, divergence, scenes, contacts."""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdslm_gym.core import kinematics as K
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.sim import (
    Box,
    CDSLMSim,
    Cylinder,
    ModelIndex,
    PipeSection,
    PlateWithHole,
    RobotPhysics,
    Scene,
    SimulationDiverged,
    SolverOptions,
    Sphere,
    WaterOptions,
    add_path,
    build_mjcf,
    build_model,
    build_robot_spec,
    buoyancy_gravcomp,
    joints_to_ctrl,
    motor_cables,
    motors_to_ctrl,
    obstacle_from_dict,
)
from cdslm_gym.sim.drive import universal_joint_to_motor
from cdslm_gym.sim.model import apply_water, guide_front
from cdslm_gym.sim.options import GRAVITY

R = RobotConfig()
LIM = R.joint_limit
H = R.disc_spacing


@functools.cache
def _model(n: int) -> tuple[mujoco.MjModel, ModelIndex]:
    robot = RobotConfig(n_sections=n)
    model = build_model(robot)
    return model, ModelIndex.from_model(model, robot, Scene())


def _pose(model, index, theta, feed):
    data = mujoco.MjData(model)
    data.qpos[index.feed_qpos] = feed
    data.qpos[index.joint_qpos] = theta
    mujoco.mj_forward(model, data)
    return data


# ------------------------------------------------------------------------------- naming
@pytest.mark.parametrize("n", [1, 3, 7])
def test_every_element_is_named(n):
    model, _ = _model(n)
    kinds = {
        mujoco.mjtObj.mjOBJ_BODY: model.nbody, mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
        mujoco.mjtObj.mjOBJ_GEOM: model.ngeom, mujoco.mjtObj.mjOBJ_SITE: model.nsite,
        mujoco.mjtObj.mjOBJ_TENDON: model.ntendon, mujoco.mjtObj.mjOBJ_ACTUATOR: model.nu,
        mujoco.mjtObj.mjOBJ_CAMERA: model.ncam, mujoco.mjtObj.mjOBJ_LIGHT: model.nlight,
        mujoco.mjtObj.mjOBJ_SENSOR: model.nsensor, mujoco.mjtObj.mjOBJ_TUPLE: model.ntuple,
        mujoco.mjtObj.mjOBJ_KEY: model.nkey,
    }
    for obj, count in kinds.items():
        for i in range(1 if obj == mujoco.mjtObj.mjOBJ_BODY else 0, count):
            assert mujoco.mj_id2name(model, obj, i), f"unnamed {obj.name} {i}"
    names = {
        mujoco.mjtObj.mjOBJ_JOINT: ["feed"] + [f"joint_{i}" for i in range(1, 2 * n + 1)],
        mujoco.mjtObj.mjOBJ_BODY: ["carriage", "guide"] + [f"link_{k}" for k in range(1, n + 1)],
        mujoco.mjtObj.mjOBJ_SITE: [f"K{j}" for j in range(1, n + 2)],
        mujoco.mjtObj.mjOBJ_TENDON: [f"cable_{k}_{c}" for k in range(1, n + 1) for c in range(4)],
        mujoco.mjtObj.mjOBJ_ACTUATOR: ["feed"] + [f"cable_{k}_{c}" for k in range(1, n + 1)
                                                  for c in range(4)],
        mujoco.mjtObj.mjOBJ_TUPLE: [f"motor_{i}" for i in range(1, 2 * n + 1)],
        mujoco.mjtObj.mjOBJ_CAMERA: ["side", "top", "overview", "tip"],
        mujoco.mjtObj.mjOBJ_KEY: ["home"],
    }
    for obj, wanted in names.items():
        for name in wanted:
            assert mujoco.mj_name2id(model, obj, name) >= 0, f"no {obj.name} {name}"
    # the tip camera rides on the last link
    assert model.cam_bodyid[model.camera("tip").id] == model.body(f"link_{n}").id
    # qpos: the feed slide first, then theta_1..theta_2n in Table 1's order
    _, index = _model(n)
    assert index.feed_qpos == 0
    np.testing.assert_array_equal(index.joint_qpos, np.arange(1, 2 * n + 1))


def test_radians_keyframe_and_mjcf_round_trip():
    model, index = _model(7)
    np.testing.assert_allclose(model.jnt_range[model.joint("joint_1").id], [-LIM, LIM])
    np.testing.assert_allclose(model.jnt_range[model.joint("feed").id], [0.0, R.total_length])
    home = model.key("home")
    np.testing.assert_array_equal(home.qpos, np.zeros(model.nq))
    xml = build_mjcf(R)
    assert 'angle="radian"' in xml
    again = mujoco.MjModel.from_xml_string(xml)
    assert (again.nq, again.nu, again.ntendon, again.ntuple) == (model.nq, model.nu,
                                                                  model.ntendon, model.ntuple)
    theta = np.linspace(-0.9, 0.9, 14)
    d1 = _pose(model, index, theta, 0.4)
    d2 = _pose(again, ModelIndex.from_model(again, R, Scene()), theta, 0.4)
    np.testing.assert_allclose(d2.site_xpos, d1.site_xpos, atol=1e-12)
    np.testing.assert_allclose(d1.sensor("tip_pos").data, K.key_points(theta, R, feed=0.4)[-1],
                               atol=1e-12)
    np.testing.assert_allclose(d2.ten_length, d1.ten_length, atol=1e-12)


def test_robot_part_has_no_world():
    spec = build_robot_spec(R)
    model = spec.compile()
    assert model.nlight == 0 and model.ncam == 1  # only the tip camera, on the arm
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor") < 0


# ------------------------------------------------------------------------- kinematics
@settings(max_examples=60, deadline=None)
@given(n=st.sampled_from([1, 2, 7]), seed=st.integers(0, 2**32 - 1),
       feed_fraction=st.floats(0.0, 1.0))
def test_key_sites_equal_dh_key_points(n, seed, feed_fraction):
    model, index = _model(n)
    robot = RobotConfig(n_sections=n)
    theta = np.random.default_rng(seed).uniform(-LIM, LIM, robot.n_joints)
    feed = feed_fraction * robot.total_length
    data = _pose(model, index, theta, feed)
    np.testing.assert_allclose(data.site_xpos[index.key_sites],
                               K.key_points(theta, robot, feed=feed), rtol=0, atol=1e-9)
    # and the link frames are the D-H frames of the key points
    frames = K.link_frames(theta, robot, feed=feed)
    for k in range(1, n + 1):
        np.testing.assert_allclose(data.xmat[model.body(f"link_{k}").id].reshape(3, 3),
                                   frames[k, :3, :3], atol=1e-9)


@pytest.mark.parametrize("deg", [-55.0, -30.0, -10.0, 10.0, 30.0, 55.0])
@pytest.mark.parametrize("which", [0, 1])
def test_single_rotation_cables_follow_eq_2_to_4(deg, which):
    model, index = _model(7)
    th = math.radians(deg)
    theta = np.zeros(14)
    theta[6 + which] = th  # section 4 alone
    data = _pose(model, index, theta, 0.7)
    lengths = data.ten_length[index.cable_tendons[3]]
    inner, outer = (0, 2) if which == 0 else (1, 3)
    on_axis = (1, 3) if which == 0 else (0, 2)
    # cable on +y/+z shortens for a positive angle: Eq. 2-4 with -theta
    np.testing.assert_allclose(lengths[inner], H + K.cable_length_change(-th, R), atol=1e-9)
    np.testing.assert_allclose(lengths[outer], H + K.cable_length_change(th, R), atol=1e-9)
    np.testing.assert_allclose(lengths[list(on_axis)], H * math.cos(th / 2), atol=1e-9)
    # the other sections' cables are straight: cable-sheath, each depends on its own joint
    others = np.delete(data.ten_length[index.cable_tendons], 3, axis=0)
    np.testing.assert_allclose(others, H, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), feed_fraction=st.floats(0.0, 1.0))
def test_tendon_lengths_equal_hole_to_hole_lengths(seed, feed_fraction):
    model, index = _model(7)
    theta = np.random.default_rng(seed).uniform(-LIM, LIM, 14)
    data = _pose(model, index, theta, feed_fraction * R.total_length)
    np.testing.assert_allclose(data.ten_length[index.cable_tendons], K.cable_lengths(theta, R),
                               rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------- drive
def test_pair_drive_controls_are_eq_1_and_eq_5():
    model, index = _model(7)
    rng = np.random.default_rng(3)
    motors = rng.uniform(-200.0, 200.0, 14)
    ctrl = motors_to_ctrl(model, motors, 0.3, index=index)
    rest = ctrl[index.cable_actuators]
    p = RobotPhysics().pretension_offset
    dl = K.motor_to_cable(motors, R)  # Eq. 1
    for i in range(1, 15):
        k, pulled, released = motor_cables(i)
        assert rest[k - 1, pulled] == pytest.approx(H - p - dl[i - 1], abs=1e-15)
        assert rest[k - 1, released] == pytest.approx(H - p + dl[i - 1], abs=1e-15)
    assert ctrl[index.feed_actuator] == 0.3
    # joints_to_ctrl goes through kinematics.joint_to_motor
    theta = rng.uniform(-LIM, LIM, 14)
    np.testing.assert_array_equal(joints_to_ctrl(model, theta, 0.3, index=index),
                                  motors_to_ctrl(model, K.joint_to_motor(theta, R), 0.3,
                                                 index=index))


def test_drive_rejects_bad_commands():
    model, index = _model(7)
    lim = index.motor_limit
    with pytest.raises(ValueError, match=r"motor_angles\[3\] \(motor_4\)"):
        motors_to_ctrl(model, np.r_[np.zeros(3), 1.01 * lim, np.zeros(10)], 0.0, index=index)
    with pytest.raises(ValueError, match="finite"):
        motors_to_ctrl(model, np.r_[np.nan, np.zeros(13)], 0.0, index=index)
    with pytest.raises(ValueError, match="shape"):
        motors_to_ctrl(model, np.zeros(12), 0.0, index=index)
    with pytest.raises(ValueError, match="feed"):
        motors_to_ctrl(model, np.zeros(14), 1.2, index=index)
    with pytest.raises(ValueError, match=r"joint_angles\[5\]"):
        joints_to_ctrl(model, np.r_[np.zeros(5), 1.1, np.zeros(8)], 0.0, index=index)
    with pytest.raises(ValueError, match="chain"):
        joints_to_ctrl(model, np.zeros(14), 0.0, index=index, chain="nope")


@pytest.mark.parametrize("drive, chain", [("pair", "universal"), ("pair", "paper"),
                                           ("ideal", "universal")])
def test_command_checked_writes_what_set_joint_targets_writes(drive, chain):
    """The env's unchecked per-step path (one linear map for the pair drive) and the
    checked public one give the same controls."""
    sim = CDSLMSim(R, physics=RobotPhysics(drive=drive), chain=chain)
    rng = np.random.default_rng(2)
    for _ in range(10):
        theta = rng.uniform(-LIM, LIM, 14)
        theta[:8] = 0.0  # sections 1-4 are in the guide at this feed
        sim.set_joint_targets(theta, 0.4)
        expected = sim.data.ctrl.copy()
        sim.data.ctrl[:] = 0.0
        sim.command_checked(theta, 0.4)
        np.testing.assert_allclose(sim.data.ctrl, expected, rtol=0, atol=1e-15)


@functools.cache
def _pair_sim() -> CDSLMSim:
    return CDSLMSim(R, physics=RobotPhysics(drive="pair"), chain="universal")


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([0.0, -0.0, 1e-12, -1e-12]) | st.floats(-LIM, LIM),
                min_size=14, max_size=14),
       st.floats(0.0, R.total_length))
def test_pair_controls_kernel_is_the_matrix_form_to_the_bit(theta, feed):
    """The pair drive's per-step controls (one kernel: each cable's one motor gain) are
    ``motor_gain @ motors + rest`` of the motor angles to the last bit, signed zeros
    included: a row of ``motor_gain`` holds one nonzero entry, so the order of the matrix
    product's sum cannot change it."""
    from cdslm_gym.sim import drive_kernels

    sim = _pair_sim()
    idx = sim.index
    theta = np.array(theta)
    sim.data.ctrl[:] = 7.0
    sim.command_checked(theta, feed)
    motors = np.empty(14)
    drive_kernels.universal_motor(theta, R.disc_spacing, R.cable_radius,
                                  2.0 * R.reduction / R.gear_diameter, motors)
    expected = np.full(sim.model.nu, 7.0)
    expected[idx.feed_actuator] = feed
    expected[np.asarray(idx.cable_actuators).ravel()] = idx.motor_gain @ motors + \
        idx.rest_straight
    np.testing.assert_array_equal(sim.data.ctrl.view(np.int64), expected.view(np.int64))


def test_pair_controls_refuse_a_gain_row_of_two_motors():
    """The kernel's one-motor-per-cable reading of ``motor_gain`` is checked."""
    from dataclasses import replace as _replace

    from cdslm_gym.sim.simulator import _universal_controls_args

    idx = _pair_sim().index
    gain = idx.motor_gain.copy()
    gain[3, (np.flatnonzero(gain[3])[0] + 1) % gain.shape[1]] = 1e-4
    with pytest.raises(ValueError, match="one nonzero entry per cable row"):
        _universal_controls_args(_replace(idx, motor_gain=gain), R)


def test_build_model_keeps_recent_models_and_hands_out_copies():
    """The same inputs twice: an equal model (compiled once), each caller its own copy;
    other inputs: another model."""
    scene = Scene(obstacles=(Sphere(center=(0.3, 0.2, 0.0), radius=0.05),))
    a = build_model(R, scene, water=None)
    b = build_model(R, scene, water=None)
    assert a is not b and a.ngeom == b.ngeom
    np.testing.assert_array_equal(a.geom_size, b.geom_size)
    b.geom_size[-1, 0] = 0.5  # a caller's edit stays with its copy
    assert build_model(R, scene, water=None).geom_size[-1, 0] == a.geom_size[-1, 0]
    wet = build_model(R, scene)
    assert wet.opt.density > 0.0 and a.opt.density == 0.0


def test_build_spec_from_a_kept_robot_spec_is_the_fresh_build():
    """build_spec keeps recent robot specs and copies them: the same MJCF as the robot built
    afresh plus the scene, for two scenes on one arm and for another arm; editing a spec
    it returned leaves the next one alone."""
    from cdslm_gym.sim.model import add_scene, build_robot_spec, build_spec

    scenes = (Scene(obstacles=(Sphere(center=(0.3, 0.2, 0.0), radius=0.05),)), Scene())
    for robot in (R, RobotConfig(n_sections=3)):
        for scene in scenes:
            got = build_spec(robot, scene, water=None)
            want = build_robot_spec(robot, water=None)
            add_scene(want, scene, robot)
            want.add_key(name="home", qpos=[0.0] * (1 + robot.n_joints),
                         ctrl=[0.0] + [robot.disc_spacing - RobotPhysics().pretension_offset]
                         * (4 * robot.n_sections))
            got.compile()
            want.compile()
            assert got.to_xml() == want.to_xml()
    edited = build_spec(R, scenes[1], water=None)
    edited.worldbody.add_geom(name="edit", size=[0.01, 0, 0])
    assert build_spec(R, scenes[1], water=None).geom("edit") is None


def test_universal_chain_equals_paper_chain_for_single_rotations_and_fits_the_geometry():
    theta = np.zeros(14)
    theta[0::2] = np.linspace(-1.0, 1.0, 7)
    np.testing.assert_allclose(universal_joint_to_motor(theta, R), K.joint_to_motor(theta, R),
                               atol=1e-9)
    # combined rotations: the pulling cable is exactly as long as the hole-to-hole geometry
    rng = np.random.default_rng(0)
    theta = rng.uniform(-LIM, LIM, 14)
    delta = K.motor_to_cable(universal_joint_to_motor(theta, R), R)
    lengths = K.cable_lengths(theta, R)
    inner = np.where(theta[0::2] >= 0, lengths[:, 0], lengths[:, 2])
    np.testing.assert_allclose(np.abs(delta[0::2]), H - inner, atol=1e-12)


def test_ideal_drive_rest_lengths_stay_in_the_actuator_range():
    robot = R
    model = build_model(robot, physics=RobotPhysics(drive="ideal"))
    index = ModelIndex.from_model(model, robot, None)
    grid = np.linspace(-LIM, LIM, 41)
    t1, t2 = np.meshgrid(grid, grid)
    theta = np.zeros((t1.size, 14))
    theta[:, 0], theta[:, 1] = t1.ravel(), t2.ravel()
    rest = K.cable_lengths(theta, robot)[:, 0] - index.pretension_offset
    assert rest.min() >= index.cable_ctrl_low[0].min()
    assert rest.max() <= index.cable_ctrl_high[0].max()


def _settle(sim, theta, *, ramp=100, hold=150):
    """Ramp the command from straight to ``theta`` over ``ramp`` periods, hold, return error."""
    feed = sim.robot.total_length
    sim.reset(feed=feed)
    for i in range(ramp):
        sim.set_joint_targets(theta * (i + 1) / ramp, feed)
        sim.step()
    sim.step(hold)
    return sim.joint_angles() - theta


@pytest.mark.parametrize("water", [WaterOptions(), None], ids=["water", "air"])
def test_ideal_drive_reaches_commanded_angles(water):
    """Motor commands from the inverse chain (joint_to_motor, through motors_to_ctrl with the
    ideal drive) bring the joints to the commanded angles: the steady-state error is the
    sag of the stiff antagonistic cables under the arm's weight (less in water)."""
    sim = CDSLMSim(water=water, physics=RobotPhysics(drive="ideal"))
    rng = np.random.default_rng(1)
    errors = []
    for _ in range(3):
        theta = rng.uniform(-0.5 * LIM, 0.5 * LIM, 14)
        feed = R.total_length
        sim.reset(feed=feed)
        for i in range(100):
            sim.set_motors(K.joint_to_motor(theta * (i + 1) / 100, R), feed)
            sim.step()
        sim.step(150)
        errors.append(np.abs(sim.joint_angles() - theta).max())
    worst = max(errors)
    print(f"\nideal drive, {'water' if water else 'air'}: steady-state joint error "
          f"max {worst * 1e3:.2f} mrad")
    assert worst < (4e-3 if water else 7e-3)  # measured 2.9 mrad in water, 5.2 in air


def test_ideal_drive_without_load_is_exact():
    sim = CDSLMSim(physics=RobotPhysics(drive="ideal"))
    sim.model.opt.gravity[:] = 0.0
    theta = np.random.default_rng(2).uniform(-0.5 * LIM, 0.5 * LIM, 14)
    assert np.abs(_settle(sim, theta)).max() < 1e-3  # measured 0.3 mrad


def test_pair_drive_one_joint_against_gravity_and_into_its_backlash():
    """The paper's pair drive sets the pulling cable exactly (pair_drive) and pays the other
    out by as much (Eq. 5), which leaves it slack by about pair_slack. Bent up, the weight
    loads the pulling cable and the joint holds its angle; bent down, the weight pushes the
    joint on until the slack cable catches, at the angle Eq. 2-4 predict."""
    sim = CDSLMSim()
    p = RobotPhysics().pretension_offset
    theta_cmd = math.radians(30.0)
    for sign in (1.0, -1.0):
        theta = np.zeros(14)
        theta[1] = sign * theta_cmd  # section 1 bends about the horizontal axis
        err = _settle(sim, theta)
        tension = sim.cables().tension[0]
        if sign > 0:
            assert abs(err[1]) < 3e-3  # measured 0.9 mrad
            assert tension[1] > tension[3]  # the pulling (upper) cable carries the weight
        else:
            # the outer cable (cable 1, above) catches where its length (Eq. 2-4) reaches its
            # rest length plus the stretch of the tension it then carries
            stiffness = RobotPhysics().cable_stiffness
            catch = float(K.cable_length_change_inverse(
                K.pair_drive(theta_cmd, R) - p + tension[1] / stiffness, R))
            assert sim.joint_angles()[1] == pytest.approx(-catch, abs=1e-3)
            assert catch - theta_cmd > 0.05  # the backlash is real: more than 50 mrad here
            assert tension[1] > tension[3]
        print(f"\npair drive, water, joint 2 commanded {math.degrees(sign * theta_cmd):+.0f} deg:"
              f" error {err[1] * 1e3:+.1f} mrad")


def test_pair_drive_steady_state_figures():
    """Random targets (|theta| <= 30 deg) with the pair drive: recorded, and bounded by the
    backlash Eq. 5 and the universal joint's coupling leave (tens of mrad)."""
    rng = np.random.default_rng(1)
    worst = {}
    for label, water in (("water", WaterOptions()), ("air", None)):
        sim = CDSLMSim(water=water)
        errs = [np.abs(_settle(sim, rng.uniform(-0.5 * LIM, 0.5 * LIM, 14))).max()
                for _ in range(2)]
        worst[label] = max(errs)
    print(f"\npair drive steady-state joint error: water {worst['water'] * 1e3:.1f} mrad, "
          f"air {worst['air'] * 1e3:.1f} mrad")
    assert max(worst.values()) < 0.2


# ---------------------------------------------------------------------------- stepping
def test_ten_thousand_random_steps_in_water_with_current_stay_finite():
    sim = CDSLMSim(water=WaterOptions(current=(0.3, -0.2, 0.1)))
    rng = np.random.default_rng(7)
    n_periods = 10_000 // sim.n_substeps
    sim.reset(feed=0.0)
    for i in range(n_periods):
        if i % 10 == 0:
            feed = rng.uniform(0.0, R.total_length)
            sim.set_joint_targets(rng.uniform(-LIM, LIM, 14), feed)
        sim.step()
    d = sim.data
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    assert np.all(np.isfinite(d.qacc))
    for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
              mujoco.mjtWarning.mjWARN_BADQVEL):
        assert d.warning[w].number == 0
    assert sim.time == pytest.approx(10_000 * sim.timestep)


def test_divergence_is_detected_and_reported():
    sim = CDSLMSim()
    sim.reset(feed=0.5)
    sim.data.qvel[3] = np.nan
    with pytest.raises(SimulationDiverged) as info:
        sim.step()
    assert "BADQVEL" in info.value.reason or "non-finite" in info.value.reason
    assert not np.all(np.isfinite(sim.data.qvel))  # not silently reset
    with pytest.raises(SimulationDiverged):
        sim.step()  # stays failed until reset
    sim.reset(feed=0.5)
    sim.step()
    # a time step far beyond stability
    sim.model.opt.timestep = 0.5
    sim.set_joint_targets(np.full(14, 0.8), 1.0)
    with pytest.raises(SimulationDiverged):
        sim.step(20)


def test_trajectory_records_every_mujoco_step_and_changes_none():
    """With a trajectory list the sim takes the same MuJoCo steps one at a time (the same
    states, to the bit) and appends a copy of qpos after each."""
    plain, logged = CDSLMSim(), CDSLMSim()
    theta = np.tile([0.3, -0.2], 7)
    logged.trajectory = []
    after_first = None
    for sim in (plain, logged):
        sim.reset(feed=1.0)
        sim.set_joint_targets(theta, 1.01)
        sim.step()
        if sim is plain:
            after_first = sim.data.qpos.copy()
        sim.step(2)
    n = logged.n_substeps
    assert len(logged.trajectory) == 3 * n
    np.testing.assert_array_equal(logged.data.qpos, plain.data.qpos)
    np.testing.assert_array_equal(logged.data.qvel, plain.data.qvel)
    np.testing.assert_array_equal(logged.trajectory[n - 1], after_first)
    np.testing.assert_array_equal(logged.trajectory[-1], logged.data.qpos)
    assert logged.trajectory[-1] is not logged.data.qpos
    assert len({row.tobytes() for row in logged.trajectory}) == 3 * n  # the arm moves


def _data_arrays(d):
    return {k: np.copy(getattr(d, k)) for k in ("time", "qpos", "qvel", "qacc", "act", "ctrl",
                                               "qacc_warmstart", "xpos", "xmat", "site_xpos",
                                               "geom_xpos", "ten_length", "actuator_force",
                                               "qfrc_actuator")}


def test_restore_gives_the_data_of_the_reset_it_saved():
    """save_state right after reset, then steps (and a divergence), then restore: the data
    equal the reset's, to the bit, and the sim steps again; a state of another size is
    refused."""
    sim = CDSLMSim()
    theta = np.tile([0.2, -0.1], 7)
    sim.reset(1.0, theta)
    want = _data_arrays(sim.data)
    start = sim.save_state()
    sim.set_joint_targets(-theta, 1.05)
    sim.step(5)
    sim.data.qvel[3] = np.nan
    with pytest.raises(SimulationDiverged):
        sim.step()
    sim.restore(start)
    for k, v in _data_arrays(sim.data).items():
        np.testing.assert_array_equal(v, want[k], err_msg=k)
    sim.step()
    with pytest.raises(ValueError, match="save_state"):
        sim.restore(start[:-1])


def test_bad_commands_raise_before_mujoco():
    sim = CDSLMSim()
    with pytest.raises(ValueError, match="finite"):
        sim.set_joint_targets(np.r_[np.nan, np.zeros(13)], 0.5)
    with pytest.raises(ValueError, match="finite"):
        sim.set_motors(np.r_[np.zeros(13), np.inf], 0.5)
    with pytest.raises(ValueError, match="feed"):
        sim.set_joint_targets(np.zeros(14), -0.1)
    with pytest.raises(ValueError, match="in_guide"):
        sim.set_joint_targets(np.zeros(14), 0.5, in_guide="maybe")
    # a NaN written into data.ctrl by hand fails the step instead of passing unnoticed
    sim.reset(feed=0.5)
    sim.data.ctrl[3] = np.nan
    with pytest.raises(SimulationDiverged, match="BADCTRL"):
        sim.step()


def test_sections_in_the_guide_are_held_straight():
    sim = CDSLMSim()
    sim.reset(feed=0.2)
    free = sim.free_sections()
    # at feed f, joint K_k is at x = f - nL + (k-1)L; it is free once past x = -L
    np.testing.assert_array_equal(free, [False] * 5 + [True] * 2)
    held = sim.set_joint_targets(np.full(14, 0.3), 0.2)
    np.testing.assert_array_equal(held, ~free)
    rest = sim.data.ctrl[sim.index.cable_actuators]
    np.testing.assert_allclose(rest[:5], sim.index.rest_straight)
    assert np.all(rest[5:, 0] < sim.index.rest_straight)  # the free sections bend
    with pytest.raises(ValueError, match="section 1 is in the guide tube"):
        sim.set_joint_targets(np.full(14, 0.3), 0.2, in_guide="raise")
    with pytest.raises(ValueError, match="still in the guide"):
        sim.reset(feed=0.2, joint_angles=np.full(14, 0.3))


def test_guide_clears_a_joint_bending_at_its_exit():
    sim = CDSLMSim()
    for t1 in (-LIM, 0.0, LIM):
        for t2 in (-LIM, 0.0, LIM):
            theta = np.zeros(14)
            theta[12:] = (t1, t2)
            sim.reset(feed=0.0, joint_angles=theta)
            d, *_ = sim.index.min_distance(sim.model, sim.data, sim.index.robot_geoms,
                                           sim.index.guide_geoms, 1.0)
            assert d > 0.0
    assert guide_front(R) < -R.link_length


# ------------------------------------------------------------------------------- water
def _free_body_model(density: float, water: WaterOptions | None) -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.timestep = 1e-3
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    apply_water(spec, water)
    body = spec.worldbody.add_body(name="ball", pos=[0, 0, 0])
    body.add_freejoint(name="free")
    body.gravcomp = buoyancy_gravcomp(density, water)
    g = body.add_geom(name="ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02, 0, 0])
    g.density = density
    g.fluid_ellipsoid = 1.0
    return spec.compile()


@pytest.mark.parametrize("density", [2700.0, 7800.0, 500.0])
def test_buoyancy_gives_the_archimedes_acceleration(density):
    water = WaterOptions()
    model = _free_body_model(density, water)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    expected = -GRAVITY * (1.0 - water.density / density)  # z acceleration at rest
    assert data.qacc[2] == pytest.approx(expected, rel=1e-9)
    # drag then builds up: the speed stays below the drag-free value and approaches a
    # terminal speed
    for _ in range(2000):
        mujoco.mj_step(model, data)
    assert abs(data.qvel[2]) < abs(expected) * data.time
    assert np.sign(data.qvel[2]) == np.sign(expected)


def test_robot_bodies_carry_buoyancy_and_fluid_geoms():
    model, index = _model(7)
    for k in range(1, 8):
        assert model.body_gravcomp[model.body(f"link_{k}").id] == pytest.approx(1000 / 2700)
    assert np.all(model.geom_fluid[index.robot_geoms, 0] == 1.0)
    assert model.opt.density == 1000.0 and model.opt.viscosity == pytest.approx(1e-3)
    dry = build_model(R, water=None)
    assert np.all(dry.body_gravcomp == 0.0) and dry.opt.density == 0.0
    assert np.all(build_model(R, water=WaterOptions(buoyancy=False)).body_gravcomp == 0.0)
    assert build_model(R, water=WaterOptions(drag=False)).opt.density == 0.0
    np.testing.assert_allclose(build_model(R, water=WaterOptions(current=(0.1, 0, 0))).opt.wind,
                               [0.1, 0, 0])


def test_drag_slows_a_moving_section():
    """One section, free (slack cables, no joint damping, no gravity), spun about its joint:
    in air it keeps its speed, in water the drag slows it."""
    robot = RobotConfig(n_sections=1)
    physics = RobotPhysics(joint_damping=0.0, armature=0.0)
    speeds = {}
    for label, water in (("air", None), ("water", WaterOptions())):
        sim = CDSLMSim(robot, water=water, physics=physics)
        sim.model.opt.gravity[:] = 0.0
        sim.reset(feed=robot.total_length)
        sim.data.ctrl[sim.index.cable_actuators] = sim.index.cable_ctrl_high  # all slack
        sim.data.qvel[sim.index.joint_dof[1]] = 3.0
        sim.step(10)  # 0.2 s, turns by about 0.5 rad
        assert np.all(sim.cables().tension == 0.0)
        speeds[label] = sim.joint_velocities()[1]
    assert speeds["air"] == pytest.approx(3.0, rel=1e-3)
    assert speeds["water"] < 0.95 * speeds["air"]


def test_current_pushes_the_arm_downstream():
    tips = {}
    for current in (0.0, 0.5):
        sim = CDSLMSim(water=WaterOptions(current=(0.0, current, 0.0)))
        sim.reset(feed=R.total_length)
        sim.step(50)
        tips[current] = sim.key_points()[-1]
    assert tips[0.5][1] - tips[0.0][1] > 1e-5


def test_water_options_are_validated():
    with pytest.raises(ValueError, match="WaterOptions.density"):
        WaterOptions(density=-1.0)
    with pytest.raises(ValueError, match="drag"):
        WaterOptions(drag=False, current=(0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match="RobotPhysics.cable_stiffness"):
        RobotPhysics(cable_stiffness=0.0)
    with pytest.raises(ValueError, match="RobotPhysics.drive"):
        RobotPhysics(drive="magic")
    with pytest.raises(ValueError, match="SolverOptions.integrator"):
        SolverOptions(integrator="leapfrog")


# ------------------------------------------------------------------------------- scene
@pytest.mark.parametrize("make, field", [
    (lambda: Sphere((0.3, 0, 0), -0.1), "Sphere.radius"),
    (lambda: Box((0.3, 0, 0), (0.1, 0.0, 0.1)), r"Box.half_size\[y\]"),
    (lambda: Cylinder((0.3, 0, 0), 0.05, 0.0), "Cylinder.length"),
    (lambda: Cylinder((0.3, 0, 0), 0.05, 0.1, axis=(0, 0, 0)), "Cylinder.axis"),
    (lambda: PlateWithHole((0.3, 0, 0), 0.2, 0.2, -0.01, 0.05), "PlateWithHole.thickness"),
    (lambda: PlateWithHole((0.3, 0, 0), 0.1, 0.2, 0.01, 0.05), "PlateWithHole.width"),
    (lambda: PipeSection.straight((0, 0, 0), (0.5, 0, 0), inner_radius=0.04,
                                  wall_thickness=0.0), "PipeSection.wall_thickness"),
    (lambda: PipeSection(((0, 0, 0),), 0.04, 0.01), "PipeSection.centerline"),
    (lambda: obstacle_from_dict({"type": "sphere", "center": [0.3, 0, 0], "radius": 0}),
     "Sphere.radius"),
    (lambda: obstacle_from_dict({"type": "torus"}), "obstacle type"),
    (lambda: Scene(obstacles=(Sphere((0.3, 0, 0), 0.02, name="a"),
                              Sphere((0.5, 0, 0), 0.02, name="a"))), "used twice"),
    (lambda: Scene(floor=float("nan")), "Scene.floor"),
])
def test_bad_scene_input_names_the_field(make, field):
    with pytest.raises(ValueError, match=field):
        make()


def test_obstacles_overlapping_the_start_configuration_are_rejected():
    with pytest.raises(ValueError, match="obstacle 'rock' overlaps the arm"):
        build_model(R, Scene(obstacles=(Sphere((-0.5, 0.0, 0.02), 0.03, name="rock"),)))
    with pytest.raises(ValueError, match="Scene.floor overlaps"):
        build_model(R, Scene(floor=-0.02))  # through the guide tube
    build_model(R, Scene(floor=-0.5))  # clear


def test_composite_obstacles_build_and_leave_their_bore_free():
    pipe = PipeSection.bend((0.05, 0, 0), (1, 0, 0), (0, 1, 0), bend_radius=0.3,
                            bend_angle=math.pi / 2, inner_radius=0.05, wall_thickness=0.005,
                            before=0.1, name="pipe")
    plate = PlateWithHole((0.6, 0.4, 0.0), 0.4, 0.4, 0.01, 0.045, normal=(0, 1, 0),
                          name="wall")
    scene = Scene(obstacles=(pipe, plate, {"type": "box", "center": [0.3, -0.4, 0.0],
                                           "half_size": [0.05, 0.05, 0.05]}))
    model = build_model(R, scene)
    index = ModelIndex.from_model(model, R, scene)
    assert {"pipe", "wall", "obstacle_2"} <= set(index.world_geom_owner)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    # points along the pipe's centre line are the bore radius (less the documented reach of
    # the staves at a bend's inside) from every wall geom; the plate's hole centre too
    line = np.asarray(pipe.centerline)
    samples = [a + u * (b - a) for a, b in zip(line[:-1], line[1:], strict=True)
               for u in np.linspace(0.0, 1.0, 21)]
    assert 0.0 < pipe.bore_loss() < 1e-3
    for obs, points, radius in ((pipe, samples, 0.05 - pipe.bore_loss()),
                                (plate, [np.asarray(plate.center)], 0.045)):
        geoms = index.world_geoms[[o == obs.name for o in index.world_geom_owner]]
        dist = min(_point_geom_distance(model, data, g, p) for g in geoms for p in points)
        assert dist >= radius - 1e-9
        assert dist <= 0.05 + 1e-9


def _point_geom_distance(model, data, g, point) -> float:
    """Distance from a world point to geom g (boxes only), m."""
    assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
    local = data.geom_xmat[g].reshape(3, 3).T @ (point - data.geom_xpos[g])
    out = np.maximum(np.abs(local) - model.geom_size[g], 0.0)
    return float(np.linalg.norm(out))


def test_contacts_and_clearance():
    ball = Sphere((0.10, 0.0, 0.0), 0.02, name="ball")
    sim = CDSLMSim(scene=Scene(obstacles=(ball,)))
    sim.reset(feed=0.0)
    c = sim.clearance()
    # nearest: the end effector's flat end at x = 0 to the ball's surface
    assert c.distance == pytest.approx(0.08, abs=1e-6)
    assert c.obstacle == "ball" and c.robot_geom == "end_effector"
    np.testing.assert_allclose(c.obstacle_point, [0.08, 0, 0], atol=1e-6)
    assert sim.contacts() == []
    # feed 5 mm into the ball: the feed servo presses the tip against it
    for _ in range(25):
        sim.set_joint_targets(np.zeros(14), 0.085)
        sim.step()
    # the arm also rests on the guide tube where its weight bends it down onto the staves:
    # those contacts push it up (the robot geom is MuJoCo's geom1 there, geom2 at the ball)
    assert {ct.obstacle for ct in sim.contacts()} <= {"ball", "guide"}
    for ct in sim.contacts():
        if ct.obstacle == "guide":
            assert ct.obstacle_geom == "guide_3" and ct.normal[2] > 0.99
    contacts = [ct for ct in sim.contacts() if ct.obstacle == "ball"]
    assert contacts and {ct.link for ct in contacts} == {"link_7"}
    assert sum(ct.normal_force for ct in contacts) > 1.0
    for ct in contacts:
        assert ct.normal[0] < 0.0  # the ball pushes the arm back along -x
        assert ct.force[0] < 0.0
    assert sim.clearance().distance <= 0.0


def test_contacts_only_between_robot_and_world():
    model, _ = _model(7)
    robot = model.geom_contype == 1
    assert np.all(model.geom_conaffinity[robot] == 0)  # no self-collision
    world = ~robot
    assert np.all(model.geom_contype[world] == 0)


# ----------------------------------------------------------------------------- render
def test_add_path_draws_connectors_into_a_scene():
    model, index = _model(7)
    data = _pose(model, index, np.zeros(14), 0.0)
    scene = mujoco.MjvScene(model, maxgeom=2000)
    mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, mujoco.MjvCamera(),
                           mujoco.mjtCatBit.mjCAT_ALL, scene)
    before = scene.ngeom
    pts = np.stack([np.linspace(0, 0.5, 11), np.zeros(11), 0.1 * np.linspace(0, 1, 11)], 1)
    added = add_path(scene, pts, radius=0.003)
    assert added == 10 and scene.ngeom == before + 10
    np.testing.assert_allclose(scene.geoms[before].pos, (pts[0] + pts[1]) / 2, atol=1e-6)
    small = mujoco.MjvScene(model, maxgeom=5)
    with pytest.raises(ValueError, match="max_geom"):
        add_path(small, pts)
    with pytest.raises(ValueError, match="points"):
        add_path(scene, pts[:1])


def test_render_side_and_tip_cameras_with_path():
    sim = CDSLMSim()
    sim.reset(feed=0.3)
    try:
        img = sim.render("side", width=160, height=120,
                         path=np.array([[0.0, 0, 0], [0.3, 0, 0.1], [0.6, 0, 0.2]]))
    except mujoco.FatalError as exc:  # no OpenGL here
        pytest.skip(f"no OpenGL context: {exc}")
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8 and img.std() > 0
    assert sim.render("tip", width=64, height=48).shape == (48, 64, 3)
    with pytest.raises(ValueError, match="camera"):
        sim.render("nope")
    sim.close()
