"""The closed-loop scripted peers (cdslm_gym.envs.peers): the exact baseline when there is
no error to correct (kinematic backend), better than the open-loop baseline in the physics
on a training path."""

import gymnasium as gym
import numpy as np
import pytest

import cdslm_gym  # noqa: F401
from cdslm_gym.courses import random_smooth_path
from cdslm_gym.envs import PEERS, IntegralPeer, make_peer
from cdslm_gym.envs.baseline import YardstickPolicy

TIP = "cdslm_gym/TipFollow-v0"
#: the peers that act from what the observation offers ("mpc" plans on the simulator's
#: state and refuses the kinematic backend: tests/test_mpc.py)
OBSERVING = sorted(set(PEERS) - {"mpc"})


def rollout(env, policy, seed=0):
    obs, _ = env.reset(seed=seed)
    actions, errors, done = [], [], False
    while not done:
        a = policy.predict(obs)[0]
        obs, _, term, trunc, info = env.step(a)
        actions.append(a)
        errors.append(info["tip_error"])
        done = term or trunc
    return np.array(actions), np.array(errors)


@pytest.mark.parametrize("name", OBSERVING)
def test_peer_is_the_exact_baseline_without_error(name):
    full = gym.make(TIP, backend="kinematic", **PEERS[name].env_kwargs)
    base_actions, base_errors = rollout(full, YardstickPolicy(full))
    peer = make_peer(name, full)
    actions, errors = rollout(full, peer)
    # the tube peer's gain (0.3) turns the measured angles' last bit (1e-17 rad) into an
    # integral of 1e-18: equal to 1e-12, not to the bit
    np.testing.assert_allclose(actions, base_actions, rtol=0,
                               atol=1e-12 if name in ("tube", "tip") else 0.0)
    terminal = gym.make(TIP, backend="kinematic")
    np.testing.assert_allclose(errors, rollout(terminal, YardstickPolicy(terminal))[1],
                               rtol=0, atol=1e-12)
    if isinstance(peer, IntegralPeer):
        assert np.abs(peer.integral).max() < 1e-15  # nothing to integrate


@pytest.mark.parametrize("name", OBSERVING)
def test_peer_improves_on_the_open_loop_baseline_in_the_physics(name):
    path = random_smooth_path(np.random.default_rng(1))  # a training path (gains tuned here)
    base = gym.make(TIP, path=path)
    base_rmse = np.sqrt(np.mean(rollout(base, YardstickPolicy(base))[1] ** 2))
    env = gym.make(TIP, path=path, **PEERS[name].env_kwargs)
    rmse = np.sqrt(np.mean(rollout(env, make_peer(name, env))[1] ** 2))
    assert rmse < base_rmse
    if name == "integral":
        assert rmse < 0.7 * base_rmse  # 8.8 mm against 14.3 mm, measured


def test_peers_refuse_what_they_cannot_drive():
    with pytest.raises(ValueError, match="action_mode='full'"):
        make_peer("integral", gym.make(TIP, backend="kinematic"))
    with pytest.raises(ValueError, match="peer must be one of"):
        make_peer("derivative", gym.make(TIP, backend="kinematic", action_mode="full"))
    with pytest.raises(ValueError, match="ki"):
        IntegralPeer(gym.make(TIP, backend="kinematic", action_mode="full"), ki=-1.0)


def test_compensated_peer_adds_nothing_to_the_tensioned_drives_own_feed_forward():
    """v1's drive balances the static load itself: the compensated peer commands the
    baseline's angles (compensating again counted the load twice)."""
    import gymnasium as gym

    from cdslm_gym.envs.peers import make_peer

    env = gym.make("cdslm_gym/TipFollow-v1", action_mode="full")
    peer = make_peer("compensated", env)
    env.reset(seed=0)
    phys = env.unwrapped.physics
    ref = np.full(phys.q.shape, 0.1)
    np.testing.assert_array_equal(peer.correction(phys, 0.1, ref), np.zeros_like(ref))
    env.close()


def test_retimed_peer_is_the_baseline_at_lead_zero_and_beats_it_on_v1():
    """lead 0: the full-mode baseline's actions to the bit, and a lead per section of equal
    values those of that one lead; the default (a lead per section, tuned on training
    episodes) and the single lead of -0.075 below the open-loop baseline on training path 1
    of the -v1 physics; a lead outside [-1, 1], or not one per section, refused."""
    from cdslm_gym.envs import RetimedPeer
    from cdslm_gym.envs.peers import RETIMED_LEAD

    path = random_smooth_path(np.random.default_rng(1))
    env = gym.make("cdslm_gym/TipFollow-v1", path=path, action_mode="full")
    n = env.unwrapped.robot.n_sections
    base_actions, base_errors = rollout(env, YardstickPolicy(env))
    actions, _ = rollout(env, RetimedPeer(env, lead=0.0))
    np.testing.assert_array_equal(actions, base_actions)
    single, single_errors = rollout(env, RetimedPeer(env, lead=-0.075))
    per_section, _ = rollout(env, RetimedPeer(env, lead=[-0.075] * n))
    np.testing.assert_array_equal(per_section, single)
    peer = RetimedPeer(env)
    assert peer.lead == RETIMED_LEAD and len(RETIMED_LEAD) == n
    default, errors = rollout(env, peer)
    base = np.sqrt(np.mean(base_errors ** 2))
    assert np.sqrt(np.mean(errors ** 2)) < 0.8 * base
    assert np.sqrt(np.mean(single_errors ** 2)) < 0.8 * base
    assert not np.array_equal(default, single)  # the sections' leads differ
    for bad, match in ((1.5, "lead"), ([-0.05] * (n - 1), "one per"), ([0.0] * (n - 1) + [2.0],
                       r"lead\[6\]")):
        with pytest.raises(ValueError, match=match):
            RetimedPeer(env, lead=bad)


def test_aimed_peer_undoes_the_tilt_of_the_sections_in_the_guide_tube():
    """Training path 3 of the randomized -v1 physics: the sections in the guide tube bend
    under the drawn load (commanded straight) and tilt the arm; re-aimed from their
    measured angles, the free sections halve the integral peer's tip error (11.7 ->
    4.7 mm measured); a smoothing outside (0, 1] is refused."""
    from cdslm_gym.envs import AimedPeer

    path = random_smooth_path(np.random.default_rng(3))
    env = gym.make("cdslm_gym/TipFollow-v1", path=path, action_mode="full",
                   randomize="default")
    rmse = {}
    for name in ("integral", "aimed"):
        _, errors = rollout(env, make_peer(name, env), seed=3)
        rmse[name] = np.sqrt(np.mean(errors ** 2))
    assert rmse["aimed"] < 0.6 * rmse["integral"]
    with pytest.raises(ValueError, match="beta"):
        AimedPeer(env, beta=0.0)
    with pytest.raises(ValueError, match="beta"):
        AimedPeer(env, beta=1.5)


def tube_angles(env):
    """The measured angles (rad) of the sections in the guide tube, (2n,) with zeros
    for the free ones."""
    phys = env.unwrapped.physics
    free = np.repeat(phys.sim.free_sections(phys.feed), 2)
    return np.where(free, 0.0, phys.sim.joint_angles())


def test_the_command_and_the_simulator_agree_on_the_sections_in_the_guide_tube():
    """One rule: a "full" command holds straight exactly the sections the simulator's
    ``free_sections`` counts as in the tube, at every feed of a sweep across each
    section's exit (the joint centre within PORT_TOLERANCE of the exit is free)."""
    from cdslm_gym.sim.robot_spec import PORT_TOLERANCE

    env = gym.make("cdslm_gym/TipFollow-v1", action_mode="full")
    env.reset(seed=0)
    phys = env.unwrapped.physics
    robot = env.unwrapped.robot
    n, L = robot.n_sections, robot.link_length
    feeds = [k * L + d for k in range(n) for d in (-2 * PORT_TOLERANCE, -1.01 * PORT_TOLERANCE,
                                                   -0.99 * PORT_TOLERANCE, 0.0, 1e-6)]
    feeds = [f for f in feeds if 0.0 <= f < phys.max_feed]
    for f in feeds:
        feeds_buf, angles, n_rec = phys.record.kernel_buffers()
        q_out = np.empty(robot.n_joints)
        counts = np.zeros(3, dtype=np.int64)
        lim = phys.command_limits._replace(max_step=0.01, feed_step=1.0)
        action = np.ones(1 + robot.n_joints)
        action[0] = 2 * f - 1  # the feed advances by (a + 1) / 2 feed_step = f from 0
        from cdslm_gym.envs import step_kernels

        feed, _ = step_kernels.command(action, 0.0, np.zeros(robot.n_joints), lim,
                                       feeds_buf.copy(), angles.copy(), n_rec, q_out, counts)
        assert feed == pytest.approx(f, abs=1e-15)
        free = np.repeat(phys.sim.free_sections(feed), 2)
        np.testing.assert_array_equal(q_out != 0.0, free, err_msg=f"feed {feed}")
    env.close()


def test_command_tube_commands_the_sections_in_the_guide_tube_in_the_physics_only():
    """``command_tube``: a "full" action moves the joints of the sections still in the
    guide tube too (they bend within the tube's clearance), where without it they stay
    commanded straight; the kinematic backend's tube (no clearance) holds them straight
    either way; the terminal modes and a tube base without it are refused."""
    action = np.zeros(15)
    action[0], action[1:] = -1.0, 0.5  # no feed, every joint half a step
    q = {}
    for backend in ("mujoco", "kinematic"):
        for tube in (False, True):
            env = gym.make("cdslm_gym/TipFollow-v1", backend=backend, action_mode="full",
                           command_tube=tube)
            env.reset(seed=0)
            env.step(action)
            q[backend, tube] = env.unwrapped.physics.q.copy()
            env.close()
    step = 0.5 * np.radians(8.0)
    # at feed 0 the terminal joint is at the guide exit (free) and the six sections behind
    # it in the tube: commanded with command_tube, in the physics
    np.testing.assert_allclose(q["mujoco", True], step, rtol=1e-12)
    for key in (("mujoco", False), ("kinematic", False), ("kinematic", True)):
        np.testing.assert_array_equal(q[key][:-2], 0.0)
        np.testing.assert_allclose(q[key][-2:], step, rtol=1e-12)
    with pytest.raises(ValueError, match="command_tube=True needs action_mode"):
        gym.make("cdslm_gym/TipFollow-v1", command_tube=True)
    with pytest.raises(ValueError, match="residual_base='tube' needs command_tube"):
        gym.make("cdslm_gym/TipFollow-v1", action_mode="residual_full", residual_base="tube")
    with pytest.raises(TypeError, match="command_tube"):
        gym.make("cdslm_gym/TipFollow-v1", action_mode="full", command_tube="yes")


def test_tube_peer_holds_the_sections_in_the_guide_tube_straight():
    """Training path 3 of the randomized -v1 physics: the sections in the guide tube bend
    under the drawn load; the tube peer commands them back (its integral term on their
    measured angles), so they bend less than under the integral and aimed peers, and its
    tip error is below both; it refuses an env that does not command the tube."""
    from cdslm_gym.envs import TubePeer

    path = random_smooth_path(np.random.default_rng(3))
    kw = dict(path=path, action_mode="full", randomize="default")
    rmse, bend = {}, {}
    for name in ("integral", "aimed", "tube"):
        env = gym.make("cdslm_gym/TipFollow-v1", **kw, command_tube=name == "tube")
        peer = make_peer(name, env)
        obs, _ = env.reset(seed=3)
        errors, angles, done = [], [], False
        while not done:
            obs, _, term, trunc, info = env.step(peer.predict(obs)[0])
            errors.append(info["tip_error"])
            angles.append(tube_angles(env))
            done = term or trunc
        rmse[name] = np.sqrt(np.mean(np.square(errors)))
        bend[name] = np.sqrt(np.mean(np.square(angles)))
        env.close()
    assert bend["tube"] < 0.5 * bend["integral"]
    assert rmse["tube"] < 0.8 * rmse["aimed"] < 0.8 * rmse["integral"]
    with pytest.raises(ValueError, match="command_tube=True"):
        TubePeer(gym.make("cdslm_gym/TipFollow-v1", action_mode="full"))
    with pytest.raises(ValueError, match="tube_ki"):
        TubePeer(gym.make("cdslm_gym/TipFollow-v1", action_mode="full", command_tube=True),
                 tube_ki=3.0)


def _tip_rmse(env, peer, seed):
    obs, _ = env.reset(seed=seed)
    peer.reset()
    errors, actions, done = [], [], False
    while not done:
        a = peer.predict(obs)[0]
        obs, _, term, trunc, info = env.step(a)
        errors.append(info["tip_error"])
        actions.append(a)
        done = term or trunc
    return float(np.sqrt(np.mean(np.square(errors)))), np.array(actions)


def test_tip_peer_takes_up_what_the_tube_peer_leaves_under_a_load():
    """Randomized -v1 physics, four training episodes: the tube peer holds the joints on
    their reference angles, and the drawn load (payload, current, buoyancy) still puts
    the tip off the path; the tip peer's integral of that error on the setpoints brings
    it nearer (0.82x on sixteen episodes, measured). With ``tip_ki`` 0 it is the tube
    peer to the bit; its gains are checked."""
    from cdslm_gym.envs import TipPeer, TubePeer

    env = gym.make("cdslm_gym/TipFollow-v1", random_path=True, num_paths=1000,
                   randomize="default", action_mode="full", command_tube=True)
    tube, tip = TubePeer(env), TipPeer(env)
    pairs = [(_tip_rmse(env, tube, s)[0], _tip_rmse(env, tip, s)[0]) for s in range(200, 204)]
    tube_mean, tip_mean = np.mean(pairs, axis=0)
    assert tip_mean < 0.9 * tube_mean
    off = TipPeer(env, tip_ki=0.0)
    np.testing.assert_array_equal(_tip_rmse(env, off, 201)[1], _tip_rmse(env, tube, 201)[1])
    for bad in ({"tip_ki": 2.5}, {"tip_beta": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad)).split("_")[1]):
            TipPeer(env, **bad)
    env.close()


def test_retimed_tip_peer_is_the_retimed_peer_plus_the_tip_terms_shift():
    """Nominal -v1 physics, a training path: with ``tip_ki`` 0 the retimed peer to the bit;
    with its default gain each correction is the retimed term's plus a :class:`TipTerm`
    of the same gains fed the same states (an independent copy), the shift held within
    its limit and off the sections in the guide tube; it ends below the retimed peer on
    the paper's spiral, where the drive leaves a lasting error at large bends (0.35
    against 0.42 mm, measured); its gains are checked."""
    from cdslm_gym.core.paths import spiral_path
    from cdslm_gym.envs import RetimedPeer, RetimedTipPeer
    from cdslm_gym.envs.peers import (
        RETIMED_TIP_BETA,
        RETIMED_TIP_KI,
        TipTerm,
        closed_loop_action,
    )

    path = random_smooth_path(np.random.default_rng(1))
    env = gym.make("cdslm_gym/TipFollow-v1", path=path, action_mode="full")
    retimed_actions, _ = rollout(env, RetimedPeer(env))
    off_actions, _ = rollout(env, RetimedTipPeer(env, tip_ki=0.0))
    np.testing.assert_array_equal(off_actions, retimed_actions)

    peer = RetimedTipPeer(env)
    u = env.unwrapped
    copy = TipTerm(u.robot, RETIMED_TIP_KI, RETIMED_TIP_BETA)
    lead = RetimedPeer(env).term
    env.reset(seed=0)
    peer.reset()
    moved = 0

    def correction(physics, feed, ref):
        c = peer.correction(physics, feed, ref)
        shift = copy(physics, feed)
        np.testing.assert_allclose(
            c, lead(physics, feed, ref) + (0.0 if shift is None else shift), rtol=0, atol=1e-15)
        free = np.repeat(physics.sim.free_sections(feed), 2)
        assert np.all(peer.term.tip.offset[~free] == 0.0)
        assert np.abs(peer.term.tip.offset).max() <= peer.term.tip.limit
        return c

    for _ in range(60):
        env.step(closed_loop_action(u.physics, peer.follower(), correction))
        moved += bool(np.any(peer.term.tip.offset != 0.0))
    assert moved > 40

    spiral = gym.make("cdslm_gym/TipFollow-v1", path=spiral_path(), action_mode="full")
    rmse = [np.sqrt(np.mean(rollout(spiral, p(spiral), seed=10000200)[1] ** 2))
            for p in (RetimedPeer, RetimedTipPeer)]
    assert rmse[1] < 0.9 * rmse[0]
    for bad in ({"tip_ki": 2.5}, {"tip_beta": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad)).split("_")[1]):
            RetimedTipPeer(env, **bad)
