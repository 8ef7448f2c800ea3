"""The manipulator's description: :class:`RobotConfig`.

Defaults are the paper's (Xue & Fan 2022): seven 2-DOF sections of 150 mm
(Table 1, D-H ``a``), joint range +-60 deg (Eq. 4), drive gear pitch diameter
D = 18 mm and reduction I = 84 (Eq. 1), 6061-T6 aluminium links (Sect. 2.1).

The paper gives no value for the cable radius ``r`` or the disc spacing ``h``
of Fig. 5, nor for the link and disc diameters. The defaults chosen here are
those of a 60 mm-disc arm of this size class: r = 25 mm, h = 30 mm, a 40 mm
link tube and 6 mm discs. They only enter the cable-joint mapping (Eq. 2-5)
and the physics model, never the D-H kinematics or the tip-following.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from cdslm_gym.core.validation import check_int, check_real

__all__ = ["RobotConfig", "ALUMINIUM_6061_T6_DENSITY", "as_robot"]

#: Density of 6061-T6 aluminium alloy, kg/m^3.
ALUMINIUM_6061_T6_DENSITY = 2700.0


@dataclass(frozen=True)
class RobotConfig:
    """Geometry, drive and material of the cable-driven snake-like manipulator.

    All lengths in metres, angles in radians, densities in kg/m^3.

    Attributes:
        n_sections: number of 2-DOF sections n (the arm has 2n joints and key
            points K1..K(n+1)). Paper: 7. Range 1..64.
        link_length: section length L, the D-H ``a`` of Table 1. Paper: 0.150 m.
        joint_limit: symmetric limit of every joint angle, rad. Paper: 60 deg
            (Eq. 4). Range (0, pi/2).
        gear_diameter: pitch circle diameter D of the drive gear (Eq. 1). Paper: 0.018 m.
        reduction: reduction ratio I of the reducer (Eq. 1). Paper: 84.
        cable_radius: distance r of a cable from the joint centre line (Fig. 5).
            Not in the paper; default 0.025 m. Must be below disc_diameter / 2.
        disc_spacing: distance h between the two joint discs of a joint when it
            is straight (Fig. 5), the joint centre midway. Not in the paper;
            default 0.030 m. Must be below link_length.
        link_diameter: outer diameter of the link tube. Default 0.040 m.
        disc_diameter: diameter of a joint disc. Default 0.060 m.
        disc_thickness: thickness of a joint disc. Default 0.006 m.
        material: name of the structural material. Paper: 6061-T6.
        density: density of that material. Default 2700 kg/m^3 (6061-T6).
    """

    n_sections: int = 7
    link_length: float = 0.150
    joint_limit: float = math.radians(60.0)
    gear_diameter: float = 0.018
    reduction: float = 84.0
    cable_radius: float = 0.025
    disc_spacing: float = 0.030
    link_diameter: float = 0.040
    disc_diameter: float = 0.060
    disc_thickness: float = 0.006
    material: str = "6061-T6"
    density: float = ALUMINIUM_6061_T6_DENSITY

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "n_sections", check_int("n_sections", self.n_sections, low=1, high=64))
        set_(self, "link_length",
             check_real("link_length", self.link_length, low=0.0, high=10.0, low_open=True))
        set_(self, "joint_limit", check_real("joint_limit", self.joint_limit, low=0.0,
                                             high=math.pi / 2, low_open=True, high_open=True))
        set_(self, "gear_diameter",
             check_real("gear_diameter", self.gear_diameter, low=0.0, high=1.0, low_open=True))
        set_(self, "reduction",
             check_real("reduction", self.reduction, low=0.0, high=1e4, low_open=True))
        set_(self, "disc_diameter", check_real("disc_diameter", self.disc_diameter, low=0.0,
                                               high=self.link_length, low_open=True))
        set_(self, "cable_radius", check_real("cable_radius", self.cable_radius, low=0.0,
                                              high=self.disc_diameter / 2, low_open=True,
                                              high_open=True))
        set_(self, "disc_spacing", check_real("disc_spacing", self.disc_spacing, low=0.0,
                                              high=self.link_length, low_open=True,
                                              high_open=True))
        set_(self, "link_diameter", check_real("link_diameter", self.link_diameter, low=0.0,
                                               high=self.disc_diameter, low_open=True))
        set_(self, "disc_thickness", check_real("disc_thickness", self.disc_thickness, low=0.0,
                                                high=self.disc_spacing, low_open=True,
                                                high_open=True))
        if not isinstance(self.material, str) or not self.material:
            raise TypeError(f"material must be a non-empty string, got {self.material!r}")
        set_(self, "density", check_real("density", self.density, low=0.0, high=30000.0,
                                         low_open=True))

    @property
    def n_joints(self) -> int:
        """Number of joint variables, 2n (theta_1..theta_2n of Table 1)."""
        return 2 * self.n_sections

    @property
    def total_length(self) -> float:
        """Length of the arm from K1 to the tip, n * L (m)."""
        return self.n_sections * self.link_length

    def dh_table(self) -> list[tuple[float, float, float]]:
        """Table 1 as rows ``(alpha, a, d)`` for theta_1..theta_2n (rad, m, m)."""
        rows = []
        for _ in range(self.n_sections):
            rows.append((math.pi / 2, 0.0, 0.0))
            rows.append((-math.pi / 2, self.link_length, 0.0))
        return rows

    def to_dict(self) -> dict:
        """The fields as a plain dict (for YAML and JSON)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def as_robot(robot: RobotConfig | None) -> RobotConfig:
    """``robot``, or the paper's ``RobotConfig()`` for None; ``TypeError`` for anything else."""
    if robot is None:
        return RobotConfig()
    if not isinstance(robot, RobotConfig):
        raise TypeError(f"robot must be a RobotConfig, got {type(robot).__name__}")
    return robot
