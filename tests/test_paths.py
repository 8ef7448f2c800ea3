import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from cdslm_gym.core.paths import (
    ParametricPath,
    PolylinePath,
    SplinePath,
    arc_path,
    helix_path,
    line_path,
    sine_path,
    spiral_path,
)

SPIRAL = spiral_path()


def test_spiral_is_eq_12_in_metres():
    t = np.array([0.0, 0.7, 2.5])
    expected = np.stack([0.160 * t, 0.200 * t * np.sin(1.5 * t), 0.200 * t * np.cos(1.5 * t)], 1)
    np.testing.assert_allclose(SPIRAL(t), expected, atol=1e-15)
    assert np.all(SPIRAL.start == 0.0)


def test_arc_length_against_quadrature():
    def speed(t):
        s, c = math.sin(1.5 * t), math.cos(1.5 * t)
        return math.sqrt(0.16 ** 2 + (0.2 * s + 0.3 * t * c) ** 2 + (0.2 * c - 0.3 * t * s) ** 2)

    assert SPIRAL.length == pytest.approx(quad(speed, 0, 2.5, epsabs=1e-14)[0], abs=1e-12)
    for s in (0.1, 0.55, 1.1):
        t = float(SPIRAL.param_at(s))
        assert quad(speed, 0, t, epsabs=1e-14)[0] == pytest.approx(s, abs=1e-11)


def test_known_lengths_and_curvatures():
    assert line_path(length=0.8).length == pytest.approx(0.8, abs=1e-14)
    arc = arc_path(radius=0.4, angle=1.0)
    assert arc.length == pytest.approx(0.4, abs=1e-12)
    np.testing.assert_allclose(arc.curvature_at([0.1, 0.3]), 2.5, rtol=1e-6)
    hx = helix_path(radius=0.1, pitch=0.6, turns=1.0)
    c = 0.6 / (2 * math.pi)
    assert hx.length == pytest.approx(2 * math.pi * math.hypot(0.1, c), abs=1e-12)
    np.testing.assert_allclose(hx.curvature_at([0.2, 0.5]), 0.1 / (0.1 ** 2 + c ** 2), rtol=1e-6)
    assert PolylinePath([[0, 0, 0], [0.3, 0, 0], [0.3, 0.4, 0]]).length == pytest.approx(0.7)


def test_equal_arc_length_discretisation():
    pts, arcs = SPIRAL.discretize(0.006)
    assert np.all(pts[0] == 0)
    np.testing.assert_allclose(np.diff(arcs), 0.006, atol=1e-15)
    np.testing.assert_allclose(SPIRAL.distance(pts), 0.0, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.02, SPIRAL.length - 0.02), st.floats(0.0, 0.02), st.floats(0, 2 * math.pi))
def test_distance_of_a_point_offset_along_the_normal_plane(s, d, phi):
    """A point offset by d < radius of curvature in the normal plane is at distance d."""
    tan = SPIRAL.tangent_at(s)
    a = np.cross(tan, [0.3, 0.5, 0.81])
    a /= np.linalg.norm(a)
    b = np.cross(tan, a)
    p = SPIRAL.point_at(s) + d * (math.cos(phi) * a + math.sin(phi) * b)
    dist, arc = SPIRAL.closest(p)
    assert dist == pytest.approx(d, abs=1e-12)
    if d < 0.005:
        assert arc == pytest.approx(s, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.02, SPIRAL.length - 0.02), st.floats(0.0, 0.02), st.floats(0, 2 * math.pi),
       st.floats(-0.01, 0.01))
def test_closest_near_is_the_normal_plane_offset_too(s, d, phi, hint_error):
    """The scalar search (Hermite refinement from a hint up to 1 cm off) finds the same
    distance as the exact construction, to 1e-12 m."""
    tan = SPIRAL.tangent_at(s)
    a = np.cross(tan, [0.3, 0.5, 0.81])
    a /= np.linalg.norm(a)
    b = np.cross(tan, a)
    p = SPIRAL.point_at(s) + d * (math.cos(phi) * a + math.sin(phi) * b)
    dist, arc = SPIRAL.closest_near(p, s + hint_error)
    assert dist == pytest.approx(d, abs=1e-12)
    if d < 0.005:
        assert arc == pytest.approx(s, abs=1e-7)


@pytest.mark.parametrize("path", [
    SplinePath([[0, 0, 0], [0.1, 0.05, 0], [0.2, -0.05, 0.05], [0.35, 0.0, 0.1]]),
    PolylinePath([[0, 0, 0], [0.3, 0, 0], [0.3, 0.3, 0], [0.4, 0.3, 0.2]]),
    helix_path(), SPIRAL.shifted([0.01, 0.0, 0.0])], ids=lambda p: p.name)
def test_closest_near_agrees_with_closest(path):
    """Points about 3 mm off the path (far closer than any other branch): the windowed
    scalar search equals the batched exact one, from a hint and from a hint far off (the
    KD-tree fallback)."""
    rng = np.random.default_rng(3)
    s = rng.uniform(0.0, path.length, 200)
    pts = path.point_at(s) + rng.normal(scale=0.003, size=(200, 3))
    ref_d, ref_a = path.closest(pts)
    near = np.array([path.closest_near(p, h) for p, h in zip(pts, s, strict=True)])
    # a hint 0.1 m of arc away: the window's nearest vertex is on its edge (no smooth path
    # here turns back within 0.1 m; the polyline's corner does), so the search falls back
    # to the KD-tree
    far_hint = np.where(s + 0.1 < path.length, s + 0.1, s - 0.1)
    far = np.array([path.closest_near(p, h, window=0.01)
                    for p, h in zip(pts, far_hint, strict=True)])
    for got in (near,) if isinstance(path, PolylinePath) else (near, far):
        np.testing.assert_allclose(got[:, 0], ref_d, atol=1e-12)
        np.testing.assert_allclose(got[:, 1], ref_a, atol=1e-7)
    with pytest.raises(ValueError, match="point"):
        path.closest_near([0.0, np.nan, 0.0], 0.0)


def test_distance_at_the_ends_and_corners():
    assert SPIRAL.distance([-0.1, 0.0, 0.0]) == pytest.approx(0.1, abs=1e-14)
    pl = PolylinePath([[0, 0, 0], [0.3, 0, 0], [0.3, 0.3, 0]])
    np.testing.assert_allclose(pl.distance([[0.35, -0.05, 0], [0.1, 0.1, 0], [0.31, 0.01, 0]]),
                               [math.hypot(0.05, 0.05), 0.1, 0.01], atol=1e-14)


def test_spline_passes_through_waypoints():
    w = np.array([[0, 0, 0], [0.2, 0.05, 0], [0.4, 0.0, 0.1], [0.6, 0.05, 0.05]])
    sp = SplinePath(w)
    np.testing.assert_allclose(sp.distance(w), 0.0, atol=1e-13)


def test_parametric_without_derivative_matches_analytic():
    f = ParametricPath(lambda t: np.stack([t, np.sin(t), 0 * t], 1), (0, 2))
    assert f.length == pytest.approx(quad(lambda t: math.sqrt(1 + math.cos(t) ** 2), 0, 2)[0],
                                     abs=1e-9)
    assert sine_path().start.tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("call,match", [
    (lambda: ParametricPath(lambda t: t, (0, 1)), "shape"),
    (lambda: ParametricPath(lambda t: np.stack([t, t, t], 1), (1, 0)), "t_range"),
    (lambda: ParametricPath(lambda t: np.stack([t / 0 * 0, t, t], 1), (0, 1)), "non-finite"),
    (lambda: SplinePath([[0, 0, 0], [0, 0, 0], [1, 0, 0]]), "coincide"),
    (lambda: PolylinePath([[0, 0, 0]]), "m >= 2"),
    (lambda: line_path(direction=(0, 0, 0)), "non-zero"),
    (lambda: SPIRAL.point_at(5.0), "arc length"),
    (lambda: SPIRAL.discretize(-1.0), "spacing"),
])
def test_bad_paths_raise(call, match):
    with np.errstate(all="ignore"), pytest.raises(ValueError, match=match):
        call()


def test_a_spline_rebuilt_from_its_tabulation_is_the_same_path():
    """SplinePath(tabulation=...) takes the dense grid of an earlier construction: the
    same vertices, arcs, length and points to the bit; a grid of another curve's range or
    out of order is refused."""
    from cdslm_gym.core.paths import SplinePath

    w = np.array([[0.0, 0.0, 0.0], [0.1, 0.02, 0.0], [0.2, 0.0, 0.05], [0.3, -0.04, 0.02]])
    a = SplinePath(w)
    b = SplinePath(w, tabulation=a.tabulation)
    assert np.array_equal(a.vertices, b.vertices)
    assert np.array_equal(a.vertex_arcs, b.vertex_arcs) and a.length == b.length
    s = np.linspace(0.0, a.length, 37)
    assert np.array_equal(a.point_at(s), b.point_at(s))
    assert np.array_equal(a.tangent_at(s), b.tangent_at(s))
    t, arcs = a.tabulation
    with pytest.raises(ValueError, match="tabulation must run"):
        SplinePath(w, tabulation=(t[::-1], arcs))
    with pytest.raises(ValueError, match="tabulation must run"):
        SplinePath(w[:3], tabulation=(t, arcs))
    with pytest.raises(ValueError, match="1-D arrays"):
        SplinePath(w, tabulation=(t, arcs[:-1]))
