"""``cdslm-gym physics``: where the exact baseline's tip error in the physics comes from.

The exact tip-following (Sect. 3, the continuous yardstick) is kinematically on the path to
1e-10 m; in the MuJoCo model its tip leaves the path by what the drive and the dynamics add.
This tool follows the paper's spiral (Eq. 12, s = 6 mm, 125 steps to 0.75 m) with the exact
baseline in ``cdslm_gym/TipFollow`` and prints the tip's RMSE and maximum (mm, against the
continuous path):

* by drive (``ideal``, the untensioned ``pair``, the ``tensioned`` pair at three preloads,
  and without its load feed-forward) and control period (20 ms, the paper's 160 ms), at the
  4 ms MuJoCo step the stiff drives need;
* for the v1 default (:data:`~cdslm_gym.envs.config.PHYSICS_VERSIONS`), the parts of its
  error, each the tip displacement it causes, ``delta_i(t)`` ((T, 3) m per step), against
  the total, the tip's deviation from the exact tip-following's tip at the same feed,
  ``e(t) = tip(t) - tip_ref(t)``:

  - **gravity** (weight minus buoyancy): ``e - e_without``, the model's gravity set to 0;
  - **lag**: ``e - e_held``, ``e_held`` with each command held (the model stepped on)
    until the joints move slower than :data:`SETTLED` rad/s;
  - **compliance**: ``e_held``, the springs' static deflection under the load the
    feed-forward leaves. Not by a stiffer spring: the pair's rack moves its two cables
    equal and opposite while their lengths' sum shrinks as the joint bends, and the
    spring takes that up; ``STIFF_FACTOR`` = 3 times stiffer springs and cables already
    need a slack cable (the row ``springs x3`` shows it), a backlash of their own;
  - **backlash**: 0 where no cable went slack (the smallest cable tension over the run
    and the drive's "slack" count are printed); a slack cable is a joint with play.

  Lag and compliance split ``e`` by construction; the check is the residual
  ``RMS(e - sum_i delta_i) / RMS(e)``, what gravity and backlash add beyond them where the
  parts do not superpose (the goal is below 10 %).

Results go to ``--out`` as ``physics.json`` and ``physics.csv``.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path as FsPath

import numpy as np

from cdslm_gym.envs.config import PHYSICS_VERSIONS, PhysicsConfig

__all__ = ["DRIVE_CASES", "PERIODS", "PARTS", "SETTLED", "STIFF_FACTOR", "RunResult",
           "STIFF_TIMESTEP",
           "PartsResult", "PhysicsReport", "spiral_run", "parts_of", "run_physics",
           "format_report", "GOAL"]

#: The drives of the table: (label, PhysicsConfig fields), each at every period of PERIODS.
DRIVE_CASES = (
    ("ideal", {"drive": "ideal"}),
    ("pair (untensioned)", {"drive": "pair"}),
    ("tensioned 100 N", {"drive": "tensioned", "drive_options": {"pretension": 100.0}}),
    ("tensioned 200 N", {"drive": "tensioned", "drive_options": {"pretension": 200.0}}),
    ("tensioned 300 N", {"drive": "tensioned"}),
    ("tensioned 300 N, no feed-forward",
     {"drive": "tensioned", "drive_options": {"feedforward": False}}),
)
#: Control periods of the table, s (the v0 default and the paper's).
PERIODS = (0.02, 0.16)
#: The parts of the v1 error, in the order printed.
PARTS = ("gravity", "lag", "compliance", "backlash")
#: Joint speed (rad/s) below which a held command counts as settled (lag off).
SETTLED = 1e-5
#: The stiffer-spring row: springs and cables' modulus this much stiffer; its time step, s.
STIFF_FACTOR = 3.0
STIFF_TIMESTEP = 0.004
#: The residual share of the total the parts must explain to (the goal of issue #13).
GOAL = 0.10
#: The spiral's max feed, m (the paper's 125 steps), and the quick run's.
MAX_FEED, QUICK_FEED = 0.75, 0.3


@dataclass(frozen=True)
class RunResult:
    """One exact-baseline run on the spiral.

    Attributes:
        label: the case; period, timestep: s.
        rmse_mm, max_mm: the tip's distance to the path over the steps, mm.
        min_tension: the smallest cable tension at any step's end, N (NaN: not read).
        slack: commands whose balance needed a slack cable (tensioned drive, else 0).
        steps: env steps; seconds: wall time of the run.
    """

    label: str
    period: float
    timestep: float
    rmse_mm: float
    max_mm: float
    min_tension: float
    slack: int
    steps: int
    seconds: float


@dataclass(frozen=True)
class PartsResult:
    """The v1 error split into parts (see the module's docstring); RMS figures in mm.

    Attributes:
        total_mm: RMS of ``e``; parts_mm: RMS of each part's ``delta`` (by PARTS);
        sum_mm: RMS of their sum; residual: ``RMS(e - sum) / RMS(e)``;
        off: the :class:`RunResult` of each part switched off (backlash: None, not run).
    """

    total_mm: float
    parts_mm: dict
    sum_mm: float
    residual: float
    off: dict


@dataclass(frozen=True)
class PhysicsReport:
    """:func:`run_physics`'s results: the drive rows, the v1 rows (4 and 8 ms), the parts
    and the files written."""

    rows: list
    v1_rows: list
    parts: PartsResult
    files: list


def spiral_run(label: str, physics: dict, *, max_feed: float = MAX_FEED,
               gravity: bool = True, hold: bool = False) -> tuple[RunResult, np.ndarray]:
    """The exact baseline on the spiral in ``cdslm_gym/TipFollow`` with the physics
    fields ``physics`` (:class:`~cdslm_gym.envs.config.PhysicsConfig`), to ``max_feed``
    (m): every step's tip distance to the path and deviation from the exact
    tip-following's tip at the same feed. ``gravity=False`` sets the model's gravity to 0
    (weight and buoyancy off); ``hold`` steps the model on after each command until the
    joints move slower than :data:`SETTLED` rad/s (at most 1000 periods).

    Returns:
        ``(RunResult, deviations (T, 3) m)``.
    """
    from cdslm_gym.envs.baseline import YardstickPolicy
    from cdslm_gym.envs.tasks.tip_follow import TipFollowEnv

    cfg = PhysicsConfig(backend="mujoco", **physics)
    env = TipFollowEnv(max_feed=max_feed, physics=cfg)
    try:
        env.reset(seed=0)
        if not gravity:
            env.sim.model.opt.gravity[:] = 0.0
            env.reset(seed=0)
        policy = YardstickPolicy(env)
        sim, path = env.sim, env.path
        tips, refs, tension = [], [], np.inf
        t0 = time.perf_counter()
        for _ in range(10 * int(np.ceil(max_feed / env.action_config.feed_step)) + 10):
            _, _, terminated, _, info = env.step(policy.action(env))
            if hold:
                for _ in range(1000):
                    if np.max(np.abs(sim.data.qvel)) < SETTLED:
                        break
                    sim.step()
            tips.append(sim.key_points()[-1])
            refs.append(env.metrics.reference_key_points[-1].copy())
            tension = min(tension, float(sim.cable_tensions().min()))
            if terminated:
                break
        seconds = time.perf_counter() - t0
        slack = int(sim.drive_limits()["slack"])
    finally:
        env.close()
    tips = np.array(tips)
    err = path.distance(tips)
    run = RunResult(label, cfg.control_period, cfg.timestep,
                    float(np.sqrt(np.mean(err ** 2)) * 1e3), float(err.max() * 1e3),
                    tension, slack, len(tips), seconds)
    return run, tips - np.array(refs)


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(v ** 2, axis=-1))))


def parts_of(physics: dict, *, max_feed: float = MAX_FEED) -> tuple[RunResult, PartsResult]:
    """The error of the physics ``physics`` (PhysicsConfig fields; the tensioned drive)
    and its parts (:data:`PARTS`, as the module's docstring says). Returns ``(the run,
    its PartsResult)``."""
    base, e = spiral_run("v1", physics, max_feed=max_feed)
    opts = dict(physics.get("drive_options") or {})
    rp = PhysicsConfig(**physics).robot_physics()
    stiff = {**physics, "timestep": STIFF_TIMESTEP, "drive_options": {
        **opts, "spring_stiffness": rp.spring_stiffness * STIFF_FACTOR,
        "cable_modulus": rp.cable_modulus * STIFF_FACTOR}}
    held, e_held = spiral_run("lag off", physics, max_feed=max_feed, hold=True)
    nograv, e_g = spiral_run("gravity off", physics, max_feed=max_feed, gravity=False)
    stiffer, _ = spiral_run(f"springs x{STIFF_FACTOR:g}", stiff, max_feed=max_feed)
    n = min(len(e), len(e_held), len(e_g))
    e, e_held, e_g = e[:n], e_held[:n], e_g[:n]
    # a taut pair has no play: backlash is 0 unless a cable went slack (then unmeasured)
    taut = base.min_tension > 0.0 and base.slack == 0
    deltas = {"gravity": e - e_g, "lag": e - e_held, "compliance": e_held,
              "backlash": np.zeros((n, 3)) if taut else np.full((n, 3), np.nan)}
    total = np.sum(list(deltas.values()), axis=0)
    parts = PartsResult(_rms(e) * 1e3, {p: _rms(deltas[p]) * 1e3 for p in PARTS},
                        _rms(total) * 1e3, _rms(e - total) / _rms(e),
                        {"gravity": nograv, "lag": held, "compliance": stiffer,
                         "backlash": None})
    return base, parts


def run_physics(out, *, quick: bool = False) -> PhysicsReport:
    """Every run of the table (``quick``: to 0.3 m, the 160 ms period only, the ideal and
    the 300 N tensioned drives), then ``physics.json`` and ``physics.csv`` into the folder
    ``out`` (created)."""
    feed = QUICK_FEED if quick else MAX_FEED
    cases = [c for c in DRIVE_CASES if c[0] in ("ideal", "tensioned 300 N")] if quick \
        else DRIVE_CASES
    rows = [spiral_run(f"{label}", {**kw, "control_period": period}, max_feed=feed)[0]
            for label, kw in cases for period in ((0.16,) if quick else PERIODS)]
    v1 = PHYSICS_VERSIONS["v1"]
    base, parts = parts_of(v1, max_feed=feed)
    v1_rows = [replace(base, label="v1 default")]
    if not quick:  # the v1 period at the 4 ms step, beside it (the 8 ms choice)
        v1_rows.append(spiral_run("v1 at 4 ms", {**v1, "timestep": 0.004}, max_feed=feed)[0])
    folder = FsPath(out)
    folder.mkdir(parents=True, exist_ok=True)
    report = PhysicsReport(rows, v1_rows, parts, [])
    files = [folder / "physics.json", folder / "physics.csv"]
    files[0].write_text(json.dumps(_as_json(report, quick), indent=2) + "\n")
    with open(files[1], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["section", *RunResult.__dataclass_fields__])
        for section, runs in (("drive", rows), ("v1", v1_rows),
                              ("part_off", [r for r in parts.off.values() if r])):
            for r in runs:
                w.writerow([section, *asdict(r).values()])
        w.writerow([])
        w.writerow(["part", "rms_mm"])
        for p in PARTS:
            w.writerow([p, parts.parts_mm[p]])
        w.writerow(["sum", parts.sum_mm])
        w.writerow(["total", parts.total_mm])
        w.writerow(["residual_share", parts.residual])
    return replace(report, files=[str(f) for f in files])


def _as_json(report: PhysicsReport, quick: bool) -> dict:
    p = report.parts
    return {"quick": quick, "max_feed_m": QUICK_FEED if quick else MAX_FEED,
            "drives": [asdict(r) for r in report.rows],
            "v1": [asdict(r) for r in report.v1_rows],
            "v1_physics": PHYSICS_VERSIONS["v1"],
            "parts": {"total_mm": p.total_mm, "parts_mm": p.parts_mm, "sum_mm": p.sum_mm,
                      "residual_share": p.residual, "goal": GOAL,
                      "off": {k: (asdict(v) if v else None) for k, v in p.off.items()}}}


def format_report(report: PhysicsReport) -> str:
    """The tables :func:`run_physics` measured, as text."""
    lines = ["The exact baseline on the spiral (Eq. 12), tip vs the continuous path:", "",
             f"{'drive':34} {'period':>7} {'step':>6} {'RMSE mm':>8} {'max mm':>7} "
             f"{'min T N':>8} {'s':>5}"]

    def row(r: RunResult) -> str:
        return (f"{r.label:34} {r.period * 1e3:5.0f}ms {r.timestep * 1e3:4.0f}ms "
                f"{r.rmse_mm:8.2f} {r.max_mm:7.2f} {r.min_tension:8.1f} {r.seconds:5.1f}")

    lines += [row(r) for r in report.rows]
    lines += ["", "v1 default (" + ", ".join(f"{k}={v!r}" for k, v in
                                               PHYSICS_VERSIONS["v1"].items()) + "):"]
    lines += [row(r) for r in report.v1_rows]
    p = report.parts
    lines += ["", "its parts (RMS of the tip displacement each causes, mm; switched off):"]
    how = {"gravity": "e - e(gravity 0)", "lag": f"e - e(held until < {SETTLED:g} rad/s)",
           "compliance": "e(held): static deflection",
           "backlash": "0 if no cable went slack"}
    for part in PARTS:
        off = p.off[part]
        tail = (f"{off.label}: RMSE {off.rmse_mm:.2f} max {off.max_mm:.2f}, min T "
                f"{off.min_tension:.0f} N, slack {off.slack}" if off else
                f"min tension {report.v1_rows[0].min_tension:.1f} N, slack commands "
                f"{report.v1_rows[0].slack}")
        lines.append(f"  {part:11} {p.parts_mm[part]:6.2f}   ({how[part]}; {tail})")
    verdict = "explained" if p.residual <= GOAL else "NOT explained"
    lines += [f"  {'sum':11} {p.sum_mm:6.2f}   vs total {p.total_mm:.2f} (RMS of tip - "
              f"reference tip)",
              f"  residual |total - sum of parts| = {100 * p.residual:.1f} % of the total: "
              f"{verdict} within {100 * GOAL:.0f} %"]
    return "\n".join(lines)
