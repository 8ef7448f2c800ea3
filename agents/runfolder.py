"""Run folders that never lie, and observation statistics without pickle.

A run of :func:`agents.train.train` is written into a staging folder beside its target,
``<out>.incomplete/``, which holds a marker file :data:`INCOMPLETE` from the first moment.
Only when the run has finished (or was stopped with Ctrl-C and saved) is ``config.yaml``
rewritten with ``status: complete`` (``interrupted``), the marker removed and the folder
renamed into place; a previous run there is renamed away first and deleted after. So a
run folder holds either a complete run whose ``config.yaml`` describes its ``model.zip``,
or (a staging folder left by a killed or failed run) the marker, and
:func:`load_run_config` refuses it. A failed start leaves nothing.

``VecNormalize`` statistics are written as plain arrays (``vecnormalize.npz``, format
:data:`VECNORMALIZE_FORMAT`) and loaded with ``allow_pickle=False``; SB3's own
``vecnormalize.pkl`` is written beside it for SB3 tools, but never read unless the caller
trusts it explicitly (``--trust-pickle``): unpickling a file runs whatever code it holds.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import yaml

__all__ = ["INCOMPLETE", "VECNORMALIZE_FORMAT", "RunStage", "load_run_config",
           "write_run_config", "is_unfinished", "save_vecnormalize", "read_vecnormalize",
           "load_vecnormalize", "vecnormalize_file", "write_atomically"]

#: Marker file of a run folder that training has not finished.
INCOMPLETE = "INCOMPLETE"
#: Version of the ``vecnormalize.npz`` layout.
VECNORMALIZE_FORMAT = 1
#: ``status`` values of ``config.yaml`` whose run folder describes its model.
_DONE = ("complete", "interrupted")


def _is_ours(folder: Path) -> bool:
    """Whether ``folder`` is empty or a (complete or staged) run folder of agents.train."""
    return not any(folder.iterdir()) or (folder / "config.yaml").is_file() or \
        (folder / INCOMPLETE).is_file()


class RunStage:
    """The staging folder of a run into ``out``: :meth:`open` before any file is written,
    :meth:`commit` once the run is saved, :meth:`discard` on a failed start."""

    def __init__(self, out, *, overwrite: bool):
        self.out = Path(out)
        self.staging = self.out.with_name(self.out.name + ".incomplete")
        if self.out.exists():
            if not self.out.is_dir():
                raise ValueError(f"--out {str(self.out)!r} exists and is not a folder")
            if not _is_ours(self.out):
                raise ValueError(f"--out {str(self.out)!r} holds files but is not a run folder "
                                 "of agents.train; choose another --out")
            if any(self.out.iterdir()) and not overwrite:
                raise ValueError(f"--out {str(self.out)!r} already holds a run; choose "
                                 "another --out or pass --overwrite")
        if self.staging.exists() and not (self.staging.is_dir() and _is_ours(self.staging)):
            raise ValueError(f"{str(self.staging)!r} exists and is not a staging folder of "
                             "agents.train; move it away")

    def open(self) -> Path:
        """Create the staging folder (a stale one of a killed run is removed) with its
        marker; return it."""
        if self.staging.exists():
            shutil.rmtree(self.staging)
        self.staging.mkdir(parents=True)
        (self.staging / INCOMPLETE).write_text(
            f"agents.train has not finished this run (it was killed or failed); it is not "
            f"{self.out.name}/ and agents.evaluate refuses it. Train again into "
            f"{self.out} to replace it.\n")
        return self.staging

    def commit(self) -> Path:
        """Move the finished run into place (its config must say ``status: complete`` or
        ``interrupted`` by now); return the run folder."""
        (self.staging / INCOMPLETE).unlink()
        if self.out.exists():
            old = self.out.with_name(self.out.name + ".replaced")
            if old.exists():
                shutil.rmtree(old)
            os.replace(self.out, old)
            os.replace(self.staging, self.out)
            shutil.rmtree(old)
        else:
            os.replace(self.staging, self.out)
        return self.out

    def discard(self) -> None:
        """Remove the staging folder (a start that failed before training began)."""
        shutil.rmtree(self.staging, ignore_errors=True)


def is_unfinished(run_dir) -> bool:
    """Whether ``run_dir`` is a run that has not finished: a staging folder (its marker
    :data:`INCOMPLETE`: still training, or killed), or a ``config.yaml`` whose status is
    not ``complete`` / ``interrupted``."""
    run_dir = Path(run_dir)
    if (run_dir / INCOMPLETE).exists():
        return True
    try:
        cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return False
    return isinstance(cfg, dict) and not _finished(cfg)


def _finished(cfg: dict) -> bool:
    """Whether a run's config says it finished (runs of earlier versions carry no status:
    finished)."""
    return cfg.get("status", "complete") in _DONE


def load_run_config(run_dir, *, unfinished: bool = False) -> dict:
    """The ``config.yaml`` of a finished run folder; a ValueError for anything else (no
    config, an unfinished run, an unreadable file). ``unfinished``: also of a run still
    training or killed (its config is written whole before the first step, and what
    describes the env and the algorithm never changes after; the caller reads only its
    checkpoints)."""
    run_dir = Path(run_dir)
    p = run_dir / "config.yaml"
    if (run_dir / INCOMPLETE).exists() and not unfinished:
        raise ValueError(f"{run_dir} is an incomplete run: agents.train was killed or failed "
                         "before it finished; train it again")
    if not p.is_file():
        raise ValueError(f"{run_dir} is not a run folder of agents.train (no config.yaml)")
    try:
        with open(p) as fh:
            cfg = yaml.safe_load(fh)
    except yaml.YAMLError as exc:
        raise ValueError(f"{p} is not valid YAML: {_yaml_where(exc)}") from None
    if not isinstance(cfg, dict) or "algo" not in cfg or "env" not in cfg:
        raise ValueError(f"{p} is not the config of an agents.train run (no algo / env)")
    if not (_finished(cfg) or unfinished):
        raise ValueError(f"{run_dir} is an incomplete run (status {cfg['status']!r}); train "
                         "it again")
    return cfg


def write_run_config(run_dir, record: dict) -> None:
    """Write ``record`` as the run folder's ``config.yaml`` (keys in their order), the file
    :func:`load_run_config` reads; ``agents.train`` and ``agents.distill`` write it at the
    start (``status: running``) and again when the run is saved."""
    with open(Path(run_dir) / "config.yaml", "w") as fh:
        yaml.safe_dump(record, fh, sort_keys=False)


def _yaml_where(exc: Exception) -> str:
    """A YAML error as one line with its position."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{problem} at line {mark.line + 1}, column {mark.column + 1}" if mark else problem


# ----------------------------------------------------------------------------- statistics
def vecnormalize_file(pkl_path: Path) -> Path:
    """The ``.npz`` statistics file beside SB3's ``.pkl`` name."""
    return Path(pkl_path).with_suffix(".npz")


def write_atomically(path, write) -> Path:
    """``write(tmp)`` to a hidden temporary name beside ``path`` (``.<name>.<pid>.tmp``),
    then renamed onto ``path``: a file of that name is always whole, however the writer is
    killed, and only a hidden ``.tmp`` file can be left."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write(str(tmp))
    os.replace(tmp, path)
    return path


def save_vecnormalize(vn, path) -> Path:
    """Write the statistics of an SB3 ``VecNormalize`` (Box observations) as plain arrays:
    ``obs_mean``, ``obs_var``, ``obs_count``, ``ret_mean``, ``ret_var``, ``ret_count``,
    ``clip_obs``, ``clip_reward``, ``gamma``, ``epsilon``, ``norm_obs``, ``norm_reward`` and
    ``format``, whole or not at all (:func:`write_atomically`: a run killed mid-write
    leaves no truncated statistics beside its checkpoint)."""
    if isinstance(vn.obs_rms, dict):
        raise TypeError("VecNormalize of Dict observations: not supported by the npz format")

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, format=np.int64(VECNORMALIZE_FORMAT),
                     obs_mean=np.asarray(vn.obs_rms.mean, float),
                     obs_var=np.asarray(vn.obs_rms.var, float),
                     obs_count=np.float64(vn.obs_rms.count),
                     ret_mean=np.asarray(vn.ret_rms.mean, float),
                     ret_var=np.asarray(vn.ret_rms.var, float),
                     ret_count=np.float64(vn.ret_rms.count),
                     clip_obs=np.float64(vn.clip_obs), clip_reward=np.float64(vn.clip_reward),
                     gamma=np.float64(vn.gamma), epsilon=np.float64(vn.epsilon),
                     norm_obs=np.bool_(vn.norm_obs), norm_reward=np.bool_(vn.norm_reward))

    return write_atomically(path, write)


_KEYS = ("format", "obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var", "ret_count",
         "clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward")


def read_vecnormalize(path) -> dict:
    """The arrays of a statistics file of :func:`save_vecnormalize` (read without pickle);
    a ValueError naming the file if it is truncated, foreign or of another format."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in _KEYS if k not in data.files]
            if missing:
                raise ValueError(f"statistics file {path} lacks {missing}")
            d = {k: data[k] for k in _KEYS}
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"statistics file {path} cannot be read (truncated or not an npz "
                         f"file: {exc})") from None
    except ValueError as exc:
        raise ValueError(f"statistics file {path} cannot be read: {exc}") from None
    if int(d["format"]) != VECNORMALIZE_FORMAT:
        raise ValueError(f"statistics file {path} has format {int(d['format'])}; this "
                         f"version reads format {VECNORMALIZE_FORMAT}")
    return d


def load_vecnormalize(path, venv):
    """An SB3 ``VecNormalize`` around ``venv`` with the statistics of the ``.npz`` file
    ``path`` (:func:`save_vecnormalize`), not updating (``training=False``), rewards not
    normalised; a ValueError for a file that is not such a file or does not fit ``venv``."""
    from stable_baselines3.common.vec_env import VecNormalize

    d = read_vecnormalize(path)
    shape = venv.observation_space.shape
    if d["obs_mean"].shape != shape:
        raise ValueError(f"statistics file {path} is for observations of shape "
                         f"{d['obs_mean'].shape}, the env's have {shape}")
    vn = VecNormalize(venv, training=False, norm_obs=bool(d["norm_obs"]), norm_reward=False,
                      clip_obs=float(d["clip_obs"]), clip_reward=float(d["clip_reward"]),
                      gamma=float(d["gamma"]), epsilon=float(d["epsilon"]))
    vn.obs_rms.mean, vn.obs_rms.var = d["obs_mean"], d["obs_var"]
    vn.obs_rms.count = float(d["obs_count"])
    vn.ret_rms.mean, vn.ret_rms.var = d["ret_mean"], d["ret_var"]
    vn.ret_rms.count = float(d["ret_count"])
    return vn
