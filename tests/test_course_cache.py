"""The on-disk course cache (cdslm_gym.courses.cache) and ObstacleCourse's course_cache.

What is checked is meaning: an entry read back is the built course to the bit, and the env
on cached courses plays the same episodes as without the cache; a key changes with every
argument that shapes a course and with the format version; an entry that is stale,
truncated or has a byte flipped is detected, rebuilt and reported, never used; a failed
write leaves no entry; processes build what one process builds.
"""

import os
import warnings
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cdslm_gym  # noqa: F401
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.courses import cache as cc
from cdslm_gym.courses import make_obstacle_course
from cdslm_gym.envs.tasks.obstacle_course import ObstacleCourseEnv
from cdslm_gym.tools import cli

R = RobotConfig()
ARGS = {"task": "test", "kind": "pipe", "clearance": 0.01}


class PipeBuilder:
    """A picklable builder of quick courses (pipes, not checked in MuJoCo); counts its
    builds in this process."""

    def __init__(self):
        self.calls = []

    def __call__(self, index):
        self.calls.append(index)
        return make_obstacle_course(np.random.default_rng(index), robot=R, kind="pipe",
                                    verify=False)


def _cache(tmp_path, args=ARGS, builder=None):
    return cc.CourseCache(args, builder or PipeBuilder(), robot=R, directory=tmp_path)


def _same_course(a, b):
    """Two courses equal to the bit in everything the env reads."""
    assert a.kind == b.kind and a.max_feed == b.max_feed and a.clearance == b.clearance
    assert np.array_equal(a.path.vertices, b.path.vertices)
    assert np.array_equal(a.path.vertex_arcs, b.path.vertex_arcs)
    assert a.scene == b.scene
    for name in ("feeds", "joint_angles", "key_points", "tip_arcs", "tip_errors"):
        assert np.array_equal(getattr(a.reference_table, name),
                              getattr(b.reference_table, name)), name
    assert a.reference_table.spacing == b.reference_table.spacing
    assert a.reference_table.max_feed == b.reference_table.max_feed
    if a.extra_configurations is None:
        assert b.extra_configurations is None
    else:
        for x, y in zip(a.extra_configurations, b.extra_configurations, strict=True):
            assert np.array_equal(x, y)


def test_an_entry_reads_back_as_the_built_course(tmp_path):
    cache = _cache(tmp_path)
    built = cache.builder(3)
    cache.store(3, built)
    read = cache.read(3)
    _same_course(built, read)
    # the path is a new object, the reference table follows it (the env's check)
    assert read.reference_table.path is read.path
    assert cache.status(3) is None and cache.status(4) == "missing"
    assert sorted(p.name for p in cache.directory.iterdir()) == ["course-3.npz", "set.json"]


def test_the_key_changes_with_every_argument_and_the_format_version():
    base = cc.set_key(ARGS)
    assert cc.set_key(dict(reversed(list(ARGS.items())))) == base  # order does not matter
    for name, value in (("kind", "plates"), ("clearance", 0.0100000001), ("task", "x")):
        assert cc.set_key({**ARGS, name: value}) != base, name
    assert cc.set_key({**ARGS, "extra": None}) != base
    assert cc.set_key(ARGS, version=cc.FORMAT_VERSION + 1) != base


def _env_key(**kw):
    env = ObstacleCourseEnv(**{"backend": "kinematic", "num_courses": 2, **kw})
    try:
        return cc.set_key(env.task._builder.key_args())
    finally:
        env.close()


def test_the_env_key_holds_every_argument_that_shapes_a_course():
    base = _env_key()
    changed = {"course_kind": "forest", "course_clearance": 0.02, "course_physics": False,
               "robot": {"n_sections": 6}, "drive": "ideal", "feed_step": 0.005,
               "max_joint_step": 0.1, "command_chain": "paper", "timestep": 0.002,
               "current": (0.1, 0.0, 0.0)}
    keys = {name: _env_key(**{name: value}) for name, value in changed.items()}
    assert base not in keys.values()
    assert len(set(keys.values())) == len(keys)
    # what does not shape a course shares the set: the backend, the pool's size and
    # start, the observation, the reward, the cache's own settings
    same = {"num_courses": 5, "start_course": 7, "n_lookahead": 3, "tip_weight": 0.3,
            "action_mode": "residual_terminal"}
    for name, value in same.items():
        assert _env_key(**{name: value}) == base, name
    env = ObstacleCourseEnv(backend="mujoco", num_courses=2)
    assert cc.set_key(env.task._builder.key_args()) == base
    env.close()


def _flip(path, at):
    raw = bytearray(path.read_bytes())
    raw[at] ^= 0x40
    path.write_bytes(bytes(raw))


def _rewrite_header(cache, index, edit):
    """Rewrite entry ``index`` with ``edit(header)`` applied, as the cache writes entries
    (its members' CRC-32s correct): a stale entry, not a corrupted one."""
    import json

    with np.load(cache.entry_path(index)) as z:
        arrays = {k: z[k] for k in z.files}
    data = json.loads(str(arrays.pop("header")))
    edit(data)
    np.savez(cache.entry_path(index), **arrays, header=np.array(json.dumps(data)))


@pytest.mark.parametrize("damage", ["flip_data", "flip_header", "truncate", "empty",
                                    "version", "arguments", "index"])
def test_a_stale_or_corrupted_entry_is_rebuilt_and_reported(tmp_path, damage):
    builder = PipeBuilder()
    cache = _cache(tmp_path, builder=builder)
    cache.ensure([0, 1], workers=1, quiet=True)
    good = cache.read(1)
    p = cache.entry_path(1)
    size = p.stat().st_size
    if damage == "flip_data":
        _flip(p, size // 2)
    elif damage == "flip_header":
        _flip(p, 40)
    elif damage == "truncate":
        p.write_bytes(p.read_bytes()[: size - 100])
    elif damage == "empty":
        p.write_bytes(b"")
    elif damage == "version":
        _rewrite_header(cache, 1, lambda d: d["entry"]["versions"].update(format=0))
    elif damage == "arguments":
        _rewrite_header(cache, 1, lambda d: d["entry"]["key_args"].update(clearance=0.02))
    else:
        _rewrite_header(cache, 1, lambda d: d["entry"].update(index=0))
    why = cache.status(1)
    assert why is not None and why != "missing"
    assert ("stale" in why) == (damage in ("version", "arguments", "index"))
    with pytest.raises(cc.StaleEntry):
        cache.read(1)
    builder.calls.clear()
    report = cache.ensure([0, 1], workers=1, quiet=True)
    assert report.reused == [0] and report.built == [] and list(report.rebuilt) == [1]
    assert report.rebuilt[1] == why
    assert builder.calls == [1]
    _same_course(good, cache.read(1))
    # and at load: a warning names the entry, the course is rebuilt, never the bad one
    _flip(p, size // 2)
    with pytest.warns(UserWarning, match="course-1.npz.*rebuilding"):
        _same_course(good, cache.get(1))
    assert cache.status(1) is None


def test_a_failed_write_leaves_no_entry_and_keeps_the_old_one(tmp_path, monkeypatch):
    cache = _cache(tmp_path)
    course = cache.builder(0)
    cache.store(0, course)
    before = cache.entry_path(0).read_bytes()

    def broken(f, **arrays):  # half a file, then the process dies
        f.write(b"PK\x03\x04 half an entry")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", broken)
    for index in (0, 1):
        with pytest.raises(KeyboardInterrupt):
            cache.store(index, course)
    assert cache.entry_path(0).read_bytes() == before
    assert not cache.entry_path(1).exists()
    assert sorted(p.name for p in cache.directory.iterdir()) == ["course-0.npz", "set.json"]


def test_a_killed_builders_temporary_file_is_swept_once_old(tmp_path):
    cache = _cache(tmp_path)
    cache.ensure([0], workers=1, quiet=True)
    old, fresh = cache.directory / "course-1.npz.x.tmp", cache.directory / "course-2.npz.y.tmp"
    old.write_bytes(b"half")
    fresh.write_bytes(b"half")  # perhaps another builder's, still writing
    os.utime(old, (0, 0))
    report = cache.ensure([0], workers=1, quiet=True)
    assert report.reused == [0] and not old.exists() and fresh.exists()


def test_parallel_build_equals_serial_build(tmp_path):
    serial = _cache(tmp_path / "serial")
    parallel = _cache(tmp_path / "parallel")
    r1 = serial.ensure(range(3), workers=1, quiet=True)
    r2 = parallel.ensure(range(3), workers=2, quiet=True)
    assert r1.built == r2.built == [0, 1, 2]
    assert parallel.builder.calls == []  # built in the worker processes
    for i in range(3):
        _same_course(serial.read(i), parallel.read(i))
    assert not [p for p in parallel.directory.iterdir() if p.suffix == ".tmp"]
    again = parallel.ensure(range(4), workers=2, quiet=True)
    assert again.reused == [0, 1, 2] and again.built == [3]


def _episodes(env, n_steps=150):
    """Observations, rewards and course indices of random-action episodes (seed 0)."""
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=0)
    out = [obs.tobytes(), env.unwrapped.course_index]
    for _ in range(n_steps):
        a = rng.uniform(-1, 1, 3).astype(np.float32)
        a[0] = 1.0
        obs, r, term, trunc, _ = env.step(a)
        out += [obs.tobytes(), np.float64(r).tobytes()]
        if term or trunc:
            obs, _ = env.reset()
            out += [obs.tobytes(), env.unwrapped.course_index]
    return out


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_env_with_cache_plays_the_same_episodes_to_the_bit(tmp_path, backend):
    kw = dict(backend=backend, num_courses=3, course_kind="pipe")
    plain = gym.make("cdslm_gym/ObstacleCourse-v1", **kw)
    want = _episodes(plain)
    assert len({x for x in want if isinstance(x, int)}) >= 2  # several courses met
    plain.close()
    # the first run builds (2 processes), the second reads; one course in memory, so
    # every change of course is read from disk and its model built anew
    for _ in range(2):
        env = gym.make("cdslm_gym/ObstacleCourse-v1", **kw, course_cache=tmp_path,
                       course_memory=1, course_workers=2, course_progress=False)
        assert _episodes(env) == want
        assert len(env.unwrapped.courses) == 1 and env.unwrapped.physics.cache_size == 1
        env.close()


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_compiled_models_are_stored_and_read_back_for_the_same_episodes(tmp_path, backend,
                                                                         monkeypatch):
    """The first run compiles each course's model and stores it (MJB) under the physics'
    model key, with its clearance query's geometry; a second run reads both back and
    never calls MuJoCo's compiler nor computes a query's geometry, playing the same
    episodes; a damaged model file is reported, compiled again and replaced."""
    from cdslm_gym.sim import distance, simulator

    kw = dict(backend=backend, num_courses=3, course_kind="pipe", course_cache=tmp_path,
              course_memory=1, course_workers=1, course_progress=False)
    env = gym.make("cdslm_gym/ObstacleCourse-v1", **kw)
    want = _episodes(env)
    task = env.unwrapped.task
    key = cc.model_key(env.unwrapped.physics.model_settings())
    met = sorted({x for x in want if isinstance(x, int)})
    files = {k: task.disk_cache.model_path(k, key) for k in met}
    assert all(f.is_file() for f in files.values())
    for k in met:
        _, derived = task.disk_cache.read_model(k, key, derived=True)
        assert set(derived) == set(distance.GEOMETRY_FIELDS)
    env.close()

    def no_compiling(*args, **kwargs):
        raise AssertionError("build_model called: the model should come from the cache")

    def no_query(*args, **kwargs):
        raise AssertionError("a query's geometry computed: it should come from the cache")

    with monkeypatch.context() as m:
        m.setattr(simulator, "build_model", no_compiling)
        m.setattr(distance.DistanceQuery, "_kernel_arrays", no_query)
        env = gym.make("cdslm_gym/ObstacleCourse-v1", **kw)
        assert _episodes(env) == want
        env.close()
    first = files[met[0]]
    raw = bytearray(first.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    first.write_bytes(bytes(raw))
    env = gym.make("cdslm_gym/ObstacleCourse-v1", **kw)
    with pytest.warns(UserWarning, match="not usable"):
        assert _episodes(env) == want
    env.close()
    # the other backend's models have another key (its model has no water)
    other = "mujoco" if backend == "kinematic" else "kinematic"
    env = gym.make("cdslm_gym/ObstacleCourse-v1", **{**kw, "backend": other})
    assert cc.model_key(env.unwrapped.physics.model_settings()) != key
    env.close()


@pytest.mark.parametrize("kind, path_type", [("forest", "spline"), ("pipe", "bend")])
def test_an_entry_without_the_paths_grid_is_read_and_upgraded(tmp_path, monkeypatch, kind,
                                                               path_type):
    """An entry without its path's dense grid (splines and bends alike) reads back as the
    same course (the path tabulated at read) and is rewritten with the grid, from which
    the path is the same to the bit."""
    cache = _cache(tmp_path)
    built = make_obstacle_course(np.random.default_rng(0), robot=R, kind=kind,
                                 verify=False)
    assert built.to_dict()["path"]["type"] == path_type
    full = cc.course_to_arrays

    def old_format(course):
        header, arrays = full(course)
        arrays.pop("path_params"), arrays.pop("path_arcs")
        return header, arrays

    with monkeypatch.context() as m:
        m.setattr(cc, "course_to_arrays", old_format)
        cache.store(0, built)
    with np.load(cache.entry_path(0)) as z:
        assert "path_params" not in z.files
    _same_course(built, cache.get(0))
    with np.load(cache.entry_path(0)) as z:
        assert "path_params" in z.files
    _same_course(built, cache.read(0))


def test_env_cache_arguments_are_checked_before_any_work(tmp_path):
    make = ObstacleCourseEnv
    with pytest.raises(ValueError, match="course_cache=.*needs a pool.*num_courses"):
        make(backend="kinematic", course_cache=tmp_path)
    with pytest.raises(TypeError, match="course_cache must be a bool, a folder"):
        make(backend="kinematic", num_courses=2, course_cache=3)
    with pytest.raises(ValueError, match="course_memory=4 has no effect without course_cache"):
        make(backend="kinematic", num_courses=2, course_memory=4)
    with pytest.raises(ValueError, match="course_workers=2 has no effect"):
        make(backend="kinematic", num_courses=2, course_workers=2)
    with pytest.raises(ValueError, match="course_memory must be"):
        make(backend="kinematic", num_courses=2, course_cache=tmp_path, course_memory=0)
    with pytest.raises(ValueError, match="course_kind must be one of"):
        make(backend="kinematic", course_kind="maze")
    with pytest.raises(TypeError, match="course_progress must be"):
        make(backend="kinematic", num_courses=2, course_cache=tmp_path, course_progress="no")
    assert not any(tmp_path.iterdir())  # nothing was built or written


def test_cache_arguments_are_checked(tmp_path):
    with pytest.raises(TypeError, match="key_args must be a mapping"):
        cc.CourseCache([1], PipeBuilder(), directory=tmp_path)
    with pytest.raises(TypeError, match="key_args must hold plain values"):
        cc.CourseCache({"a": object()}, PipeBuilder(), directory=tmp_path)
    with pytest.raises(TypeError, match="builder must be callable"):
        cc.CourseCache(ARGS, 3, directory=tmp_path)
    with pytest.raises(TypeError, match="directory must be"):
        cc.CourseCache(ARGS, PipeBuilder(), directory=3)
    cache = _cache(tmp_path)
    with pytest.raises(ValueError, match="course index must be >= 0, got -1"):
        cache.entry_path(-1)
    with pytest.raises(TypeError, match="course index must be an int"):
        cache.ensure([1.5])
    with pytest.raises(ValueError, match=r"workers must be in \[1, 1024\].*got 0"):
        cache.ensure([0], workers=0)
    assert not any(tmp_path.iterdir())


def test_default_folder_follows_the_environment_variable(tmp_path, monkeypatch):
    monkeypatch.setenv("CDSLM_GYM_CACHE", str(tmp_path / "c"))
    assert cc.default_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("CDSLM_GYM_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cc.default_cache_dir() == tmp_path / "cdslm_gym" / "courses"


def test_cli_builds_then_reuses_then_rebuilds(tmp_path, capsys):
    argv = ["courses", "build", "--num-courses", "2", "--start-course", "5", "--kind",
            "pipe", "--workers", "1", "--cache-dir", str(tmp_path), "--quiet"]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "courses 5 .. 6" in out and "2 built, 0 reused, 0 rebuilt" in out
    assert "kinematic models: 2 compiled, 0 kept" in out
    assert "mujoco models: 2 compiled, 0 kept" in out
    assert len(list(tmp_path.glob("*/models/*/course-*.npz"))) == 4  # 2 courses x 2 backends
    entry = next(tmp_path.glob("*/course-6.npz"))
    entry.write_bytes(entry.read_bytes()[:-10])
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "rebuilt course 6: unreadable" in out and "0 built, 1 reused, 1 rebuilt" in out
    assert "mujoco models: 0 compiled, 2 kept" in out
    # the env with the same arguments finds the set ready
    env = gym.make("cdslm_gym/ObstacleCourse-v1", backend="kinematic", num_courses=2,
                   start_course=5, course_kind="pipe", course_cache=tmp_path)
    report = env.unwrapped.task.ensure_courses(verify=True, quiet=True)
    assert report.reused == [5, 6]
    env.close()
    for bad, msg in ((["--num-courses", "0"], "--num-courses must be >= 1"),
                     (["--num-courses", "1", "--workers", "0"], "--workers must be >= 1"),
                     (["--num-courses", "1", "--kind", "maze"], "course_kind must be one of")):
        with pytest.raises(SystemExit) as exc:
            cli.main(["courses", "build", "--cache-dir", str(tmp_path), *bad])
        assert exc.value.code == 2
        assert msg in capsys.readouterr().err


def test_no_pickle_in_an_entry(tmp_path):
    cache = _cache(tmp_path)
    cache.store(0, cache.builder(0))
    with np.load(cache.entry_path(0), allow_pickle=False) as z:
        for name in z.files:
            assert z[name].dtype != object
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cache.read(0)
    assert os.path.getsize(cache.entry_path(0)) > 0


def test_bench_env_prints_the_cached_set_rows(tmp_path, capsys):
    assert cli.main(["courses", "build", "--env-id", "cdslm_gym/ObstacleCourse-v0",
                     "--num-courses", "2", "--workers", "1", "--cache-dir", str(tmp_path),
                     "--quiet"]) == 0
    capsys.readouterr()
    assert cli.main(["bench", "env", "--steps", "10", "--rounds", "1", "--no-subproc",
                     "--num-envs", "0", "--course-cache", str(tmp_path),
                     "--cached-courses", "2", "--course-reuse", "4"]) == 0
    out = capsys.readouterr().out
    assert out.count("num_courses=2 cached") == 2
    assert "cached set beside the pool" in out and "failed" not in out
    assert "mean reset ms" in out
    rows = [line.split() for line in out.splitlines()
            if line.startswith("cdslm_gym/ObstacleCourse-v0") and len(line.split()) == 9]
    assert [tuple(r[1:4]) for r in rows] == [
        (backend, actions, reuse) for backend in ("kinematic", "mujoco")
        for actions in ("random", "baseline") for reuse in ("1", "4")]
    assert "0 built" not in out  # nothing was built during the bench: the set was ready
    with pytest.raises(SystemExit):
        cli.main(["bench", "env", "--cached-courses", "0"])
    with pytest.raises(SystemExit):
        cli.main(["bench", "env", "--course-reuse", "0.5"])
    assert "--course-reuse must be a finite number >= 1" in capsys.readouterr().err


def test_background_build_plays_the_same_episodes_and_fills_the_set(tmp_path):
    """course_build="background": the first reset does not wait for the set; the episodes
    equal the plain pool's to the bit (a course the env needs first is built on the spot,
    taken from the workers' queue), and the workers fill in every entry; without a cache
    the option is refused."""
    import time

    kw = dict(backend="kinematic", num_courses=4, course_kind="pipe")
    plain = gym.make("cdslm_gym/ObstacleCourse-v1", **kw)
    want = _episodes(plain)
    plain.close()
    env = gym.make("cdslm_gym/ObstacleCourse-v1", **kw, course_cache=tmp_path,
                   course_workers=2, course_progress=False, course_build="background")
    assert _episodes(env) == want
    task = env.unwrapped.task
    build = task.background
    assert build is not None and build.total <= 4
    deadline = time.monotonic() + 120
    while build.running and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not build.running and not build.errors
    assert task.ensure_courses(verify=True, quiet=True).reused == [0, 1, 2, 3]
    env.close()
    with pytest.raises(ValueError, match="course_build='background' has no effect without"):
        ObstacleCourseEnv(backend="kinematic", num_courses=2, course_build="background")
    with pytest.raises(ValueError, match="course_build must be one of"):
        ObstacleCourseEnv(backend="kinematic", num_courses=2, course_cache=tmp_path,
                          course_build="later")


@settings(max_examples=40, deadline=None)
@given(shapes=st.lists(st.lists(st.integers(0, 5), max_size=3), min_size=1, max_size=4),
       dtype=st.sampled_from(["<f8", "<i8", "|u1", "<f4", "|b1"]), seed=st.integers(0, 99))
def test_the_entry_reader_reads_what_numpy_writes(tmp_path_factory, shapes, dtype, seed):
    """The cache's own reader of an uncompressed ``.npz`` returns numpy.load's arrays
    (values, dtypes, shapes), each a writable, aligned copy; a byte flipped in any
    array's data is a checksum mismatch."""
    rng = np.random.default_rng(seed)
    arrays = {f"a{i}": (rng.normal(size=tuple(s)) * 50).astype(dtype)
              for i, s in enumerate(shapes)}
    arrays["header"] = np.array('{"entry": "x"}')
    p = tmp_path_factory.mktemp("npz") / "e.npz"
    np.savez(p, **arrays)
    got = cc._stored_arrays(bytearray(p.read_bytes()))
    with np.load(p) as z:
        assert sorted(got) == sorted(z.files)
        for name in z.files:
            want = z[name]
            assert got[name].dtype == want.dtype and got[name].shape == want.shape
            assert np.array_equal(got[name], want)
            assert got[name].flags.writeable and got[name].flags.aligned
    raw = bytearray(p.read_bytes())
    with zipfile.ZipFile(p) as z:
        info = max(z.infolist(), key=lambda i: i.file_size)
    at = info.header_offset
    start = at + 30 + len(info.filename) + int.from_bytes(raw[at + 28:at + 30], "little")
    raw[start + info.file_size - 1] ^= 0x01  # the array's last data byte
    with pytest.raises(cc.StaleEntry, match="checksum mismatch"):
        cc._stored_arrays(raw)


def test_a_compressed_entry_is_refused_not_misread(tmp_path):
    p = tmp_path / "e.npz"
    np.savez_compressed(p, a=np.arange(9.0), header=np.array("{}"))
    with pytest.raises(cc.StaleEntry, match="not a stored .npy"):
        cc._stored_arrays(bytearray(p.read_bytes()))


def _course_indices(env, resets, seed=0):
    env.reset(seed=seed)
    out = [env.unwrapped.course_index]
    for _ in range(resets):
        env.reset()
        out.append(env.unwrapped.course_index)
    return out


def test_course_reuse_one_is_the_plain_pool_and_more_replays_what_is_in_memory(tmp_path,
                                                                             monkeypatch):
    """course_reuse=1 draws the same courses as the default; R > 1 replays a course in
    memory (never one outside it) with probability 1 - 1/R, so the distinct courses met
    are about 1/R of the resets and a reset reads the disk about 1/R of the time; with a
    cache the episodes are those of the in-memory pool with the same R."""
    from cdslm_gym.envs.tasks import obstacle_course as oc

    kw = dict(backend="kinematic", course_kind="pipe", course_physics=False)
    # the pool's courses built quickly (pipes, not checked in MuJoCo)
    monkeypatch.setattr(oc.CourseBuilder, "__call__", lambda self, k: make_obstacle_course(
        np.random.default_rng(k), robot=R, kind="pipe", verify=False))
    monkeypatch.setattr(oc.CourseBuilder, "make", lambda self, rng: make_obstacle_course(
        rng, robot=R, kind="pipe", verify=False))
    plain = _course_indices(gym.make("cdslm_gym/ObstacleCourse-v1", num_courses=10_000, **kw),
                            30)
    one = _course_indices(gym.make("cdslm_gym/ObstacleCourse-v1", num_courses=10_000,
                                   course_reuse=1, **kw), 30)
    assert one == plain and len(set(plain)) == 31  # (no repeat among 31 of 10,000)

    resets, reuse = 400, 8.0
    env = gym.make("cdslm_gym/ObstacleCourse-v1", num_courses=10_000, course_reuse=reuse, **kw)
    env.reset(seed=0)
    seen, replays, fresh = set(), 0, 0
    for _ in range(resets):
        before = set(env.unwrapped.courses)
        env.reset()
        k = env.unwrapped.course_index
        replays += k in before
        fresh += k not in before
        seen.add(k)
    assert fresh == len(seen) - 1 or fresh == len(seen)  # (the first course came before)
    # binomial(400, 1/8): mean 50, sd 6.6
    assert 30 <= fresh <= 70 and replays == resets - fresh
    assert env.unwrapped.course_reuse == reuse
    want = _course_indices(env, 60, seed=3)
    env.close()

    calls = []
    cached = gym.make("cdslm_gym/ObstacleCourse-v1", num_courses=10_000, course_reuse=reuse,
                      course_cache=tmp_path, course_memory=1000, course_workers=1,
                      course_build="background", course_progress=False, **kw)
    cache = cached.unwrapped.disk_cache
    real_get = cache.get
    monkeypatch.setattr(cache, "get", lambda k: calls.append(k) or real_get(k))
    assert _course_indices(cached, 60, seed=3) == want
    assert len(calls) == len(set(want)) < 20  # each distinct course read from disk once
    workers = list(cached.unwrapped.task.background._pool._processes.values())
    assert workers
    cached.close()
    assert not any(w.is_alive() for w in workers)  # no build worker left behind


def test_course_reuse_is_checked_before_any_work(tmp_path):
    make = ObstacleCourseEnv
    with pytest.raises(ValueError, match="course_reuse=4.0 needs a pool of courses"):
        make(backend="kinematic", course_reuse=4.0)
    with pytest.raises(ValueError, match="course_reuse must be >= 1.0, got 0.5"):
        make(backend="kinematic", num_courses=2, course_reuse=0.5)
    with pytest.raises(ValueError, match="course_reuse must be finite"):
        make(backend="kinematic", num_courses=2, course_reuse=float("inf"))
    with pytest.raises(TypeError, match="course_reuse must be a real number"):
        make(backend="kinematic", num_courses=2, course_reuse="8")


def test_vector_arms_share_the_default_course_memory(tmp_path):
    """The arms of a vector env on a cached set of more than 64 courses keep
    64 // num_envs courses each; on a pool of at most 64 the whole pool while the arms'
    simulators number at most 256 (256 // num_envs each); or the course_memory given."""
    from cdslm_gym.envs.vector import vector_course_memory

    for courses, n, memory, want in ((100, 8, None, 8), (100, 100, None, 1), (100, 4, 3, 3),
                                     (4, 64, None, 4), (4, 100, None, 2), (64, 8, None, 32),
                                     (2, 3, None, 2), (65, 8, None, 8)):
        kw = dict(backend="mujoco", num_courses=courses, course_cache=tmp_path,
                  course_progress=False)
        extra = {} if memory is None else {"course_memory": memory}
        if memory is None:
            assert vector_course_memory(n, courses) == want
        if n > 8:
            continue  # the rule, without making the many arms
        envs = gym.make_vec("cdslm_gym/ObstacleCourse-v1", n,
                            vectorization_mode="vector_entry_point", **kw, **extra)
        assert [e.unwrapped.course_memory for e in envs.envs] == [want] * n
        envs.close()
    assert not any(tmp_path.iterdir())  # nothing built before a reset
    with pytest.raises(ValueError, match="num_courses must be"):
        vector_course_memory(8, 0)
    with pytest.raises(TypeError, match="num_courses must be an int"):
        gym.make_vec("cdslm_gym/ObstacleCourse-v1", 2, vectorization_mode="vector_entry_point",
                     backend="mujoco", num_courses="4", course_cache=tmp_path)


def test_readers_of_one_entry_share_its_course_until_it_is_rewritten(tmp_path):
    """CourseCache.get returns one object per entry to every reader in the process while
    one holds it (the arms of a vector env share a pool's courses), freed with the last
    holder; an entry rewritten since is read again, and one modified within the last
    second is not shared (its time stamp may not have ticked)."""
    import gc
    import os
    import time

    cache = _cache(tmp_path)
    cache.ensure([0], workers=1, quiet=True)
    entry = cache.entry_path(0)
    fresh_a, fresh_b = cache.get(0), _cache(tmp_path).get(0)
    assert fresh_a is not fresh_b  # just written: each reader its own
    old = time.time_ns() - 10**10
    os.utime(entry, ns=(old, old))
    a = cache.get(0)
    b = _cache(tmp_path).get(0)  # another env's cache of the same set
    assert a is b
    _same_course(a, fresh_a)
    cache.store(0, a)  # rewritten (a new file moved into place)
    os.utime(entry, ns=(old + 1, old + 1))
    c = cache.get(0)
    assert c is not a
    _same_course(a, c)
    assert cache.get(0) is c
    held = [k for k in cc._READ_COURSES.keys() if k[0] == os.path.realpath(entry)]
    assert len(held) == 2  # a's entry and c's, while they are held
    del a, b, c, fresh_a, fresh_b
    gc.collect()
    assert not [k for k in cc._READ_COURSES.keys() if k[0] == os.path.realpath(entry)]
