"""Train PPO, SAC or TD3 (Stable-Baselines3) on a cdslm_gym env into a run folder.

::

    python -m agents.train --algo ppo --env cdslm_gym/TipFollow-v0 \\
        --config configs/tipfollow_spiral_kinematic.yaml --timesteps 100000 --out runs/ppo

The run folder holds ``model.zip``, ``vecnormalize.pkl`` (when the hyperparameters
normalise), ``config.yaml`` (algo, env, hyperparameters, seed, timesteps, versions),
``learning_curve.csv`` / ``learning_curve.png`` (episode return and tip error against
timesteps), ``monitor/`` (SB3 ``Monitor`` CSVs), ``eval/evaluations.npz`` and
``best/`` (``EvalCallback`` on a separate eval env), ``checkpoints/`` and ``tb/``
(TensorBoard).

Hyperparameters: the env id's entry of ``configs/hyperparams/<algo>.yml`` (RL Zoo format),
or its ``<env id>@<backend>`` entry where the file has one for the run's backend.

Normalisation (``normalize`` in ``configs/hyperparams/<algo>.yml``): the observation
mixes radians, metres of very different sizes (feed up to 1 m, tip error of mm) and
rad/s, so every algorithm normalises observations (``VecNormalize``); PPO also normalises
rewards (its value targets), SAC and TD3 do not (their replay buffer already holds raw
rewards and the critics' targets need no rescaling at these magnitudes). The eval env
uses the training statistics with reward normalisation off.

Repeatability: with the same seed, arguments and machine a run is repeated exactly
(``set_random_seed``, the algorithm's ``seed``, env reset and action-space seeds
``seed + rank``; the eval env uses ``seed + 10000``; torch threads default to 1).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime as _dt
import functools
import shlex
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

if not __package__:  # run as a file (python agents/train.py): make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    ProgressBarCallback,
)

from agents.common import (
    ALGO_NAMES,
    MONITOR_KEYWORDS,
    EnvSetup,
    actor_parameters,
    algo_class,
    check_env_kwargs,
    check_model_kwargs,
    load_hyperparams,
    make_env,
    parse_key_values,
    prepare_hyperparams,
    resolve_env,
    vec_episode_tracking,
    versions,
    zero_action_layer,
)
from agents.runfolder import (
    RunStage,
    load_run_config,
    save_vecnormalize,
    vecnormalize_file,
    write_atomically,
    write_run_config,
)
from cdslm_gym.tools.cliutil import HelpFormatter, add_debug_flag, check_device, guarded_main, plain

__all__ = ["train", "build_vec_env", "write_learning_curve", "load_run_config", "main",
           "EVAL_SEED_OFFSET", "MAX_SEED"]

#: How training envs are vectorised: SB3's DummyVecEnv / SubprocVecEnv of single envs, or
#: ``gymnasium.make_vec``'s vector entry point in this process (TipFollow's kinematic
#: backend is batched in numpy there, :mod:`cdslm_gym.envs.vector`).
VEC_ENVS = ("dummy", "subproc", "batched")

#: The eval env's seeds start here above the training seed (other scenes than training).
EVAL_SEED_OFFSET = 10_000
LEARNING_CURVE_COLUMNS = ("timesteps", "episode", "return", "length", "tip_rmse_mm",
                          "tip_max_mm", "body_deviation_max_mm", "progress", "is_success",
                          "collision", "wall_time_s")


def build_vec_env(setup: EnvSetup, *, n_envs: int, seed: int, monitor_dir: Path | None = None,
                  vec_env: str = "dummy"):
    """A ``VecEnv`` of ``n_envs`` copies of ``setup``'s env, each in ``Monitor`` (writing
    :data:`~agents.common.MONITOR_KEYWORDS` to ``monitor_dir`` if given) around
    :class:`~agents.common.EpisodeTracking`; seeds ``seed + rank``."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {vec_env!r}")
    if vec_env == "batched":  # gymnasium.make_vec's vector entry point, in this process
        import gymnasium as gym

        import cdslm_gym  # noqa: F401
        from cdslm_gym.envs.vector import sb3_vec_env

        if gym.spec(setup.env_id).vector_entry_point:
            venv = gym.make_vec(setup.env_id, num_envs=n_envs,
                                vectorization_mode="vector_entry_point", **setup.kwargs())
        else:  # no batched version: single envs, reset within the step as SB3 expects
            venv = gym.make_vec(setup.env_id, num_envs=n_envs, vectorization_mode="sync",
                                vector_kwargs={"autoreset_mode":
                                               gym.vector.AutoresetMode.SAME_STEP},
                                **setup.kwargs())
        if monitor_dir is not None:
            monitor_dir.mkdir(parents=True, exist_ok=True)
        return VecMonitor(vec_episode_tracking(sb3_vec_env(venv)),
                          None if monitor_dir is None else str(monitor_dir / "batched"),
                          info_keywords=MONITOR_KEYWORDS)
    cls = DummyVecEnv if vec_env == "dummy" else SubprocVecEnv
    return make_vec_env(functools.partial(make_env, setup.env_id), n_envs=n_envs, seed=seed,
                        env_kwargs=setup.kwargs(), vec_env_cls=cls,
                        monitor_dir=None if monitor_dir is None else str(monitor_dir),
                        monitor_kwargs={"info_keywords": MONITOR_KEYWORDS})


def _learning_curve_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class LearningCurve(BaseCallback):
        """Collects every finished training episode (``info["episode"]`` from ``Monitor``)
        with the exact number of timesteps at which it ended."""

        def __init__(self):
            super().__init__()
            self.rows: list[dict] = []
            self._t0 = time.perf_counter()

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                ep = info.get("episode")
                if ep is None:
                    continue
                self.rows.append({
                    "timesteps": int(self.num_timesteps), "episode": len(self.rows) + 1,
                    "return": float(ep["r"]), "length": int(ep["l"]),
                    "tip_rmse_mm": 1e3 * float(ep["tip_rmse"]),
                    "tip_max_mm": 1e3 * float(ep["tip_max"]),
                    "body_deviation_max_mm": 1e3 * float(ep["body_deviation_max"]),
                    "progress": float(ep["progress"]), "is_success": bool(ep["is_success"]),
                    "collision": bool(ep["collision"]),
                    "wall_time_s": time.perf_counter() - self._t0})
            return True

    return LearningCurve()


def write_learning_curve(run_dir: Path, rows: list[dict]) -> list[Path]:
    """Write ``learning_curve.csv`` (one row per training episode) and
    ``learning_curve.png`` (return and tip RMSE against timesteps, with the eval env's
    mean return from ``eval/evaluations.npz`` where there is one)."""
    run_dir = Path(run_dir)
    csv_path = run_dir / "learning_curve.csv"
    with open(csv_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=LEARNING_CURVE_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_r, ax_e) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    if rows:
        t = np.array([r["timesteps"] for r in rows])
        ret = np.array([r["return"] for r in rows])
        err = np.array([r["tip_rmse_mm"] for r in rows])
        k = max(1, len(rows) // 20)
        smooth = lambda y: np.convolve(y, np.ones(k) / k, mode="valid")  # noqa: E731
        ax_r.plot(t, ret, ".", ms=3, alpha=0.35, color="C0", label="training episodes")
        ax_r.plot(t[k - 1:], smooth(ret), color="C0", label=f"running mean ({k})")
        ax_e.plot(t, err, ".", ms=3, alpha=0.35, color="C1")
        ax_e.plot(t[k - 1:], smooth(err), color="C1")
        if np.all(err > 0):
            ax_e.set_yscale("log")
    else:
        ax_r.text(0.5, 0.5, "no finished training episode", ha="center",
                  transform=ax_r.transAxes)
    ev = run_dir / "eval" / "evaluations.npz"
    if ev.exists():
        data = np.load(ev)
        if len(data["timesteps"]):
            ax_r.errorbar(data["timesteps"], data["results"].mean(axis=1),
                          yerr=data["results"].std(axis=1), fmt="s-", color="C3", ms=4,
                          label="eval env (deterministic)")
    ax_r.set_ylabel("episode return")
    if ax_r.get_legend_handles_labels()[0]:
        ax_r.legend(fontsize=8)
    ax_e.set_ylabel("episode tip error RMSE (mm)")
    ax_e.set_xlabel("timesteps")
    ax_r.set_title(run_dir.name, fontsize=9)
    fig.tight_layout()
    png = run_dir / "learning_curve.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return [csv_path, png]


def _yaml_safe(value):
    """``value`` with anything YAML cannot write (objects) as its ``repr``."""
    if isinstance(value, Mapping):
        return {str(k): _yaml_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_yaml_safe(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, np.generic):
        return value.item()
    return repr(value)


def _default_run_dir(algo: str, env_id: str, seed: int) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    name = env_id.split(":")[-1].split("/")[-1]
    return Path("runs") / f"{algo}-{name}-seed{seed}-{stamp}"


def _check_int(name: str, value, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    if value < low or (high is not None and value > high):
        span = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{name} must be {span}, got {value}")
    return int(value)


#: Largest seed: the eval env and the envs' ranks add to it, within numpy's 2**32 - 1.
MAX_SEED = 2 ** 31 - 1


@dataclasses.dataclass(frozen=True)
class _Plan:
    """Everything a run needs, validated before any file is written."""

    cls: type
    setup: EnvSetup
    raw: dict
    prep: object
    seed: int
    n_envs: int
    timesteps: int
    run_dir: Path


def _plan(algo, env_id, config, hyperparams, overrides, env_kwargs, n_envs, seed, timesteps,
          out, backend, device, eval_freq, eval_episodes, vec_env) -> _Plan:
    """Check every argument of :func:`train` (a ValueError / TypeError naming it) and
    resolve the env, hyperparameters and run folder."""
    cls = algo_class(algo)
    if env_id is None and config is None:
        raise ValueError("give env_id or a config naming one")
    seed = _check_int("seed", seed, 0, MAX_SEED - EVAL_SEED_OFFSET)
    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {vec_env!r}")
    check_device(device, what="device")
    if n_envs is not None:
        n_envs = _check_int("n_envs", n_envs, 1, 1024)
    if timesteps is not None:
        timesteps = _check_int("timesteps", timesteps, 1)
    _check_int("eval_freq", eval_freq, -(2 ** 62))
    if eval_freq > 0:
        _check_int("eval_episodes", eval_episodes, 1)
    setup = resolve_env(env_id, config=config, env_kwargs=env_kwargs, backend=backend)
    raw = load_hyperparams(algo, setup.env_id, hyperparams,
                           backend=setup.env_kwargs.get("backend", "mujoco"))
    raw.update(dict(overrides or {}))
    prep = prepare_hyperparams(raw)
    check_model_kwargs(algo, prep.model_kwargs)
    if prep.critic_warmup and algo != "ppo":
        raise ValueError(f"critic_warmup needs an on-policy actor-critic (ppo), got {algo!r}")
    if prep.env_kwargs:  # the hyperparameter file's env_kwargs rank below everything else
        setup = dataclasses.replace(setup, env_kwargs={**prep.env_kwargs, **setup.env_kwargs})
        check_env_kwargs(setup.env_id, setup.env_kwargs, what="env_kwargs (hyperparameters)")
    n_envs = prep.n_envs if n_envs is None else n_envs
    timesteps = prep.n_timesteps if timesteps is None else timesteps
    if timesteps is None or timesteps < 1:
        raise ValueError(f"timesteps must be >= 1 (or n_timesteps in the hyperparameters), "
                         f"got {timesteps}")
    run_dir = Path(out) if out is not None else _default_run_dir(algo, setup.env_id, seed)
    return _Plan(cls, setup, raw, prep, seed, n_envs, timesteps, run_dir)


def train(algo: str, env_id: str | None = None, *, config=None, hyperparams=None,
          overrides: Mapping | None = None, env_kwargs: Mapping | None = None,
          n_envs: int | None = None, seed: int = 0, timesteps: int | None = None,
          out=None, backend: str | None = None, device: str = "cpu",
          eval_freq: int = 10_000, eval_episodes: int = 3, save_freq: int = 50_000,
          vec_env: str = "dummy", n_threads: int = 1, progress_bar: bool = True,
          tensorboard: bool = True, verbose: int = 0, overwrite: bool = False,
          callbacks=()) -> Path:
    """Train ``algo`` on an env and save everything into a run folder; return its path.

    Args:
        algo: ``"ppo"``, ``"sac"`` or ``"td3"``.
        env_id: registered id (``"cdslm_gym/TipFollow-v0"``); may be left out when
            ``config`` names one.
        config: env config (``configs/*.yaml`` path or parsed document).
        hyperparams: RL Zoo-format file or ``{env_id: {...}}`` mapping; default
            ``configs/hyperparams/<algo>.yml``.
        overrides: hyperparameters on top of the file's (``{"n_steps": 64}``).
        env_kwargs: env keyword arguments on top of the config's.
        n_envs: parallel envs (default the hyperparameters' ``n_envs``).
        seed: seeds everything (see the module docstring), 0 to 2**31 - 10001.
        timesteps: training budget (default the hyperparameters' ``n_timesteps``).
        out: run folder (default ``runs/<algo>-<env>-seed<seed>-<time>``); it must not hold
            a run already unless ``overwrite``. The run is written into
            ``<out>.incomplete/`` and moved into place when it is saved
            (:mod:`agents.runfolder`): a killed run never leaves a folder that lies.
        backend: ``"mujoco"`` or ``"kinematic"``, on top of everything else.
        device: torch device (``cpu``, ``auto``, ``cuda[:i]``; checked to exist here).
        eval_freq: evaluate every this many timesteps (all envs together) on a separate
            env; ``<= 0`` disables. eval_episodes: episodes per evaluation.
        save_freq: checkpoint every this many timesteps; ``<= 0`` disables.
        vec_env: ``"dummy"`` (default; the envs step in well under a millisecond, so
            subprocesses rarely pay on 2 cores), ``"subproc"``, or ``"batched"``
            (``gymnasium.make_vec``'s vector entry point in this process: TipFollow's
            kinematic backend batched in numpy, :mod:`cdslm_gym.envs.vector`; other envs as
            Gymnasium's ``SyncVectorEnv``).
        n_threads: torch threads (``<= 0``: torch's default).
        progress_bar, tensorboard, verbose: SB3's.
        callbacks: further SB3 callbacks for ``learn``.

    Every argument is checked (ValueError / TypeError naming it) before any file is
    written; a start that fails later (the env refuses a value) removes its staging folder.
    Ctrl-C during training saves the model so far (``status: interrupted``).
    """
    # Over 80 lines only for its docstring (each argument documented): the body is the
    # run's sequence in about 40 lines, its steps in _plan (every check), _build (envs,
    # model, callbacks) and _save_run.
    import torch
    from stable_baselines3.common.utils import set_random_seed

    started = time.perf_counter()
    plan = _plan(algo, env_id, config, hyperparams, overrides, env_kwargs, n_envs, seed,
                 timesteps, out, backend, device, eval_freq, eval_episodes, vec_env)
    stage = RunStage(plan.run_dir, overwrite=overwrite)
    record = {
        "algo": algo, "env": plan.setup.document(), "hyperparams": _yaml_safe(plan.raw),
        "normalize": plan.prep.normalize, "n_envs": plan.n_envs, "seed": plan.seed,
        "timesteps": plan.timesteps, "device": device, "vec_env": vec_env,
        "eval_freq": eval_freq, "eval_episodes": eval_episodes, "save_freq": save_freq,
        "n_threads": n_threads, "versions": versions(), "command": shlex.join(sys.orig_argv),
        "created": _dt.datetime.now().isoformat(timespec="seconds"), "status": "running",
    }
    staging = stage.open()
    try:
        write_run_config(staging, record)
        if n_threads > 0:
            torch.set_num_threads(int(n_threads))
        set_random_seed(plan.seed)
        model, envs, curve, cbs = _build(plan, staging, device=device, eval_freq=eval_freq,
                                         eval_episodes=eval_episodes, save_freq=save_freq,
                                         vec_env=vec_env, progress_bar=progress_bar,
                                         tensorboard=tensorboard, verbose=verbose)
    except BaseException:
        stage.discard()
        raise
    status = "complete"
    try:
        model.learn(total_timesteps=plan.timesteps, callback=CallbackList([*cbs, *callbacks]),
                    tb_log_name=algo, progress_bar=False)
    except KeyboardInterrupt:
        status = "interrupted"
    finally:
        for env in envs:
            env.close()
    _save_run(staging, model, curve, record, status=status,
              wall=time.perf_counter() - started)
    run_dir = stage.commit()
    if status == "interrupted":
        raise KeyboardInterrupt(f"training interrupted; the model so far is in {run_dir}")
    return run_dir


def _build(plan: _Plan, run_dir: Path, *, device, eval_freq, eval_episodes, save_freq,
           vec_env, progress_bar, tensorboard, verbose):
    """The model, its envs (to close), the learning-curve callback and the callbacks."""
    from stable_baselines3.common.vec_env import VecNormalize

    env = build_vec_env(plan.setup, n_envs=plan.n_envs, seed=plan.seed,
                        monitor_dir=run_dir / "monitor", vec_env=vec_env)
    envs = [env]
    normalize = plan.prep.normalize
    if normalize is not None:
        env = VecNormalize(env, **normalize)
    curve = _learning_curve_callback()
    cbs = [curve]
    if eval_freq > 0:
        # the same vectorisation as training, so that SB3 can sync the VecNormalize stats
        eval_env = build_vec_env(plan.setup, n_envs=1, seed=plan.seed + EVAL_SEED_OFFSET,
                                 vec_env="batched" if vec_env == "batched" else "dummy")
        envs.append(eval_env)
        if normalize is not None:
            eval_env = VecNormalize(eval_env, **{**normalize, "training": False,
                                                 "norm_reward": False})
        cbs.append(EvalCallback(
            eval_env, n_eval_episodes=eval_episodes,
            eval_freq=max(eval_freq // plan.n_envs, 1), log_path=str(run_dir / "eval"),
            best_model_save_path=str(run_dir / "best"),
            callback_on_new_best=_save_stats_callback(run_dir / "best" / "vecnormalize.pkl"),
            deterministic=True, verbose=verbose))
    if save_freq > 0:
        cbs.append(_checkpoint_callback(max(save_freq // plan.n_envs, 1),
                                        run_dir / "checkpoints", plan.cls.__name__.lower(),
                                        normalize is not None, verbose))
    if progress_bar:
        cbs.append(_progress_bar_callback())
    kwargs = dict(plan.prep.model_kwargs)
    noise = plan.prep.action_noise(int(np.prod(env.action_space.shape)))
    if noise is not None:
        kwargs["action_noise"] = noise
    model = plan.cls(env=env, seed=plan.seed, device=device, verbose=verbose,
                     tensorboard_log=str(run_dir / "tb") if tensorboard else None, **kwargs)
    if plan.prep.zero_init_action:
        zero_action_layer(model)
    if plan.prep.critic_warmup:
        cbs.append(_critic_warmup_callback(actor_parameters(model), plan.prep.critic_warmup))
    return model, envs, curve, cbs


def _critic_warmup_callback(actor: list, timesteps: int):
    """``critic_warmup``: the policy's own parameters frozen (no gradient, so the
    optimizer leaves them) until ``timesteps`` have been collected; the updates after
    the rollout that reaches it train both."""

    class CriticWarmup(BaseCallback):
        def _set(self, trainable: bool) -> None:
            for p in actor:
                p.requires_grad_(trainable)

        def _on_training_start(self) -> None:
            self._set(self.model.num_timesteps >= timesteps)

        def _on_rollout_end(self) -> None:
            if self.model.num_timesteps >= timesteps:
                self._set(True)

        def _on_step(self) -> bool:
            return True

    return CriticWarmup()


def _save_run(run_dir: Path, model, curve, record: dict, *, status: str, wall: float) -> None:
    """The model, its statistics (npz and SB3's pkl), the learning curve and the final
    config (written last)."""
    model.save(run_dir / "model.zip")
    vn = model.get_vec_normalize_env()
    if vn is not None:
        vn.save(str(run_dir / "vecnormalize.pkl"))
        save_vecnormalize(vn, run_dir / "vecnormalize.npz")
    write_learning_curve(run_dir, curve.rows)
    record.update(trained_timesteps=int(model.num_timesteps), wall_time_s=round(wall, 3),
                  episodes=len(curve.rows), status=status)
    write_run_config(run_dir, record)


def _save_stats_callback(pkl: Path):
    """On a new best eval: the training env's statistics beside best_model.zip (npz, and
    SB3's pkl)."""

    class SaveVecNormalize(BaseCallback):
        def _on_step(self) -> bool:
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                vn.save(str(pkl))
                save_vecnormalize(vn, vecnormalize_file(pkl))
            return True

    return SaveVecNormalize()


def _checkpoint_callback(save_freq: int, folder: Path, prefix: str, normalized: bool,
                         verbose: int):
    """SB3's checkpoints (``<prefix>_<N>_steps.zip``, its replay buffer and ``VecNormalize``
    pickle as SB3 names them), with the statistics also as
    ``<prefix>_vecnormalize_<N>_steps.npz``. The statistics are written first and the
    model last, each through :func:`~agents.runfolder.write_atomically`, so that a model
    file that exists is whole and has its statistics beside it, however the run is
    killed (SB3's own callback writes the model first, in place)."""

    class Checkpoint(CheckpointCallback):
        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq != 0:
                return True
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                save_vecnormalize(vn, folder / f"{prefix}_vecnormalize_{self.num_timesteps}"
                                  "_steps.npz")
                if self.save_vecnormalize:
                    write_atomically(self._checkpoint_path("vecnormalize_", extension="pkl"),
                                     vn.save)
            if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
                write_atomically(self._checkpoint_path("replay_buffer_", extension="pkl"),
                                 self.model.save_replay_buffer)
            model_path = self._checkpoint_path(extension="zip")
            write_atomically(model_path, self.model.save)
            if self.verbose >= 2:
                print(f"Saving model checkpoint to {model_path}")
            return True

    return Checkpoint(save_freq=save_freq, save_path=str(folder), name_prefix=prefix,
                      save_vecnormalize=normalized, verbose=verbose)


def _progress_bar_callback():
    """SB3's progress bar, its total the timesteps the algorithm will actually run (PPO
    collects whole rollouts of ``n_steps * n_envs``; the others stop within one step of all
    envs), so that it ends at its total."""
    from stable_baselines3.common.callbacks import tqdm

    class ProgressBar(ProgressBarCallback):
        def _on_training_start(self) -> None:
            total = self.locals["total_timesteps"] - self.model.num_timesteps
            n = self.training_env.num_envs
            chunk = getattr(self.model, "n_steps", 1) * n
            self.pbar = tqdm(total=-(-total // chunk) * chunk)

    return ProgressBar()



EPILOG = """examples:
  python -m agents.train --algo ppo --config configs/tipfollow_spiral_kinematic.yaml \\
      --timesteps 100000 --out runs/ppo
  python -m agents.train --algo sac --env cdslm_gym/TipFollow-v0 --backend kinematic \\
      --params learning_starts:1000 policy_kwargs:'dict(net_arch=[64, 64])'
  python -m agents.train --algo ppo --config configs/obstacle_course_kinematic.yaml \\
      --env-kwargs num_courses:8 --seed 3 --out runs/ppo-courses --overwrite

The run is written into <out>.incomplete/ and moved to <out> when it is saved; a killed
run leaves only that staging folder, which agents.evaluate refuses. A model.zip is
pickled code: evaluate only models you trained or trust."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m agents.train", description=plain(
        __doc__.split("\n\n")[0]), formatter_class=HelpFormatter, epilog=EPILOG)
    ap.add_argument("--algo", required=True, choices=ALGO_NAMES, help="the SB3 algorithm")
    ap.add_argument("--env", help="env id, e.g. cdslm_gym/TipFollow-v0 (or from --config)")
    ap.add_argument("--config", help="env config YAML (configs/*.yaml)")
    ap.add_argument("--hyperparams", help="RL Zoo-format YAML (default "
                    "configs/hyperparams/<algo>.yml)")
    ap.add_argument("--params", "-params", "--hyperparam", dest="hyperparam", nargs="+",
                    default=[], metavar="KEY:VALUE",
                    help="override hyperparameters, e.g. n_steps:64 "
                    "policy_kwargs:'dict(net_arch=[8])' (-params, RL Zoo's spelling, still "
                    "works but is deprecated)")
    ap.add_argument("--env-kwargs", nargs="+", default=[], metavar="KEY:VALUE",
                    help="env keyword arguments, e.g. max_feed:0.3")
    ap.add_argument("--n-envs", type=int, help="parallel envs, 1 to 1024 (default the "
                    "hyperparameters' n_envs)")
    ap.add_argument("--seed", type=int, default=0,
                    help=f"seeds everything, 0 to {MAX_SEED - EVAL_SEED_OFFSET}")
    ap.add_argument("--timesteps", type=int, help="training budget, >= 1 (default "
                    "n_timesteps of the hyperparameters)")
    ap.add_argument("--out", help="run folder (default runs/<algo>-<env>-seed<S>-<time>)")
    ap.add_argument("--backend", choices=("mujoco", "kinematic"),
                    help="simulation backend, on top of --config and --env-kwargs")
    ap.add_argument("--device", default="cpu", help="torch device: cpu, auto, cuda or "
                    "cuda:<index> (checked to exist)")
    ap.add_argument("--eval-freq", type=int, default=10_000, help="timesteps; <= 0: none")
    ap.add_argument("--eval-episodes", type=int, default=3, help="episodes per evaluation")
    ap.add_argument("--save-freq", type=int, default=50_000, help="timesteps; <= 0: none")
    ap.add_argument("--vec-env", choices=VEC_ENVS, default="dummy",
                    help="batched: gymnasium.make_vec's batched TipFollow (the kinematic "
                         "backend in numpy, the mujoco backend on a thread pool, one thread "
                         "per core)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (<= 0: default)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace the run in --out (once the new one is saved)")
    ap.add_argument("-v", "--verbose", type=int, default=0, help="SB3's verbosity, 0 to 2")
    add_debug_flag(ap)
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if "-params" in argv:
        print("agents.train: note: -params is deprecated; write --params", file=sys.stderr)

    def body() -> int:
        run = train(args.algo, args.env, config=args.config, hyperparams=args.hyperparams,
                    overrides=parse_key_values(args.hyperparam),
                    env_kwargs=parse_key_values(args.env_kwargs), n_envs=args.n_envs,
                    seed=args.seed, timesteps=args.timesteps, out=args.out,
                    backend=args.backend, device=args.device, eval_freq=args.eval_freq,
                    eval_episodes=args.eval_episodes, save_freq=args.save_freq,
                    vec_env=args.vec_env, n_threads=args.threads,
                    progress_bar=not args.no_progress, tensorboard=not args.no_tensorboard,
                    verbose=args.verbose, overwrite=args.overwrite)
        cfg = load_run_config(run)
        print(f"trained {cfg['algo']} on {cfg['env']['env_id']} for "
              f"{cfg['trained_timesteps']} timesteps ({cfg['episodes']} episodes) in "
              f"{cfg['wall_time_s']:.1f} s")
        print(f"run folder: {run}")
        return 0

    return guarded_main("agents.train", body, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
