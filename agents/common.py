"""What training and evaluation share: the env a run uses, the RL Zoo-format
hyperparameters, the env factory with per-episode tracking statistics, and versions.

The hyperparameter files (``configs/hyperparams/{ppo,sac,td3}.yml``) are read with the
semantics of RL Baselines3 Zoo (``rl_zoo3.exp_manager.ExperimentManager``), so the same
file drives ``python -m rl_zoo3.train`` and ``agents/train.py``; rl_zoo3 itself is not
needed here. Supported keys: ``n_timesteps``, ``policy``, ``n_envs``, ``normalize``
(``true``, a dict or a ``"dict(...)"`` string of ``VecNormalize`` arguments),
``env_kwargs``, ``policy_kwargs`` (a dict or a ``"dict(...)"`` string), ``noise_type`` /
``noise_std`` (``normal`` or ``ornstein-uhlenbeck``), ``lin_<x>`` schedules for
``learning_rate``, ``clip_range`` and ``clip_range_vf``, ``train_freq`` as a list, and any
keyword of the algorithm's constructor. The zoo's wrapper, callback and frame-stack keys
are rejected with a message (use rl_zoo3 for those). One key is this project's own (the
zoo does not read it): ``zero_init_action: true`` sets the policy's last action layer to
zero before training (:func:`zero_action_layer`), so that the untrained deterministic
policy outputs exactly 0: in a residual action mode, exactly the base controller (the
initialisation of residual policy learning, Silver et al. 2018). Another is
``critic_warmup: N`` (PPO): for the first N timesteps only the value function
learns, the policy's own parameters frozen (:func:`actor_parameters`), so that the first
policy updates see a trained critic's advantages (the critic burn-in of residual policy
learning); 0, the default, trains both from the start.
"""

from __future__ import annotations

import math
import os
import platform
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

__all__ = ["ALGO_NAMES", "REPO_ROOT", "HYPERPARAMS_DIR", "MONITOR_KEYWORDS", "EnvSetup",
           "zero_action_layer",
           "Prepared", "algo_class", "bare_env_id", "resolve_env", "load_hyperparams",
           "parse_key_values", "prepare_hyperparams", "make_env", "read_yaml", "check_env_id",
           "check_env_kwargs", "check_model_kwargs",
           "EpisodeTracking", "versions"]

ALGO_NAMES = ("ppo", "sac", "td3")
REPO_ROOT = Path(__file__).resolve().parent.parent
HYPERPARAMS_DIR = REPO_ROOT / "configs" / "hyperparams"
#: Per-episode values that ``Monitor`` writes to its CSV (added by :class:`EpisodeTracking`).
MONITOR_KEYWORDS = ("tip_rmse", "tip_max", "body_deviation_max", "progress", "is_success",
                    "collision")
_UNSUPPORTED_ZOO_KEYS = ("env_wrapper", "vec_env_wrapper", "callback", "frame_stack",
                         "monitor_kwargs", "replay_buffer_class")


def algo_class(algo: str):
    """The SB3 class of ``algo`` (``"ppo"``, ``"sac"`` or ``"td3"``)."""
    if algo not in ALGO_NAMES:
        raise ValueError(f"algo must be one of {ALGO_NAMES}, got {algo!r}")
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


def bare_env_id(env_id: str) -> str:
    """``"cdslm_gym:cdslm_gym/TipFollow-v0"`` -> ``"cdslm_gym/TipFollow-v0"`` (the key of the
    hyperparameter files)."""
    return env_id.split(":", 1)[1] if ":" in env_id else env_id


# ----------------------------------------------------------------------------- the env
@dataclass(frozen=True)
class EnvSetup:
    """The env of a run as a :func:`cdslm_gym.tools.config.load_env_config` document:
    ``env_id``, ``env_kwargs`` (YAML values) and optionally ``path`` / ``robot`` specs."""

    env_id: str
    env_kwargs: dict = field(default_factory=dict)
    path: dict | None = None
    robot: dict | None = None

    def document(self) -> dict:
        """The YAML-ready document (what ``config.yaml`` stores under ``env``)."""
        doc = {"env_id": self.env_id, "env_kwargs": dict(self.env_kwargs)}
        if self.path is not None:
            doc["path"] = dict(self.path)
        if self.robot is not None:
            doc["robot"] = dict(self.robot)
        return doc

    def kwargs(self) -> dict:
        """Keyword arguments for ``gymnasium.make(env_id, ...)`` (path spec turned into a
        :class:`~cdslm_gym.core.paths.Path`)."""
        from cdslm_gym.tools.config import load_env_config

        return load_env_config(self.document()).kwargs

    def make(self, **overrides) -> gym.Env:
        """``gymnasium.make(env_id, **kwargs, **overrides)``."""
        import cdslm_gym  # noqa: F401 - registers the ids

        return gym.make(self.env_id, **{**self.kwargs(), **overrides})


def read_yaml(name: str, what: str):
    """The parsed YAML file ``name``; a ValueError naming ``what`` and the position of a
    syntax error (or a missing file)."""
    if not os.path.isfile(name):
        raise ValueError(f"{what} {name!r} does not exist")
    try:
        with open(name) as fh:
            return yaml.safe_load(fh)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise ValueError(f"{what} {name!r} is not valid YAML: {problem}{where}") from None


def _read_env_doc(config):
    """The document of an env config (its path and robot specs kept as written, for
    ``config.yaml``; :func:`~cdslm_gym.tools.config.load_env_config` turns them into objects)."""
    if isinstance(config, Mapping):
        doc, name = dict(config), "<mapping>"
    else:
        name = os.fspath(config)
        doc = read_yaml(name, "env config file")
    if not isinstance(doc, Mapping):
        raise ValueError(f"env config {name!r} must be a mapping with env_id and env_kwargs, "
                         f"got {type(doc).__name__}")
    for key in ("env_kwargs", "path", "robot"):
        if doc.get(key) is not None and not isinstance(doc[key], Mapping):
            raise ValueError(f"{key} in env config {name!r} must be a mapping (key: value), "
                             f"got {type(doc[key]).__name__} {doc[key]!r}")
    return dict(doc)


def check_env_id(env_id) -> str:
    """``env_id`` if Gymnasium knows it (a ``"module:"`` prefix is imported first); a
    ValueError listing the cdslm_gym ids otherwise."""
    import cdslm_gym

    if not isinstance(env_id, str) or not env_id:
        raise ValueError(f"env id must be a non-empty str, got {env_id!r}")
    if ":" in env_id:
        import importlib

        module = env_id.split(":", 1)[0]
        try:
            importlib.import_module(module)
        except ImportError:
            raise ValueError(f"env id {env_id!r}: module {module!r} cannot be imported") \
                from None
    if bare_env_id(env_id) not in gym.registry:
        raise ValueError(f"unknown env id {env_id!r}; the ids of cdslm_gym are "
                         f"{', '.join(cdslm_gym.ENV_IDS)}")
    return env_id


def check_env_kwargs(env_id: str, kwargs: Mapping, *, what: str = "env_kwargs") -> None:
    """A ValueError naming every key of ``kwargs`` that the env's constructor does not take
    (and the keys it takes); the values are the env's to check."""
    import inspect

    from gymnasium.envs.registration import load_env_creator

    entry = gym.spec(bare_env_id(env_id)).entry_point
    creator = load_env_creator(entry) if isinstance(entry, str) else entry
    # a class whose __init__ passes **kwargs on takes its bases' keywords too (the task
    # envs: TipFollowEnv's path-set keywords, then CDSLMEnv's)
    chain = [c.__init__ for c in creator.__mro__ if "__init__" in vars(c)] \
        if isinstance(creator, type) else [creator]
    allowed = []
    for fn in chain:
        try:
            params = inspect.signature(fn).parameters
        except (TypeError, ValueError):
            return
        allowed += [n for n, p in params.items() if n != "self" and n not in allowed and
                    p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
        if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
            break
    else:
        return  # every __init__ takes **kwargs: nothing to check against
    unknown = [k for k in kwargs if k not in allowed]
    if unknown:
        raise ValueError(f"{what}: {bare_env_id(env_id)} takes no keyword {unknown[0]!r}; "
                         f"it takes {', '.join(allowed)}")


def resolve_env(env_id: str | None = None, *, config=None, env_kwargs: Mapping | None = None,
                backend: str | None = None) -> EnvSetup:
    """The env of a run, from (lowest precedence first) the ``config`` file (path or parsed
    document, see ``configs/*.yaml``), ``env_kwargs`` and ``backend``.

    ``env_id`` may be omitted when ``config`` names one; when both are given they must
    agree (a ``"module:"`` prefix aside).
    """
    doc = {}
    if config is not None:
        from cdslm_gym.tools.config import load_env_config

        doc = _read_env_doc(config)
        load_env_config(doc)  # validates keys and values with the project's messages
    cfg_id = doc.get("env_id")
    if env_id is None and cfg_id is None:
        raise ValueError("give an env id (--env) or a config file naming one (--config)")
    if env_id is not None and cfg_id is not None and bare_env_id(env_id) != bare_env_id(cfg_id):
        raise ValueError(f"--env {env_id!r} disagrees with the config's env_id {cfg_id!r}")
    check_env_id(env_id or cfg_id)
    kwargs = {**dict(doc.get("env_kwargs") or {}), **dict(env_kwargs or {})}
    check_env_kwargs(env_id or cfg_id, kwargs, what="env_kwargs (--config, --env-kwargs)")
    if backend is not None:
        if backend not in ("mujoco", "kinematic"):
            raise ValueError(f"backend must be 'mujoco' or 'kinematic', got {backend!r}")
        kwargs["backend"] = backend
    return EnvSetup(env_id or cfg_id, kwargs, doc.get("path"), doc.get("robot"))


class EpisodeTracking(gym.Wrapper):
    """Adds the episode's tracking statistics to ``info`` at its last step (``tip_rmse``,
    ``tip_max``, ``body_deviation_max``, all m; ``tip_rmse`` over steps 1..T, as
    :attr:`cdslm_gym.tipfollow.TipFollowResult.tip_rmse`), so that ``Monitor`` can write
    them (:data:`MONITOR_KEYWORDS`)."""

    def reset(self, **kwargs):
        self._sq, self._max, self._body, self._n = 0.0, 0.0, 0.0, 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        e = float(info["tip_error"])
        self._sq += e * e
        self._max = max(self._max, e)
        self._body = max(self._body, float(info["body_deviation"]))
        self._n += 1
        if terminated or truncated:
            info = {**info, "tip_rmse": math.sqrt(self._sq / self._n), "tip_max": self._max,
                    "body_deviation_max": self._body}
        return obs, reward, terminated, truncated, info


def vec_episode_tracking(venv):
    """:class:`EpisodeTracking` for an SB3 ``VecEnv`` whose finished envs report their last
    step's info (as :func:`cdslm_gym.envs.vector.sb3_vec_env` does): the same statistics in the
    info of each env's last step."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class VecEpisodeTracking(VecEnvWrapper):
        def reset(self):
            n = self.num_envs
            self._sq, self._max, self._body = np.zeros(n), np.zeros(n), np.zeros(n)
            self._n = np.zeros(n, dtype=np.int64)
            return self.venv.reset()

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            for i, info in enumerate(infos):
                e = float(info["tip_error"])
                self._sq[i] += e * e
                self._max[i] = max(self._max[i], e)
                self._body[i] = max(self._body[i], float(info["body_deviation"]))
                self._n[i] += 1
                if dones[i]:
                    info.update(tip_rmse=math.sqrt(self._sq[i] / self._n[i]),
                                tip_max=self._max[i], body_deviation_max=self._body[i])
                    self._sq[i] = self._max[i] = self._body[i] = 0.0
                    self._n[i] = 0
            return obs, rewards, dones, infos

    return VecEpisodeTracking(venv)


def make_env(env_id: str, **kwargs) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)`` wrapped in :class:`EpisodeTracking`; importable
    by subprocess workers (it registers the ids itself)."""
    import cdslm_gym  # noqa: F401

    return EpisodeTracking(gym.make(env_id, **kwargs))


# ----------------------------------------------------------------------------- hyperparams
def load_hyperparams(algo: str, env_id: str, source=None, backend: str | None = None) -> dict:
    """The raw RL Zoo hyperparameters of ``env_id`` (a copy): from ``source`` (a YAML file
    or an already parsed ``{env_id: {...}}`` mapping; default
    ``configs/hyperparams/<algo>.yml``), falling back to its ``default`` entry. With a
    ``backend``, an entry ``<env_id>@<backend>`` comes first (the kinematic backend learns
    best with other settings than the physics; RL Zoo itself reads the plain entries)."""
    if source is None:
        algo_class(algo)
        source = HYPERPARAMS_DIR / f"{algo}.yml"
    if isinstance(source, Mapping):
        table, name = source, "<mapping>"
    else:
        name = os.fspath(source)
        table = read_yaml(name, "hyperparameter file") or {}
        if not isinstance(table, Mapping):
            raise ValueError(f"hyperparameter file {name!r} must map env ids to "
                             f"hyperparameters, got {type(table).__name__}")
    key = bare_env_id(env_id)
    if backend is not None and f"{key}@{backend}" in table:
        key = f"{key}@{backend}"
        hp = table[key]
    elif key in table:
        hp = table[key]
    elif "default" in table:
        hp = table["default"]
    else:
        raise ValueError(f"no hyperparameters for {key!r} (nor 'default') in {name}; it has "
                         f"{sorted(table)}")
    if not isinstance(hp, Mapping):
        raise ValueError(f"hyperparameters of {key!r} in {name} must be a mapping, got {hp!r}")
    return dict(hp)


def _parse_scalar(text: str):
    if text.strip() == "None":  # Python's spelling, as RL Zoo's users write it (YAML's: null)
        return None
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return yaml.safe_load(text)


def parse_key_values(items) -> dict:
    """``["n_steps:64", "policy_kwargs:dict(net_arch=[8])"]`` -> a dict, as RL Zoo's
    ``-params`` / ``--env-kwargs key:value`` (values parsed as numbers or YAML instead of
    ``eval``)."""
    out = {}
    for item in items or ():
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise ValueError(f"expected key:value, got {item!r}")
        out[key] = _parse_scalar(value)
    return out


_EVAL_NAMES = {"dict": dict, "list": list, "tuple": tuple, "float": float, "int": int,
               "True": True, "False": False, "None": None}


def _eval_python(key: str, text: str):
    """RL Zoo's ``eval`` of ``"dict(...)"`` strings, limited to literals, ``dict`` and
    ``nn.<Module>``."""
    import torch

    try:
        return eval(text, {"__builtins__": {}, "nn": torch.nn, "th": torch, **_EVAL_NAMES})
    except Exception as exc:
        raise ValueError(f"hyperparameter {key} = {text!r} is not a valid expression: "
                         f"{exc}") from exc


@dataclass(frozen=True)
class Prepared:
    """Hyperparameters turned into objects: the algorithm's keyword arguments and what
    the run around it needs."""

    model_kwargs: dict  # without action_noise, which needs the action space
    n_envs: int
    n_timesteps: int | None
    normalize: dict | None  # VecNormalize kwargs, or None for no normalisation
    env_kwargs: dict
    noise: tuple[str, float] | None = None  # (noise_type, noise_std)
    zero_init_action: bool = False  # the policy's last action layer set to zero
    critic_warmup: int = 0  # timesteps in which only the value function learns

    def action_noise(self, n_actions: int):
        """The SB3 action noise of ``noise_type`` / ``noise_std`` (None without)."""
        if self.noise is None:
            return None
        from stable_baselines3.common.noise import (
            NormalActionNoise,
            OrnsteinUhlenbeckActionNoise,
        )

        cls = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}
        return cls[self.noise[0]](mean=np.zeros(n_actions), sigma=self.noise[1] *
                                  np.ones(n_actions))


_NOISE_TYPES = ("normal", "ornstein-uhlenbeck")


def prepare_hyperparams(raw: Mapping) -> Prepared:
    """Turn raw RL Zoo hyperparameters into SB3 objects (schedules, policy kwargs), with
    the zoo's semantics."""
    from stable_baselines3.common.utils import ConstantSchedule, LinearSchedule

    hp = dict(raw)
    bad = [k for k in _UNSUPPORTED_ZOO_KEYS if k in hp]
    if bad:
        raise ValueError(f"hyperparameter keys {bad} are not supported by agents/train.py; "
                         "train with python -m rl_zoo3.train for those")
    n_envs = hp.pop("n_envs", 1)
    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    n_timesteps = hp.pop("n_timesteps", None)
    n_timesteps = None if n_timesteps is None else int(float(n_timesteps))
    env_kwargs = hp.pop("env_kwargs", None) or {}
    if not isinstance(env_kwargs, Mapping):
        raise ValueError(f"hyperparameter env_kwargs must be a mapping, got "
                         f"{type(env_kwargs).__name__} {env_kwargs!r}")
    env_kwargs = dict(env_kwargs)
    normalize = hp.pop("normalize", False)
    if isinstance(normalize, str):
        normalize = _eval_python("normalize", normalize)
    if isinstance(normalize, Mapping):
        normalize = dict(normalize)
    elif normalize is True:
        normalize = {}
    elif normalize is False or normalize is None:
        normalize = None
    else:
        raise ValueError(f"normalize must be a bool, a dict or a 'dict(...)' string, got "
                         f"{normalize!r}")
    if normalize is not None and "gamma" in hp:
        normalize["gamma"] = hp["gamma"]  # the zoo uses the algorithm's discount
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        value = hp.get(key)
        if isinstance(value, str):
            kind, _, start = value.partition("_")
            if kind != "lin":
                raise ValueError(f"{key} = {value!r}: schedules must read lin_<initial value>")
            hp[key] = LinearSchedule(float(start), 0.0, 1.0)
        elif isinstance(value, int | float) and value >= 0:
            hp[key] = ConstantSchedule(float(value))
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    for key in ("policy_kwargs", "replay_buffer_kwargs"):
        if isinstance(hp.get(key), str):
            hp[key] = _eval_python(key, hp[key])
    noise_type = hp.pop("noise_type", None)
    noise_std = hp.pop("noise_std", None)
    noise = None
    if noise_type is not None:
        if noise_type.strip() not in _NOISE_TYPES:
            raise ValueError(f"noise_type must be one of {_NOISE_TYPES}, got {noise_type!r}")
        if noise_std is None:
            raise ValueError(f"noise_type {noise_type!r} needs noise_std")
        noise = (noise_type.strip(), float(noise_std))
    zero_init = hp.pop("zero_init_action", False)
    if not isinstance(zero_init, bool):
        raise ValueError(f"zero_init_action must be true or false, got {zero_init!r}")
    warmup = hp.pop("critic_warmup", 0)
    if isinstance(warmup, float) and warmup.is_integer():
        warmup = int(warmup)  # (YAML's 5e4)
    if isinstance(warmup, bool) or not isinstance(warmup, int) or not 0 <= warmup <= 10**9:
        raise ValueError(f"critic_warmup must be an int of timesteps in [0, 1e9], got "
                         f"{warmup!r}")
    hp.setdefault("policy", "MlpPolicy")
    return Prepared(hp, n_envs, n_timesteps, normalize, env_kwargs, noise, zero_init, warmup)


def actor_parameters(model) -> list:
    """The parameters of an on-policy ``model``'s policy that only the policy loss
    trains: its policy network, action layer and log-std (PPO's
    ``ActorCriticPolicy``; a features extractor shared with the value function is not
    among them). ValueError for a model without them (SAC, TD3)."""
    import torch

    policy = model.policy
    if not (hasattr(policy, "action_net") and hasattr(policy, "mlp_extractor")):
        raise ValueError(f"critic_warmup needs an actor-critic policy (PPO), got "
                         f"{type(model).__name__}")
    params = list(policy.mlp_extractor.policy_net.parameters())
    params += list(policy.action_net.parameters())
    if isinstance(getattr(policy, "log_std", None), torch.nn.Parameter):
        params.append(policy.log_std)
    if not policy.share_features_extractor:
        params += list(policy.pi_features_extractor.parameters())
    return params


def zero_action_layer(model) -> None:
    """Set the last layer of ``model``'s action output to zero (weights and bias): PPO's
    ``policy.action_net`` (the Gaussian's mean; its log-std stays), SAC's ``actor.mu``
    (before the tanh squash), TD3's ``actor.mu`` last linear layer (and its target's
    copy). The deterministic action is then 0 in every state until training moves it."""
    import torch

    def last_linear(mu) -> list:  # SAC's mu is a Linear, TD3's a Sequential ending in one
        return [mu] if isinstance(mu, torch.nn.Linear) else \
            [m for m in mu if isinstance(m, torch.nn.Linear)][-1:]

    policy = model.policy
    if hasattr(policy, "action_net"):
        layers = [policy.action_net]
    else:
        layers = last_linear(policy.actor.mu)
        target = getattr(policy, "actor_target", None)
        if target is not None:
            layers += last_linear(target.mu)
    with torch.no_grad():
        for layer in layers:
            layer.weight.zero_()
            layer.bias.zero_()


def check_model_kwargs(algo: str, kwargs: Mapping) -> None:
    """A ValueError naming the first key of ``kwargs`` (hyperparameters left for the
    algorithm's constructor) that ``algo``'s class does not take, with the keys it takes."""
    import inspect

    params = inspect.signature(algo_class(algo).__init__).parameters
    allowed = [n for n in params if n not in ("self", "env", "seed", "device", "verbose",
                                               "tensorboard_log", "_init_setup_model")]
    unknown = [k for k in kwargs if k not in params or k not in allowed]
    if unknown:
        raise ValueError(f"hyperparameter {unknown[0]!r} is not one of {algo}'s (-params / "
                         f"--hyperparams); it takes {', '.join(sorted(allowed))}, n_envs, "
                         "n_timesteps, normalize, env_kwargs, noise_type, noise_std, "
                         "zero_init_action, critic_warmup")


# ----------------------------------------------------------------------------- provenance
def versions() -> dict:
    """Versions of the stack (for ``config.yaml``)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for dist in ("cdslm_gym", "stable_baselines3", "torch", "gymnasium", "mujoco", "numpy"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = None
    return out
