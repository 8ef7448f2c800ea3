"""Compiled (numba) kernels of the env step (:class:`cdslm_gym.envs.CDSLMEnv`): the
observation vector, and the single env's step in two calls, :func:`command` (the action
applied: feed, commanded joints, record write and replay) before the physics and
:func:`measure` (foot point, reference deviation, cable slack, progress and the
observation) after it. Compiled on first use and cached (numba's ``cache=True``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from cdslm_gym.core.path_kernels import foot_near
from cdslm_gym.sim.drive_kernels import geometric_slack
from cdslm_gym.sim.robot_spec import PORT_TOLERANCE
from cdslm_gym.tipfollow.record_kernels import record_replay, record_write, reference_deviation

__all__ = ["observation", "command", "command_many", "measure", "measure_many", "compiled_for",
           "kernel_types",
           "CommandLimits", "ModelArrays", "NearTables", "LookaheadTable", "PathArrays",
           "ReferenceArrays", "SlackConsts", "MeasureConsts", "MeasureOut", "Measured"]


# ---------------------------------------------------------------- the kernels' arguments
# NamedTuples of arrays and scalars, built once per model, path, reference or env; numba
# reads their fields by name. A batched kernel (``*_many``) takes the same structure with
# a leading row axis on the per-row fields.
class CommandLimits(NamedTuple):
    """How an action becomes a command (:func:`command`): per env and world."""

    feed_step: float  # m per action unit
    retraction: bool  # the feed action in [-1, 1] moves back and forth (else [0, 1])
    max_feed: float  # m
    max_step: float  # rad per action unit
    limit: float  # rad, the joints' limit
    terminal: bool  # the terminal pair commanded, the body replayed (else all 2n)
    quantum: float  # m, the record's feed quantum (FEED_QUANTUM)
    n_sections: int
    link_length: float  # m
    hold_tube: bool  # "full": the sections in the guide tube held straight


class ModelArrays(NamedTuple):
    """The MuJoCo data's arrays :func:`measure` reads (views, per model)."""

    site_xpos: np.ndarray  # (S, 3) m
    key_rows: np.ndarray  # (n+1,) int, the key points' rows of site_xpos
    tip_xmat: np.ndarray  # (3, 3), the terminal link's rotation
    ctrl: np.ndarray  # the actuators' controls (rest lengths, m)
    ten_length: np.ndarray  # the tendons' lengths, m
    cables: np.ndarray  # (8,) int: the terminal section's 4 actuators, then 4 tendons


class NearTables(NamedTuple):
    """A path's foot point tables (:meth:`Path.near_tables
    <cdslm_gym.core.paths.Path.near_tables>`, :func:`foot_near`'s leading arguments)."""

    vertices: np.ndarray  # (V, 3) m, dense
    arcs: np.ndarray  # (V,) m
    cubic: np.ndarray  # the Hermite cubics
    mean_ds: float  # m
    smooth: bool


class LookaheadTable(NamedTuple):
    """A path at equal arc spacing ``ds`` (about 0.25 mm): the foot and lookahead points
    are rows ``i, i + stride, ..`` of ``table``, linearly interpolated."""

    table: np.ndarray  # (M, 3) m
    inv_ds: float  # 1/m
    stride: int  # rows between lookahead points
    last: int  # the last row below the path's end


class PathArrays(NamedTuple):
    """A path's arrays the step reads (per path)."""

    near: NearTables
    arcs: np.ndarray  # (V,) m, the path's vertex arcs
    vertices: np.ndarray  # (V, 3) m, the path's vertices
    look: LookaheadTable


class ReferenceArrays(NamedTuple):
    """A reference table's per-step interpolation arrays (built once per reference)."""

    key_points: np.ndarray  # (F, n+1, 3) m, on the feed grid
    key_point_steps: np.ndarray  # (F-1, n+1, 3) m, differences between grid rows
    tip_errors: np.ndarray  # (F,) m, the reference tip's distance to the path
    last_feed: float  # m, the grid's last feed
    spacing: float  # m, the grid's feed spacing
    goal_arc: float  # m, the arc at which progress is 1


class SlackConsts(NamedTuple):
    """The terminal section's cable slack constants (:func:`geometric_slack`)."""

    disc_spacing: float  # m
    cable_radius: float  # m
    ideal: bool  # the ideal drive (no slack)
    universal: bool  # command_chain == "universal"
    cab_a: float  # Eq. 2-4 in closed form, L(theta)^2 = A + B cos(theta) + C sin(theta)
    cab_b: float
    cab_c: float


class MeasureConsts(NamedTuple):
    """:func:`measure`'s constants, per env."""

    slack: SlackConsts
    lookahead_spacing: float  # m
    n_lookahead: int
    foot_window: float  # m, the foot point's local search window
    physics: bool  # the mujoco backend (slack from the tendons)


class MeasureOut(NamedTuple):
    """:func:`measure`'s output arrays (fresh per step: the metrics keep them)."""

    key_points: np.ndarray  # (n+1, 3) m
    tip_rotation: np.ndarray  # (3, 3)
    reference_key_points: np.ndarray  # (n+1, 3) m
    obs: np.ndarray  # (dim,) float32


class Measured(NamedTuple):
    """:func:`measure`'s scalars (for the batch, :func:`measure_many`, (N,) arrays and
    ``cable_slack`` (N, 4))."""

    tip_error: float  # m
    foot_arc: float  # m
    reference_tip_error: float  # m
    body_deviation: float  # m, largest |K_j - K_j^ref|
    mean_body_deviation: float  # m
    pulling_slack: float  # m
    progress: float  # in [0, 1]
    cable_slack: tuple  # (4,) m


def kernel_types(kernel, *args) -> tuple:
    """The numba types ``kernel``'s dispatch gives ``args`` (a signature's entries)."""
    return tuple(kernel.typeof_pyval(a) for a in args)


def compiled_for(kernel, *args):
    """``kernel``'s compiled function for the numba types of ``args`` (compiled, or loaded
    from numba's cache, if new; ``kernel.compile`` of :func:`kernel_types`). Calling it
    skips numba's type dispatch per call, which costs about 1 us per NamedTuple argument
    (numba types a NamedTuple in Python): the caller must then pass arguments of exactly
    these types (the same dtypes, dimensions, layouts and NamedTuple classes), as the
    env's physics does, binding once per world."""
    return kernel.compile(kernel_types(kernel, *args))



@njit(cache=True)
def observation(path, foot_arc, spacing, n_look, tip, rot, ref_tip, head, tail, out):
    """The observation vector into ``out`` (6 + 3 (n_look + 2) + 6,) float32: ``head``
    (6,) (terminal angles and velocities, feed, progress), then the lookahead points (arcs
    ``foot_arc + k spacing``, k = 1..n_look), the foot point and ``ref_tip``, each less
    ``tip`` and rotated into the tip frame (``rot`` (3, 3), world <- tip: R^T (p - tip)),
    then ``tail`` (6,) (clearances, cable slack). Path points (``path``,
    :class:`PathArrays`) come from its :class:`LookaheadTable` or, near the end, from its
    vertices (clamped at the end)."""
    table, inv_ds, stride, last = path.look.table, path.look.inv_ds, path.look.stride, \
        path.look.last
    s, v = path.arcs, path.vertices
    for i in range(6):
        out[i] = head[i]
    x = foot_arc * inv_ds
    i0 = int(x)
    f = x - i0
    fast = i0 + stride * n_look < last
    for k in range(n_look + 2):
        # slot k: lookahead k + 1 for k < n_look, then the foot (arc offset 0), then ref
        if k == n_look + 1:
            px, py, pz = ref_tip[0], ref_tip[1], ref_tip[2]
        else:
            m = k + 1 if k < n_look else 0
            if fast:
                a = i0 + stride * m
                px = table[a, 0] + f * (table[a + 1, 0] - table[a, 0])
                py = table[a, 1] + f * (table[a + 1, 1] - table[a, 1])
                pz = table[a, 2] + f * (table[a + 1, 2] - table[a, 2])
            else:
                arc = foot_arc + m * spacing
                j = np.searchsorted(s, arc, side="right") - 1
                j = min(j, s.size - 2)
                w = min((arc - s[j]) / (s[j + 1] - s[j]), 1.0)  # beyond the end: the end
                px = v[j, 0] + w * (v[j + 1, 0] - v[j, 0])
                py = v[j, 1] + w * (v[j + 1, 1] - v[j, 1])
                pz = v[j, 2] + w * (v[j + 1, 2] - v[j, 2])
        ex, ey, ez = px - tip[0], py - tip[1], pz - tip[2]
        for c in range(3):
            out[6 + 3 * k + c] = ex * rot[0, c] + ey * rot[1, c] + ez * rot[2, c]
    base = 6 + 3 * (n_look + 2)
    for i in range(6):
        out[base + i] = tail[i]




@njit(cache=True)
def command(action, feed0, q_prev, lim, rec_feeds, rec_angles, rec_n, q_out, counts):
    """One env action (``action`` (3,) or (1 + 2n,), in [-1, 1]; clipped there) applied to
    the commanded state (``feed0`` m, joints ``q_prev`` (2n,) rad) under ``lim``
    (:class:`CommandLimits`): the new feed, ``feed0`` plus ``action[0] feed_step``
    (``retraction``) or ``(action[0] + 1) / 2 feed_step``, held in [0, ``max_feed``]; the
    commanded joints (the terminal pair, or all 2n) moved by ``action[1:] max_step`` and
    held at +-``limit``; and the 2n joint angles into ``q_out``: with ``terminal`` the pair
    written to the feed record (``rec_feeds`` (K,), ``rec_angles`` (K, 2), ``rec_n`` rows
    used, at least one free; :func:`record_write`) and every section replayed from it
    (:func:`record_replay`, sections on the feed line straight), else the moved joints with
    the sections still in the guide tube (joint centre ``K_k`` more than
    ``PORT_TOLERANCE`` behind the guide exit x = -L, ``feed - (n - 1 - k) L <=
    -PORT_TOLERANCE``: the simulator's ``free_sections`` rule) straight unless
    ``lim.hold_tube`` is False (``command_tube``). Returns the feed and
    ``sum(clipped action ** 2)``; ``counts`` (3,) int gets the clipped entries, the
    joint-limit hits and the record's new count; ``counts[0] = -1`` and nothing changed if
    the action is not finite."""
    for i in range(action.size):
        if not math.isfinite(action[i]):
            counts[0] = -1
            return feed0, 0.0
    clipped, hits = 0, 0
    vals = np.empty(action.size)
    action_sq = 0.0
    for i in range(action.size):
        x = float(action[i])
        if x > 1.0 or x < -1.0:
            x = 1.0 if x > 1.0 else -1.0
            clipped += 1
        vals[i] = x
        action_sq += x * x
    step = lim.feed_step
    df = vals[0] * step if lim.retraction else 0.5 * (vals[0] + 1.0) * step
    feed = min(max(feed0 + df, 0.0), lim.max_feed)
    first = q_prev.size - 2 if lim.terminal else 0
    for i in range(first, q_prev.size):
        t = q_prev[i] + vals[1 + i - first] * lim.max_step
        if t > lim.limit or t < -lim.limit:
            t = lim.limit if t > lim.limit else -lim.limit
            hits += 1
        q_out[i] = t
    n = rec_n
    n_sec, link = lim.n_sections, lim.link_length
    if lim.terminal:
        n = record_write(rec_feeds, rec_angles, rec_n, feed, q_out[first], q_out[first + 1],
                         lim.quantum)
        record_replay(rec_feeds, rec_angles, n, feed, n_sec, link, 1e-12, q_out)
    else:
        k = 0
        while lim.hold_tube and k < n_sec and feed - (n_sec - 1 - k) * link <= -PORT_TOLERANCE:
            q_out[2 * k] = 0.0
            q_out[2 * k + 1] = 0.0
            k += 1
    counts[0], counts[1], counts[2] = clipped, hits, n
    return feed, action_sq


@njit(cache=True)
def command_many(action, feed0, q_prev, lim, rec_feeds, rec_angles, rec_n, feed, action_sq,
                 q_out, counts):
    """:func:`command` for rows: ``action`` (N, a), ``feed0`` (N,), ``q_prev`` (N, 2n),
    records ``rec_feeds`` (N, K), ``rec_angles`` (N, K, 2), ``rec_n`` (N,), into ``feed``,
    ``action_sq`` (N,), ``q_out`` (N, 2n) and ``counts`` (N, 3)."""
    for i in range(feed0.size):
        feed[i], action_sq[i] = command(action[i], feed0[i], q_prev[i], lim, rec_feeds[i],
                                        rec_angles[i], rec_n[i], q_out[i], counts[i])


@njit(cache=True)
def measure(model, path, ref, consts, feed, q1, q2, qd1, qd2, foot_hint, clear_tip,
            clear_body, out):
    """One env state's derived quantities and its observation, in one call: the key points
    ``out.key_points`` (n+1, 3) and the tip rotation ``out.tip_rotation`` (3, 3) copied
    from the data (``model``, :class:`ModelArrays`); the tip's foot on the path
    (:func:`foot_near` from arc ``foot_hint`` m); the reference configuration
    ``out.reference_key_points`` and the body's deviation (:func:`reference_deviation`;
    ``ref``, :class:`ReferenceArrays`); the terminal section's cable slack (angles ``q1``,
    ``q2`` rad): :func:`geometric_slack`, or with ``consts.physics`` the actuators' rest
    lengths less the tendons' lengths, and the pulling cables' slack beyond the geometric
    one; the progress ``foot arc / goal arc`` in [0, 1]; and the :func:`observation` into
    ``out.obs`` (joint rates ``qd1``, ``qd2`` rad/s, feed m, clearances m). Returns the
    :class:`Measured` scalars."""
    kp, rot, ref_kp = out.key_points, out.tip_rotation, out.reference_key_points
    for j in range(model.key_rows.size):
        for c in range(3):
            kp[j, c] = model.site_xpos[model.key_rows[j], c]
    for a in range(3):
        for b in range(3):
            rot[a, b] = model.tip_xmat[a, b]
    n = model.key_rows.size - 1
    near = path.near
    tip_err, arc = foot_near(near.vertices, near.arcs, near.cubic, near.mean_ds, near.smooth,
                             kp[n, 0], kp[n, 1], kp[n, 2], foot_hint, consts.foot_window)
    ref_e, worst, mean = reference_deviation(ref.key_points, ref.key_point_steps,
                                             ref.tip_errors, ref.spacing, ref.last_feed,
                                             feed, kp, ref_kp)
    geo = np.empty(4)
    sc = consts.slack
    geometric_slack(q1, q2, sc.disc_spacing, sc.cable_radius, sc.ideal, sc.universal,
                    sc.cab_a, sc.cab_b, sc.cab_c, geo)
    pulling = 0.0
    if consts.physics:
        # the pulling cables' slack beyond what the commanded geometry leaves (the decoupled
        # drive cannot take all of it up, kinematics.pair_slack): in the physics, lost
        # tension; zero in the kinematic backend by definition
        cables = model.cables
        for c in range(4):
            g = geo[c]
            geo[c] = max(model.ctrl[cables[c]] - model.ten_length[cables[4 + c]], 0.0)
            if (c == 0 and q1 >= 0.0) or (c == 2 and q1 < 0.0) or \
                    (c == 1 and q2 >= 0.0) or (c == 3 and q2 < 0.0):
                pulling += max(geo[c] - g, 0.0)
    goal = ref.goal_arc
    progress = min(max(arc / goal, 0.0), 1.0) if goal > 0 else 0.0
    observation(path, arc, consts.lookahead_spacing, consts.n_lookahead, kp[n], rot,
                ref_kp[n], (q1, q2, qd1, qd2, feed, progress),
                (clear_tip, clear_body, geo[0], geo[1], geo[2], geo[3]), out.obs)
    return Measured(tip_err, arc, ref_e, worst, mean, pulling, progress,
                    (geo[0], geo[1], geo[2], geo[3]))


@njit(cache=True)
def measure_many(model, path, ref, consts, feed, q_term, qdot, foot_hint, clear_tip,
                 clear_body, out, res):
    """:func:`measure` for rows: ``model.site_xpos`` (N, S, 3) and ``model.tip_xmat``
    (N, 3, 3); ``feed``, ``foot_hint`` (N,); the terminal angles ``q_term`` and rates
    ``qdot`` (N, 2); into ``out`` (:class:`MeasureOut` of (N, ..) arrays) and ``res``
    (:class:`Measured` of (N,) arrays, ``cable_slack`` (N, 4))."""
    for i in range(feed.size):
        measure_row(i, model, path, ref, consts, feed, q_term, qdot, foot_hint, clear_tip,
                    clear_body, out, res)


@njit(cache=True)
def measure_row(i, model, path, ref, consts, feed, q_term, qdot, foot_hint, clear_tip,
                clear_body, out, res):
    """Row ``i`` of :func:`measure_many` (and of the vector env's ``measure_rows``, whose
    rows each have their own ``path`` and ``ref``)."""
    row = ModelArrays(model.site_xpos[i], model.key_rows, model.tip_xmat[i], model.ctrl,
                      model.ten_length, model.cables)
    r = measure(row, path, ref, consts, feed[i], q_term[i, 0], q_term[i, 1], qdot[i, 0],
                qdot[i, 1], foot_hint[i], clear_tip, clear_body,
                MeasureOut(out.key_points[i], out.tip_rotation[i],
                           out.reference_key_points[i], out.obs[i]))
    res.tip_error[i], res.foot_arc[i] = r.tip_error, r.foot_arc
    res.reference_tip_error[i], res.body_deviation[i] = r.reference_tip_error, \
        r.body_deviation
    res.mean_body_deviation[i], res.pulling_slack[i] = r.mean_body_deviation, \
        r.pulling_slack
    res.progress[i] = r.progress
    for c in range(4):
        res.cable_slack[i, c] = r.cable_slack[c]
