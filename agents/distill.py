"""Distil a teacher (iterative learning control, or a model-predictive search on the
simulator's state) into an SB3 policy (DAgger) for a residual env, into a run folder that
``agents.evaluate`` and ``cdslm_gym.pretrained`` load.

::

    python -m agents.distill --config configs/tipfollow_residual_v1.yaml \\
        --env-kwargs residual_base:retimed_tip --episodes 600 --rounds 2 --seed 0 \\
        --out runs/distill-v1
    python -m agents.distill --config configs/tipfollow_residual_v0.yaml --teacher mpc \\
        --episodes 600 --rounds 2 --seed 0 --out runs/distill-v0-mpc

Why not PPO alone: in the nominal physics what is left of the best scripted peer's error
(0.16 mm on the held-out suite) is a few hundredths of the reward's per-step level, and a
policy's exploration noise of the size that could find it costs more than it (round 2:
PPO's residual drifted to 1.2x the peer on the paths it trained on). The physics is
deterministic, though, so each training episode can be replayed and its corrections
found directly: :class:`~cdslm_gym.envs.teacher.ILCTeacher` (iterative learning control
in the tip's space) halves the peer's tip RMSE on training episodes (0.185 to 0.092 mm
over 600). Those corrections are a function of the episode's future, not of what a
policy sees; fitting a policy to them asks what part of them the observation predicts.

Each round: the teacher demonstrates every training episode (reset seeds
``seed * 100000 + i``, ``i < episodes``, drawn from the env's own training distribution:
its path set or courses, never the held-out suite's seeds), in round 0 from the base alone
and from round 1 on from the current policy's own closed-loop run (DAgger: states the
learner reaches); the policy's mean network (SB3's ``MlpPolicy`` actor, tanh, ``net_arch``)
is fitted by least squares to every round's demonstrations so far (Adam, minibatches, the
weights of the best validation loss on an eighth of the episodes held apart), on
observations normalised by the data's mean and variance (written as the run's
``vecnormalize.npz``, as ``VecNormalize`` would). The feed's output is held at 0 (the base
keeps the feed). The run folder is a PPO run's (``model.zip``, ``vecnormalize.npz``,
``config.yaml`` with ``method: distilled`` and ``trained_timesteps`` the env steps that all
teacher runs took) plus ``distill.csv`` (per round: the teacher's and the fit's figures).

**The MPC teacher** (``--teacher mpc``, :class:`~cdslm_gym.envs.teacher.MPCTeacher`)
labels states, not episodes: in each episode's run (round 0 its own corrections, later
rounds the policy's actions) every state gets the correction of a cross-entropy search
that runs each candidate two control periods ahead on a copy of the simulator's state
(:mod:`cdslm_gym.envs.mpc`). It needs a base it can run ahead (``residual_base`` integral
or exact). Its look-aheads are simulator periods outside ``trained_timesteps`` (the env
steps of the runs); ``config.yaml`` records them as ``distill.lookahead_periods``. For the
v0 pair drive, whose error is the joints' swing in the drive's play (docs/results.md), the
search sees where in its play each joint sits and the ILC update cannot; the policy is
asked what of that its observation shows. ``distill.csv``'s teacher columns then hold the
run's own tip RMSE (the teacher's in round 0, the policy's after).

Repeatability: the same seed, arguments, torch build and machine give the same run.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import datetime as _dt
import multiprocessing as mp
import os
import shlex
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

if not __package__:  # run as a file: make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.common import EnvSetup, parse_key_values, resolve_env, versions
from agents.report import write_csv
from agents.runfolder import RunStage, load_run_config, save_vecnormalize, write_run_config
from cdslm_gym.tools.cliutil import HelpFormatter, add_debug_flag, guarded_main, plain

__all__ = ["distill", "main", "MLPMean", "SEED_STRIDE", "fit_mean"]

#: A run of seed S teaches the reset seeds S * SEED_STRIDE + i (i < episodes).
SEED_STRIDE = 100_000
#: Largest seed (its reset seeds stay below the held-out suite's, 10,000,000 and up).
MAX_DISTILL_SEED = 99
#: The log standard deviation written into the policy (only a stochastic predict reads it;
#: PPO fine-tuning from the run starts there).
LOG_STD = -3.0
CSV_COLUMNS = ("round", "episodes", "env_steps", "teacher_first_rmse_mm",
               "teacher_best_rmse_mm", "pairs", "fit_train_mse", "fit_val_mse", "fit_val_r2",
               "wall_time_s")


def _normalise(obs, mean, var, clip: float, epsilon: float) -> np.ndarray:
    """Observations as ``VecNormalize`` gives them to the policy: centred, scaled by
    ``sqrt(var + epsilon)``, clipped to ``+-clip``, float32."""
    x = (np.asarray(obs, float) - mean) / np.sqrt(np.asarray(var) + epsilon)
    return np.clip(x, -clip, clip).astype(np.float32)


class MLPMean:
    """The fitted actor as numpy arrays: ``predict(obs)`` is the deterministic action of
    the SB3 policy it is written into (tanh layers, observations normalised and clipped
    as ``VecNormalize`` does), for the teacher's closed-loop runs in worker processes."""

    def __init__(self, weights: Sequence[tuple[np.ndarray, np.ndarray]], mean, var,
                 clip: float = 10.0, epsilon: float = 1e-8):
        self.weights = [(np.asarray(w, np.float32), np.asarray(b, np.float32))
                        for w, b in weights]
        self.mean, self.var = np.asarray(mean), np.asarray(var)
        self.clip, self.epsilon = float(clip), float(epsilon)

    def __call__(self, obs) -> np.ndarray:
        x = _normalise(obs, self.mean, self.var, self.clip, self.epsilon)
        for i, (w, b) in enumerate(self.weights):
            x = x @ w.T + b
            if i < len(self.weights) - 1:
                x = np.tanh(x)
        return np.clip(x, -1.0, 1.0)


# ----------------------------------------------------------------------------- teaching
_WORKER: dict = {}


def _make_teacher(setup: EnvSetup, teacher: str, teacher_kwargs: Mapping):
    from cdslm_gym.envs.teacher import TEACHERS

    env = setup.make()
    try:
        return TEACHERS[teacher](env, **teacher_kwargs)
    except BaseException:
        env.close()
        raise


def _worker_init(setup: EnvSetup, teacher: str, teacher_kwargs: Mapping) -> None:
    _WORKER["teacher"] = _make_teacher(setup, teacher, teacher_kwargs)


def _teach(seeds: Sequence[int], policy: MLPMean | None):
    teacher = _WORKER["teacher"]
    return [teacher.teach(int(s), initial=policy) for s in seeds]


def _parts(seeds: Sequence[int], chunks: int) -> list[list[int]]:
    """``seeds`` in at most ``chunks`` consecutive non-empty parts (one task each)."""
    return [list(p) for p in np.array_split(np.asarray(seeds), chunks) if len(p)]


def _validate(seeds: Sequence[int], policies):
    """Each policy's closed-loop runs of ``seeds``: ``(sum of squared tip errors (m^2),
    steps, collisions)`` per policy."""
    teacher = _WORKER["teacher"]
    out = []
    for policy in policies:
        sq, steps, hits = 0.0, 0, 0
        for s in seeds:
            tips, collision = teacher.rollout(int(s), policy)
            sq, steps, hits = sq + float(np.sum(tips ** 2)), steps + len(tips), hits + collision
        out.append((sq, steps, hits))
    return out


def choose_output_scale(pool, seeds: Sequence[int], weights, mean, var, scales,
                        chunks: int) -> tuple[float, list[dict]]:
    """The scale of the fitted policy's output (its last layer's weights and bias times
    the scale) with the fewest collisions, then the least pooled tip RMSE, over the
    closed-loop runs of ``seeds`` (episodes of the training distribution that were not
    taught): ``(scale, rows)``, one row per scale (``output_scale``, ``tip_rmse_mm``,
    ``collisions``); ties go to the larger scale."""
    policies = [MLPMean(_scaled(weights, a), mean, var) for a in scales]
    parts = _parts(seeds, chunks)
    results = ([_validate(p, policies) for p in parts] if pool is None else
               [f.result() for f in [pool.submit(_validate, p, policies) for p in parts]])
    rows = []
    for k, a in enumerate(scales):
        sq = sum(r[k][0] for r in results)
        steps = sum(r[k][1] for r in results)
        rows.append({"output_scale": float(a), "tip_rmse_mm": 1e3 * float(np.sqrt(sq / steps)),
                     "collisions": int(sum(r[k][2] for r in results))})
    best = min(rows, key=lambda r: (r["collisions"], r["tip_rmse_mm"], -r["output_scale"]))
    return best["output_scale"], rows


def _scaled(weights, scale: float):
    """``weights`` with the last layer's weight and bias times ``scale``."""
    w, b = weights[-1]
    return [*weights[:-1], (w * np.float32(scale), b * np.float32(scale))]


def _demonstrate(pool, seeds: Sequence[int], policy, chunks: int, progress=None):
    """The demonstrations of ``seeds`` in order; ``progress(done, total)`` after each part."""
    parts = _parts(seeds, chunks)
    total, done, out = len(seeds), 0, {}
    if pool is None:
        for i, part in enumerate(parts):
            out[i] = _teach(part, policy)
            done += len(part)
            if progress is not None:
                progress(done, total)
    else:
        futures = {pool.submit(_teach, part, policy): i for i, part in enumerate(parts)}
        for f in cf.as_completed(futures):
            out[futures[f]] = f.result()
            done += len(out[futures[f]])
            if progress is not None:
                progress(done, total)
    return [d for i in range(len(parts)) for d in out[i]]


# ----------------------------------------------------------------------------- fitting
def fit_mean(obs: np.ndarray, act: np.ndarray, groups: np.ndarray, *, net_arch=(64, 64),
             epochs: int = 200, lr: float = 1e-3, batch_size: int = 512, seed: int = 0,
             epsilon: float = 1e-8, clip: float = 10.0):
    """Least-squares fit of a tanh MLP from normalised ``obs`` ``(N, d)`` to the joint
    entries of ``act`` ``(N, 1 + 2n)`` (the feed's output held at 0), validated on the
    eighth of the ``groups`` (episode ids) held apart. Returns ``(weights, mean, var,
    figures)``: ``weights`` the layers as ``(W, b)`` numpy pairs (the last one's feed row
    0), figures ``train_mse``, ``val_mse``, ``val_r2`` (over the joint entries)."""
    import torch

    mean, var = obs.mean(0), obs.var(0)
    x = _normalise(obs, mean, var, clip, epsilon)
    y = np.asarray(act, np.float32)[:, 1:]
    rng = np.random.default_rng(seed)
    ids = np.unique(groups)
    rng.shuffle(ids)
    val = np.isin(groups, ids[: max(1, len(ids) // 8)])
    if val.all():  # a single episode: validate on what it trains on
        val = np.zeros_like(val)
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    layers, width = [], x.shape[1]
    for h in net_arch:
        layers += [torch.nn.Linear(width, int(h)), torch.nn.Tanh()]
        width = int(h)
    layers.append(torch.nn.Linear(width, y.shape[1]))
    net = torch.nn.Sequential(*layers)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    xt, yt = torch.from_numpy(x[~val]), torch.from_numpy(y[~val])
    xv, yv = (torch.from_numpy(x[val]), torch.from_numpy(y[val])) if val.any() else (xt, yt)
    best = (np.inf, None, np.inf)
    for _ in range(int(epochs)):
        perm = torch.randperm(len(xt), generator=gen)
        for i in range(0, len(xt), int(batch_size)):
            b = perm[i:i + int(batch_size)]
            loss = (net(xt[b]) - yt[b]).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            v = float((net(xv) - yv).pow(2).mean())
        if v < best[0]:
            with torch.no_grad():
                t = float((net(xt) - yt).pow(2).mean())
            best = (v, [p.detach().clone() for p in net.parameters()], t)
    with torch.no_grad():
        for p, q in zip(net.parameters(), best[1], strict=True):
            p.copy_(q)
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    weights = [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy())
               for m in linears]
    w, b = weights[-1]  # the feed's row first, 0
    weights[-1] = (np.vstack([np.zeros((1, w.shape[1]), w.dtype), w]),
                   np.concatenate([np.zeros(1, b.dtype), b]))
    denom = float(yv.var(0, unbiased=False).mean())
    figures = {"train_mse": best[2], "val_mse": best[0],
               "val_r2": 1.0 - best[0] / denom if denom > 0 else float("nan")}
    return weights, mean, var, figures


def _write_model(run_dir: Path, setup: EnvSetup, weights, mean, var, count: int, net_arch,
                 seed: int) -> None:
    """``model.zip`` (an SB3 PPO whose actor is ``weights``) and ``vecnormalize.npz``."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = DummyVecEnv([setup.make])
    try:
        arch = [int(h) for h in net_arch]
        model = PPO("MlpPolicy", venv, seed=seed, device="cpu", policy_kwargs=dict(
            log_std_init=LOG_STD, net_arch=dict(pi=arch, vf=arch)))
        pol = model.policy
        linears = [m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
        linears.append(pol.action_net)
        with torch.no_grad():
            for m, (w, b) in zip(linears, weights, strict=True):
                m.weight.copy_(torch.from_numpy(w))
                m.bias.copy_(torch.from_numpy(b))
        model.save(run_dir / "model.zip")
        vn = VecNormalize(venv, training=False, norm_obs=True, norm_reward=False)
        vn.obs_rms.mean, vn.obs_rms.var, vn.obs_rms.count = mean, var, float(count)
        save_vecnormalize(vn, run_dir / "vecnormalize.npz")
    finally:
        venv.close()


# ----------------------------------------------------------------------------- the run
def _check(name: str, value, low, high=None, kind=int):
    from cdslm_gym.core.validation import check_int, check_real

    if kind is int:
        return check_int(name, value, low=low, high=high)
    return check_real(name, value, low=low, high=high, low_open=True)


def distill(env_id: str | None = None, *, config=None, env_kwargs: Mapping | None = None,
            backend: str | None = None, episodes: int = 600, rounds: int = 2,
            iterations: int = 10, gain: float = 0.2, net_arch: Sequence[int] = (64, 64),
            epochs: int = 200, lr: float = 1e-3, batch_size: int = 512, seed: int = 0,
            workers: int | None = None, out=None, overwrite: bool = False,
            output_scales: Sequence[float] | None = None, validation_episodes: int = 16,
            teacher: str = "ilc", teacher_kwargs: Mapping | None = None,
            verbose: bool = True) -> Path:
    """Distil a teacher into a policy (module docstring); return the run folder.

    Args:
        env_id, config, env_kwargs, backend: the env, as ``agents.train`` takes it; it
            must be in ``action_mode="residual_full"`` with the mujoco backend.
        episodes: training episodes taught per round, 1 to 100,000.
        rounds: teaching rounds, 1 to 20 (1: behaviour cloning of the teacher on the base).
        iterations, gain: the ILC teacher's runs per episode and update gain
            (:class:`~cdslm_gym.envs.teacher.ILCTeacher`).
        teacher: ``"ilc"`` (:class:`~cdslm_gym.envs.teacher.ILCTeacher`) or ``"mpc"``
            (:class:`~cdslm_gym.envs.teacher.MPCTeacher`: labels every visited state with
            a model-predictive search on the simulator's state; ``residual_base``
            ``"integral"`` or ``"exact"``).
        teacher_kwargs: the MPC teacher's search arguments
            (:class:`~cdslm_gym.envs.mpc.MPCSearch`: ``horizon``, ``candidates``,
            ``iterations``, ``sigma``, ``decay``, ``seed``); none for ``"ilc"``.
        net_arch: the actor's hidden widths (each 1 to 4096).
        epochs, lr, batch_size: the fit's Adam epochs, step size and minibatch.
        seed: 0 to 99; the reset seeds taught are ``seed * 100000 + i``.
        workers: teaching processes (default: the CPU count; 1: in this process).
        out: run folder (default ``runs/distill-<env>-seed<seed>-<time>``); written into
            ``<out>.incomplete/`` and moved into place when saved.
        output_scales: candidate scales of the final policy's output, each in (0, 2], or
            None (the fit as it is). The policy keeps the one with the least tip RMSE
            (:func:`choose_output_scale`) over ``validation_episodes`` (1 to 50,000)
            closed-loop episodes of the training distribution that are never taught
            (reset seeds ``seed * 100000 + 50000 + i``; ``episodes`` at most 50,000):
            where the fit explains little of the teacher's corrections (the randomized
            physics: validation R^2 about 0.4), its full output on top of a closed-loop
            base overshoots, and a smaller one is better (docs/results.md).

    Every argument is checked before any work (a ValueError / TypeError naming it).
    """
    import torch

    started = time.perf_counter()
    episodes = _check("episodes", episodes, 1, SEED_STRIDE)
    rounds = _check("rounds", rounds, 1, 20)
    iterations = _check("iterations", iterations, 1, 1000)
    gain = _check("gain", gain, 0.0, 2.0, float)
    epochs = _check("epochs", epochs, 1, 100_000)
    lr = _check("lr", lr, 0.0, 1.0, float)
    batch_size = _check("batch_size", batch_size, 1, 1 << 20)
    seed = _check("seed", seed, 0, MAX_DISTILL_SEED)
    net_arch = tuple(_check(f"net_arch[{i}]", h, 1, 4096) for i, h in enumerate(net_arch))
    if not net_arch:
        raise ValueError("net_arch must name at least one hidden layer")
    if workers is None:
        workers = os.cpu_count() or 1
    workers = _check("workers", workers, 1, 256)
    if output_scales is not None:
        output_scales = [_check(f"output_scales[{i}]", a, 0.0, 2.0, float)
                         for i, a in enumerate(output_scales)]
        if not output_scales:
            raise ValueError("output_scales must name at least one scale (or be None)")
        validation_episodes = _check("validation_episodes", validation_episodes, 1,
                                     SEED_STRIDE // 2)
        if episodes > SEED_STRIDE // 2:
            raise ValueError(f"episodes must be at most {SEED_STRIDE // 2} with "
                             f"output_scales (the validation seeds follow), got {episodes}")
    from cdslm_gym.envs.teacher import TEACHERS

    if teacher not in TEACHERS:
        raise ValueError(f"teacher must be one of {sorted(TEACHERS)}, got {teacher!r}")
    teacher_kwargs = dict(teacher_kwargs or {})
    if teacher == "ilc":
        if teacher_kwargs:
            raise ValueError("teacher_kwargs are the MPC teacher's; the ILC teacher takes "
                             f"iterations and gain, got {sorted(teacher_kwargs)}")
        teacher_kwargs = {"iterations": iterations, "gain": gain}
    setup = resolve_env(env_id, config=config, env_kwargs=env_kwargs, backend=backend)
    kw = setup.env_kwargs
    if kw.get("action_mode") != "residual_full":
        raise ValueError("distil into a residual env: action_mode must be 'residual_full' "
                         f"(--env-kwargs action_mode:residual_full), got "
                         f"{kw.get('action_mode', 'terminal')!r}")
    if kw.get("backend", "mujoco") != "mujoco":
        raise ValueError(f"the teacher needs the mujoco backend, got {kw.get('backend')!r}")
    probe = _make_teacher(setup, teacher, teacher_kwargs)  # every teacher argument checked
    periods = probe.search.periods_per_step if teacher == "mpc" else 0
    if workers > 1:  # the workers make their own; one worker teaches with this one
        probe.env.close()
        probe = None
    stem = setup.env_id.split("/")[-1].lower()
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = Path(out) if out is not None else \
        Path("runs") / f"distill-{stem}-seed{seed}-{stamp}"
    stage = RunStage(run_dir, overwrite=overwrite)
    record = {
        "algo": "ppo", "method": "distilled", "env": setup.document(),
        "hyperparams": {"policy": "MlpPolicy", "policy_kwargs":
                        f"dict(log_std_init={LOG_STD}, net_arch=dict(pi={list(net_arch)}, "
                        f"vf={list(net_arch)}))"},
        "normalize": {"norm_obs": True, "norm_reward": False},
        "distill": {"teacher": teacher, "teacher_kwargs": teacher_kwargs,
                    "episodes": episodes, "rounds": rounds, "iterations": iterations,
                    "gain": gain, "net_arch": list(net_arch), "epochs": epochs, "lr": lr,
                    "batch_size": batch_size, "workers": workers,
                    "reset_seeds": [seed * SEED_STRIDE, seed * SEED_STRIDE + episodes - 1],
                    "output_scales": output_scales},
        "seed": seed, "device": "cpu", "n_threads": 1, "versions": versions(),
        "command": shlex.join(sys.orig_argv),
        "created": _dt.datetime.now().isoformat(timespec="seconds"), "status": "running",
    }
    staging = stage.open()
    pool = None
    try:
        write_run_config(staging, record)
        torch.set_num_threads(1)
        seeds = range(seed * SEED_STRIDE, seed * SEED_STRIDE + episodes)
        if workers > 1:
            pool = cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                          initializer=_worker_init,
                                          initargs=(setup, teacher, teacher_kwargs))
        else:
            _WORKER["teacher"] = probe
        data, rows, policy, env_steps = [], [], None, 0
        for r in range(rounds):
            t0 = time.perf_counter()
            def progress(done, total, r=r, t0=t0):
                if verbose:
                    print(f"round {r}: {done}/{total} episodes taught "
                          f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)

            demos = _demonstrate(pool, seeds, policy, min(episodes, workers * 8), progress)
            env_steps += sum(d.env_steps for d in demos)
            data += demos
            obs = np.concatenate([d.observations for d in data]).astype(np.float64)
            act = np.concatenate([d.actions for d in data])
            groups = np.concatenate([np.full(len(d.actions), d.seed) for d in data])
            weights, mean, var, fig = fit_mean(obs, act, groups, net_arch=net_arch,
                                               epochs=epochs, lr=lr, batch_size=batch_size,
                                               seed=seed)
            policy = MLPMean(weights, mean, var)
            first = [d.rmse[0] for d in demos]
            best = [d.rmse[d.best] for d in demos]
            rows.append({
                "round": r, "episodes": len(demos), "env_steps": env_steps,
                "teacher_first_rmse_mm": 1e3 * float(np.sqrt(np.mean(np.square(first)))),
                "teacher_best_rmse_mm": 1e3 * float(np.sqrt(np.mean(np.square(best)))),
                "pairs": len(obs), "fit_train_mse": fig["train_mse"],
                "fit_val_mse": fig["val_mse"], "fit_val_r2": fig["val_r2"],
                "wall_time_s": round(time.perf_counter() - t0, 3)})
            if verbose:
                row = rows[-1]
                print(f"round {r}: teacher {row['teacher_first_rmse_mm']:.4f} -> "
                      f"{row['teacher_best_rmse_mm']:.4f} mm over {len(demos)} episodes; "
                      f"fit on {len(obs)} pairs, validation R^2 {fig['val_r2']:.3f} "
                      f"({row['wall_time_s']:.0f} s)", flush=True)
        if output_scales is not None:
            t0 = time.perf_counter()
            start = seed * SEED_STRIDE + SEED_STRIDE // 2
            val_seeds = range(start, start + validation_episodes)
            scale, scale_rows = choose_output_scale(
                pool, val_seeds, weights, mean, var, output_scales,
                min(validation_episodes, workers))
            weights = _scaled(weights, scale)
            record["distill"].update(output_scale=scale, validation_seeds=[
                val_seeds[0], val_seeds[-1]], validation=scale_rows)
            write_csv(staging / "output_scale.csv", scale_rows)
            if verbose:
                table = ", ".join(f"{r['output_scale']:g}: {r['tip_rmse_mm']:.4f} mm"
                                  for r in scale_rows)
                print(f"output scale {scale:g} of {table} over {validation_episodes} "
                      f"validation episodes ({time.perf_counter() - t0:.0f} s)", flush=True)
        _write_model(staging, setup, weights, mean, var, len(obs), net_arch, seed)
        with open(staging / "distill.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
            w.writeheader()
            w.writerows(rows)
        if periods:  # the MPC teacher's look-aheads: simulator periods, not env steps
            record["distill"]["lookahead_periods"] = int(env_steps * periods)
        record.update(trained_timesteps=int(env_steps), status="complete",
                      wall_time_s=round(time.perf_counter() - started, 3),
                      episodes=int(episodes * rounds))
        write_run_config(staging, record)
    except BaseException:
        stage.discard()
        raise
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    return stage.commit()



EPILOG = """examples:
  python -m agents.distill --config configs/tipfollow_residual_v1.yaml \\
      --env-kwargs residual_base:retimed_tip --episodes 600 --rounds 2 --seed 0 \\
      --out runs/distill-v1
  python -m agents.evaluate --model runs/distill-v1 --suite heldout
  python -m agents.distill --config configs/tipfollow_residual_v0.yaml --teacher mpc \\
      --episodes 600 --rounds 2 --seed 0 --output-scales 0.5 0.75 1 --out runs/distill-v0

The run is written into <out>.incomplete/ and moved to <out> when it is saved."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m agents.distill", description=plain(
        __doc__.split("\n\n")[0]), formatter_class=HelpFormatter, epilog=EPILOG)
    ap.add_argument("--env", help="env id (or from --config)")
    ap.add_argument("--config", help="env config YAML (configs/*.yaml)")
    ap.add_argument("--env-kwargs", nargs="+", default=[], metavar="KEY:VALUE",
                    help="env keyword arguments, e.g. residual_base:retimed")
    ap.add_argument("--backend", choices=("mujoco", "kinematic"), help="simulation backend")
    ap.add_argument("--episodes", type=int, default=600, help="episodes taught per round")
    ap.add_argument("--rounds", type=int, default=2, help="teaching rounds (DAgger)")
    ap.add_argument("--teacher", choices=("ilc", "mpc"), default="ilc",
                    help="ilc: iterative learning control on each episode; mpc: a "
                    "model-predictive search on the simulator's state labels every "
                    "visited state (residual_base integral or exact)")
    ap.add_argument("--iterations", type=int, default=10,
                    help="ILC teacher runs per episode")
    ap.add_argument("--gain", type=float, default=0.2, help="ILC teacher update gain, (0, 2]")
    ap.add_argument("--teacher-kwargs", nargs="+", default=[], metavar="KEY:VALUE",
                    help="the MPC teacher's search, e.g. horizon:2 candidates:24 "
                    "iterations:2 sigma:0.15 (cdslm_gym.envs.mpc.MPCSearch)")
    ap.add_argument("--net-arch", type=int, nargs="+", default=[64, 64], metavar="WIDTH",
                    help="the actor's hidden layers")
    ap.add_argument("--epochs", type=int, default=200, help="fit epochs per round")
    ap.add_argument("--lr", type=float, default=1e-3, help="fit step size (Adam)")
    ap.add_argument("--batch-size", type=int, default=512, help="fit minibatch")
    ap.add_argument("--seed", type=int, default=0, help=f"0 to {MAX_DISTILL_SEED}")
    ap.add_argument("--workers", type=int, help="teaching processes (default: CPU count)")
    ap.add_argument("--out", help="run folder (default runs/distill-<env>-seed<S>-<time>)")
    ap.add_argument("--overwrite", action="store_true", help="replace the run in --out")
    ap.add_argument("--output-scales", type=float, nargs="+", metavar="A",
                    help="candidate scales of the final policy's output, each in (0, 2]: "
                         "it keeps the best over --validation-episodes untaught episodes "
                         "(default: none, the fit as it is)")
    ap.add_argument("--validation-episodes", type=int, default=16,
                    help="episodes that choose among --output-scales")
    add_debug_flag(ap)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> int:
        run = distill(args.env, config=args.config,
                      env_kwargs=parse_key_values(args.env_kwargs), backend=args.backend,
                      episodes=args.episodes, rounds=args.rounds, iterations=args.iterations,
                      gain=args.gain, net_arch=args.net_arch, epochs=args.epochs, lr=args.lr,
                      batch_size=args.batch_size, seed=args.seed, workers=args.workers,
                      out=args.out, overwrite=args.overwrite,
                      output_scales=args.output_scales,
                      validation_episodes=args.validation_episodes,
                      teacher=args.teacher,
                      teacher_kwargs=parse_key_values(args.teacher_kwargs))
        cfg = load_run_config(run)
        print(f"distilled a policy for {cfg['env']['env_id']} from "
              f"{cfg['trained_timesteps']} env steps in {cfg['wall_time_s']:.1f} s")
        print(f"run folder: {run}")
        return 0

    return guarded_main("agents.distill", body, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
