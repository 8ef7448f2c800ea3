"""``cdslm-gym bench env``: env steps per second of both ids and backends, in one process
and with 2 subprocess envs, beside Gymnasium's Reacher-v5 and Ant-v5 in the same run; and
the batched kinematic TipFollow (``gymnasium.make_vec``, one process) beside Reacher-v5 in
Gymnasium's ``SyncVectorEnv`` of the same size. With ``--course-cache DIR`` also
ObstacleCourse on a set of ``--cached-courses`` courses read from the on-disk cache
(prebuilt with ``cdslm-gym courses build --env-id cdslm_gym/ObstacleCourse-v0``), beside the
peers and beside the 4-course pool in the same run, once drawing every episode's course
from the whole set and once with ``course_reuse`` (``--course-reuse``). Beside the batched
physics, MuJoCo's ``mj_step`` alone on one thread and on one per core (Ant-v5's and ours,
replayed from a recorded rollout): the machine's ceiling for any batched physics, since a
batch gains at most that scaling over one thread. The ids are the -v0 ones, so that the
rows compare with earlier rounds' (their deprecation warning is not shown)."""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import warnings

import gymnasium as gym
import numpy as np

from cdslm_gym.tools.cliutil import HelpFormatter, plain

CASES = [
    ("cdslm_gym/TipFollow-v0", {"backend": "kinematic"}, "Reacher-v5"),
    ("cdslm_gym/TipFollow-v0", {"backend": "mujoco"}, "Ant-v5"),
    ("cdslm_gym/ObstacleCourse-v0", {"backend": "kinematic"}, "Reacher-v5"),
    ("cdslm_gym/ObstacleCourse-v0", {"backend": "mujoco"}, "Ant-v5"),
    # a fixed set of courses (Procgen's num_levels), each generated once: the step alone
    ("cdslm_gym/ObstacleCourse-v0", {"backend": "kinematic", "num_courses": 4}, "Reacher-v5"),
    ("cdslm_gym/ObstacleCourse-v0", {"backend": "mujoco", "num_courses": 4}, "Ant-v5"),
]


def _policy_action(env_id: str, space, rng):
    """Random actions for the peers; for ours, full feed with random terminal commands
    (a random feed would rarely leave the first section)."""
    a = rng.uniform(-1.0, 1.0, space.shape).astype(np.float32)
    if env_id.startswith("cdslm_gym"):
        a[..., 0] = 1.0
        a[..., 1:] *= 0.3
    return a


def _fill_pool(env, kwargs: dict) -> None:
    """Generate an in-memory course pool (``num_courses``) before timing: 4 resets per
    course; a cached set is read as the episodes need it."""
    if not kwargs.get("course_cache"):
        for _ in range(4 * kwargs.get("num_courses", 0)):
            env.reset()


def single(env_id: str, kwargs: dict, steps: int, seed: int = 0) -> float:
    """Steps per second of one env (resets included, as in training)."""
    import cdslm_gym  # noqa: F401

    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    _fill_pool(env, kwargs)
    for _ in range(10):
        env.step(_policy_action(env_id, env.action_space, rng))
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(_policy_action(env_id, env.action_space, rng))
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def followed(env_id: str, kwargs: dict, steps: int, seed: int = 0) -> float:
    """Steps per second of one env driven by the exact baseline (each episode's own
    :class:`~cdslm_gym.envs.baseline.YardstickPolicy` action, episodes of a trained
    agent's length), timing the env's ``step`` and ``reset`` only (resets included)."""
    import cdslm_gym  # noqa: F401
    from cdslm_gym.envs.baseline import YardstickPolicy

    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    _fill_pool(env, kwargs)
    pol = YardstickPolicy(env)
    spent = 0.0
    for _ in range(steps):
        a = pol.action(env.unwrapped)
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
        spent += time.perf_counter() - t0
    env.close()
    return steps / spent


def reset_ms(env_id: str, kwargs: dict, resets: int = 160, seed: int = 0) -> float:
    """The mean time (ms) of one ``env.reset()`` of ``env_id``, over ``resets`` resets
    after the first (a set's first reset checks the set): with a cached set nearly every
    reset reads a course from the disk cache (with ``course_reuse`` R about 1/R of
    them: the mean is what a reset costs in training), with a pool of 4 every one finds
    its course in memory."""
    import cdslm_gym  # noqa: F401

    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    _fill_pool(env, kwargs)
    times = []
    for _ in range(resets):
        t0 = time.perf_counter()
        env.reset()
        times.append(time.perf_counter() - t0)
    env.close()
    return 1e3 * statistics.fmean(times)


def baseline_actions(env_id: str = "cdslm_gym/TipFollow-v0") -> np.ndarray:
    """The exact tip-following baseline's actions for one episode of ``env_id`` (kinematic
    backend, seed 0), ``(steps, 3)``: what a trained agent's actions look like, replayed
    by :func:`single` so that only the env is timed."""
    import cdslm_gym  # noqa: F401
    from cdslm_gym.envs.baseline import YardstickPolicy

    env = gym.make(env_id, backend="kinematic")
    env.reset(seed=0)
    pol = YardstickPolicy(env)
    actions = []
    while True:
        a = pol.action(env.unwrapped)
        actions.append(a)
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    env.close()
    return np.array(actions)


def replayed(env_id: str, kwargs: dict, steps: int, actions: np.ndarray) -> float:
    """Steps per second of one env replaying ``actions`` episode after episode (seed 0,
    resets included)."""
    import cdslm_gym  # noqa: F401

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    t0 = time.perf_counter()
    k = 0
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(actions[k])
        k += 1
        if term or trunc or k == len(actions):
            env.reset(seed=0)
            k = 0
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def vectorised(env_id: str, kwargs: dict, steps: int, n_envs: int = 2, seed: int = 0) -> float:
    """Total steps per second of ``n_envs`` envs in SB3 subprocesses."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    full = env_id if not env_id.startswith("cdslm_gym/") else f"cdslm_gym:{env_id}"
    venv = make_vec_env(full, n_envs=n_envs, vec_env_cls=SubprocVecEnv, env_kwargs=kwargs,
                        seed=seed)
    rng = np.random.default_rng(seed)
    venv.reset()
    for _ in range(4 * kwargs.get("num_courses", 0)):  # each env's course pool first
        venv.reset()
    for _ in range(5):
        venv.step(_policy_action(env_id, venv.action_space, rng)[None].repeat(n_envs, 0))
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(np.stack([_policy_action(env_id, venv.action_space, rng)
                            for _ in range(n_envs)]))
    dt = time.perf_counter() - t0
    venv.close()
    return n_envs * steps / dt


def batched(env_id: str, kwargs: dict, steps: int, num_envs: int, seed: int = 0) -> float:
    """Total steps per second of ``gymnasium.make_vec(env_id, num_envs)`` in this process:
    ours through its vector entry point (:class:`cdslm_gym.envs.vector.TipFollowVectorEnv`
    for the kinematic backend, :class:`cdslm_gym.envs.vector_physics.PhysicsVectorEnv`
    for the physics), the peer's as a ``SyncVectorEnv``."""
    import cdslm_gym  # noqa: F401

    mode = "vector_entry_point" if env_id.startswith("cdslm_gym") else "sync"
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode, **kwargs)
    rng = np.random.default_rng(seed)
    for env in getattr(venv, "envs", ()) if kwargs.get("num_courses") else ():
        for _ in range(4 * kwargs["num_courses"]):  # each arm's course pool first
            env.reset()
    venv.reset(seed=seed)
    for _ in range(5):
        venv.step(_policy_action(env_id, venv.action_space, rng))
    n = max(steps // num_envs, 10)
    t0 = time.perf_counter()
    for _ in range(n):
        venv.step(_policy_action(env_id, venv.action_space, rng))
    dt = time.perf_counter() - t0
    venv.close()
    return num_envs * n / dt


def prebuild_paths(env_id: str, kwargs: dict) -> None:
    """Draw every path of the set ``kwargs`` ask for (``num_paths``) in this process, so
    that the batched envs timed after share it built (as a training run's later
    episodes meet it; the first ``num_paths`` resets pay about 30 ms each)."""
    env = gym.make(env_id, **kwargs)
    env.unwrapped.task.ensure_paths()
    env.close()


def _recorded_rollout(env_id: str, kwargs: dict, steps: int, seed: int = 0):
    """A rollout of :func:`_policy_action` on a MuJoCo env with a fixed model, recorded for
    replaying its physics: ``(model, substeps, starts, ctrls, after_reset, t_env)``, the
    physics state before each step (``mjSTATE_FULLPHYSICS``), the controls the step
    applied, whether an episode ended at it, and the rollout's wall time (resets
    included). ``substeps`` is what one env step asks of ``mj_step``: ``frame_skip`` for
    the peer, ``n_substeps`` for ours."""
    import mujoco

    import cdslm_gym  # noqa: F401

    env = gym.make(env_id, **kwargs)
    u = env.unwrapped
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    m, d = u.model, u.data
    n_sub = int(u.frame_skip) if hasattr(u, "frame_skip") else u.sim.solver.n_substeps
    what = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, what))
    starts, ctrls, after_reset = [], [], []
    t_env = 0.0
    for _ in range(steps):
        mujoco.mj_getState(m, d, state, what)
        a = _policy_action(env_id, env.action_space, rng)
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        t_env += time.perf_counter() - t0
        starts.append(state.copy())
        ctrls.append(d.ctrl.copy())
        after_reset.append(bool(term or trunc))
        if term or trunc:
            t0 = time.perf_counter()
            env.reset()
            t_env += time.perf_counter() - t0
            if u.model is not m:
                raise ValueError(f"{env_id} changed its model at reset: the physics replay "
                                 "needs a fixed model")
    env.close()
    return m, n_sub, starts, ctrls, after_reset, t_env


def _replay(m, n_sub: int, starts: list, ctrls: list, step: bool = True,
            out: np.ndarray | None = None) -> float:
    """Wall time of the recorded steps replayed on a fresh ``MjData`` of ``m`` (each state
    set, its controls, ``mj_step`` over ``n_sub`` substeps; ``step=False``: the setting
    alone), the last step's resulting ``mjSTATE_FULLPHYSICS`` state into ``out`` if given.
    MuJoCo releases Python's GIL inside ``mj_step``, so threads replaying at once run
    their physics in parallel."""
    import mujoco

    what = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(m)
    t0 = time.perf_counter()
    for st, c in zip(starts, ctrls, strict=True):
        mujoco.mj_setState(m, d, st, what)
        d.ctrl[:] = c
        if step:
            mujoco.mj_step(m, d, n_sub)
    dt = time.perf_counter() - t0
    if out is not None:
        mujoco.mj_getState(m, d, out, what)
    return dt


def physics_share(env_id: str, kwargs: dict, steps: int, seed: int = 0) -> tuple[float, float]:
    """Where one env step's time goes, for a MuJoCo env with a fixed model: ``(physics,
    total)`` in microseconds per step. A rollout of :func:`_policy_action` records the
    physics state before each step and the controls the step applied
    (:func:`_recorded_rollout`); ``physics`` is the time of MuJoCo's ``mj_step`` over that
    step's substeps replayed from those states (less the time to set them), and ``total``
    the rollout's time per step (resets included). ``total - physics`` is the env's own
    code."""
    import mujoco

    m, n_sub, starts, ctrls, after_reset, t_env = _recorded_rollout(env_id, kwargs, steps,
                                                                   seed)
    physics = min(_replay(m, n_sub, starts, ctrls) for _ in range(2)) - min(
        _replay(m, n_sub, starts, ctrls, step=False) for _ in range(2))
    # what was timed is the rollout's physics: each replayed step lands on the next state
    # (in order, from a fresh MjData at each episode start: a used MjData set to a state
    # can step differently, MuJoCo keeps a little state outside mjSTATE_FULLPHYSICS)
    what = mujoco.mjtState.mjSTATE_FULLPHYSICS
    got = np.empty_like(starts[0])
    d2 = mujoco.MjData(m)
    for k in range(len(starts) - 1):
        if after_reset[k]:
            d2 = mujoco.MjData(m)
            continue
        mujoco.mj_setState(m, d2, starts[k], what)
        d2.ctrl[:] = ctrls[k]
        mujoco.mj_step(m, d2, n_sub)
        mujoco.mj_getState(m, d2, got, what)
        if not np.array_equal(got, starts[k + 1]):
            raise RuntimeError(f"{env_id}: the replayed physics of step {k} differs from the "
                               "rollout's; the env does more than mj_step per step")
    return 1e6 * physics / steps, 1e6 * t_env / steps


def thread_scaling(env_id: str, kwargs: dict, steps: int, threads: int, rounds: int = 1,
                   seed: int = 0) -> list[tuple[float, float]]:
    """MuJoCo alone on ``threads`` threads: the recorded steps of one rollout
    (:func:`_recorded_rollout`, recorded once) replayed, in each of ``rounds`` rounds, on
    one thread and then on ``threads`` threads at once, each its own ``MjData`` (every
    thread's replay ends on the one-thread replay's state, or RuntimeError), the faster of
    two replays on each side. Returns each round's ``(steps/s on one thread, total steps/s
    on threads)``: their ratio is the most any batching of this physics on this machine
    can gain over one thread (no Python at all between the steps), the ceiling of the
    batched physics rows."""
    from concurrent.futures import ThreadPoolExecutor

    m, n_sub, starts, ctrls, _, _ = _recorded_rollout(env_id, kwargs, steps, seed)
    n = len(starts)
    want = np.empty_like(starts[0])
    ends = [np.empty_like(want) for _ in range(threads)]
    rates = []
    with ThreadPoolExecutor(threads) as pool:
        for _ in range(rounds):  # each round the faster of two replays on each side
            one = min(_replay(m, n_sub, starts, ctrls, out=want) for _ in range(2))
            many = np.inf
            for _ in range(2):
                t0 = time.perf_counter()
                list(pool.map(lambda k: _replay(m, n_sub, starts, ctrls, out=ends[k]),
                              range(threads)))
                many = min(many, time.perf_counter() - t0)
            if not all(np.array_equal(e, want) for e in ends):
                raise RuntimeError(f"{env_id}: a thread's replay ended elsewhere than one "
                                   "thread's")
            rates.append((n / one, threads * n / many))
    return rates


def paired(ours, peer, rounds: int) -> tuple[float, float, float]:
    """``rounds`` alternating measurements of ``peer()`` then ``ours()`` (steps/s each):
    the medians of ours, of the peer, and of the per-round ratios (each ratio taken from
    two runs next to each other, which is what survives a noisy shared machine)."""
    o, p = [], []
    for _ in range(rounds):
        p.append(peer())
        o.append(ours())
    return (statistics.median(o), statistics.median(p),
            statistics.median(a / b for a, b in zip(o, p, strict=True)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="cdslm-gym bench env", description=plain(__doc__),
                                 formatter_class=HelpFormatter)
    ap.add_argument("--steps", type=int, default=2000, help="steps per measurement")
    ap.add_argument("--rounds", type=int, default=3,
                    help="alternating measurements of ours and the peer per row (medians)")
    ap.add_argument("--no-subproc", action="store_true", help="skip the 2-subprocess runs")
    ap.add_argument("--num-envs", type=int, nargs="+", default=[64, 256],
                    help="batch sizes of the batched runs (0 skips them)")
    ap.add_argument("--course-cache", default=None, metavar="DIR",
                    help="a course cache holding ObstacleCourse-v0's courses 0 .. "
                         "--cached-courses - 1 (cdslm-gym courses build): adds its rows")
    ap.add_argument("--cached-courses", type=int, default=10_000,
                    help="the cached set's size")
    ap.add_argument("--course-reuse", type=float, default=64.0,
                    help="the cached set's course_reuse in its second row (episodes per "
                         "course read, on average)")
    args = ap.parse_args(argv)
    with warnings.catch_warnings():  # the -v0 ids, on purpose
        warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
        return _run(ap, args)


def _run(ap: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if not args.course_reuse >= 1.0 or args.course_reuse == float("inf"):
        ap.error(f"--course-reuse must be a finite number >= 1, got {args.course_reuse}")
    if args.cached_courses < 1:
        ap.error(f"--cached-courses must be >= 1, got {args.cached_courses}")
    if args.steps < 10:
        ap.error(f"--steps must be >= 10, got {args.steps}")
    if args.rounds < 1:
        ap.error(f"--rounds must be >= 1, got {args.rounds}")
    if any(n < 0 for n in args.num_envs):
        ap.error(f"--num-envs must be >= 0, got {args.num_envs}")
    n, R = args.steps, args.rounds
    print(f"medians of {R} alternating rounds of {n} steps; ratio = median of the per-round "
          "ratios\n")
    print(f"{'env':<30}{'backend':<11}{'1 proc /s':>11}{'2 subproc /s':>14}"
          f"{'peer':>12}{'peer 1p /s':>12}{'ratio 1p':>10}")
    for peer in ("Reacher-v5", "Ant-v5"):
        s1 = statistics.median(single(peer, {}, n) for _ in range(R))
        s2 = None if args.no_subproc else vectorised(peer, {}, n // 2)
        print(f"{peer:<30}{'-':<11}{s1:>11.0f}{(f'{s2:.0f}' if s2 else '-'):>14}")
    cases = list(CASES)
    if args.course_cache:
        for backend, peer in (("kinematic", "Reacher-v5"), ("mujoco", "Ant-v5")):
            cases.append(("cdslm_gym/ObstacleCourse-v0",
                          {"backend": backend, "num_courses": args.cached_courses,
                           "course_cache": args.course_cache, "course_progress": False},
                          peer))
    for env_id, kw, peer in cases:
        try:
            s1, p1, ratio = paired(lambda env_id=env_id, kw=kw: single(env_id, kw, n),
                                   lambda peer=peer: single(peer, {}, n), R)
            s2 = None if args.no_subproc else vectorised(env_id, kw, n // 2)
        except Exception as exc:  # a case that cannot run is reported, not hidden
            print(f"{env_id:<30}{kw['backend']:<11} failed: {type(exc).__name__}: {exc}")
            continue
        label = env_id if "num_courses" not in kw else f"  ... num_courses={kw['num_courses']}"
        if kw.get("course_cache"):
            label += " cached "  # (its backend column shifts right rather than touch it)
        print(f"{label:<30}{kw['backend']:<11}{s1:>11.0f}{(f'{s2:.0f}' if s2 else '-'):>14}"
              f"{peer:>12}{p1:>12.0f}{ratio:>10.2f}")
    if args.course_cache:
        print(f"\n{'cached set beside the pool':<30}{'backend':<11}{'actions':<10}"
              f"{'reuse':>6}{'cached /s':>11}{'4-course pool /s':>18}{'ratio':>8}"
              f"{'mean reset ms':>15}{'pool':>7}")
        oc = "cdslm_gym/ObstacleCourse-v0"
        for backend in ("kinematic", "mujoco"):
            pool = {"backend": backend, "num_courses": 4}
            rp = reset_ms(oc, pool)
            # random commands (short episodes: a reset every ~50 steps), and the exact
            # baseline's (an episode of the whole path, as a trained agent's)
            for actions, rate in (("random", single), ("baseline", followed)):
                for reuse in (1.0, args.course_reuse):
                    cached = {**pool, "num_courses": args.cached_courses,
                              "course_cache": args.course_cache, "course_progress": False,
                              "course_reuse": reuse}
                    c1, p1, ratio = paired(lambda cached=cached, rate=rate: rate(oc, cached, n),
                                           lambda pool=pool, rate=rate: rate(oc, pool, n), R)
                    rc = reset_ms(oc, cached)
                    print(f"{oc:<30}{backend:<11}{actions:<10}{reuse:>6g}{c1:>11.0f}"
                          f"{p1:>18.0f}{ratio:>8.2f}{rc:>15.2f}{rp:>7.2f}")
    actions = baseline_actions()
    print(f"\n{'baseline actions, one process':<30}{'backend':<11}{'1 proc /s':>11}"
          f"{'peer':>14}{'peer 1p /s':>12}{'ratio 1p':>10}")
    for backend, peer in (("kinematic", "Reacher-v5"), ("mujoco", "Ant-v5")):
        s1, p1, ratio = paired(
            lambda backend=backend: replayed("cdslm_gym/TipFollow-v0", {"backend": backend},
                                             n, actions),
            lambda peer=peer: single(peer, {}, n), R)
        print(f"{'cdslm_gym/TipFollow-v0':<30}{backend:<11}{s1:>11.0f}{peer:>14}{p1:>12.0f}"
              f"{ratio:>10.2f}")
    print(f"\n{'time per step (us), one process':<41}{'physics':>9}{'env code':>10}"
          f"{'total':>8}")
    for env_id, kw in (("Ant-v5", {}), ("cdslm_gym/TipFollow-v0", {"backend": "mujoco"})):
        physics, total = physics_share(env_id, kw, n)
        label = env_id + (" (mujoco)" if kw else "")
        print(f"{label:<41}{physics:>9.0f}{total - physics:>10.0f}{total:>8.0f}")
    sizes = [k for k in args.num_envs if k > 0]
    if sizes:
        print(f"\n{'batched, one process':<30}{'num_envs':>9}{'steps/s':>11}"
              f"{'Reacher-v5 sync':>17}{'ratio':>8}")
    for k in sizes:
        ours, peer, ratio = paired(
            lambda k=k: batched("cdslm_gym/TipFollow-v0", {"backend": "kinematic"}, 20 * n, k),
            lambda k=k: batched("Reacher-v5", {}, 5 * n, k), R)
        print(f"{'cdslm_gym/TipFollow-v0':<30}{k:>9}{ours:>11.0f}{peer:>17.0f}{ratio:>8.2f}")
        ours, peer, ratio = paired(
            lambda k=k: batched("cdslm_gym/TipFollow-v0",
                                {"backend": "kinematic", "random_path": True}, 20 * n, k),
            lambda k=k: batched("Reacher-v5", {}, 5 * n, k), R)
        print(f"{'  ... random_path=True':<30}{k:>9}{ours:>11.0f}{peer:>17.0f}{ratio:>8.2f}")
        kw = {"backend": "kinematic", "random_path": True, "num_paths": 200}
        prebuild_paths("cdslm_gym/TipFollow-v0", kw)
        ours, peer, ratio = paired(
            lambda k=k, kw=kw: batched("cdslm_gym/TipFollow-v0", kw, 20 * n, k),
            lambda k=k: batched("Reacher-v5", {}, 5 * n, k), R)
        print(f"{'  ... num_paths=200':<30}{k:>9}{ours:>11.0f}{peer:>17.0f}{ratio:>8.2f}")
        fixed = {"backend": "kinematic"}
        ours, peer, ratio = paired(  # the goal's comparison: the set beside the fixed path
            lambda k=k, kw=kw: batched("cdslm_gym/TipFollow-v0", kw, 20 * n, k),
            lambda k=k, fixed=fixed: batched("cdslm_gym/TipFollow-v0", fixed, 20 * n, k), R)
        print(f"{'  ... num_paths=200 / fixed':<30}{k:>9}{ours:>11.0f}{peer:>17.0f}{ratio:>8.2f}"
              "  (the fixed-path batched env in the peer's column)")
    if sizes:  # the physics: the pool's threads (PhysicsVectorEnv) against Ant-v5's sync
        print(f"\n{'batched physics, one process':<30}{'num_envs':>9}{'steps/s':>11}"
              f"{'Ant-v5 sync':>17}{'ratio':>8}")
    for k in sizes:
        for env_id in ("cdslm_gym/TipFollow-v0", "cdslm_gym/TipFollow-v1"):
            ours, peer, ratio = paired(
                lambda k=k, env_id=env_id: batched(env_id, {"backend": "mujoco"}, 2 * n, k),
                lambda k=k: batched("Ant-v5", {}, 2 * n, k), R)
            print(f"{env_id:<30}{k:>9}{ours:>11.0f}{peer:>17.0f}{ratio:>8.2f}")
        with tempfile.TemporaryDirectory() as folder:  # the arms share the pool's 4 courses
            pool = {"backend": "mujoco", "num_courses": 4, "course_cache": folder,
                    "course_progress": False}
            ours, peer, ratio = paired(
                lambda k=k, pool=pool: batched("cdslm_gym/ObstacleCourse-v0", pool, 2 * n, k),
                lambda k=k: batched("Ant-v5", {}, 2 * n, k), R)
            print(f"{'cdslm_gym/ObstacleCourse-v0':<30}{k:>9}{ours:>11.0f}{peer:>17.0f}"
                  f"{ratio:>8.2f}  (num_courses=4)")
    if sizes:  # what two threads can give at most here: MuJoCo alone, no Python
        from cdslm_gym.envs.vector_physics import default_threads

        threads = default_threads()
        print(f"\n{f'mj_step alone, {threads} threads':<30}{'1 thread /s':>14}"
              f"{f'{threads} threads /s':>15}{'scaling':>9}")
        for env_id, kw in (("Ant-v5", {}), ("cdslm_gym/TipFollow-v0", {"backend": "mujoco"}),
                           ("cdslm_gym/TipFollow-v1", {"backend": "mujoco"})):
            rates = thread_scaling(env_id, kw, n, threads, rounds=R)
            one = statistics.median(r[0] for r in rates)
            many = statistics.median(r[1] for r in rates)
            scale = statistics.median(r[1] / r[0] for r in rates)
            print(f"{env_id:<30}{one:>14.0f}{many:>15.0f}{scale:>9.2f}")
        print("(the scaling is the ceiling of any batched physics on this machine: a batch "
              "is at most scaling x its one-thread rate, so 2x Ant-v5's sync env needs "
              "ours at 2 / scaling of Ant-v5 per thread)")
    print("\ngoals: kinematic >= Reacher-v5, mujoco >= Ant-v5 (ratio 1p >= 1); batched "
          "physics >= 2x Ant-v5 (TipFollow), >= 1.5x (ObstacleCourse)")
    return 0
