"""The env step's kernels (cdslm_gym.envs.step_kernels) with their named structures: the
physics' bound kernels equal numba's dispatch, and the batched forms equal the scalar
kernels row by row."""

import numpy as np

import cdslm_gym  # noqa: F401
from cdslm_gym.envs import TipFollowEnv, step_kernels
from cdslm_gym.envs.step_kernels import Measured, MeasureOut


def _env(**kw):
    env = TipFollowEnv(backend="kinematic", **kw)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(40):
        env.step(rng.uniform(-1, 1, 3))
    return env


def _measure_args(physics):
    q, qd = physics.q, physics.qdot
    return (physics.path_arrays, physics.reference_arrays, physics.measure_consts, physics.feed,
            q[-2], q[-1], qd[0], qd[1], physics.metrics.foot_arc, 0.3, 0.2)


def _out(n1, dim, rows=()):
    return MeasureOut(np.empty(rows + (n1, 3)), np.empty(rows + (3, 3)),
                      np.empty(rows + (n1, 3)), np.empty(rows + (dim,), dtype=np.float32))


def test_bound_measure_equals_dispatch_and_batch():
    physics = _env().physics
    model = physics.model_arrays
    n1, dim = physics.robot.n_sections + 1, physics.obs_dim
    a, b = _out(n1, dim), _out(n1, dim)
    bound = step_kernels.compiled_for(step_kernels.measure, model, *_measure_args(physics), a)
    ra = bound(model, *_measure_args(physics), a)
    rb = step_kernels.measure(model, *_measure_args(physics), b)
    assert ra == rb
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    # the batch: the same row twice, the model's arrays with a leading row axis
    kp = np.stack([a.key_points] * 2)
    rows = model._replace(site_xpos=kp, key_rows=np.arange(n1),
                          tip_xmat=np.stack([a.tip_rotation] * 2))
    path, ref, consts, feed, q1, q2, qd1, qd2, hint, ct, cb = _measure_args(physics)
    out = _out(n1, dim, (2,))
    res = Measured(*(np.empty(2) for _ in range(7)), np.empty((2, 4)))
    step_kernels.measure_many(rows, path, ref, consts, np.full(2, feed),
                              np.array([[q1, q2]] * 2), np.array([[qd1, qd2]] * 2),
                              np.full(2, hint), ct, cb, out, res)
    for i in range(2):
        assert tuple(res.cable_slack[i]) == ra.cable_slack
        assert [f[i] for f in res[:7]] == list(ra[:7])
        for x, y in zip(out, a, strict=True):
            np.testing.assert_array_equal(x[i], y)


def test_command_many_equals_command_rows():
    physics = _env().physics
    lim = physics.command_limits
    rng = np.random.default_rng(2)
    n, nj = 4, physics.robot.n_joints
    feeds, angles = np.zeros((n, 16)), np.zeros((n, 16, 2))
    n_rec = np.ones(n, dtype=np.int64)
    feed0, q0 = np.zeros(n), np.zeros((n, nj))
    for _ in range(10):
        act = rng.uniform(-1.3, 1.3, (n, 3))
        single = []
        for i in range(n):
            f, a, q, c = feeds[i].copy(), angles[i].copy(), np.empty(nj), np.empty(3, np.int64)
            single.append((*step_kernels.command(act[i], feed0[i], q0[i], lim, f, a,
                                                 n_rec[i], q, c), q, c, f, a))
        feed, sq = np.empty(n), np.empty(n)
        q, counts = np.empty((n, nj)), np.empty((n, 3), dtype=np.int64)
        step_kernels.command_many(act, feed0, q0, lim, feeds, angles, n_rec, feed, sq, q, counts)
        for i, (f1, s1, q1, c1, rf, ra) in enumerate(single):
            assert (feed[i], sq[i]) == (f1, s1)
            np.testing.assert_array_equal(q[i], q1)
            np.testing.assert_array_equal(counts[i], c1)
            np.testing.assert_array_equal(feeds[i], rf)
            np.testing.assert_array_equal(angles[i], ra)
        feed0, q0, n_rec = feed, q, counts[:, 2].copy()


def test_command_refuses_a_non_finite_action():
    physics = _env().physics
    counts = np.zeros(3, dtype=np.int64)
    feeds, angles, n = physics.record.kernel_buffers()
    feed, sq = step_kernels.command(np.array([0.0, np.nan, 0.0]), 0.1, physics.q,
                                    physics.command_limits, feeds, angles, n,
                                    np.empty(physics.robot.n_joints), counts)
    assert counts[0] == -1 and (feed, sq) == (0.1, 0.0)


def test_the_interned_types_are_numbas_own():
    """The physics' quick type key gives numba's own type of each kernel argument, for
    arrays of other dtypes, dimensions, layouts, writability and alignment, bare or in
    (named) tuples; equal types are the same (interned) object."""
    from cdslm_gym.envs import physics as ph
    from cdslm_gym.envs import step_kernels as sk

    base = np.zeros((6, 3))
    readonly = base.copy()
    readonly.flags.writeable = False
    raw = np.zeros(6 * 3 * 8 + 1, dtype=np.uint8)
    unaligned = raw[1:].view(np.float64).reshape(6, 3)
    variants = [base, base.copy(), base.astype(np.float32), base.ravel(), base[:, ::2],
                np.asfortranarray(base), readonly, unaligned, base.astype(np.int64)]
    for a in variants:
        for value in (a, (a, 1.0, 2), sk.PathArrays(*(a,) * 4)):
            want = sk.kernel_types(sk.measure, value)[0]
            assert ph._interned_type(value) == want
    assert ph._interned_type(base) is ph._interned_type(base.copy())
    assert ph._interned_type(base) != ph._interned_type(readonly)
