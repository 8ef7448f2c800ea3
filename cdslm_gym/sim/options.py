"""Physical and numerical options of the MuJoCo model that
:class:`~cdslm_gym.core.robot.RobotConfig` does not hold: the medium (:class:`WaterOptions`),
the arm's physics beyond its geometry (:class:`RobotPhysics`)
and the integration (:class:`SolverOptions`).

All in SI units. Every field is validated on construction; a bad value raises ``ValueError``
or ``TypeError`` naming the field, the value and the allowed range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cdslm_gym.core.validation import as_float_array, check_int, check_real

__all__ = [
    "DRIVES",
    "PAPER_CONTROL_PERIOD",
    "WaterOptions",
    "DEFAULT_WATER",
    "RobotPhysics",
    "SolverOptions",
    "GRAVITY",
    "WATER_DENSITY",
    "WATER_VISCOSITY",
]

#: Standard gravity, m/s^2 (the model's gravity points along -z).
GRAVITY = 9.81
#: Density of fresh water at about 20 degC, kg/m^3.
WATER_DENSITY = 1000.0
#: Dynamic viscosity of water at about 20 degC, Pa s.
WATER_VISCOSITY = 1.0e-3


def _check_bool(name: str, value) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be a bool, got {value!r} ({type(value).__name__})")
    return bool(value)


@dataclass(frozen=True)
class WaterOptions:
    """The water the arm works in (Sect. 2.1: an underwater manipulator).

    MuJoCo has fluid drag (the ellipsoid model, ``fluidshape="ellipsoid"`` on every robot
    geom, with ``option density/viscosity``) and a uniform flow of the medium
    (``option wind``), but no buoyancy; buoyancy is modelled as body gravity compensation
    (``body gravcomp``) equal to the weight of the displaced water over the body's weight.
    The links are permeable (Sect. 2.1): water floods them, so a body displaces exactly the
    volume of its metal and ``gravcomp = density / material density`` for every robot body,
    applied at its centre of mass, which is then also its centre of buoyancy.

    Pass ``water=None`` to the builders for a dry arm (no buoyancy, no drag: the
    comparison "in air", where air's buoyancy and drag are below 0.2 % of the water's).

    Attributes:
        density: water density, kg/m^3, default 1000. Range (0, 2e4].
        viscosity: dynamic viscosity, Pa s, default 1e-3. Range [0, 10].
        buoyancy: apply buoyancy (gravcomp). Default True.
        drag: apply MuJoCo's ellipsoid fluid forces (drag, lift, viscous resistance).
            Default True.
        current: uniform water velocity in the world frame, m/s, shape (3,); it acts
            through the drag only, so a non-zero current needs ``drag=True``.
            Default (0, 0, 0). Each component within +-20 m/s.
    """

    density: float = WATER_DENSITY
    viscosity: float = WATER_VISCOSITY
    buoyancy: bool = True
    drag: bool = True
    current: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "density", check_real("WaterOptions.density", self.density, low=0.0,
                                         high=2.0e4, low_open=True))
        set_(self, "viscosity", check_real("WaterOptions.viscosity", self.viscosity,
                                           low=0.0, high=10.0))
        set_(self, "buoyancy", _check_bool("WaterOptions.buoyancy", self.buoyancy))
        set_(self, "drag", _check_bool("WaterOptions.drag", self.drag))
        cur = as_float_array("WaterOptions.current", self.current, last_dim=3, min_ndim=1)
        if cur.shape != (3,):
            raise ValueError(f"WaterOptions.current must have shape (3,), got {cur.shape}")
        if np.any(np.abs(cur) > 20.0):
            raise ValueError(f"WaterOptions.current components must lie within +-20 m/s, "
                             f"got {cur.tolist()}")
        if not self.drag and np.any(cur != 0.0):
            raise ValueError(f"WaterOptions.current = {cur.tolist()} m/s acts only through "
                             "the drag; set drag=True or current=(0, 0, 0)")
        set_(self, "current", tuple(float(c) for c in cur))


#: The default medium of every builder: fresh water with buoyancy and drag, no current.
DEFAULT_WATER = WaterOptions()

#: Cable drives: "pair", the paper's gear-rack unit (one motor per antagonistic pair, Eq. 1
#: and Eq. 5); "ideal", every cable set to its exact length (no Eq. 5 approximation);
#: "tensioned", the pair unit with a preloaded tension spring in series with every cable.
DRIVES = ("pair", "ideal", "tensioned")
#: The paper's control period, s (Sect. 4: one command every 0.16 s); at the default 4 ms
#: time step, ``control_substeps = 40`` (:func:`cdslm_gym.sim.substeps_for`).
PAPER_CONTROL_PERIOD = 0.16
#: The default cable tension of the straight, unloaded arm by drive, N.
_DEFAULT_PRETENSION = {"pair": 50.0, "ideal": 50.0, "tensioned": 300.0}


@dataclass(frozen=True)
class RobotPhysics:
    """What the physics model adds to the arm's geometry (:class:`RobotConfig`).

    Cables (Sect. 2.1, 2.3): every cable runs in a sheath from its rack to its joint, so its
    length across the joint depends only on that joint (cable-sheath transmission). A
    cable is a pull-only axial spring between the rack, an ideal position servo, and the
    disc; MuJoCo's position actuator on the cable's tendon with the rest length as control:

        tension = clip(cable_stiffness * (length - rest) + cable_damping * d(length)/dt,
                       0, max_tension).

    Drive (``drive``):

    * ``"pair"`` (default), the paper's gear-rack unit (Fig. 2): one motor per antagonistic
      pair, ``rest = h - pretension / cable_stiffness -+ Delta l`` with ``Delta l`` from the
      motor angle by Eq. 1, equal and opposite for the two cables (Eq. 5). Eq. 5 holds only
      approximately: the outer cable of a bent joint is left slack by about
      :func:`kinematics.pair_slack`, and with both angles of a universal joint non-zero the
      cable lengths differ from Eq. 2-4; a joint therefore has backlash where its load
      pushes it towards the slack cable (up to tens of mrad, see the tests);
    * ``"ideal"``: every cable's rest length is its exact hole-to-hole length at the
      commanded joint angles (:func:`kinematics.cable_lengths`) minus the pretension
      stretch, as four independent drives per section would set it: antagonistic, stiff,
      no slack;
    * ``"tensioned"``: the pair unit of ``"pair"`` with a tension spring (``spring_stiffness``,
      preload ``pretension``) in series with every cable, so that both cables of a pair
      stay taut and a joint keeps a stiffness (closed forms in
      :mod:`cdslm_gym.sim.tensioned`). Each cable of section k (1..n) runs from its rack
      through a sheath of ``sheath_length`` and the k - 1 links before it:
      ``l_k = sheath_length + (k - 1) L + h / 2``, its own stiffness
      ``k_cable = cable_modulus * pi * cable_diameter^2 / 4 / l_k``, the series stiffness
      ``k_eff = 1 / (1 / spring_stiffness + 1 / k_cable)`` (the actuator's kp; 56.8 to
      49.2 kN/m from section 1 to 7 at the defaults) and the rest length of the straight
      arm ``h - pretension / k_eff``. The joint command goes through a torque balance
      (rack displacements such that the tensions hold the joints' static load, with the
      load feed-forward ``feedforward``), and the motors' limits (rack travel from Eq. 1,
      ``motor_speed``, ``motor_torque``) are counted where a command meets them
      (``CDSLMSim.drive_limits``). ``cable_stiffness`` is not used.

    Attributes:
        cable_stiffness: axial stiffness of one cable between rack and disc, N/m. Default
            2e6 (a 2 mm steel rope of about 0.2 m; the stiffer the cable, the smaller the
            sag under load and the larger ``armature`` must be for the time step).
        cable_damping: axial damping of one cable (sheath friction, linearised), N s/m.
            Default 500.
        pretension: tension of each cable of the straight, unloaded arm, N (with
            ``"tensioned"`` the spring's preload T0). Default None: 50 for ``"pair"`` and
            ``"ideal"``, 300 for ``"tensioned"``. Range [0, max_tension).
        max_tension: tension limit of a cable (the force range of its actuator), N.
            Default 1000.
        tube_solidity: fraction of the link tube's envelope (a cylinder of
            ``link_diameter`` between the two discs) that is metal: the links are
            permeable tubes (Sect. 2.1). It scales the tube's mass; the drag acts on the
            whole envelope. Default 0.2 (a 40 mm tube with a 2 mm wall, 0.19, plus
            fittings). Range (0, 1].
        joint_damping: viscous damping of every universal-joint hinge (bearing and sheath
            friction), N m s/rad. Default 1.
        armature: inertia added to every hinge, kg m^2. It keeps the stiff cable-joint
            oscillation of the light distal links resolved by the time step (about
            40 Hz at the defaults); it slows transients and leaves the steady state
            unchanged. Default 0.04.
        feed_stiffness: stiffness of the feed-in drive's position servo, N/m. Default 2e4.
        feed_damping: its damping (on the feed joint, so implicit in every integrator),
            N s/m. Default 500.
        feed_max_force: its force limit, N. Default 500.
        knuckle_fraction: diameter of the universal joint's cross (a sphere between the
            discs) as a fraction of the gap ``h - disc_thickness`` between the discs.
            Default 0.8. Range (0, 1].
        drive: ``"pair"``, ``"ideal"`` or ``"tensioned"``, see above.
        spring_stiffness: ``"tensioned"``: stiffness of the tension spring in series with
            each cable, N/m. Default 6e4. Range (0, 1e8].
        cable_diameter: ``"tensioned"``: the cable's diameter, m. Default 2e-3. Range
            (0, 0.02].
        cable_modulus: ``"tensioned"``: the cable's effective Young's modulus (metal
            area), Pa. Default 1.06e11 (a 7x19 steel rope). Range (0, 1e12].
        sheath_length: ``"tensioned"``: sheath length from the rack to the base, m.
            Default 0.3. Range [0, 100].
        motor_speed: ``"tensioned"``: the motors' top speed, rad/s; a command that would
            move a rack faster than ``motor_speed * D / (2 I)`` (Eq. 1) in one control
            period is rate-limited to it (and counted). Default None (no limit; 5000 rpm
            = 523.6 rad/s gives 0.056 m/s at the rack). Range (0, 1e5].
        motor_torque: ``"tensioned"``: the motors' torque limit, N m; commands whose
            balanced tensions need more, ``|T_pulled - T_released| D / (2 I) >
            motor_torque``, are counted. Default None (no limit). Range (0, 1e3].
        feedforward: ``"tensioned"``: add the static load (weight minus buoyancy at the
            commanded configuration, every section, ``mj_rne``) to the torque balance.
            Default True; False for ablations.
    """

    cable_stiffness: float = 2.0e6
    cable_damping: float = 500.0
    pretension: float | None = None
    max_tension: float = 1000.0
    tube_solidity: float = 0.2
    joint_damping: float = 1.0
    armature: float = 0.04
    feed_stiffness: float = 2.0e4
    feed_damping: float = 500.0
    feed_max_force: float = 500.0
    knuckle_fraction: float = 0.8
    drive: str = "pair"
    spring_stiffness: float = 6.0e4
    cable_diameter: float = 2.0e-3
    cable_modulus: float = 1.06e11
    sheath_length: float = 0.3
    motor_speed: float | None = None
    motor_torque: float | None = None
    feedforward: bool = True

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.drive not in DRIVES:
            raise ValueError(f"RobotPhysics.drive must be one of {DRIVES}, got {self.drive!r}")
        if self.pretension is None:
            set_(self, "pretension", _DEFAULT_PRETENSION[self.drive])

        def real(name, **kw):
            set_(self, name, check_real(f"RobotPhysics.{name}", getattr(self, name), **kw))

        real("cable_stiffness", low=0.0, high=1e9, low_open=True)
        real("cable_damping", low=0.0, high=1e7)
        real("max_tension", low=0.0, high=1e6, low_open=True)
        real("pretension", low=0.0, high=self.max_tension, high_open=True)
        real("tube_solidity", low=0.0, high=1.0, low_open=True)
        real("joint_damping", low=0.0, high=1e4)
        real("armature", low=0.0, high=1e3)
        real("feed_stiffness", low=0.0, high=1e9, low_open=True)
        real("feed_damping", low=0.0, high=1e7)
        real("feed_max_force", low=0.0, high=1e7, low_open=True)
        real("knuckle_fraction", low=0.0, high=1.0, low_open=True)
        real("spring_stiffness", low=0.0, high=1e8, low_open=True)
        real("cable_diameter", low=0.0, high=0.02, low_open=True)
        real("cable_modulus", low=0.0, high=1e12, low_open=True)
        real("sheath_length", low=0.0, high=100.0)
        for name, high in (("motor_speed", 1e5), ("motor_torque", 1e3)):
            if getattr(self, name) is not None:
                real(name, low=0.0, high=high, low_open=True)
        set_(self, "feedforward", _check_bool("RobotPhysics.feedforward", self.feedforward))

    @property
    def pretension_offset(self) -> float:
        """How much shorter than ``h`` a cable's rest length is on the straight arm, m
        (``"pair"`` and ``"ideal"``; per section for ``"tensioned"``:
        :meth:`section_rest_straight`)."""
        return self.pretension / self.cable_stiffness

    def section_stiffness(self, robot) -> np.ndarray:
        """``(n,)`` axial stiffness of the cables of sections 1..n (the actuators' kp), N/m:
        ``cable_stiffness`` for ``"pair"`` and ``"ideal"``; for ``"tensioned"`` the spring
        in series with the cable, ``1 / (1 / spring_stiffness + 1 / k_cable)``,
        ``k_cable = cable_modulus * pi * cable_diameter^2 / 4 / l_k``,
        ``l_k = sheath_length + (k - 1) L + h / 2``."""
        n = robot.n_sections
        if self.drive != "tensioned":
            return np.full(n, self.cable_stiffness)
        length = (self.sheath_length + robot.link_length * np.arange(n)
                  + 0.5 * robot.disc_spacing)
        k_cable = self.cable_modulus * np.pi * self.cable_diameter ** 2 / 4.0 / length
        return 1.0 / (1.0 / self.spring_stiffness + 1.0 / k_cable)

    def section_rest_straight(self, robot) -> np.ndarray:
        """``(n,)`` rest length of every cable of sections 1..n on the straight, unloaded
        arm, ``h - pretension / k``, m (k: :meth:`section_stiffness`)."""
        if self.drive != "tensioned":
            return np.full(robot.n_sections, robot.disc_spacing - self.pretension_offset)
        return robot.disc_spacing - self.pretension / self.section_stiffness(robot)


_INTEGRATORS = {"euler", "implicit", "implicitfast", "rk4"}


@dataclass(frozen=True)
class SolverOptions:
    """Time step and solver of the MuJoCo model.

    Attributes:
        timestep: MuJoCo time step, s. Default 0.004. Range (0, 0.05]. The stiff cables
            of ``"pair"`` and ``"ideal"`` need it; the softer ``"tensioned"`` drive (at
            its defaults) also runs stably at 0.008 s (the spiral's tip error unchanged,
            no warning under random commands; 0.016 s diverged), half the steps.
        n_substeps: MuJoCo steps per control period (the period of one ``CDSLMSim.step``
            and of one environment step). Default 5, so the control period is 0.02 s
            (``CDSLMSim(control_substeps=...)`` overrides it; the paper's 0.16 s,
            :data:`PAPER_CONTROL_PERIOD`, is 40 at 0.004 s).
        integrator: one of "euler", "implicit", "implicitfast", "rk4". Default "euler"
            (semi-implicit, joint damping implicit): as stable here as "implicitfast" and
            five times cheaper in water, where implicitfast differentiates the ellipsoid
            fluid forces of every geom (140 of 170 us per step measured).
        iterations: maximum constraint-solver iterations. Default 20.
        ls_iterations: maximum line-search iterations. Default 10.
        tolerance: solver tolerance. Default 1e-8.
    """

    timestep: float = 0.004
    n_substeps: int = 5
    integrator: str = "euler"
    iterations: int = 20
    ls_iterations: int = 10
    tolerance: float = 1e-8

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "timestep", check_real("SolverOptions.timestep", self.timestep, low=0.0,
                                          high=0.05, low_open=True))
        set_(self, "n_substeps", check_int("SolverOptions.n_substeps", self.n_substeps,
                                           low=1, high=10000))
        if self.integrator not in _INTEGRATORS:
            raise ValueError(f"SolverOptions.integrator must be one of {sorted(_INTEGRATORS)}, "
                             f"got {self.integrator!r}")
        set_(self, "iterations", check_int("SolverOptions.iterations", self.iterations,
                                           low=1, high=10000))
        set_(self, "ls_iterations", check_int("SolverOptions.ls_iterations",
                                              self.ls_iterations, low=1, high=10000))
        set_(self, "tolerance", check_real("SolverOptions.tolerance", self.tolerance,
                                           low=0.0, high=1.0))

    @property
    def control_period(self) -> float:
        """Duration of one control period, ``timestep * n_substeps`` (s)."""
        return self.timestep * self.n_substeps

