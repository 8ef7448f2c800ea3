"""Evaluation on named cases: a suite of :mod:`cdslm_gym.envs.suites` (``--suite heldout``)
or the user's own path (``--path module:function`` or ``--path waypoints.npy|.csv``).

Every method runs every case (one episode, the case's reset seed and world; the scripted
peers on the same scenes with ``action_mode="full"``). The report has a row per case and
method and an aggregated row per method: tip RMSE pooled over all steps of all cases,
its ratio to the baseline's and to each peer's (pooled RMSE over pooled RMSE; per case:
on that case), path completed, collision-free rate, success and steps. Files:
``report.md``, ``cases.csv`` (per case), ``metrics.csv`` (aggregated), ``steps.csv``.
"""

from __future__ import annotations

import importlib
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path as FilePath

import numpy as np

from agents.common import EnvSetup, bare_env_id
from agents.report import SUITE_COLUMNS, format_table, method_line, step_rows, write_csv

__all__ = ["load_user_path", "user_case", "evaluate_cases", "TIP_FOLLOW", "remeasure"]

TIP_FOLLOW = "cdslm_gym/TipFollow-v0"


def _at_origin(what: str, start) -> None:
    start = np.asarray(start, dtype=float)
    if np.linalg.norm(start) > 1e-9:
        raise ValueError(f"{what} must start at the entry port (0, 0, 0), got start "
                         f"{start.tolist()} m; shift it by its first point")


def _read_waypoints(name: str) -> np.ndarray:
    file = FilePath(name)
    if not file.is_file():
        raise ValueError(f"--path {name!r}: no such file")
    try:
        if file.suffix == ".npy":
            w = np.load(file, allow_pickle=False)
        else:
            try:
                w = np.loadtxt(file, delimiter=",", ndmin=2)
            except ValueError:  # a header line
                w = np.loadtxt(file, delimiter=",", ndmin=2, skiprows=1)
    except (ValueError, OSError) as exc:
        raise ValueError(f"--path {name!r} cannot be read as numbers "
                         f"({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
    w = np.asarray(w, dtype=float) if np.issubdtype(np.asarray(w).dtype, np.number) else w
    if not isinstance(w, np.ndarray) or w.dtype.kind not in "fiu" or w.ndim != 2 or \
            w.shape[1] != 3 or w.shape[0] < 2:
        raise ValueError(f"--path {name!r} must hold waypoints of shape (m, 3), m >= 2, in "
                         f"metres; got shape {getattr(w, 'shape', None)}")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"--path {name!r} holds non-finite waypoints (NaN or inf)")
    _at_origin(f"--path {name!r}", w[0])
    return w


def load_user_path(spec: str):
    """The :class:`~cdslm_gym.core.paths.Path` of ``--path``: ``module:function`` (called
    without arguments; it must return a ``Path`` starting at the origin) or a ``.npy`` /
    ``.csv`` file of ``(m, 3)`` waypoints in metres from the origin (a C2 spline through
    them, as the env's ``path=`` waypoints; a CSV may have one header line).

    Raises:
        ValueError: what is wrong with ``spec``, in one sentence.
    """
    from cdslm_gym.core.paths import Path, as_path

    if not isinstance(spec, str) or not spec:
        raise ValueError(f"--path must be module:function or a .npy / .csv file, got {spec!r}")
    if spec.endswith((".npy", ".csv")):
        try:
            return as_path(_read_waypoints(spec))
        except ValueError as exc:
            msg = str(exc)
            raise ValueError(msg if msg.startswith("--path") else f"--path {spec!r}: {msg}") \
                from None
    module, sep, func = spec.partition(":")
    if not sep or not module or not func:
        raise ValueError(f"--path must be module:function or a .npy / .csv file of (m, 3) "
                         f"waypoints, got {spec!r}")
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"--path {spec!r}: module {module!r} cannot be imported ({exc})") \
            from None
    fn = getattr(mod, func, None)
    if not callable(fn):
        raise ValueError(f"--path {spec!r}: module {module!r} has no function {func!r}")
    path = fn()
    if not isinstance(path, Path):
        raise ValueError(f"--path {spec!r} must return a cdslm_gym Path, got "
                         f"{type(path).__name__}")
    _at_origin(f"--path {spec!r}", path.start)
    return path


def user_case(spec: str, env_id: str, seed: int = 0):
    """The :class:`~cdslm_gym.envs.suites.EvalCase` of ``--path spec`` on ``env_id`` (only
    TipFollow follows a given path; the other tasks make their own)."""
    from cdslm_gym.envs.suites import EvalCase, task_of

    if task_of(bare_env_id(env_id)) != task_of(TIP_FOLLOW):
        raise ValueError(f"--path is for {TIP_FOLLOW} (ObstacleCourse and Reach make their own "
                         f"paths), got --env {env_id!r}")
    path = load_user_path(spec)
    return EvalCase(f"path {spec}", TIP_FOLLOW, int(seed), path=lambda: path)


def evaluate_cases(methods: Sequence, setup: EnvSetup, cases: Sequence, *, out=None,
                   title: str = "cases") -> tuple[list[dict], list[dict]]:
    """Run every method on every case (on ``setup``'s env with the case's overrides);
    write the report into ``out`` if given. Returns ``(per-case rows, aggregated rows)``
    (:func:`agents.evaluate.summarize` keys, ``case`` and the ``vs_*`` ratios)."""
    from agents.evaluate import add_ratios, run_methods, summarize

    if not methods:
        raise ValueError("nothing to evaluate: give a model, a baseline method or a peer")
    t0 = time.perf_counter()
    names = [m.name for m in methods]
    names = [n if names.count(n) == 1 else f"{n} #{i + 1}" for i, n in enumerate(names)]
    per_case, pooled = [], {n: [] for n in names}
    for case in cases:
        logs = run_methods(methods, names, setup, [case.seed], **case.overrides())
        rows = add_ratios([summarize(v) for v in logs.values()], methods)
        per_case += [{"case": case.name, **r} for r in rows]
        for n in names:
            pooled[n] += logs[n]
    aggregated = add_ratios([{"case": "all", **summarize(v)} for v in pooled.values()],
                            methods)
    if out is not None:
        _write(FilePath(out), per_case, aggregated, pooled, setup, methods, cases, title,
               time.perf_counter() - t0)
    return per_case, aggregated


def _write(out: FilePath, per_case, aggregated, pooled, setup, methods, cases, title,
           wall) -> None:
    import yaml

    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "cases.csv", per_case)
    write_csv(out / "metrics.csv", aggregated)
    write_csv(out / "steps.csv", step_rows(pooled))
    lines = [f"# {setup.env_id}: {title}", "",
             f"{len(cases)} case(s), one episode each, every method on the same scenes "
             "(deterministic). Tip RMSE over steps 1..T (aggregated: pooled over all steps "
             "of all cases); RMSE / X: the method's tip RMSE over X's on the same episodes "
             "(X the first baseline, each scripted peer); path completed: final progress; "
             "collision-free: episodes without a collision; steps: episode length.", "",
             "## Aggregated", "", format_table(aggregated, SUITE_COLUMNS), "",
             "## Per case", "", format_table(per_case, SUITE_COLUMNS), "", "## Cases", ""]
    lines += [f"* {c.describe()}" for c in cases]
    lines += ["", "## Env", "", "```yaml",
              yaml.safe_dump(setup.document(), sort_keys=False).rstrip(), "```", "",
              "## Methods", ""]
    for m in methods:
        lines.append(f"* **{m.name}**: `{m.info['model']}`" if m.info.get("kind") == "agent"
                     else method_line(m))
    lines += ["", f"Command: `{shlex.join(sys.orig_argv)}`", "",
              f"Evaluation time: {wall:.1f} s", ""]
    (out / "report.md").write_text("\n".join(lines))


def remeasure(name: str, *, root=None) -> tuple[float, dict]:
    """Re-measure a shipped policy's stated figure: ``(tip RMSE in mm, its check)`` of
    pretrained policy ``name`` on its ``check`` case (:class:`cdslm_gym.pretrained.
    PolicyInfo`: one case of a suite, on the policy's training env with the check's
    ``env_kwargs`` on top). A ValueError for a policy without a check or an unknown case."""
    from agents.evaluate import run_methods, summarize
    from agents.methods import pretrained_method
    from cdslm_gym import pretrained
    from cdslm_gym.envs.suites import suite_cases

    infos = {p.name: p for p in pretrained.list_policies(root=root)}
    agent, method = pretrained_method(name, root=root)  # unknown names refused here
    check = infos[name].check
    if check is None:
        raise ValueError(f"pretrained policy {name!r} states no check (a case and its tip "
                         "RMSE): nothing to re-measure")
    env = agent.config["env"]
    cases = {c.name: c for c in suite_cases(check["suite"], env["env_id"])}
    if check["case"] not in cases:
        raise ValueError(f"pretrained policy {name!r}: check case {check['case']!r} is not "
                         f"in suite {check['suite']!r} (cases: {sorted(cases)})")
    case = cases[check["case"]]
    setup = EnvSetup(env["env_id"], {**env.get("env_kwargs", {}), **check["env_kwargs"]},
                     env.get("path"), env.get("robot"))
    logs = run_methods([method], [method.name], setup, [case.seed], **case.overrides())
    return summarize(logs[method.name])["tip_rmse_mm"], check
