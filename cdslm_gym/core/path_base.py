"""The path base class with arc-length parametrisation (Sect. 3.1) and the generic
:class:`ParametricPath`; the shapes live in :mod:`cdslm_gym.core.path_shapes`, and
:mod:`cdslm_gym.core.paths` gathers both.

Every path is a smooth (or piecewise-linear) curve ``P(t)``, ``t`` in a closed
range, evaluated exactly wherever the library needs a point on it: the dense
polyline kept by each path only brackets roots and nearest points, which are
then refined on ``P`` itself. Lengths in metres.

* :class:`ParametricPath` - any vectorised ``func(t) -> (m, 3)``;
* :func:`spiral_path` - the paper's spiral, Eq. 12, in metres;
* :func:`helix_path`, :func:`line_path`, :func:`arc_path`, :func:`sine_path`;
* :class:`SplinePath` - a C2 cubic spline through waypoints;
* :class:`PolylinePath` - straight segments through vertices.

Arc length ``s`` runs from 0 at ``P(t0)`` to :attr:`Path.length`. The library's
tip-following expects a path that starts at the entry port, the origin
(:meth:`Path.shifted` moves one there).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np
from scipy.interpolate import CubicHermiteSpline
from scipy.spatial import cKDTree

from cdslm_gym.core import path_kernels
from cdslm_gym.core.validation import as_float_array, check_real

__all__ = ["Path", "ParametricPath", "with_recipe"]

# 5-point Gauss-Legendre rule on [0, 1] for the arc-length integral.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


class Path:
    """A curve in space with arc-length parametrisation, exact point evaluation and distance.

    Subclasses implement :meth:`_eval` (and optionally :meth:`_deriv`) on arrays of the
    curve parameter. Construction tabulates the curve on a dense grid (vertex spacing
    about ``resolution`` metres) used for the arc-length map and to bracket searches.

    Args:
        t_range: ``(t0, t1)`` with ``t0 < t1``.
        resolution: target spacing (m) of the dense polyline, in (0, 0.05].
        name: a short label for plots and tables.
        tabulation: ``(params, arcs)`` of an earlier construction of the same curve
            (:attr:`tabulation`): the dense grid taken as it is instead of computed (the
            same floats, without the arc-length integrals; a course cache stores it).
    """

    def __init__(self, t_range, *, resolution: float = 2.5e-4, name: str = "path",
                 tabulation: tuple[np.ndarray, np.ndarray] | None = None):
        t0 = check_real("t_range[0]", t_range[0])
        t1 = check_real("t_range[1]", t_range[1])
        if not t0 < t1:
            raise ValueError(f"t_range must satisfy t_range[0] < t_range[1], got {t_range}")
        self.t0, self.t1 = t0, t1
        self.resolution = check_real("resolution", resolution, low=0.0, high=0.05, low_open=True)
        self.name = str(name)
        self._fd_h = 1e-5 * (t1 - t0)
        if tabulation is None:
            self._tabulate()
        else:
            self._restore(*tabulation)

    # ---------------------------------------------------------------- curve, to override
    def _eval(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _deriv(self, t: np.ndarray) -> np.ndarray:
        """dP/dt, ``(m,)`` -> ``(m, 3)``; central differences unless overridden."""
        h = self._fd_h
        tp = np.minimum(t + h, self.t1)
        tm = np.maximum(t - h, self.t0)
        pts = self._eval(np.concatenate([tp, tm]))
        m = t.shape[0]
        return (pts[:m] - pts[m:]) / (tp - tm)[:, None]

    def _deriv2(self, t: np.ndarray) -> np.ndarray:
        """d2P/dt2 by central differences of :meth:`_deriv` (one call)."""
        h = 1e-4 * (self.t1 - self.t0)
        tc = np.clip(t, self.t0 + h, self.t1 - h)
        m = t.shape[0]
        d = self._deriv(np.concatenate([tc - h, tc + h]))
        return (d[m:] - d[:m]) / (2 * h)

    # ---------------------------------------------------------------- tabulation
    def _speed(self, t: np.ndarray) -> np.ndarray:
        return np.linalg.norm(self._deriv(t), axis=-1)

    def _arc_table(self, t: np.ndarray) -> np.ndarray:
        """Cumulative arc length at the grid ``t`` (Gauss-Legendre on each interval)."""
        dt = np.diff(t)
        nodes = t[:-1, None] + dt[:, None] * _GL_X[None, :]
        sp = self._speed(nodes.ravel()).reshape(nodes.shape)
        seg = dt * (sp @ _GL_W)
        return np.concatenate([[0.0], np.cumsum(seg)])

    def _tabulate(self) -> None:
        coarse_t = np.linspace(self.t0, self.t1, 2049)
        coarse = self._eval(coarse_t)
        if coarse.shape != (coarse_t.size, 3):
            raise ValueError(
                f"the path function must map t of shape (m,) to points of shape (m, 3), "
                f"got shape {coarse.shape} for m = {coarse_t.size}")
        if not np.all(np.isfinite(coarse)):
            raise ValueError("the path function returned non-finite points on t_range")
        coarse_s = self._arc_table(coarse_t)
        length = float(coarse_s[-1])
        if not length > 0.0:
            raise ValueError(f"the path has zero length on t_range {(self.t0, self.t1)}")
        n = int(min(max(np.ceil(length / self.resolution), 64), 2_000_000))
        # Vertices at (nearly) equal arc spacing: invert the coarse table, then re-integrate.
        s_target = np.linspace(0.0, length, n + 1)
        t = np.interp(s_target, coarse_s, coarse_t)
        t[0], t[-1] = self.t0, self.t1
        t = np.unique(np.concatenate([t, self._breakpoints()]))
        self._set_grid(t, self._arc_table(t))

    def _restore(self, t, s) -> None:
        """The dense grid of :attr:`tabulation` (checked for shape and order), as
        :meth:`_tabulate` would compute it for this curve."""
        t = np.array(t, dtype=np.float64)
        s = np.array(s, dtype=np.float64)
        if t.ndim != 1 or t.shape != s.shape or t.size < 2:
            raise ValueError(f"tabulation must be two 1-D arrays of one length >= 2, got "
                             f"shapes {t.shape} and {s.shape}")
        if t[0] != self.t0 or t[-1] != self.t1 or np.any(np.diff(t) <= 0.0) \
                or s[0] != 0.0 or np.any(np.diff(s) < 0.0):
            raise ValueError(f"tabulation must run from t0 = {self.t0} to t1 = {self.t1} "
                             "in increasing parameters and non-decreasing arcs from 0")
        self._set_grid(t, s)

    @property
    def tabulation(self) -> tuple[np.ndarray, np.ndarray]:
        """The dense grid ``(params (N,), arcs (N,) m)``: passed back as ``tabulation=``
        it rebuilds the same path without the arc-length integrals."""
        return self._t.copy(), self._s.copy()

    def _set_grid(self, t: np.ndarray, s: np.ndarray) -> None:
        """The path's tables from its dense grid: parameters ``t`` and arcs ``s``."""
        self._t = t
        self._s = s
        self._v = self._eval(t)
        self.length = float(s[-1])
        speed = self._speed(t)
        if np.any(speed <= 0.0):
            raise ValueError("the path must be regular (dP/dt != 0) on t_range")
        self._t_of_s = CubicHermiteSpline(s, t, 1.0 / speed)
        self._s_of_t = CubicHermiteSpline(t, s, speed)
        self._tree: cKDTree | None = None
        self._cubic: np.ndarray | None = None
        self._mean_ds = self.length / (len(s) - 1)
        self._smooth = self._breakpoints().size == 0

    def _breakpoints(self) -> np.ndarray:
        """Parameter values that must be grid vertices (corners); none for smooth curves."""
        return np.empty(0)

    # The dense table as Python floats, for scalar inner loops (the tip-following solvers),
    # made at first use (a path read back from a course cache may never need them: 2 ms).
    @functools.cached_property
    def vertex_list(self) -> list[list[float]]:
        """The dense vertices as ``[[x, y, z], ..]`` m (Python floats)."""
        return self._v.tolist()

    @functools.cached_property
    def param_list(self) -> list[float]:
        """The dense vertices' curve parameters (Python floats)."""
        return self._t.tolist()

    @functools.cached_property
    def arc_list(self) -> list[float]:
        """The dense vertices' arcs, m (Python floats)."""
        return self._s.tolist()

    # ---------------------------------------------------------------- public API
    @property
    def start(self) -> np.ndarray:
        """``P(t0)``, (3,) m."""
        return self._v[0].copy()

    @property
    def end(self) -> np.ndarray:
        """``P(t1)``, (3,) m."""
        return self._v[-1].copy()

    @property
    def vertices(self) -> np.ndarray:
        """The dense polyline, ``(N, 3)`` m (read-only view)."""
        v = self._v.view()
        v.flags.writeable = False
        return v

    @property
    def vertex_arcs(self) -> np.ndarray:
        """Arc length of each dense vertex, ``(N,)`` m."""
        return self._s.copy()

    @property
    def vertex_params(self) -> np.ndarray:
        """Curve parameter of each dense vertex, ``(N,)``."""
        return self._t.copy()

    def __call__(self, t) -> np.ndarray:
        """Points at curve parameters ``t`` (any shape) -> ``(..., 3)``."""
        t = as_float_array("t", t)
        if np.any(t < self.t0) or np.any(t > self.t1):
            raise ValueError(f"t must lie in [{self.t0}, {self.t1}], got {t.min()}..{t.max()}")
        return self._eval(t.ravel()).reshape(t.shape + (3,))

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """Points at a 1-D float64 array of curve parameters ``t`` (m,), each in
        ``[t0, t1]``, -> ``(m, 3)`` m: :meth:`__call__` without its checks, for solvers'
        inner loops that keep ``t`` in range themselves."""
        return self._eval(t)

    def param_at(self, s) -> np.ndarray:
        """Curve parameter at arc length ``s`` (any shape, m, in [0, length])."""
        s = self._check_arc(s)
        return np.clip(self._t_of_s(s), self.t0, self.t1)

    def point_at(self, s) -> np.ndarray:
        """Points at arc lengths ``s`` (any shape, m) -> ``(..., 3)`` m."""
        t = self.param_at(s)
        return self._eval(t.ravel()).reshape(t.shape + (3,))

    def tangent_at(self, s) -> np.ndarray:
        """Unit tangents at arc lengths ``s`` -> ``(..., 3)``."""
        t = self.param_at(s)
        d = self._deriv(t.ravel())
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return d.reshape(t.shape + (3,))

    def curvature_at(self, s) -> np.ndarray:
        """Curvature ``|P' x P''| / |P'|^3`` (1/m) at arc lengths ``s``."""
        t = self.param_at(s).ravel()
        d1 = self._deriv(t)
        d2 = self._deriv2(t)
        k = np.linalg.norm(np.cross(d1, d2), axis=-1) / np.linalg.norm(d1, axis=-1) ** 3
        return k.reshape(np.shape(s))

    def arc_of_param(self, t) -> np.ndarray:
        """Arc length at curve parameters ``t`` (cubic Hermite on the dense table)."""
        t = as_float_array("t", t)
        return self._s_of_t(np.clip(t, self.t0, self.t1))

    def discretize(self, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """Equal-arc-length points (Sect. 3.1): ``P_1 = start``, then every ``spacing`` metres.

        Returns:
            ``(points, arcs)``: ``(m, 3)`` m and ``(m,)`` m, the last point at or before the end.
        """
        spacing = check_real("spacing", spacing, low=0.0, high=self.length, low_open=True)
        arcs = np.arange(0.0, self.length + 1e-12, spacing)
        arcs = arcs[arcs <= self.length]
        return self.point_at(arcs), arcs

    def closest(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Exact distance from points to the continuous path, and the arc length of the foot.

        The dense polyline's two nearest vertices bracket the foot point; a safeguarded
        Newton iteration on ``(P(t) - p) . P'(t) = 0`` then refines it on the curve.

        Args:
            points: ``(..., 3)`` m.

        Returns:
            ``(distance, arc)``, each of shape ``(...)``, m.
        """
        p = as_float_array("points", points, last_dim=3)
        shape = p.shape[:-1]
        q = p.reshape(-1, 3)
        if self._tree is None:
            self._tree = cKDTree(self._v)
        _, idx = self._tree.query(q, k=2)
        best_d = np.full(q.shape[0], np.inf)
        best_t = np.zeros(q.shape[0])
        last = self._t.size - 1
        for col in range(idx.shape[1]):
            i = idx[:, col]
            lo = self._t[np.maximum(i - 1, 0)]
            hi = self._t[np.minimum(i + 1, last)]
            t = self._foot(q, lo, hi, self._t[i])
            d = np.linalg.norm(self._eval(t) - q, axis=-1)
            better = d < best_d
            best_d[better] = d[better]
            best_t[better] = t[better]
        return best_d.reshape(shape), self.arc_of_param(best_t).reshape(shape)

    def closest_near(self, point, arc_hint: float, *, window: float = 0.02) -> tuple[float, float]:
        """Distance from one point to the path and the arc of its foot, searching the arcs
        within ``window`` (m) of ``arc_hint`` first: the cheap call for a point that moves
        a little between calls (an env's tip), the scalar twin of :meth:`closest`.

        The foot comes from Newton's method on the cubic Hermite interpolant of the dense
        table (vertices and one-sided dP/dt), started at ``arc_hint`` where that is safe (a
        smooth path, the point not near a centre of curvature); otherwise from the nearest
        dense vertex in the window (or, when that lies on the window's edge and the edge is
        not the path's end, the nearest vertex of the whole path, by brute force) and the
        projection onto its two polyline segments, refined by the same Newton steps
        (compiled: :func:`cdslm_gym.core.path_kernels.foot_near`). Newton stops once a
        step moves the foot by less than 0.1 um (the foot is then within about 1e-13 m, as
        Newton converges quadratically). The interpolant departs from the curve by about
        ds^4 |d4P/ds4| / 384 (1e-14 m on the spiral at ds = 0.25 mm; exact for polylines,
        whose corners are vertices), so the distance agrees with :meth:`closest` to about
        1e-12 m.

        Args:
            point: ``(3,)`` m. arc_hint: m. window: m, > 0.

        Returns:
            ``(distance, arc)``, m.
        """
        try:
            px, py, pz = point.tolist() if type(point) is np.ndarray else map(float, point)
        except (TypeError, ValueError):
            raise ValueError(f"point must be a finite (3,) array, got {point!r}") from None
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
            raise ValueError(f"point must be a finite (3,) array, got {point!r}")
        if not window > 0.0:
            raise ValueError(f"window must be > 0 m, got {window!r}")
        if not math.isfinite(arc_hint):
            raise ValueError(f"arc_hint must be finite, got {arc_hint!r}")
        return path_kernels.foot_near(*self.near_tables(), px, py, pz, float(arc_hint),
                                  float(window))

    def near_tables(self) -> tuple:
        """The leading arguments of :func:`~cdslm_gym.core.path_kernels.foot_near` for this
        path (dense vertices, their arcs, the Hermite cubics, the mean spacing, smoothness), for a
        caller that runs the compiled search itself on points it knows to be finite."""
        return self._v, self._s, self._hermite(), self._mean_ds, self._smooth

    def closest_near_many(self, points, arc_hints, *, window: float = 0.02
                          ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`closest_near` for a batch: the same compiled search row by row
        (:func:`cdslm_gym.core.path_kernels.foot_near_many`).

        Args:
            points: ``(m, 3)`` m, finite. arc_hints: ``(m,)`` m. window: m, > 0.

        Returns:
            ``(distance, arc)``, each ``(m,)`` m.
        """
        p = np.asarray(points, dtype=np.float64)
        hints = np.asarray(arc_hints, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or hints.shape != p.shape[:1]:
            raise ValueError(f"points must have shape (m, 3) and arc_hints (m,), got "
                             f"{p.shape} and {hints.shape}")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(hints))):
            raise ValueError("points and arc_hints must be finite")
        if not window > 0.0:
            raise ValueError(f"window must be > 0 m, got {window!r}")
        dist, arc = np.empty(p.shape[0]), np.empty(p.shape[0])
        path_kernels.foot_near_many(*self.near_tables(),
                                np.ascontiguousarray(p), np.ascontiguousarray(hints),
                                float(window), dist, arc)
        return dist, arc

    def _hermite(self) -> np.ndarray:
        """Per dense segment j, the cubic ``P(u) = c0 + c1 u + c2 u^2 + c3 u^3`` (u in
        [0, 1]) of the Hermite interpolant of its end vertices and one-sided dP/dt:
        ``(n_vertices - 1, 12)``, columns ``c0, c1, c2, c3`` (built on first use)."""
        if self._cubic is None:
            t, v = self._t, self._v
            dt = np.diff(t)
            eps = 1e-7 * dt  # one-sided: a corner (a breakpoint vertex) has two tangents
            d0 = self._deriv(t[:-1] + eps) * dt[:, None]
            d1 = self._deriv(t[1:] - eps) * dt[:, None]
            p0, p1 = v[:-1], v[1:]
            c2 = 3.0 * (p1 - p0) - 2.0 * d0 - d1
            c3 = 2.0 * (p0 - p1) + d0 + d1
            self._cubic = np.ascontiguousarray(np.concatenate([p0, d0, c2, c3], axis=1))
        return self._cubic

    def distance(self, points) -> np.ndarray:
        """Exact distance (m) from ``(..., 3)`` points to the continuous path -> ``(...)``."""
        return self.closest(points)[0]

    def shifted(self, offset) -> Path:
        """This path translated by ``offset`` (3,) m (e.g. ``path.shifted(-path.start)``)."""
        off = as_float_array("offset", offset, last_dim=3)
        base = self
        deriv = None if type(self)._deriv is Path._deriv else (lambda t: base._deriv(t))
        out = ParametricPath(lambda t: base._eval(t) + off, (self.t0, self.t1),
                             derivative=deriv, resolution=self.resolution,
                             name=f"{self.name} shifted")
        return with_recipe(out, _shift, base=self, offset=tuple(off.tolist()))

    # ---------------------------------------------------------------- internals
    def _check_arc(self, s) -> np.ndarray:
        s = as_float_array("s", s)
        tol = 1e-9 * max(1.0, self.length)
        if np.any(s < -tol) or np.any(s > self.length + tol):
            raise ValueError(f"arc length s must lie in [0, {self.length}] m, "
                             f"got {s.min()}..{s.max()}")
        return np.clip(s, 0.0, self.length)  # only removes the rounding tolerance above

    def _slope(self, t: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Half the derivative of |P(t) - q|^2: (P(t) - q) . P'(t)."""
        return np.einsum("ij,ij->i", self._eval(t) - q, self._deriv(t))

    def _foot(self, q: np.ndarray, lo: np.ndarray, hi: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Minimise |P(t) - q|^2 over [lo, hi] per row: safeguarded Newton on its derivative,
        iterating only the rows not yet converged."""
        lo, hi, t = lo.copy(), hi.copy(), t.copy()
        span = self.t1 - self.t0
        # A minimiser at an end of the bracket (the path's ends, or a corner) needs no
        # iteration: the squared distance rises from there.
        g_lo, g_hi = self._slope(lo, q), self._slope(hi, q)
        at_lo, at_hi = g_lo >= 0.0, (g_hi <= 0.0) & (g_lo < 0.0)
        t[at_lo], t[at_hi] = lo[at_lo], hi[at_hi]
        act = np.flatnonzero(~(at_lo | at_hi))
        for _ in range(60):
            if act.size == 0:
                break
            ta, qa = t[act], q[act]
            pt = self._eval(ta)
            d1 = self._deriv(ta)
            r = pt - qa
            g = np.einsum("ij,ij->i", r, d1)
            hess = np.einsum("ij,ij->i", d1, d1) + np.einsum("ij,ij->i", r, self._deriv2(ta))
            la, ha = lo[act], hi[act]
            ha = np.where(g > 0, ta, ha)
            la = np.where(g < 0, ta, la)
            with np.errstate(divide="ignore", invalid="ignore"):
                t_new = ta - np.where(hess > 0, g / hess, np.nan)
            bad = ~np.isfinite(t_new) | (t_new < la) | (t_new > ha)
            converged = ~bad & (np.abs(t_new - ta) <= 1e-13 * span)
            t_new = np.where(bad, 0.5 * (la + ha), t_new)
            lo[act], hi[act], t[act] = la, ha, t_new
            converged |= (ha - la <= 1e-15 * span) | (g == 0)
            act = act[~converged]
        return t

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r} length={self.length:.6f} m>"

    def __reduce__(self):
        # Paths made by this module's constructors pickle as the call that made them (their
        # curve functions are closures); any other path pickles its state.
        recipe = getattr(self, "_recipe", None)
        if recipe is not None:
            func, kwargs = recipe
            return _rebuild, (func, kwargs)
        return super().__reduce__()


def _shift(base: Path, offset) -> Path:
    return base.shifted(offset)


def _rebuild(func, kwargs):
    return func(**kwargs)


def with_recipe(path: Path, func, **kwargs) -> Path:
    """``path``, marked to pickle as the call ``func(**kwargs)`` that made it (its curve
    functions are closures, which do not pickle)."""
    path._recipe = (func, kwargs)
    return path


class ParametricPath(Path):
    """A path given by a vectorised function of its parameter.

    Args:
        func: maps t of shape ``(m,)`` to points of shape ``(m, 3)`` (m).
        t_range: ``(t0, t1)``.
        derivative: optional ``dP/dt`` with the same signature (central differences otherwise).
        resolution: dense-polyline spacing (m).
        name: label.
        tabulation: ``(params, arcs)`` of an earlier construction of the same curve (see
            :class:`Path`).
    """

    def __init__(self, func: Callable[[np.ndarray], np.ndarray], t_range, *,
                 derivative: Callable[[np.ndarray], np.ndarray] | None = None,
                 resolution: float = 2.5e-4, name: str = "parametric",
                 tabulation: tuple[np.ndarray, np.ndarray] | None = None):
        if not callable(func):
            raise TypeError(f"func must be callable, got {type(func).__name__}")
        if derivative is not None and not callable(derivative):
            raise TypeError(f"derivative must be callable or None, got {type(derivative).__name__}")
        self._func = func
        self._dfunc = derivative
        super().__init__(t_range, resolution=resolution, name=name, tabulation=tabulation)

    def _eval(self, t):
        return np.asarray(self._func(t), dtype=np.float64)

    def _deriv(self, t):
        if self._dfunc is None:
            return super()._deriv(t)
        return np.asarray(self._dfunc(t), dtype=np.float64)
