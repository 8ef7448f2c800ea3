import math

import pytest

from cdslm_gym.core.robot import RobotConfig


def test_defaults_are_the_papers():
    r = RobotConfig()
    assert r.n_sections == 7 and r.n_joints == 14
    assert r.link_length == 0.150
    assert math.isclose(math.degrees(r.joint_limit), 60.0)
    assert r.gear_diameter == 0.018 and r.reduction == 84
    assert r.material == "6061-T6" and r.density == 2700.0
    assert r.total_length == pytest.approx(1.05)


def test_dh_table_matches_table_1():
    rows = RobotConfig().dh_table()
    assert len(rows) == 14
    for i, (alpha, a, d) in enumerate(rows):
        assert d == 0.0
        if i % 2 == 0:
            assert alpha == pytest.approx(math.pi / 2) and a == 0.0
        else:
            assert alpha == pytest.approx(-math.pi / 2) and a == 0.150


@pytest.mark.parametrize("field,value,match", [
    ("n_sections", 0, "n_sections must be >= 1, got 0"),
    ("n_sections", 2.5, "n_sections must be an integer"),
    ("link_length", -0.1, "link_length must be > 0.0, got -0.1"),
    ("link_length", float("nan"), "link_length must be finite"),
    ("joint_limit", 2.0, "joint_limit must be <"),
    ("reduction", 0.0, "reduction must be > 0.0"),
    ("cable_radius", 0.05, "cable_radius must be < 0.03"),
    ("disc_spacing", 0.2, "disc_spacing must be < 0.15"),
    ("density", float("inf"), "density must be finite"),
    ("material", "", "material must be a non-empty string"),
])
def test_bad_fields_name_field_value_and_range(field, value, match):
    with pytest.raises((ValueError, TypeError), match=match):
        RobotConfig(**{field: value})


def test_frozen():
    with pytest.raises(AttributeError):
        RobotConfig().n_sections = 3
