"""cdslm_gym.tools.paper_readings (Fig. 8 read literally) and the two-readings block of
``cdslm-gym reproduce`` (issue #13 item 5): the reading against an independent derivation,
its invariants, the block's figures and verdict coming from the functions, bad input refused."""

import dataclasses
import math

import numpy as np
import pytest

from cdslm_gym.core.kinematics import inverse_kinematics, key_points
from cdslm_gym.core.paths import line_path, spiral_path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.tipfollow import PathTooShortError, follow_path
from cdslm_gym.tools import reproduce
from cdslm_gym.tools.paper_readings import (
    discrete_points,
    error_stats,
    follow_fig8_literal,
    growth_ratio,
)

SPIRAL = spiral_path()
R = RobotConfig()
L = R.link_length
STEP = 0.006
W = 25  # Eq. 7: L / s


def _brute_chain(pts, feed):
    """The discrete chain of one step found without Fig. 8's walk: for each link, the first
    discrete point past the previous one at least L from the centre, or the one before it,
    whichever is nearer L; the next centre is that discrete point."""
    q = math.ceil(feed / L - 1e-12)
    centre = np.array([feed - q * L, 0.0, 0.0])
    chain, prev = [centre], 0
    for _ in range(q):
        d = np.linalg.norm(pts - centre, axis=1)
        j = prev + 1 + int(np.argmax(d[prev + 1:] >= L))
        m = j - 1 if j - 1 > prev and abs(d[j - 1] - L) < abs(d[j] - L) else j
        chain.append(pts[m])
        centre, prev = pts[m], m
    return np.asarray(chain), q


@pytest.mark.parametrize("discretisation,spacing", [("arc", 1e-3), ("arc", 6e-3), ("t", 2e-3)])
def test_plain_reading_equals_an_independent_derivation(discretisation, spacing):
    """Without Eq. 8-9 the reading's arm is the discrete chain's directions laid end to end
    with links of length L: its key points, through inverse_kinematics (Eq. 10-11 applied to
    whole key points) and key_points (Eq. 6), equal the reading's, step by step."""
    res = follow_fig8_literal(SPIRAL, step=STEP, n_steps=125, spacing=spacing,
                              discretisation=discretisation, interpolate=False)
    pts = discrete_points(SPIRAL, spacing, discretisation)
    for i in (1, 13, 25, 26, 60, 99, 125):
        feed = i * STEP
        chain, q = _brute_chain(pts, feed)
        np.testing.assert_array_equal(res.targets[i], chain[1:])
        kp = np.zeros((R.n_sections + 1, 3))
        kp[:, 0] = feed - R.total_length + L * np.arange(R.n_sections + 1)
        units = np.diff(chain, axis=0)
        units /= np.linalg.norm(units, axis=1, keepdims=True)
        kp[R.n_sections - q + 1:] = kp[R.n_sections - q] + L * np.cumsum(units, axis=0)
        theta = inverse_kinematics(kp, R)
        np.testing.assert_allclose(res.joint_angles[i], theta, atol=1e-12)
        np.testing.assert_allclose(res.key_points[i], key_points(theta, R, feed=feed),
                                   atol=1e-12)
        assert res.tip_error[i] == pytest.approx(float(SPIRAL.distance(kp[-1:])[0]), abs=1e-12)


@pytest.mark.parametrize("interpolate", [False, True])
def test_invariants_of_the_literal_reading(interpolate):
    spacing = 1e-3
    res = follow_fig8_literal(SPIRAL, spacing=spacing, interpolate=interpolate)
    method = "yardstick-interp" if interpolate else "yardstick"
    ours = follow_path(SPIRAL, R, step=STEP, n_steps=125, method=method, spacing=spacing)
    # every key point L from the previous one; K1 on the feed line
    links = np.linalg.norm(np.diff(res.key_points, axis=1), axis=-1)
    np.testing.assert_allclose(links, L, rtol=1e-12)
    assert np.allclose(res.key_points[:, 0, 1:], 0.0)
    for i in range(1, 126):
        feed = i * STEP
        q = math.ceil(feed / L - 1e-12)
        m = res.found[i]
        assert len(m) == q == len(res.targets[i]) and np.all(np.diff(m) > 0)
        # each discrete point within half a spacing of L from the previous discrete point
        centres = np.vstack([[feed - q * L, 0.0, 0.0], res.points[m[:-1]]])
        d = np.linalg.norm(res.points[m] - centres, axis=1)
        assert np.all(np.abs(d - L) <= spacing / 2 + 1e-12)
        if interpolate:  # C: on a chord of neighbouring points, L from the centre to O(h^2)
            c = res.targets[i]
            assert np.all(np.abs(np.linalg.norm(c - centres, axis=1) - L) < spacing ** 2 / L)
            assert np.all(np.linalg.norm(c - res.points[m], axis=1) <= spacing + 1e-12)
        else:
            np.testing.assert_array_equal(res.targets[i], res.points[m])
    # one link on the path (first w steps): the same search as the package's yardstick
    np.testing.assert_allclose(res.tip_error[:W + 1], ours.tip_error[:W + 1], atol=1e-13)
    np.testing.assert_allclose(res.tip[:W + 1], ours.key_points[:W + 1, -1], atol=1e-13)
    # later the chain is searched about discrete points, not the arm's: the readings part
    assert np.abs(res.tip_error[W + 1:] - ours.tip_error[W + 1:]).max() > 1e-5
    # statistics are those of the tip error
    assert res.rmse == pytest.approx(math.sqrt(np.mean(res.tip_error[1:] ** 2)), rel=1e-15)
    assert res.max == res.tip_error[1:].max()
    e = res.tip_error[1:]
    assert res.growth == pytest.approx(
        math.sqrt(np.mean(e[-W:] ** 2)) / math.sqrt(np.mean(e[W:2 * W] ** 2)), rel=1e-12)


def test_literal_reading_keeps_most_of_the_error_and_grows():
    """What distinguishes the reading: with Eq. 8-9 the error falls by a fraction (not the
    ~97 % of ours) and grows with time, as in Fig. 16."""
    plain = follow_fig8_literal(SPIRAL, interpolate=False)
    interp = follow_fig8_literal(SPIRAL, interpolate=True)
    assert 0.0 < 1.0 - interp.rmse / plain.rmse < 0.6
    assert interp.growth > 1.0 and plain.growth > 1.0
    assert int(np.argmax(interp.tip_error)) > 100


def test_growth_ratio_and_error_stats():
    e = np.r_[0.0, np.full(25, 9.0), np.full(25, 1.0), np.full(25, 2.0), np.full(25, 3.0)]
    assert growth_ratio(e, 25) == pytest.approx(3.0)
    assert math.isnan(growth_ratio(e[:40], 25))
    st = error_stats(e, 25)
    assert st["max"] == 9.0 and st["rmse"] == pytest.approx(math.sqrt(np.mean(e[1:] ** 2)))


# ------------------------------------------------------------------- the reproduce block
CASES = (("ours", 6e-3, "arc"), ("fig8-literal", 1e-3, "arc"), ("fig8-literal", 2e-3, "t"))


def test_block_figures_come_from_the_functions():
    rows = reproduce.table3_readings(SPIRAL, R, step=STEP, n_steps=125, cases=CASES)
    block = reproduce.format_readings(rows)
    for row in rows:
        if row.reading == "ours":
            runs = [follow_path(SPIRAL, R, step=STEP, n_steps=125, method=m,
                                spacing=row.spacing) for m in ("yardstick", "yardstick-interp")]
            rmse = [r.tip_rmse for r in runs]
            mx = [r.tip_max for r in runs]
        else:
            runs = [follow_fig8_literal(SPIRAL, R, spacing=row.spacing, interpolate=ip,
                                        discretisation=row.discretisation)
                    for ip in (False, True)]
            rmse = [r.rmse for r in runs]
            mx = [r.max for r in runs]
            assert row.interp["growth"] == runs[1].growth
        assert [row.plain["rmse"], row.interp["rmse"]] == pytest.approx(rmse, rel=1e-12)
        assert [row.plain["max"], row.interp["max"]] == pytest.approx(mx, rel=1e-12)
        for st in (row.plain, row.interp):
            assert f"{st['rmse'] * 1e3:.4f}" in block and f"{st['max'] * 1e3:.3f}" in block
            assert f"{st['growth']:.2f}" in block
        assert f"{row.reduction_pct:.1f} %" in block
    for paper in ("0.6276", "0.2971", "52 %", "< 0.8"):
        assert paper in block
    flat = " ".join(block.split())
    assert " ".join(reproduce.readings_verdict(rows).split()) in flat
    # as the research found: the literal reading is the likelier, and neither gives 52 %
    assert "most likely ran the Fig. 8 literal reading" in flat
    assert "Neither reading reproduces the 52 %" in flat


def _scaled(factor_interp, *, flat=None):
    """A follow_fig8_literal whose interpolated tip error is scaled (or made flat)."""
    real = follow_fig8_literal

    def fake(*args, interpolate=True, **kw):
        res = real(*args, interpolate=interpolate, **kw)
        if not interpolate:
            return res
        err = res.tip_error * factor_interp if flat is None else np.r_[0.0, np.full(
            len(res.tip_error) - 1, flat)]
        return dataclasses.replace(res, tip_error=err)
    return fake


def test_verdict_follows_the_numbers(monkeypatch):
    """Change the literal reading's numbers and the verdict changes with them."""
    base = reproduce.table3_readings(SPIRAL, R, cases=CASES[1:2])[0]
    # interpolated RMSE made 48 % of the plain one: the 52 % is "reproduced"
    factor = 0.48 * base.plain["rmse"] / base.interp["rmse"]
    monkeypatch.setattr(reproduce, "follow_fig8_literal", _scaled(factor))
    rows = reproduce.table3_readings(SPIRAL, R, cases=CASES)
    assert rows[1].reduction_pct == pytest.approx(52.0)
    v = reproduce.readings_verdict(rows)
    assert "The 52 % is reproduced by Fig. 8 literal at 1 mm (arc)" in v
    assert "Neither" not in v and f"{rows[1].interp['rmse'] * 1e3:.4f}" in v
    # a flat 2 mm interpolated error: no growth, max over 0.8, worse than plain -> ours
    monkeypatch.setattr(reproduce, "follow_fig8_literal", _scaled(1.0, flat=2e-3))
    rows = reproduce.table3_readings(SPIRAL, R, cases=CASES)
    v = reproduce.readings_verdict(rows)
    assert v.startswith("Verdict: the paper most likely ran the ours reading")
    assert "does not grow with time (x1.00)" in v and "max 2.000 mm (>= 0.8)" in v


# ------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kw,exc,match", [
    ({"step": 0.0}, ValueError, "step"),
    ({"step": 0.2}, ValueError, "step"),
    ({"n_steps": 0}, ValueError, "n_steps"),
    ({"n_steps": 1.5}, TypeError, "n_steps"),
    ({"n_steps": 176}, ValueError, "n_steps"),
    ({"spacing": 0.0}, ValueError, "spacing"),
    ({"spacing": 0.08}, ValueError, "spacing"),
    ({"spacing": math.nan}, ValueError, "spacing"),
    ({"discretisation": "chord"}, ValueError, "discretisation"),
    ({"interpolate": "yes"}, TypeError, "interpolate"),
])
def test_bad_inputs_are_refused(kw, exc, match):
    with pytest.raises(exc, match=match):
        follow_fig8_literal(SPIRAL, **kw)


def test_bad_paths_are_refused():
    with pytest.raises(TypeError, match="path"):
        follow_fig8_literal(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="origin"):
        follow_fig8_literal(SPIRAL.shifted((0.01, 0.0, 0.0)))
    with pytest.raises(ValueError, match="n_steps \\* step"):
        follow_fig8_literal(line_path(length=0.5))
    with pytest.raises(PathTooShortError):  # feed fits, but the chain runs off the end
        follow_fig8_literal(line_path(length=0.751), n_steps=125)
    with pytest.raises(ValueError, match="reading"):
        reproduce.table3_readings(cases=(("guess", 1e-3, "arc"),))
    with pytest.raises(ValueError, match="arc length"):
        reproduce.table3_readings(cases=(("ours", 1e-3, "t"),))
