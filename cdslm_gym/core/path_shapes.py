"""The reference path shapes: the paper's spiral (Eq. 12, in metres), a helix, a line, an
arc, a sine, a C2 spline through waypoints and a polyline, each a
:class:`~cdslm_gym.core.path_base.Path` that pickles as the call that made it.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from cdslm_gym.core.path_base import ParametricPath, Path, with_recipe
from cdslm_gym.core.validation import as_float_array, check_real

__all__ = [
    "SplinePath",
    "PolylinePath",
    "spiral_path",
    "helix_path",
    "line_path",
    "arc_path",
    "sine_path",
    "as_path",
]


def spiral_path(t_max: float = 2.5, *, resolution: float = 2.5e-4) -> ParametricPath:
    """The paper's space path, Eq. 12, in metres:

        x = 0.160 t,  y = 0.200 t sin(1.5 t),  z = 0.200 t cos(1.5 t),  t in [0, t_max].

    The paper does not print the range of t; the default t_max = 2.5 gives a path of
    about 1.19 m, longer than the 125 x 6 mm = 0.75 m of feed of its Sect. 4.
    """
    t_max = check_real("t_max", t_max, low=0.0, high=100.0, low_open=True)

    def f(t):
        out = np.empty((t.shape[0], 3))
        a = 1.5 * t
        out[:, 0] = 0.160 * t
        out[:, 1] = 0.200 * t * np.sin(a)
        out[:, 2] = 0.200 * t * np.cos(a)
        return out

    def df(t):
        out = np.empty((t.shape[0], 3))
        a = 1.5 * t
        s, c = np.sin(a), np.cos(a)
        out[:, 0] = 0.160
        out[:, 1] = 0.200 * s + 0.300 * t * c
        out[:, 2] = 0.200 * c - 0.300 * t * s
        return out

    path = ParametricPath(f, (0.0, t_max), derivative=df, resolution=resolution,
                          name="spiral (Eq. 12)")
    return with_recipe(path, spiral_path, t_max=t_max, resolution=resolution)


def helix_path(radius: float = 0.10, pitch: float = 0.60, turns: float = 1.5, *,
               resolution: float = 2.5e-4) -> ParametricPath:
    """A helix about the feed axis through the origin:
    ``x = pitch phi / 2pi, y = R sin(phi), z = R (1 - cos(phi))``, phi in [0, 2 pi turns]."""
    radius = check_real("radius", radius, low=0.0, high=100.0, low_open=True)
    pitch = check_real("pitch", pitch, low=0.0, high=100.0, low_open=True)
    turns = check_real("turns", turns, low=0.0, high=1000.0, low_open=True)
    c = pitch / (2 * np.pi)

    def f(p):
        return np.stack([c * p, radius * np.sin(p), radius * (1 - np.cos(p))], axis=-1)

    def df(p):
        return np.stack([np.full_like(p, c), radius * np.cos(p), radius * np.sin(p)], axis=-1)

    path = ParametricPath(f, (0.0, 2 * np.pi * turns), derivative=df, resolution=resolution,
                          name=f"helix R={radius:g} pitch={pitch:g}")
    return with_recipe(path, helix_path, radius=radius, pitch=pitch, turns=turns,
                        resolution=resolution)


def line_path(direction=(1.0, 0.0, 0.0), length: float = 1.0, *,
              resolution: float = 2.5e-4) -> ParametricPath:
    """A straight line from the origin along ``direction`` (normalised), ``length`` m long."""
    u = as_float_array("direction", direction, last_dim=3)
    norm = float(np.linalg.norm(u))
    if norm == 0.0:
        raise ValueError("direction must be non-zero, got (0, 0, 0)")
    u = u / norm
    length = check_real("length", length, low=0.0, high=1000.0, low_open=True)
    path = ParametricPath(lambda t: t[:, None] * u, (0.0, length),
                          derivative=lambda t: np.broadcast_to(u, (t.size, 3)).copy(),
                          resolution=resolution, name="line")
    return with_recipe(path, line_path, direction=tuple(u.tolist()), length=length,
                        resolution=resolution)


def arc_path(radius: float = 0.5, angle: float = np.pi / 2, *, lead_in: float = 0.0,
             resolution: float = 2.5e-4) -> Path:
    """A planar circular arc in the x-y plane, tangent to +x at the origin, bending to +y.

    Args:
        radius: m. angle: rad, in (0, 2 pi]. lead_in: optional straight run along +x before
            the arc (m).
    """
    radius = check_real("radius", radius, low=0.0, high=1000.0, low_open=True)
    angle = check_real("angle", angle, low=0.0, high=2 * np.pi, low_open=True)
    lead_in = check_real("lead_in", lead_in, low=0.0, high=1000.0)

    def f(s):
        phi = np.clip(s - lead_in, 0.0, None) / radius
        straight = np.minimum(s, lead_in)
        return np.stack([straight + radius * np.sin(phi), radius * (1 - np.cos(phi)),
                         np.zeros_like(s)], axis=-1)

    def df(s):
        phi = np.clip(s - lead_in, 0.0, None) / radius
        on_arc = s > lead_in
        return np.stack([np.where(on_arc, np.cos(phi), 1.0), np.where(on_arc, np.sin(phi), 0.0),
                         np.zeros_like(s)], axis=-1)

    path = ParametricPath(f, (0.0, lead_in + radius * angle), derivative=df,
                          resolution=resolution, name=f"arc R={radius:g}")
    return with_recipe(path, arc_path, radius=radius, angle=angle, lead_in=lead_in,
                        resolution=resolution)


def sine_path(amplitude: float = 0.05, wavelength: float = 0.6, length: float = 1.2, *,
              resolution: float = 2.5e-4) -> ParametricPath:
    """A planar sine wave ``y = A sin(2 pi x / lambda)`` for x in [0, length] (the feed axis x)."""
    amplitude = check_real("amplitude", amplitude, low=0.0, high=100.0)
    wavelength = check_real("wavelength", wavelength, low=0.0, high=1000.0, low_open=True)
    length = check_real("length", length, low=0.0, high=1000.0, low_open=True)
    k = 2 * np.pi / wavelength

    def f(x):
        return np.stack([x, amplitude * np.sin(k * x), np.zeros_like(x)], axis=-1)

    def df(x):
        return np.stack([np.ones_like(x), amplitude * k * np.cos(k * x), np.zeros_like(x)],
                        axis=-1)

    path = ParametricPath(f, (0.0, length), derivative=df, resolution=resolution,
                          name=f"sine A={amplitude:g}")
    return with_recipe(path, sine_path, amplitude=amplitude, wavelength=wavelength, length=length,
                        resolution=resolution)


def _distinct_points(name: str, points) -> tuple[np.ndarray, np.ndarray]:
    """``points`` as an ``(m, 3)`` float array (m >= 2, consecutive points distinct) and the
    ``(m - 1,)`` distances between consecutive ones; ValueError naming ``name`` otherwise."""
    p = as_float_array(name, points, last_dim=3)
    if p.ndim != 2 or p.shape[0] < 2:
        raise ValueError(f"{name} must have shape (m, 3) with m >= 2, got {p.shape}")
    gaps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    if np.any(gaps <= 0.0):
        i = int(np.argmin(gaps))
        raise ValueError(f"{name} {i} and {i + 1} coincide; consecutive {name} must be "
                         "distinct")
    return p, gaps


class SplinePath(Path):
    """A C2 cubic spline (scipy ``CubicSpline``) through waypoints, parametrised by
    cumulative chord length.

    Args:
        waypoints: ``(m, 3)`` m, m >= 2, consecutive points distinct.
        bc_type: scipy boundary condition, default ``"natural"``.
        tabulation: as :class:`~cdslm_gym.core.path_base.Path`'s (an earlier spline's
            :attr:`~cdslm_gym.core.path_base.Path.tabulation` through the same waypoints
            with the same ``bc_type``).
    """

    def __init__(self, waypoints, *, bc_type="natural", resolution: float = 2.5e-4,
                 name: str = "spline", tabulation=None):
        w, chords = _distinct_points("waypoints", waypoints)
        knots = np.concatenate([[0.0], np.cumsum(chords)])
        self.waypoints = w.copy()
        self._spline = CubicSpline(knots, w, axis=0, bc_type=bc_type)
        self._dspline = self._spline.derivative()
        self._ddspline = self._dspline.derivative()
        super().__init__((0.0, float(knots[-1])), resolution=resolution, name=name,
                         tabulation=tabulation)

    def _eval(self, t):
        return self._spline(t)

    def _deriv(self, t):
        return self._dspline(t)

    def _deriv2(self, t):
        return self._ddspline(t)


class PolylinePath(Path):
    """Straight segments through vertices, parametrised by arc length.

    Args:
        vertices: ``(m, 3)`` m, m >= 2, consecutive vertices distinct.
    """

    def __init__(self, vertices, *, resolution: float = 2.5e-4, name: str = "polyline"):
        v, seg = _distinct_points("vertices", vertices)
        self.corners = v.copy()
        self._knots = np.concatenate([[0.0], np.cumsum(seg)])
        self._dirs = np.diff(v, axis=0) / seg[:, None]
        super().__init__((0.0, float(self._knots[-1])), resolution=resolution, name=name)

    def _segment(self, t):
        return np.clip(np.searchsorted(self._knots, t, side="right") - 1, 0, len(self._dirs) - 1)

    def _eval(self, t):
        i = self._segment(t)
        return self.corners[i] + (t - self._knots[i])[:, None] * self._dirs[i]

    def _deriv(self, t):
        return self._dirs[self._segment(t)].copy()

    def _deriv2(self, t):
        return np.zeros((t.size, 3))

    def _breakpoints(self):
        return self._knots.copy()


def as_path(path_or_waypoints, *, resolution: float = 2.5e-4) -> Path:
    """A :class:`Path` as given, or a :class:`SplinePath` through ``(m, 3)`` waypoints."""
    if isinstance(path_or_waypoints, Path):
        return path_or_waypoints
    return SplinePath(path_or_waypoints, resolution=resolution)

