"""An on-disk cache of courses (:class:`CourseCache`): each course of a set is built once,
stored as one uncompressed ``.npz`` file (numpy arrays and a JSON header, no pickle
anywhere; ``numpy.load`` reads it) and read back by later runs, equal to the built course
to the bit. Entries are uncompressed (about 680 kB a course, 6.8 GB for 10,000) because a
training run reads one at nearly every reset: a read takes about 0.5 ms, against 6 ms for
a compressed one through ``numpy.load``.

A *set* is every course that one list of shaping arguments makes: ``key_args``, a plain
mapping (JSON values) of everything that shapes a course besides its index (the course
kind, the clearance, the robot, the physics the course is designed in, ...; the
environments write it, :meth:`~cdslm_gym.envs.tasks.obstacle_course.ObstacleCourse.course_key`),
together with :data:`FORMAT_VERSION`, this package's and MuJoCo's versions. Its folder is
``<directory>/<set key>``, the set key being a SHA-256 of those; course ``k`` is the file
``course-<k>.npz`` in it. Each entry carries its format version, set key, index and
shaping arguments, and every member (array) the zip's CRC-32 of its bytes, checked at
every read with the member's name in its local header: an entry of another
format version or other arguments (stale), or one that cannot be read or whose checksum
disagrees (corrupted: truncated, a byte flipped), is never used; it is rebuilt and
replaced, and the rebuild reported (:class:`BuildReport`, and a ``UserWarning`` where it
happens at load). Entries are written to a temporary file in the same folder and moved
into place with ``os.replace``, so that builders running side by side, or a build
interrupted, never leave half an entry under an entry's name.

Missing entries are built by :meth:`CourseCache.ensure` in ``workers`` processes
(``concurrent.futures.ProcessPoolExecutor``, each process writing its entries) with a
progress bar (tqdm). The builder is any picklable callable ``index -> Course``.

The default folder is ``$CDSLM_GYM_CACHE`` if set, else ``$XDG_CACHE_HOME/cdslm_gym/courses``
(``~/.cache/cdslm_gym/courses``).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import re
import tempfile
import time
import warnings
import weakref
import zipfile
import zlib
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path as FilePath

import numpy as np

from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.courses.course import COURSE_DESIGNERS, Course
from cdslm_gym.courses.paths import path_from_dict
from cdslm_gym.sim.scene import Scene, obstacle_from_dict, to_plain
from cdslm_gym.tipfollow import ReferenceTable

__all__ = ["FORMAT_VERSION", "CourseCache", "BuildReport", "BackgroundBuild", "default_cache_dir",
           "set_key", "model_key", "course_to_arrays", "course_from_arrays"]

#: The courses read from entries by :meth:`CourseCache.get` and still held somewhere in
#: this process (weakly: a course is freed when no env keeps it), keyed by the entry
#: file's real path, size, modification time (ns) and inode, and the robot's repr.
_READ_COURSES: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
#: How long before it is read an entry must have been last modified for its course to be
#: shared (ns).
_SETTLED_NS = 1_000_000_000

#: Version of the entry format (and of what an entry means). Bump it whenever an entry
#: written before would be read differently, or the courses a set's arguments make change:
#: every entry of another version is stale and rebuilt. 2: uncompressed, each member's
#: CRC-32 checked (1: compressed, with a BLAKE2b checksum member).
FORMAT_VERSION = 2

_ENV_VAR = "CDSLM_GYM_CACHE"
_DERIVED = "derived_"  # the prefix of a model entry's derived arrays
#: The reference table's arrays an entry holds, by entry name and attribute.
_TABLE_ARRAYS = (("table_feeds", "feeds"), ("table_joint_angles", "joint_angles"),
                 ("table_key_points", "key_points"), ("table_tip_arcs", "tip_arcs"),
                 ("table_tip_errors", "tip_errors"))


def default_cache_dir() -> FilePath:
    """The default cache folder: ``$CDSLM_GYM_CACHE``, else
    ``$XDG_CACHE_HOME/cdslm_gym/courses`` (``~/.cache/cdslm_gym/courses``)."""
    env = os.environ.get(_ENV_VAR)
    if env:
        return FilePath(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join("~", ".cache")
    return FilePath(base).expanduser() / "cdslm_gym" / "courses"


def _versions() -> dict:
    import mujoco

    import cdslm_gym

    return {"format": FORMAT_VERSION, "cdslm_gym": cdslm_gym.__version__,
            "mujoco": mujoco.__version__}


def _canonical(key_args: Mapping) -> str:
    """``key_args`` as canonical JSON (sorted keys, exact float repr); TypeError for a
    value JSON cannot hold."""
    if not isinstance(key_args, Mapping):
        raise TypeError(f"key_args must be a mapping, got {type(key_args).__name__}")
    try:
        return json.dumps(to_plain(dict(key_args)), sort_keys=True, allow_nan=True)
    except TypeError as exc:
        raise TypeError(f"key_args must hold plain values (numbers, str, bool, None, lists, "
                        f"dicts): {exc}") from None


def set_key(key_args: Mapping, *, version: int = FORMAT_VERSION) -> str:
    """The SHA-256 (hex) of a set's shaping arguments and the format version (and this
    package's and MuJoCo's versions): the set's folder name."""
    header = dict(_versions(), format=version)
    text = json.dumps({"versions": header, "args": json.loads(_canonical(key_args))},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def model_key(settings: Mapping) -> str:
    """The key of one kind of compiled model of a set's courses: a SHA-256 (hex) of
    ``settings`` (plain values: every argument the model is built from besides the course,
    e.g. the backend's water, drive physics and solver options), :data:`FORMAT_VERSION`,
    this package's and MuJoCo's versions (an MJB file is MuJoCo's own, version-bound)."""
    text = json.dumps({"versions": dict(_versions(), format=FORMAT_VERSION),
                       "settings": json.loads(_canonical(settings))}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


# ---------------------------------------------------------------------- one course
def course_to_arrays(course: Course) -> tuple[dict, dict[str, np.ndarray]]:
    """A course as ``(header, arrays)``: a plain dict (its :meth:`Course.to_dict`, the
    reference table's spacing and max feed) and float64 arrays (the reference table's
    feeds, joint angles, key points, tip arcs and tip errors; the extra configurations),
    from which :func:`course_from_arrays` makes the same course."""
    table = course.reference_table
    if table is None:
        raise ValueError("a course needs its reference_table to be cached (made by "
                         "make_obstacle_course), got one without")
    header = course.to_dict()
    header.pop("robot")  # the set's robot (its key) is the one read back
    header["table"] = {"spacing": float(table.spacing), "max_feed": float(table.max_feed)}
    arrays = {name: np.ascontiguousarray(getattr(table, attr), dtype=np.float64)
              for name, attr in _TABLE_ARRAYS}
    if course.extra_configurations is not None:
        feeds, angles = course.extra_configurations
        arrays["extra_feeds"] = np.ascontiguousarray(feeds, dtype=np.float64)
        arrays["extra_angles"] = np.ascontiguousarray(angles, dtype=np.float64)
    # the path's dense grid: read back without the arc-length integrals
    arrays["path_params"], arrays["path_arcs"] = course.path.tabulation
    return header, arrays


def course_from_arrays(header: Mapping, arrays: Mapping[str, np.ndarray],
                       robot: RobotConfig) -> Course:
    """The course :func:`course_to_arrays` wrote (for ``robot``): its path rebuilt from its
    parameters (:func:`~cdslm_gym.courses.path_from_dict`, the designers' own
    construction), its obstacles from their dicts, its reference table from the arrays
    (:meth:`ReferenceTable.from_arrays <cdslm_gym.tipfollow.ReferenceTable.from_arrays>`);
    the same floats as the built course's."""
    robot = as_robot(robot)
    kind = header["kind"]
    if kind not in COURSE_DESIGNERS:
        raise ValueError(f"entry kind must be one of {tuple(COURSE_DESIGNERS)}, got {kind!r}")
    spec = dict(header["path"])
    tabulation = (arrays["path_params"], arrays["path_arcs"]) if "path_params" in arrays \
        else None  # (entries written before the grid was stored tabulate it here)
    path = path_from_dict(spec, tabulation=tabulation)
    scene = Scene(obstacles=tuple(obstacle_from_dict(dict(o)) for o in header["obstacles"]))
    t = header["table"]
    table = ReferenceTable.from_arrays(
        path, robot, max_feed=t["max_feed"], spacing=t["spacing"],
        **{attr: arrays[name] for name, attr in _TABLE_ARRAYS})
    extra = None
    if "extra_feeds" in arrays:
        extra = (arrays["extra_feeds"], arrays["extra_angles"])
    return Course(kind, path, scene, float(header["max_feed"]), float(header["clearance"]),
                  robot, None, spec, float(header["min_clearance"]), table, extra)


def _check_fields(entry: Mapping, want: Mapping, names: tuple[str, ...]) -> None:
    """StaleEntry where ``entry`` disagrees with ``want`` on one of ``names``."""
    for name in names:
        if entry.get(name) != want[name]:
            raise StaleEntry(f"stale: its {name} {entry.get(name)!r} is not {want[name]!r}")


def _write_entry(target: FilePath, text: str, arrays: Mapping[str, np.ndarray]) -> None:
    """``arrays`` with the header ``text`` as one uncompressed ``.npz`` at ``target`` (each
    member carries the zip's CRC-32 of its bytes), written atomically: a temporary file in
    its folder, flushed to disk, then ``os.replace`` (removed where anything fails)."""
    payload = dict(arrays, header=np.array(text))
    fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **payload)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


#: A ``.npy`` header as ``numpy.lib.format`` writes it (version 1-3).
_NPY_HEADER = re.compile(r"\{'descr': '([<>|][a-zA-Z]\d+)', 'fortran_order': False, "
                         r"'shape': \(((?:\d+, ?)*\d*)\), \}\s*")


def _stored_arrays(raw: bytearray) -> dict[str, np.ndarray]:
    """The arrays of an uncompressed ``.npz`` held in ``raw``, each member's CRC-32 and
    local name checked against the zip's directory, read without ``numpy.load``'s
    per-member overhead (about 0.5 ms for a course's 680 kB, against 3.7 ms); each array
    a fresh, aligned, writable copy.

    Raises:
        StaleEntry: not a zip, a member compressed or not an ``.npy``, a name or CRC-32
            that disagrees, a header this reader does not know (why in the message).
    """
    try:
        members = zipfile.ZipFile(io.BytesIO(raw)).infolist()
    except (zipfile.BadZipFile, ValueError, OSError) as exc:
        raise StaleEntry(f"unreadable ({type(exc).__name__}: {exc})") from None
    view = memoryview(raw)
    arrays = {}
    for info in members:
        name = info.filename
        if info.compress_type != zipfile.ZIP_STORED or not name.endswith(".npy"):
            raise StaleEntry(f"unreadable (member {name!r} is not a stored .npy)")
        at = info.header_offset
        n_name = int.from_bytes(raw[at + 26:at + 28], "little")
        n_extra = int.from_bytes(raw[at + 28:at + 30], "little")
        if raw[at:at + 4] != b"PK\x03\x04" or raw[at + 30:at + 30 + n_name] != name.encode():
            raise StaleEntry(f"checksum mismatch (corrupted: the local header of {name!r})")
        start = at + 30 + n_name + n_extra
        data = view[start:start + info.file_size]
        if len(data) != info.file_size or zlib.crc32(data) != info.CRC:
            raise StaleEntry(f"checksum mismatch (corrupted: {name!r})")
        arrays[name[:-4]] = _npy_array(data, name)
    return arrays


def _npy_array(data: memoryview, name: str) -> np.ndarray:
    """The array of one ``.npy`` file's bytes (a copy); StaleEntry where its header is not
    one :data:`_NPY_HEADER` reads."""
    if bytes(data[:6]) != b"\x93NUMPY" or data[6] not in (1, 2, 3):
        raise StaleEntry(f"unreadable ({name!r} is not an .npy)")
    width = 2 if data[6] == 1 else 4
    length = int.from_bytes(data[8:8 + width], "little")
    offset = 8 + width + length
    m = _NPY_HEADER.fullmatch(bytes(data[8 + width:offset]).decode("latin1"))
    if m is None:
        raise StaleEntry(f"unreadable (the .npy header of {name!r})")
    dtype = np.dtype(m.group(1))
    shape = tuple(int(d) for d in m.group(2).replace(" ", "").split(",") if d)
    count = math.prod(shape)
    if len(data) - offset != count * dtype.itemsize:
        raise StaleEntry(f"unreadable ({name!r} holds {len(data) - offset} bytes, not "
                         f"{count * dtype.itemsize})")
    return np.frombuffer(data, dtype=dtype, count=count, offset=offset).reshape(shape).copy()


class StaleEntry(Exception):
    """An entry that is not the one asked for, or cannot be read (why in the message)."""


@dataclass
class BuildReport:
    """What :meth:`CourseCache.ensure` did: the indices ``built`` (missing), ``reused``
    (valid entries) and ``rebuilt`` (``{index: why}``, stale or corrupted entries), and the
    wall time (s)."""

    built: list = field(default_factory=list)
    reused: list = field(default_factory=list)
    rebuilt: dict = field(default_factory=dict)
    seconds: float = 0.0

    def summary(self) -> str:
        """One line: counts and time."""
        return (f"{len(self.built)} built, {len(self.reused)} reused, {len(self.rebuilt)} "
                f"rebuilt (stale or corrupted) in {self.seconds:.1f} s")


class CourseCache:
    """The on-disk courses of one set (see the module).

    Args:
        key_args: every argument that shapes a course besides its index (plain values).
        builder: a picklable callable ``index -> Course`` (run in worker processes).
        robot: the robot of the set's courses (the one read-back courses carry).
        directory: the cache root (str or path-like), default :func:`default_cache_dir`;
            the set lives in ``directory / set key``.
    """

    def __init__(self, key_args: Mapping, builder: Callable[[int], Course], *,
                 robot: RobotConfig | None = None, directory=None):
        self._args_text = _canonical(key_args)
        self.key_args = json.loads(self._args_text)
        if not callable(builder):
            raise TypeError(f"builder must be callable (index -> Course), got "
                            f"{type(builder).__name__}")
        self.builder = builder
        self.robot = as_robot(robot)
        if directory is None:
            directory = default_cache_dir()
        elif not isinstance(directory, str | os.PathLike):
            raise TypeError(f"directory must be a str, a path-like or None, got "
                            f"{type(directory).__name__}")
        elif not str(directory):
            raise ValueError("directory must be a folder name, got ''")
        self.root = FilePath(directory).expanduser()
        self.key = set_key(self.key_args)
        self.directory = self.root / self.key

    # ------------------------------------------------------------------ entries
    def entry_path(self, index: int) -> FilePath:
        """The file of course ``index``."""
        return self.directory / f"course-{_check_index(index)}.npz"

    def _header(self, index: int) -> dict:
        return {"versions": _versions(), "set_key": self.key, "index": int(index),
                "key_args": self.key_args}

    def store(self, index: int, course: Course) -> FilePath:
        """Write course ``index`` atomically (a temporary file in the set's folder, then
        ``os.replace``); returns its file."""
        target = self.entry_path(index)
        header, arrays = course_to_arrays(course)
        text = json.dumps({"entry": self._header(index), "course": to_plain(header)},
                          sort_keys=True, allow_nan=True)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._write_set_file()
        _write_entry(target, text, arrays)
        return target

    def _write_set_file(self) -> None:
        """``set.json`` beside the entries: the set's arguments and versions, for people
        (never read back)."""
        p = self.directory / "set.json"
        if p.exists():
            return
        text = json.dumps({"versions": _versions(), "key_args": self.key_args}, indent=1,
                          sort_keys=True)
        fd, tmp = tempfile.mkstemp(prefix="set.json.", suffix=".tmp", dir=self.directory)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, p)

    def read(self, index: int) -> Course:
        """Course ``index`` from its entry, checked: its checksum, format version, set key,
        index and shaping arguments.

        Raises:
            FileNotFoundError: no entry.
            StaleEntry: the entry is stale or corrupted (why in the message).
        """
        return self._read(index)[0]

    def _read(self, index: int) -> tuple[Course, bool]:
        """:meth:`read`, and whether the entry lacks its path's dense grid (written
        before entries held it: :meth:`get` rewrites it with the grid)."""
        data, arrays = self._read_checked(self.entry_path(index))
        try:
            entry, header = data["entry"], data["course"]
        except (KeyError, TypeError) as exc:
            raise StaleEntry(f"bad header ({exc})") from None
        _check_fields(entry, self._header(index), ("versions", "set_key", "index", "key_args"))
        try:
            course = course_from_arrays(header, arrays, self.robot)
        except (KeyError, ValueError, TypeError) as exc:
            raise StaleEntry(f"bad course in the entry ({type(exc).__name__}: {exc})") \
                from None
        return course, "path_params" not in arrays

    @classmethod
    def _read_checked(cls, p: FilePath) -> tuple[object, dict]:
        """An entry file's JSON header and its arrays, every member's CRC-32 checked.

        Raises:
            FileNotFoundError: no file.
            StaleEntry: unreadable, without its header, a checksum that disagrees, or a
                header that is not JSON."""
        arrays = cls._read_arrays(p)
        text = arrays.pop("header")
        try:
            return json.loads(text), arrays
        except ValueError as exc:
            raise StaleEntry(f"bad header ({exc})") from None

    @staticmethod
    def _read_arrays(p: FilePath) -> dict:
        """An entry file's arrays (:func:`_stored_arrays`), its ``header`` as str.

        Raises:
            FileNotFoundError: no file.
            StaleEntry: unreadable, corrupted, or without its header."""
        try:
            with open(p, "rb") as f:
                raw = bytearray(os.fstat(f.fileno()).st_size)
                got = f.readinto(raw)
        except FileNotFoundError:
            raise
        except OSError as exc:
            raise StaleEntry(f"unreadable ({exc})") from None
        if got != len(raw):
            raise StaleEntry(f"unreadable (read {got} of {len(raw)} bytes)")
        arrays = _stored_arrays(raw)
        try:
            header = arrays["header"]
        except KeyError:
            raise StaleEntry("no header in the entry") from None
        if header.dtype.kind != "U" or header.shape != ():
            raise StaleEntry(f"bad header (a {header.dtype} array of shape {header.shape})")
        arrays["header"] = str(header)
        return arrays

    def status(self, index: int) -> str | None:
        """None for a valid entry of course ``index``, else why not (``"missing"``, or
        :class:`StaleEntry`'s message)."""
        try:
            self.read(index)
        except FileNotFoundError:
            return "missing"
        except StaleEntry as exc:
            return str(exc)
        return None

    def get(self, index: int) -> Course:
        """Course ``index``: read from its entry, or built here and stored where it is
        missing, stale or corrupted (a ``UserWarning`` names the entry and why).

        Courses are values (frozen, never changed after they are made), so every env of
        the process that gets the same entry gets one object while any of them holds it
        (:data:`_READ_COURSES`, keyed by the entry file's path, size, modification time
        and inode and by the robot): the arms of a vector env that play one pool share
        its courses' arrays and derived tables instead of reading and keeping a copy
        each. An entry rewritten since is a new key, read and checked again; one
        modified less than :data:`_SETTLED_NS` (1 s) before it was read is not shared
        (as git's "racy" index entries: a file's time stamp ticks coarsely, so a rewrite
        of the same size in place within the tick would keep its key)."""
        entry = self.entry_path(index)
        shared_key = None
        try:
            st = os.stat(entry)
        except OSError:
            pass
        else:
            key = (os.path.realpath(entry), st.st_size, st.st_mtime_ns, st.st_ino,
                   repr(self.robot))
            course = _READ_COURSES.get(key)
            if course is not None:
                return course
            if time.time_ns() - st.st_mtime_ns > _SETTLED_NS:
                shared_key = key
        try:
            course, upgrade = self._read(index)
        except FileNotFoundError:
            pass
        except StaleEntry as exc:
            warnings.warn(f"course cache entry {self.entry_path(index)} is not usable "
                          f"({exc}): rebuilding it", stacklevel=2)
        else:
            if upgrade:  # the same course, its path's grid now stored (a read-only cache
                with contextlib.suppress(OSError):  # stays as it is)
                    self.store(index, course)
            elif shared_key is not None:
                _READ_COURSES[shared_key] = course
            return course
        course = self.builder(index)
        self.store(index, course)
        return course

    # ------------------------------------------------------------------ compiled models
    def model_path(self, index: int, model_key: str) -> FilePath:
        """The file of course ``index``'s compiled MuJoCo model for the model settings
        ``model_key`` (:func:`model_key`): ``models/<model key>/course-<index>.npz``."""
        if not (isinstance(model_key, str) and model_key.isalnum()):
            raise ValueError(f"model_key must be an alphanumeric str, got {model_key!r}")
        return self.directory / "models" / model_key / f"course-{_check_index(index)}.npz"

    def read_model(self, index: int, model_key: str, *, derived: bool = False):
        """Course ``index``'s stored model (a ``mujoco.MjModel`` from its MJB bytes) for
        ``model_key``, checked as entries are (CRC-32s, versions, set key, index, model
        key); None where there is none. With ``derived``: ``(model, arrays)``, ``arrays``
        the named arrays stored with it (:meth:`store_model`), or None where there is no
        model. A stale or corrupted one is removed with a ``UserWarning`` (its caller
        compiles the model and stores it anew)."""
        import mujoco

        p = self.model_path(index, model_key)
        try:
            entry, arrays = self._read_checked(p)
            if not isinstance(entry, dict):
                raise StaleEntry(f"bad header ({entry!r})")
            _check_fields(entry, dict(self._header(index), model_key=model_key),
                          ("versions", "set_key", "index", "model_key"))
            try:
                model = mujoco.MjModel.from_binary_path(
                    "model.mjb", {"model.mjb": arrays.pop("mjb").tobytes()})
            except (KeyError, ValueError) as exc:
                raise StaleEntry(f"bad model ({type(exc).__name__}: {exc})") from None
        except FileNotFoundError:
            return (None, None) if derived else None
        except StaleEntry as exc:
            warnings.warn(f"course cache model {p} is not usable ({exc}): compiling it "
                          f"again", stacklevel=2)
            with contextlib.suppress(OSError):
                p.unlink()
            return (None, None) if derived else None
        if not derived:
            return model
        return model, {name[len(_DERIVED):]: a for name, a in arrays.items()
                       if name.startswith(_DERIVED)}

    def store_model(self, index: int, model_key: str, model, derived=None) -> FilePath:
        """Write course ``index``'s compiled ``model`` (MJB bytes, ``mujoco.mj_saveModel``)
        for ``model_key`` atomically, with ``derived``: named numeric arrays computed from
        this model that its users would otherwise compute again (the env's distance
        query's geometry); returns its file."""
        import mujoco

        arrays = {}
        for name, a in ({} if derived is None else dict(derived)).items():
            a = np.asarray(a)
            if not (isinstance(name, str) and name.isidentifier()) or a.dtype.kind not in "biuf":
                raise ValueError(f"derived arrays must be named by identifiers and numeric, "
                                 f"got {name!r} of dtype {a.dtype}")
            arrays[_DERIVED + name] = np.ascontiguousarray(a)
        target = self.model_path(index, model_key)
        mjb = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
        mujoco.mj_saveModel(model, None, mjb)
        arrays["mjb"] = mjb
        text = json.dumps(dict(self._header(index), model_key=model_key), sort_keys=True)
        target.parent.mkdir(parents=True, exist_ok=True)
        _write_entry(target, text, arrays)
        return target

    # ------------------------------------------------------------------ sets
    def ensure(self, indices: Iterable[int], *, workers: int | None = None,
               quiet: bool = False, verify: bool = True) -> BuildReport:
        """Make every entry of ``indices`` valid: missing ones built, stale or corrupted
        ones (``verify``: each entry read and checked, about 2 ms each; else only missing
        files count) rebuilt, in ``workers`` processes (default ``os.cpu_count()``; 1: in
        this process) with a progress bar (none if ``quiet``)."""
        indices = [_check_index(i) for i in indices]
        workers = _check_workers(workers)
        if not isinstance(quiet, bool) or not isinstance(verify, bool):
            raise TypeError(f"quiet and verify must be bools, got {quiet!r}, {verify!r}")
        t0 = time.perf_counter()
        self._sweep_temporaries()
        report = BuildReport()
        todo = []
        for i in dict.fromkeys(indices):
            why = self.status(i) if verify else (
                None if self.entry_path(i).is_file() else "missing")
            if why is None:
                report.reused.append(i)
            else:
                todo.append(i)
                if why == "missing":
                    report.built.append(i)
                else:
                    report.rebuilt[i] = why
        if todo:
            self._build(todo, workers, quiet)
        report.seconds = time.perf_counter() - t0
        return report

    def build_in_background(self, indices: Iterable[int], *,
                            workers: int | None = None) -> BackgroundBuild:
        """Start building the missing entries of ``indices`` (no file yet) in ``workers``
        processes (default ``os.cpu_count()``; the platform's default start method, as
        :meth:`ensure`'s) and return at once: a :class:`BackgroundBuild` that the caller
        asks (:meth:`BackgroundBuild.claim`) before it reads an entry, and closes."""
        indices = [_check_index(i) for i in indices]
        workers = _check_workers(workers)
        self._sweep_temporaries()
        todo = [i for i in dict.fromkeys(indices) if not self.entry_path(i).is_file()]
        return BackgroundBuild(self, todo, workers)

    def _sweep_temporaries(self, age: float = 3600.0) -> None:
        """Remove temporary files older than ``age`` s from the set's folder: left by a
        builder killed while writing (an entry takes well under a second to write, so a
        builder still running owns none that old); never an entry."""
        if not self.directory.is_dir():
            return
        now = time.time()
        for p in self.directory.glob("*.tmp"):
            with contextlib.suppress(OSError):
                if now - p.stat().st_mtime > age:
                    p.unlink()

    def _build(self, todo: list[int], workers: int, quiet: bool) -> None:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(todo), desc="building courses", unit="course", disable=quiet)
        try:
            if workers == 1 or len(todo) == 1:
                for i in todo:
                    self.store(i, self.builder(i))
                    bar.update()
                return
            with ProcessPoolExecutor(max_workers=min(workers, len(todo)),
                                     initializer=_init_worker, initargs=(self,)) as pool:
                for fut in as_completed([pool.submit(_build_one, i) for i in todo]):
                    fut.result()  # a builder's error is raised here
                    bar.update()
        finally:
            bar.close()


class BackgroundBuild:
    """Entries being built by worker processes while their user goes on
    (:meth:`CourseCache.build_in_background`). Before reading entry ``k`` the user calls
    :meth:`claim`: a build of ``k`` still queued is taken back (the user builds it
    itself, as :meth:`CourseCache.get` does for a missing entry), one under way is waited
    for. :attr:`built` counts the finished builds, :attr:`total` the ones started;
    :meth:`close` stops the workers (queued builds are dropped; an entry is written
    atomically, so none is left half-written)."""

    def __init__(self, cache: CourseCache, todo: list[int], workers: int):
        self.total = len(todo)
        self.built = 0
        self.errors: dict[int, BaseException] = {}
        self._pool = None
        self._futures: dict = {}
        if not todo:
            return
        self._pool = ProcessPoolExecutor(max_workers=min(workers, len(todo)),
                                         initializer=_init_worker, initargs=(cache,))
        for i in todo:
            fut = self._futures[i] = self._pool.submit(_build_one, i)
            fut.index = i
            fut.add_done_callback(self._finished)

    def _finished(self, fut) -> None:
        if fut.cancelled():
            return
        exc = fut.exception()
        if exc is None:
            self.built += 1
        else:
            self.errors[fut.index] = exc

    def claim(self, index: int) -> None:
        """Make entry ``index`` the caller's to read: a queued build of it is cancelled
        (the caller builds it, as :meth:`CourseCache.get` builds a missing entry), a
        running one waited for. A worker that failed is noted in :attr:`errors` and the
        caller builds the entry itself (where the course cannot be built, the caller's
        own build raises the error)."""
        fut = self._futures.pop(index, None)
        if fut is not None and not fut.cancel():
            try:
                fut.result()
            except Exception as exc:  # noqa: BLE001 - the caller's build reports it
                self.errors[index] = exc

    @property
    def running(self) -> bool:
        """Whether builds are still queued or under way."""
        return any(not f.done() for f in self._futures.values())

    def close(self) -> None:
        """Stop: queued builds dropped, the builds under way finished by their workers,
        which have exited when this returns (at most one course's build each). Not
        waiting had left a worker behind, idle for ever, where its parent then left by
        ``os._exit`` (as pytest-xdist's workers do) before the pool's manager thread told
        it to stop."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


# ---------------------------------------------------------------------- worker processes
_WORKER_CACHE: CourseCache | None = None


def _init_worker(cache: CourseCache) -> None:
    global _WORKER_CACHE
    _WORKER_CACHE = cache


def _build_one(index: int) -> int:
    _WORKER_CACHE.store(index, _WORKER_CACHE.builder(index))
    return index


# ---------------------------------------------------------------------- checks
def _check_index(index) -> int:
    if isinstance(index, bool) or not isinstance(index, int | np.integer):
        raise TypeError(f"course index must be an int, got {index!r}")
    if index < 0:
        raise ValueError(f"course index must be >= 0, got {index}")
    return int(index)


def _check_workers(workers) -> int:
    if workers is None:
        return os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer):
        raise TypeError(f"workers must be an int >= 1 or None (os.cpu_count()), got "
                        f"{workers!r}")
    if not 1 <= workers <= 1024:
        raise ValueError(f"workers must be in [1, 1024] or None (os.cpu_count()), got "
                         f"{workers}")
    return int(workers)
