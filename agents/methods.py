"""The methods an evaluation compares: a trained run (its SB3 model with the run's
``VecNormalize`` statistics from the plain npz), a policy shipped in
:mod:`cdslm_gym.pretrained`, the tip-following baseline and the closed-loop scripted peers,
each as a :class:`Method` whose ``bind(env)`` gives ``predict(obs) -> action`` for that env
(:mod:`agents.evaluate` runs them on the same scenes)."""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

if not __package__:  # run as a file: make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.common import algo_class, resolve_env
from agents.runfolder import (
    is_unfinished,
    load_run_config,
    load_vecnormalize,
    read_vecnormalize,
    save_vecnormalize,
    vecnormalize_file,
)
from cdslm_gym.tools.cliutil import check_device

__all__ = ["Method", "DEFAULT_PEERS", "peer_method", "baseline_method", "Agent", "load_agent",
           "agent_method", "pretrained_method"]

@dataclass(frozen=True)
class Method:
    """A named policy: ``bind(env)`` returns ``predict(obs) -> action`` for that env."""

    name: str
    bind: Callable
    info: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)  # on top of the evaluation's env


#: The scripted peers every evaluation runs beside the baseline by default
#: (:data:`cdslm_gym.envs.peers.PEERS`; ``--no-peers`` skips them).
DEFAULT_PEERS = ("integral", "compensated", "retimed", "aimed", "tube", "tip", "retimed_tip")


def peer_method(name: str) -> Method:
    """The closed-loop scripted peer ``name`` (:data:`cdslm_gym.envs.peers.PEERS`) as a
    :class:`Method`; its env is the evaluation's with ``action_mode="full"`` (same scenes
    and seeds)."""
    from cdslm_gym.envs.peers import PEERS, make_peer

    if name not in PEERS:
        raise ValueError(f"peer must be one of {sorted(PEERS)}, got {name!r}")

    def bind(env):
        pol = make_peer(name, env)
        return lambda obs: pol.predict(obs, deterministic=True)[0]

    return Method(f"peer ({name})", bind, {"kind": "peer", "peer": name},
                  dict(PEERS[name].env_kwargs))


def baseline_method(method: str = "exact", *, spacing: float = 1e-3) -> Method:
    """:class:`~cdslm_gym.envs.baseline.YardstickPolicy` with ``method`` as a :class:`Method`."""
    from cdslm_gym.envs.baseline import YardstickPolicy

    def bind(env):
        pol = YardstickPolicy(env, method=method, spacing=spacing)
        return lambda obs: pol.predict(obs, deterministic=True)[0]

    return Method(f"baseline ({method})", bind, {"kind": "baseline", "solver": method})


@dataclass(frozen=True)
class Agent:
    """A loaded run: the SB3 model, its ``VecNormalize`` file (or None) and config."""

    name: str
    model: object
    vecnormalize: Path | None
    config: dict
    run_dir: Path
    model_path: Path


def _stats_files(src: Path, which: str) -> tuple[Path, Path, Path]:
    """``(run_dir, model_path, vecnormalize .pkl name)`` of a run folder or a model file."""
    if src.is_file():
        run_dir = src.parent if (src.parent / "config.yaml").exists() else src.parent.parent
        parts = src.stem.rsplit("_", 2)  # checkpoints: <algo>_<N>_steps.zip
        vn = (src.parent / f"{parts[0]}_vecnormalize_{parts[1]}_steps.pkl"
              if src.parent.name == "checkpoints" and len(parts) == 3
              else src.parent / "vecnormalize.pkl")
        return run_dir, src, vn
    if src.is_dir():
        if which == "final":
            return src, src / "model.zip", src / "vecnormalize.pkl"
        if which == "best":
            return src, src / "best" / "best_model.zip", src / "best" / "vecnormalize.pkl"
        raise ValueError(f"which must be 'final' or 'best', got {which!r}")
    raise ValueError(f"model {str(src)!r} is neither a run folder nor a model file")


def _statistics(model_path: Path, pkl: Path, cfg: dict, trust_pickle: bool) -> Path | None:
    """The ``.npz`` statistics of a model (converted from SB3's pickle only when
    ``trust_pickle``), or None for a run without normalisation."""
    npz = vecnormalize_file(pkl)
    if cfg.get("normalize") is None and not npz.is_file():
        return None
    if npz.is_file():
        read_vecnormalize(npz)  # refuses a broken file before any work
        return npz
    if not pkl.is_file():
        raise ValueError(f"{model_path} was trained on normalised observations but its "
                         f"statistics {npz} are missing")
    if not trust_pickle:
        raise ValueError(f"{model_path} has its statistics only as a pickle ({pkl.name}, "
                         "written before version 2 of the run folder); loading a pickle runs "
                         "the code it holds: if you trust its source, pass --trust-pickle "
                         f"once (trust_pickle=True), which writes {npz.name} beside it")
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    env = resolve_env(config=cfg["env"]).make()
    try:
        vn = VecNormalize.load(str(pkl), DummyVecEnv([lambda: env]))
    except Exception as exc:  # noqa: BLE001 - whatever a broken pickle raises
        raise ValueError(f"statistics {pkl} cannot be read ({type(exc).__name__}: {exc})") \
            from None
    finally:
        env.close()
    return save_vecnormalize(vn, npz)


def load_agent(source, *, which: str = "final", device: str = "cpu",
               trust_pickle: bool = False, unfinished: bool = False) -> Agent:
    """Load a run folder of :func:`agents.train.train` (or a ``.zip`` inside one: the
    final or best model, or a checkpoint, each with its own statistics).

    ``which`` (for a folder): ``"final"`` (``model.zip`` and ``vecnormalize.npz``) or
    ``"best"`` (``best/best_model.zip`` and ``best/vecnormalize.npz``, the best eval).
    The statistics are read as plain arrays (:func:`agents.runfolder.load_vecnormalize`);
    a run folder that has them only as SB3's pickle is refused unless ``trust_pickle``.
    Note that an SB3 ``model.zip`` holds pickled objects too: load only models you trust.
    An unfinished run (still training, or killed: its staging folder
    ``<out>.incomplete``) is refused, except a checkpoint of it
    (``checkpoints/<algo>_<N>_steps.zip``, with its own statistics) with ``unfinished``:
    a checkpoint is whole once written, and the run's config already says what it was
    trained on; a ``UserWarning`` says that the run has not finished."""
    src = Path(source)
    run_dir, model_path, pkl = _stats_files(src, which)
    checkpoint = src.is_file() and src.parent.name == "checkpoints"
    if is_unfinished(run_dir):
        if not (unfinished and checkpoint):
            hint = ("; to evaluate this checkpoint anyway pass --unfinished "
                    "(unfinished=True)") if checkpoint else (
                    "; its checkpoints can be evaluated with --unfinished "
                    f"({run_dir / 'checkpoints'})")
            try:
                load_run_config(run_dir)  # refuses it, saying why
            except ValueError as exc:
                raise ValueError(f"{exc}{hint}") from None
        warnings.warn(f"{model_path} is a checkpoint of a run that has not finished "
                      f"({run_dir}: still training, or killed)", UserWarning, stacklevel=2)
    if not model_path.is_file():
        raise ValueError(f"no model file {model_path} (train one with python -m agents.train)")
    cfg = load_run_config(run_dir, unfinished=unfinished and checkpoint)
    vn = _statistics(model_path, pkl, cfg, trust_pickle)
    check_device(device, what="device")
    try:
        model = algo_class(cfg["algo"]).load(model_path, device=device)
    except Exception as exc:  # noqa: BLE001 - a truncated or foreign zip raises anything
        raise ValueError(f"model file {model_path} cannot be loaded as a {cfg['algo']} model "
                         f"(truncated or not an SB3 zip: {type(exc).__name__}: {exc})") \
            from None
    suffix = f" [{src.stem}]" if src.is_file() else "" if which == "final" else f" [{which}]"
    label = cfg.get("method", cfg["algo"])  # "distilled" for agents.distill's runs
    return Agent(f"{label} ({run_dir.name}){suffix}", model, vn, cfg, run_dir,
                 model_path)


def _check_spaces(agent: Agent, env) -> None:
    """A ValueError when ``env``'s observation or action space is not the one the model
    was trained on (other env_kwargs change what the policy sees)."""
    for what, ours, theirs in (("observation", env.observation_space,
                                agent.model.observation_space),
                               ("action", env.action_space, agent.model.action_space)):
        if ours.shape != theirs.shape:
            raise ValueError(f"the env's {what} shape {ours.shape} differs from the "
                             f"{theirs.shape} that {agent.model_path} was trained on: the "
                             f"env kwargs (--config / --env-kwargs) must keep its {what}s "
                             f"(trained with {agent.config['env'].get('env_kwargs')})")


def agent_method(agent: Agent) -> Method:
    """A loaded :class:`Agent` as a :class:`Method`: observations normalised with the
    run's statistics (not updated), deterministic actions."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    def bind(env):
        _check_spaces(agent, env)
        model = agent.model
        if agent.vecnormalize is None:
            return lambda obs: model.predict(obs, deterministic=True)[0]
        vn = load_vecnormalize(agent.vecnormalize, DummyVecEnv([lambda: env]))
        return lambda obs: model.predict(vn.normalize_obs(obs), deterministic=True)[0]

    return Method(agent.name, bind, {"kind": "agent", "algo": agent.config["algo"],
                                     "run": str(agent.run_dir), "model": str(agent.model_path),
                                     "trained_env": agent.config["env"]})


def pretrained_method(name: str, *, root=None, device: str = "cpu") -> tuple[Agent, Method]:
    """The policy ``name`` shipped in :mod:`cdslm_gym.pretrained` (verified against the
    manifest in ``root``, default the package's, then loaded from the checked bytes) as an
    :class:`Agent` (for the env it was trained on) and its :class:`Method`."""
    from cdslm_gym import pretrained

    pol = pretrained.load(name, device=device, root=root)
    agent = Agent(f"pretrained ({name})", pol.model, None, pol.config, pol.folder,
                  pol.folder / "model.zip")

    def bind(env):
        _check_spaces(agent, env)
        return pol.predict

    return agent, Method(agent.name, bind, {
        "kind": "agent", "algo": pol.config["algo"], "run": str(pol.folder),
        "model": f"pretrained:{name} ({agent.model_path})", "pretrained": name,
        "trained_env": pol.config["env"]})
