"""Pretrained policies shipped with the package, checked against a sha256 manifest.

::

    from cdslm_gym import pretrained

    pretrained.list_policies()                   # [PolicyInfo(name, figure, command, ...)]
    pol = pretrained.load("ppo-tipfollow")       # verified, then loaded on the CPU
    action = pol.predict(obs)                    # observations normalised with its statistics

    python -m cdslm_gym.pretrained list
    python -m cdslm_gym.pretrained add runs/ppo ppo-tipfollow \\
        --command "python -m agents.train --algo ppo ..." --figure "held-out tip RMSE 1.9 mm"
    python -m agents.evaluate --model pretrained:ppo-tipfollow

**Why a manifest.** A ``model.zip`` of Stable-Baselines3 is pickled code: loading it runs
whatever the pickles inside hold, so a damaged or swapped file is not merely wrong numbers
but someone else's program. What makes a *shipped* policy trustworthy is
``manifest.json``: it records, per policy, the sha256 and size of every file of its folder
(``model.zip``, ``vecnormalize.npz``, ``config.yaml``, ``README.md``), and :func:`load`
reads each file once, checks it against its entry and only then hands those same bytes to
SB3 (the bytes hashed are the bytes unpickled). A hash that differs, a size that differs,
a listed file that is missing, a file in the folder that the manifest does not list, a
manifest of another :data:`FORMAT`, or an unknown name raises a ValueError that names the
file and says it will not be loaded. The manifest is only as trustworthy as the package
it came in: it guards against damage and tampering after the release, not against a
release you do not trust. The observation statistics are plain arrays
(``vecnormalize.npz``, read with ``allow_pickle=False``), never SB3's pickle.

Each policy is a folder ``<root>/<name>/`` copied by :func:`add` from a finished run folder
of :func:`agents.train.train` (a run that was killed, marked by
:data:`agents.runfolder.INCOMPLETE`, is refused); its ``README.md`` says the command that
trained it and its stated held-out figure, and its manifest entry a ``check`` (one
held-out case and the policy's tip RMSE there) that ``python -m cdslm_gym.pretrained
check NAME`` and the tests re-measure. Shipped: residual PPO policies of issue #14's
training runs (``python -m cdslm_gym.pretrained list``).
Loading needs Stable-Baselines3 (``pip install cdslm_gym[train]``); every function takes a
``root=`` (default: this package's folder) so that tests and users can keep their own.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

__all__ = ["FORMAT", "ROOT", "MANIFEST", "PolicyInfo", "Pretrained", "list_policies",
           "load", "verify", "add"]

#: Version of the ``manifest.json`` layout this module reads and writes.
FORMAT = 1
#: The package's own folder of policies (the default ``root``).
ROOT = Path(__file__).resolve().parent
#: File name of the manifest inside ``root``.
MANIFEST = "manifest.json"
#: Files every policy folder holds; ``vecnormalize.npz`` too for a run that normalised.
_REQUIRED = ("model.zip", "config.yaml", "README.md")
_STATS = "vecnormalize.npz"
_STATS_FORMAT = 1  # agents.runfolder.VECNORMALIZE_FORMAT (the npz layout written by training)
_STATS_KEYS = ("format", "obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var",
               "ret_count", "clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs")
_ALGOS = {"ppo": "PPO", "sac": "SAC", "td3": "TD3"}
_NAME = re.compile(r"[a-z0-9][a-z0-9_.-]{0,63}")


@dataclass(frozen=True)
class PolicyInfo:
    """A manifest entry: the policy's ``name``, its stated held-out ``figure`` and the
    ``command`` that trained it (both as given to :func:`add`), ``algo``, ``env_id`` and
    ``check``: the figure in a form a test re-measures (None where none was given):
    ``{"suite": "heldout", "case": <case name>, "env_kwargs": {...}, "tip_rmse_mm": x,
    "rtol": r}``, the policy's tip RMSE on that one case of
    :data:`cdslm_gym.envs.suites.SUITES` (``env_kwargs`` on top of the policy's training
    env, e.g. ``{"randomize": "off"}``), to within the relative tolerance ``rtol``
    (``tests/test_pretrained.py`` runs it for every shipped policy)."""

    name: str
    figure: str
    command: str
    algo: str
    env_id: str
    check: dict | None = None


# ----------------------------------------------------------------------------- manifest
def _root(root) -> Path:
    return ROOT if root is None else Path(root)


def _read_manifest(root: Path) -> dict:
    """The parsed manifest of ``root``; a ValueError for a missing, broken or foreign one."""
    path = root / MANIFEST
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"no pretrained manifest {path}: nothing there will be loaded") \
            from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"pretrained manifest {path} cannot be read ({exc}); nothing "
                         "there will be loaded") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("policies"), dict):
        raise ValueError(f"pretrained manifest {path} is not a mapping with 'format' and "
                         "'policies'; nothing there will be loaded")
    if doc.get("format") != FORMAT:
        raise ValueError(f"pretrained manifest {path} has format {doc.get('format')!r}; "
                         f"this version reads format {FORMAT}, so nothing there will be "
                         "loaded (update cdslm_gym)")
    return doc


def _info(name: str, entry: dict) -> PolicyInfo:
    check = entry.get("check")
    return PolicyInfo(name, str(entry.get("figure", "")), str(entry.get("command", "")),
                      str(entry.get("algo", "")), str(entry.get("env_id", "")),
                      dict(check) if isinstance(check, dict) else None)


def _check_entry(check) -> dict | None:
    """``check`` of :func:`add` validated: None or a dict with ``case`` (a str),
    ``tip_rmse_mm`` (> 0) and optionally ``suite`` (default ``"heldout"``),
    ``env_kwargs`` (a dict) and ``rtol`` (in (0, 1], default 0.1)."""
    if check is None:
        return None
    if not isinstance(check, dict):
        raise TypeError(f"check must be a dict or None, got {type(check).__name__}")
    unknown = set(check) - {"suite", "case", "env_kwargs", "tip_rmse_mm", "rtol"}
    if unknown:
        raise ValueError(f"check has unknown keys {sorted(unknown)}; allowed: suite, case, "
                         "env_kwargs, tip_rmse_mm, rtol")
    out = {"suite": check.get("suite", "heldout"), "case": check.get("case"),
           "env_kwargs": dict(check.get("env_kwargs") or {}),
           "tip_rmse_mm": check.get("tip_rmse_mm"), "rtol": check.get("rtol", 0.1)}
    if not isinstance(out["case"], str) or not out["case"]:
        raise ValueError(f"check['case'] must be a case name of the suite, got {out['case']!r}")
    for key, high in (("tip_rmse_mm", 1e6), ("rtol", 1.0)):
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= high:
            raise ValueError(f"check[{key!r}] must be a number in (0, {high:g}], got {v!r}")
        out[key] = float(v)
    return out


def list_policies(*, root=None) -> list[PolicyInfo]:
    """The policies of the manifest in ``root`` (default the package's), sorted by name,
    with their stated figures; ``[]`` while the package ships none."""
    doc = _read_manifest(_root(root))
    return [_info(n, doc["policies"][n]) for n in sorted(doc["policies"])]


def _entry(name, root: Path) -> dict:
    """The manifest entry of ``name``; a ValueError listing the known names otherwise."""
    policies = _read_manifest(root)["policies"]
    if not isinstance(name, str) or name not in policies:
        known = ", ".join(sorted(policies)) or "none yet"
        raise ValueError(f"unknown pretrained policy {name!r}; it will not be loaded. The "
                         f"manifest {root / MANIFEST} lists: {known}")
    entry = policies[name]
    files = entry.get("files") if isinstance(entry, dict) else None
    if not isinstance(files, dict) or any(f not in files for f in _REQUIRED):
        raise ValueError(f"pretrained policy {name!r}: its manifest entry does not list "
                         f"{', '.join(_REQUIRED)}; it will not be loaded")
    for fname, rec in files.items():
        if (not isinstance(fname, str) or Path(fname).name != fname or fname in (".", "..")
                or not isinstance(rec, dict) or "sha256" not in rec or "size" not in rec):
            raise ValueError(f"pretrained policy {name!r}: manifest entry {fname!r} is not a "
                             "plain file name with sha256 and size; it will not be loaded")
    return entry


def _digest(data: bytes) -> dict:
    return {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}


def verify(name: str, *, root=None) -> dict[str, bytes]:
    """Check every file of policy ``name`` against the manifest in ``root``; return
    ``{file name: its bytes}`` as checked. A ValueError naming the file, and saying it
    will not be loaded, for a missing file, a size or sha256 that differs, or a file in the
    folder that the manifest does not list (or an unknown name, listing the known ones)."""
    root = _root(root)
    files = _entry(name, root)["files"]
    folder = root / name
    where = f"pretrained policy {name!r}:"
    contents = {}
    for fname in sorted(files):
        path = folder / fname
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise ValueError(f"{where} file {path} is missing; the policy will not be "
                             "loaded") from None
        want, got = files[fname], _digest(data)
        for key in ("size", "sha256"):
            if got[key] != want[key]:
                raise ValueError(f"{where} file {path} has {key} {got[key]} but the manifest "
                                 f"says {want[key]}: it was changed or damaged, and the "
                                 "policy will not be loaded")
        contents[fname] = data
    extra = sorted(p.name for p in folder.iterdir() if p.name not in files)
    if extra:
        raise ValueError(f"{where} file {folder / extra[0]} is not in the manifest; the "
                         "policy will not be loaded (remove the file or add the run again)")
    return contents


# ----------------------------------------------------------------------------- loading
def _read_stats(data: bytes, path: Path) -> dict:
    """The arrays of a ``vecnormalize.npz`` (no pickle); a ValueError naming ``path``."""
    import zipfile

    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            stats = {k: npz[k] for k in _STATS_KEYS if k in npz.files}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"statistics file {path} cannot be read ({exc}); it will not be "
                         "loaded") from None
    lacking = [k for k in _STATS_KEYS if k not in stats]
    if lacking or int(stats["format"]) != _STATS_FORMAT:
        raise ValueError(f"statistics file {path} is not of npz format {_STATS_FORMAT} "
                         f"(lacks {lacking} or has another format); it will not be loaded")
    return stats


@dataclass(frozen=True)
class Pretrained:
    """A verified, loaded policy: the SB3 ``model``, its observation ``statistics`` (the
    arrays of ``vecnormalize.npz``, or None for a run without normalisation), the run's
    ``config`` (its ``config.yaml``), its manifest ``info``, its ``folder``, and ``env``:
    the VecEnv the model was loaded with (:meth:`vecnormalize` around the env given to
    :func:`load`), or None."""

    name: str
    model: object
    statistics: dict | None
    config: dict
    info: PolicyInfo
    folder: Path
    env: object = None

    def normalize_obs(self, obs) -> np.ndarray:
        """``obs`` (shape ``(obs_dim,)`` or ``(n, obs_dim)``) as the policy saw it in
        training: SB3's ``VecNormalize.normalize_obs`` with the shipped statistics (clipped
        to ``±clip_obs``); unchanged without statistics."""
        s = self.statistics
        obs = np.asarray(obs)
        if s is None or not bool(s["norm_obs"]):
            return obs
        z = (obs - s["obs_mean"]) / np.sqrt(s["obs_var"] + float(s["epsilon"]))
        return np.clip(z, -float(s["clip_obs"]), float(s["clip_obs"])).astype(np.float32)

    def predict(self, obs, deterministic: bool = True):
        """The policy's action for the raw observation ``obs`` (normalised here)."""
        return self.model.predict(self.normalize_obs(obs), deterministic=deterministic)[0]

    def vecnormalize(self, venv):
        """An SB3 ``VecNormalize`` around ``venv`` with the shipped statistics, not updating
        and rewards not normalised (``venv`` itself without statistics)."""
        if self.statistics is None:
            return venv
        from stable_baselines3.common.vec_env import VecNormalize

        s = self.statistics
        vn = VecNormalize(venv, training=False, norm_obs=bool(s["norm_obs"]),
                          norm_reward=False, clip_obs=float(s["clip_obs"]),
                          clip_reward=float(s["clip_reward"]), gamma=float(s["gamma"]),
                          epsilon=float(s["epsilon"]))
        for prefix, rms in (("obs", vn.obs_rms), ("ret", vn.ret_rms)):
            rms.mean, rms.var = s[f"{prefix}_mean"], s[f"{prefix}_var"]
            rms.count = float(s[f"{prefix}_count"])
        return vn


def _algo_class(algo: str):
    try:
        import stable_baselines3 as sb3
    except ImportError:
        raise ImportError("loading a pretrained policy needs Stable-Baselines3: "
                          "pip install 'cdslm_gym[train]'") from None
    return getattr(sb3, _ALGOS[algo])


def load(name: str, env=None, device: str = "cpu", *, root=None) -> Pretrained:
    """Verify policy ``name`` (:func:`verify`) and load it from the checked bytes.

    Args:
        name: a name of :func:`list_policies`.
        env: optional Gymnasium env or SB3 VecEnv of the policy's spaces; the model is
            loaded with it wrapped in :meth:`Pretrained.vecnormalize` (``result.env``).
        device: torch device for the policy (``cpu``, ``auto``, ``cuda[:i]``).
        root: folder of ``manifest.json`` and the policy folders (default the package's).

    Returns a :class:`Pretrained`; a ValueError (naming the file, saying it will not be
    loaded) for anything :func:`verify` refuses or a config that is not a run's.
    """
    from cdslm_gym.tools.cliutil import check_device

    root = _root(root)
    contents = verify(name, root=root)
    entry = _read_manifest(root)["policies"][name]
    folder = root / name
    try:
        config = yaml.safe_load(contents["config.yaml"].decode("utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"{folder / 'config.yaml'} is not valid YAML ({exc}); the policy "
                         "will not be loaded") from None
    algo = config.get("algo") if isinstance(config, dict) else None
    if algo not in _ALGOS or algo != entry.get("algo"):
        raise ValueError(f"{folder / 'config.yaml'} names algo {algo!r}, not the manifest's "
                         f"{entry.get('algo')!r} (one of {sorted(_ALGOS)}); the policy will "
                         "not be loaded")
    if config.get("normalize") is not None and _STATS not in contents:
        raise ValueError(f"pretrained policy {name!r} was trained on normalised observations "
                         f"but its manifest lists no {_STATS}; it will not be loaded")
    stats = _read_stats(contents[_STATS], folder / _STATS) if _STATS in contents else None
    check_device(device, what="device")
    pol = Pretrained(name, None, stats, config, _info(name, entry), folder)
    venv = None
    if env is not None:
        from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

        venv = pol.vecnormalize(env if isinstance(env, VecEnv) else DummyVecEnv([lambda: env]))
    model = _algo_class(config["algo"]).load(io.BytesIO(contents["model.zip"]), env=venv,
                                             device=device)
    return Pretrained(name, model, stats, config, pol.info, folder, venv)


# ----------------------------------------------------------------------------- adding
def _one_line(what: str, text) -> str:
    if not isinstance(text, str) or not text.strip() or "\n" in text:
        raise ValueError(f"{what} must be a non-empty one-line str, got {text!r}")
    return text.strip()


def _kind(config: dict) -> str:
    """What made the policy: ``agents.train``'s algorithm, or ``agents.distill``'s
    ``"distilled (ppo policy)"`` (an SB3 PPO policy fitted to a teacher)."""
    method = config.get("method")
    return config["algo"] if method is None else f"{method} ({config['algo']} policy)"


def _readme(name: str, command: str, figure: str, config: dict) -> str:
    env = config["env"].get("env_id", "?")
    return (f"# {name}\n\n"
            f"Trained with: `{command}`\n\n"
            f"Held-out figure (as stated when added): {figure}\n\n"
            f"{_kind(config)} on {env}, {config.get('trained_timesteps', '?')} timesteps, "
            f"run status {config.get('status', 'complete')!r}, created "
            f"{config.get('created', '?')}. Checked against ../{MANIFEST} before loading "
            "(a model.zip is pickled code).\n")


def _write_manifest(root: Path, doc: dict) -> None:
    tmp = root / f".{MANIFEST}.tmp"
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, root / MANIFEST)


def add(run_dir, name: str, *, command: str, figure: str, root=None,
        overwrite: bool = False, check: dict | None = None) -> PolicyInfo:
    """Copy the finished run folder ``run_dir`` (of :func:`agents.train.train`) into
    ``<root>/<name>/`` and write its manifest entry; return it.

    Copied: ``model.zip``, ``config.yaml`` and ``vecnormalize.npz`` (required when the run
    normalised observations; SB3's ``vecnormalize.pkl`` is never copied), plus a
    ``README.md`` saying ``command`` (what trained it) and ``figure`` (its stated held-out
    figure, e.g. ``"held-out tip RMSE 1.9 mm (agents.evaluate --suite heldout)"``). An
    incomplete run folder (:data:`agents.runfolder.INCOMPLETE`), a missing file, a
    ``name`` that is not ``[a-z0-9][a-z0-9_.-]*`` or already taken (unless
    ``overwrite``) raise a ValueError. ``check``: the figure as a test re-measures it
    (:class:`PolicyInfo`). Needs the repository's ``agents`` package.
    """
    from agents.runfolder import load_run_config

    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(f"name must match [a-z0-9][a-z0-9_.-]* (at most 64 characters), "
                         f"got {name!r}")
    command, figure = _one_line("command", command), _one_line("figure", figure)
    check = _check_entry(check)
    root, run_dir = _root(root), Path(run_dir)
    config = load_run_config(run_dir)  # refuses an incomplete run, saying why
    if (root / MANIFEST).exists():
        doc = _read_manifest(root)
    else:  # a new root of the user's own
        root.mkdir(parents=True, exist_ok=True)
        doc = {"format": FORMAT, "policies": {}}
    if name in doc["policies"] and not overwrite:
        raise ValueError(f"pretrained policy {name!r} exists in {root / MANIFEST}; choose "
                         "another name or pass overwrite=True (--overwrite)")
    names = ["model.zip", "config.yaml"]
    if config.get("normalize") is not None or (run_dir / _STATS).is_file():
        names.append(_STATS)
    for fname in names:
        if not (run_dir / fname).is_file():
            raise ValueError(f"run folder {run_dir} lacks {fname}; it cannot be added (a run "
                             f"with only vecnormalize.pkl: convert it once with "
                             f"python -m agents.evaluate --model {run_dir} --trust-pickle)")
    if _STATS in names:
        _read_stats((run_dir / _STATS).read_bytes(), run_dir / _STATS)
    staging = root / f".{name}.adding"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    for fname in names:
        shutil.copyfile(run_dir / fname, staging / fname)
    (staging / "README.md").write_text(_readme(name, command, figure, config), encoding="utf-8")
    files = {p.name: _digest(p.read_bytes()) for p in sorted(staging.iterdir())}
    if (root / name).exists():
        shutil.rmtree(root / name)
    os.replace(staging, root / name)
    doc["policies"][name] = {"algo": config["algo"], "env_id": config["env"].get("env_id"),
                             "command": command, "figure": figure, "files": files,
                             "trained_timesteps": config.get("trained_timesteps")}
    if check is not None:
        doc["policies"][name]["check"] = check
    _write_manifest(root, doc)
    return _info(name, doc["policies"][name])
