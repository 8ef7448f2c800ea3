"""Readings of the paper's yardstick method that the package does not follow but that may be
what the paper ran: here, Fig. 8 read literally, the reading closest to Table 3's
interpolation figure (issue #13 item 5).

The package's yardstick (:func:`cdslm_gym.tipfollow.follow_path`, ``"yardstick"`` and
``"yardstick-interp"``) searches each next key point about the arm's *actual* key point and
matches Table 3's plain RMSE (0.57 mm at a 6 mm spacing against 0.6276 mm), but with Eq. 8-9
it removes 97.5 % of that error where the paper reports 52 %. :func:`follow_fig8_literal`
is the reading that comes closest; no reading found reproduces the 52 %.

Our reading of the paper, not the paper's code: the paper prints no code but Fig. 8's
pseudo-code, and leaves the discrete spacing unstated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cdslm_gym.core.kinematics import key_points, section_frame, section_inverse
from cdslm_gym.core.paths import Path
from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.tipfollow import PathTooShortError

__all__ = ["DISCRETISATIONS", "ReadingResult", "discrete_points", "error_stats",
           "follow_fig8_literal", "growth_ratio"]

#: How :func:`discrete_points` spaces the path's points: ``"arc"`` equal arc length (Sect. 3.1),
#: ``"t"`` equal steps of the curve parameter.
DISCRETISATIONS = ("arc", "t")


@dataclass(frozen=True)
class ReadingResult:
    """One run of :func:`follow_fig8_literal` (``n_steps`` feed steps, row 0 = feed 0).

    Attributes:
        feeds: ``(n_steps+1,)`` m.
        joint_angles: ``(n_steps+1, 2n)`` rad.
        key_points: ``(n_steps+1, n+1, 3)`` m, K1..K(n+1) by forward kinematics (Eq. 6).
        tip: ``(n_steps+1, 3)`` m, the tip K(n+1).
        tip_error: ``(n_steps+1,)`` m, distance of the tip to the continuous path (Sect. 4.2).
        targets: per step, ``(q, 3)`` m: the key points the reading stored (``C`` of Eq. 9,
            or ``P_m`` without interpolation), base side first; ``q`` links are on the path.
        found: per step, ``(q,)`` int: the index ``m`` of each discrete point Fig. 8 found.
        points: ``(m, 3)`` m, the discrete points ``P_1..P_m``.
        rmse, max: m, over steps 1..n_steps.
        growth: :func:`growth_ratio` of ``tip_error`` (nan when ``n_steps < 2 w``).
        spacing: m; discretisation: ``"arc"`` or ``"t"``; interpolate: Eq. 8-9 used.
    """

    feeds: np.ndarray
    joint_angles: np.ndarray
    key_points: np.ndarray
    tip: np.ndarray
    tip_error: np.ndarray
    targets: tuple
    found: tuple
    points: np.ndarray
    rmse: float
    max: float
    growth: float
    spacing: float
    discretisation: str
    interpolate: bool


def growth_ratio(tip_error, w: int) -> float:
    """How the error grows with time: the RMSE of the last ``w`` steps over that of steps
    ``w+1..2w`` (Eq. 7's ``w = L / s`` steps, one link's worth of feed; the first ``w`` steps
    have one link on the path and are left out). ``> 1``: the error grows, as in Fig. 16.

    Args:
        tip_error: ``(n_steps+1,)`` m, row 0 = feed 0 (not used).
        w: steps per link, >= 1.

    Returns:
        The ratio, or nan when ``n_steps < 2 w`` or the steps ``w+1..2w`` have no error.
    """
    w = check_int("w", w, low=1)
    e = np.asarray(tip_error, dtype=np.float64)[1:]
    if len(e) < 2 * w:
        return math.nan
    early = math.sqrt(float(np.mean(e[w:2 * w] ** 2)))
    late = math.sqrt(float(np.mean(e[-w:] ** 2)))
    return late / early if early > 0.0 else math.nan


def error_stats(tip_error, w: int) -> dict[str, float]:
    """``{"rmse", "max", "growth"}`` of a tip error ``(n_steps+1,)`` m (row 0 = feed 0 left
    out): RMSE and max in m, :func:`growth_ratio` with ``w`` steps per link."""
    e = np.asarray(tip_error, dtype=np.float64)[1:]
    return {"rmse": float(np.sqrt(np.mean(e ** 2))), "max": float(e.max()),
            "growth": growth_ratio(tip_error, w)}


def discrete_points(path: Path, spacing: float, discretisation: str = "arc") -> np.ndarray:
    """The path's discrete points ``P_1, P_2, ..`` ``(m, 3)`` m, ``P_1`` = the start.

    ``"arc"``: every ``spacing`` metres of arc (Sect. 3.1, :meth:`Path.discretize`); ``"t"``:
    as many points, ``floor(length / spacing) + 1``, at equal steps of the curve parameter
    from ``t0`` to ``t1`` (what sampling Eq. 12 at equal ``t`` would give).
    """
    if discretisation not in DISCRETISATIONS:
        raise ValueError(f"discretisation must be one of {DISCRETISATIONS}, "
                         f"got {discretisation!r}")
    if discretisation == "arc":
        return path.discretize(spacing)[0]
    n = int(math.floor(path.length / spacing + 1e-9)) + 1
    return path(np.linspace(path.t0, path.t1, n))


def _dev(pts: list, i: int, centre: list, length: float) -> float:
    return abs(math.dist(pts[i], centre) - length)


def _fig8_search(pts: list, centre: list, m: int, floor: int, length: float) -> int:
    """Fig. 8's loop: from index ``m``, step to whichever neighbour has the smaller
    ``|Euclidean(P, K) - L|`` until ``P_m`` has the smallest of the three (case b).
    Indices below ``floor`` (points already used) are not candidates."""
    last = len(pts) - 1
    m = min(max(m, floor), last - 1)
    while True:
        a = _dev(pts, m - 1, centre, length) if m - 1 >= floor else math.inf
        b = _dev(pts, m, centre, length)
        c = _dev(pts, m + 1, centre, length)
        if b <= a and b <= c:
            return m
        m = m - 1 if (a < b and a <= c) else m + 1
        if m + 1 > last:
            raise PathTooShortError("the path ends before the yardstick finds the next key "
                                    "point: lengthen the path or take fewer steps")


def _eq9(pts: list, centre: list, m: int, length: float) -> list:
    """Eq. 8-9: ``C = P_m - (d_m - L) / (d_m - d_nb) (P_m - P_nb)``, ``P_nb`` the neighbour
    of ``P_m`` on the other side of the sphere of radius ``L`` (``P_(m-1)`` as printed when
    ``d_m > L``, else ``P_(m+1)``); ``P_m`` itself when no neighbour brackets ``L``."""
    dm = math.dist(pts[m], centre)
    nb = m - 1 if dm >= length else m + 1
    dn = math.dist(pts[nb], centre)
    if (dm - length) * (dn - length) > 0.0 or dm == dn:
        return list(pts[m])
    r = (dm - length) / (dm - dn)
    return [p - r * (p - q) for p, q in zip(pts[m], pts[nb], strict=True)]


def _check_reading(path: Path, robot: RobotConfig, step, n_steps, spacing, discretisation,
                   interpolate) -> tuple[float, int, float]:
    """:func:`follow_fig8_literal`'s arguments checked: ``(step m, n_steps, spacing m)``."""
    length = robot.link_length
    step = check_real("step", step, low=0.0, high=length, low_open=True)
    n_steps = check_int("n_steps", n_steps, low=1)
    spacing = check_real("spacing", spacing, low=1e-5, high=length / 2)
    if discretisation not in DISCRETISATIONS:
        raise ValueError(f"discretisation must be one of {DISCRETISATIONS}, "
                         f"got {discretisation!r}")
    if not isinstance(interpolate, bool):
        raise TypeError(f"interpolate must be a bool, got {interpolate!r}")
    max_steps = int(math.floor(robot.total_length / step + 1e-9))
    if n_steps > max_steps:
        raise ValueError(f"n_steps must be <= {max_steps} for step = {step} m (n_steps * step "
                         f"<= n L = {robot.total_length} m), got {n_steps}")
    if n_steps * step > path.length + 1e-12:
        raise ValueError(f"n_steps * step = {n_steps * step:.6f} m must not exceed the path's "
                         f"length {path.length:.6f} m")
    if np.linalg.norm(path.start) > 1e-9:
        raise ValueError(f"path must start at the entry port (the origin), got start "
                         f"{path.start.tolist()} m; use path.shifted(-path.start)")
    return step, n_steps, spacing


def _fig8_links(points: np.ndarray, pts: list, f: float, theta_row: np.ndarray,
                length: float, spacing: float, a_l: int, discretisation: str,
                interpolate: bool) -> tuple[list, list]:
    """One feed ``f`` (m) of :func:`follow_fig8_literal`: the ``q`` links on the path, base
    side first (steps 1-3 there); writes their joint angles (rad) into ``theta_row`` (2n,)
    and returns the stored key points ``X`` (q lists of 3, m) and the found indices ``m``."""
    n = theta_row.size // 2
    q = int(math.ceil(f / length - 1e-12))
    centre = [f - q * length, 0.0, 0.0]
    prev_x, prev_m = centre, -1
    r = np.eye(3).tolist()
    xs, ms = [], []
    for k in range(q):
        floor = max(prev_m + 1, 1)
        if discretisation == "t":
            d = np.linalg.norm(points[floor:] - centre, axis=1)
            if not np.any(d >= length):
                raise PathTooShortError("the path ends before the yardstick finds the next "
                                        "key point: lengthen the path or take fewer steps")
            m0 = floor + int(np.argmax(d >= length))
        else:
            m0 = int(math.ceil(f / spacing - 1e-9)) if prev_m < 0 else prev_m + a_l
        m = _fig8_search(pts, centre, m0, floor, length)
        x = _eq9(pts, centre, m, length) if interpolate else list(pts[m])
        t1, t2, _ = section_inverse(*(a - b for a, b in zip(x, prev_x, strict=True)), r)
        col = 2 * (n - q + k)
        theta_row[col], theta_row[col + 1] = t1, t2
        r = section_frame(r, t1, t2)
        centre, prev_x, prev_m = list(pts[m]), x, m
        xs.append(x)
        ms.append(m)
    return xs, ms


def follow_fig8_literal(path: Path, robot: RobotConfig | None = None, *, step: float = 0.006,
                        n_steps: int = 125, spacing: float = 0.001,
                        discretisation: str = "arc", interpolate: bool = True) -> ReadingResult:
    """Tip-follow ``path`` with the yardstick of Fig. 8 read literally. Our reading of the
    paper (Sect. 3.2-3.3), not the paper's code.

    At feed ``f`` (step ``i``, ``f = i s``), ``q = ceil(f / L)`` links are on the path and
    the last key point still on the feed line is ``K = (f - q L, 0, 0)``. For each of the
    ``q`` links, base side first (the chain ``P_(1,j), P_(2,j), ..`` of Fig. 7):

    1. Fig. 8's search: from ``k(i) = k(i-1) + aL`` (``aL = L / spacing``; the first from the
       point at arc ``f``) walk to the discrete point ``P_m`` with the locally smallest
       ``| |P_m - K| - L |``; with ``"t"`` spacing, ``aL`` has no meaning and the walk starts
       at the first point past the previous one at least ``L`` from ``K``.
    2. With ``interpolate``, Eq. 8-9 give ``C`` on the chord between ``P_m`` and its
       neighbour across the sphere ``|X - K| = L``; the stored key point is ``X = C``, else
       ``X = P_m``.
    3. The next search is about ``K = P_m``, Fig. 8's ``K_7 = P_m`` taken literally: about the
       discrete point, not ``C`` and not where the arm's key point really is.

    Each link's joint angles come from Eq. 10-11 (:func:`section_inverse`) for the direction
    from the previous stored key point to ``X`` (``K`` on the feed line for the first), in the
    previous link's frame; links off the path are straight (zero angles). The arm is placed
    by forward kinematics (Eq. 6) with links of exact length ``L``, so each chord's length
    error (``|X_k - X_(k-1)| != L``: ``C`` is ``L`` from ``P_(m-1)``, not from ``C_(k-1)``)
    moves every key point after it, and the tip error piles up along the body and grows with
    time. Joint limits are not checked.

    Args:
        path: a :class:`~cdslm_gym.core.paths.Path` that starts at the origin.
        robot: the arm; default :class:`RobotConfig` ``()``.
        step: feed step ``s`` (m), in (0, L].
        n_steps: feed steps, >= 1, with ``n_steps * step`` <= the path's length and <= n L.
        spacing: discrete spacing (m), in [1e-5, L / 2]: of arc (``"arc"``) or the mean
            spacing of equal steps of the curve parameter (``"t"``).
        discretisation: ``"arc"`` (Sect. 3.1) or ``"t"``.
        interpolate: apply Eq. 8-9.

    Returns:
        :class:`ReadingResult`.

    Raises:
        PathTooShortError: (a ``ValueError``) the path ends before a key point is found.
    """
    if not isinstance(path, Path):
        raise TypeError(f"path must be a cdslm_gym.core.paths.Path, got {type(path).__name__}")
    robot = as_robot(robot)
    step, n_steps, spacing = _check_reading(path, robot, step, n_steps, spacing,
                                            discretisation, interpolate)
    length, n = robot.link_length, robot.n_sections
    points = discrete_points(path, spacing, discretisation)
    pts = points.tolist()
    a_l = int(round(length / spacing))
    feeds = step * np.arange(n_steps + 1)
    theta = np.zeros((n_steps + 1, 2 * n))
    targets, found = [np.empty((0, 3))], [np.empty(0, dtype=int)]
    for i in range(1, n_steps + 1):
        xs, ms = _fig8_links(points, pts, float(feeds[i]), theta[i], length, spacing, a_l,
                             discretisation, interpolate)
        targets.append(np.asarray(xs))
        found.append(np.asarray(ms, dtype=int))
    kp = key_points(theta, robot, feed=feeds)
    tip = kp[:, -1]
    err = path.distance(tip)
    stats = error_stats(err, max(1, int(round(length / step))))
    return ReadingResult(feeds=feeds, joint_angles=theta, key_points=kp, tip=tip,
                         tip_error=err, targets=tuple(targets), found=tuple(found),
                         points=points, rmse=stats["rmse"], max=stats["max"],
                         growth=stats["growth"], spacing=spacing,
                         discretisation=discretisation, interpolate=interpolate)
