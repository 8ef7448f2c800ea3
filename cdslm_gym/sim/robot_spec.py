"""The arm's MuJoCo spec: :func:`build_robot_spec` makes the arm with its feed-in
mechanism (carriage, guide tube, drive), without a world; names of its elements
(:func:`joint_name`, ...), the motor-cable map, water (buoyancy, drag) and the guide
tube's geometry. Frames, names and what is modelled: :mod:`cdslm_gym.sim.model`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from cdslm_gym.core import kinematics
from cdslm_gym.core.kinematics import CABLE_ANGLES
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.sim.options import (
    DEFAULT_WATER,
    GRAVITY,
    RobotPhysics,
    SolverOptions,
    WaterOptions,
)

__all__ = [
    "build_robot_spec",
    "PORT_TOLERANCE",
    "motor_limit",
    "motor_cables",
    "rack_travel",
    "buoyancy_gravcomp",
    "apply_water",
    "joint_name",
    "link_name",
    "cable_name",
    "motor_name",
    "key_site_name",
    "quat_from_axes",
    "look_at",
    "GUIDE_CLEARANCE",
    "guide_exit",
    "guide_front",
]

#: Radial clearance between the guide tube's bore and the joint discs, m.
GUIDE_CLEARANCE = 0.001
#: Wall staves of the guide tube and their thickness (m). Four flat staves make a square
#: bore whose sides are parallel to the straight discs' bounding boxes, so MuJoCo's
#: bounding-box midphase rejects every disc-stave pair of a straight arm without a
#: narrow-phase test (eight staves cost 50 us per step at feed 0).
GUIDE_STAVES = 4
GUIDE_WALL = 0.003
#: Contact bits: robot geoms collide with world geoms (obstacles, floor, guide) only.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 0
WORLD_CONTYPE, WORLD_CONAFFINITY = 0, 1
#: Visual groups: robot, guide, key-point sites, cable-hole sites (hidden by default).
ROBOT_GROUP, GUIDE_GROUP, KEY_SITE_GROUP, HOLE_SITE_GROUP = 1, 2, 3, 4
#: Friction of robot-world contacts (aluminium on hard surfaces, wet).
CONTACT_FRICTION = (0.3, 0.005, 0.0001)

_Z_TO_X = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])  # z axis -> +x
_ALUMINIUM_RGBA = (0.75, 0.77, 0.80, 1.0)
_DISC_RGBA = (0.45, 0.55, 0.70, 1.0)
_CABLE_RGBA = (0.9, 0.5, 0.1, 1.0)

def joint_name(i: int) -> str:
    """Hinge of theta_i, i = 1..2n (Table 1)."""
    return f"joint_{i}"


def link_name(k: int) -> str:
    """Body of link k, k = 1..n."""
    return f"link_{k}"


def cable_name(k: int, c: int) -> str:
    """Tendon and actuator of cable c (0..3, :data:`CABLE_ANGLES`) of section k (1..n)."""
    return f"cable_{k}_{c}"


def motor_name(i: int) -> str:
    """Tuple of motor i (1..2n), which drives joint i's cable pair."""
    return f"motor_{i}"


def key_site_name(j: int) -> str:
    """Site of key point K_j, j = 1..n+1."""
    return f"K{j}"


def motor_cables(i: int) -> tuple[int, int, int]:
    """Section k and the pair (pulled, released) of cables driven by motor i (1-based).

    Motor 2k-1 drives cables 0 and 2 (joint theta_(2k-1)), motor 2k cables 1 and 3; a
    positive motor angle pulls cable 0 resp. 1 (:func:`kinematics.pair_drive`).
    """
    k = (i + 1) // 2
    return (k, 0, 2) if i % 2 == 1 else (k, 1, 3)


def motor_limit(robot: RobotConfig) -> float:
    """Motor angle (rad) that sets a joint to its limit (Eq. 1 of ``pair_drive(joint_limit)``)."""
    return float(kinematics.cable_to_motor(kinematics.pair_drive(robot.joint_limit, robot),
                                           robot))


def rack_travel(robot: RobotConfig, physics: RobotPhysics) -> np.ndarray:
    """``(n,)`` largest rack displacement of each section's motors, m: the pair drive's
    displacement at the joint limit (Eq. 2-4, 29.0 mm for the default arm; Eq. 1: 270.8
    motor rad), and for ``"tensioned"`` the preload stretch ``pretension / k_eff`` on top,
    room for the torque balance and the load feed-forward. The cable actuators' ctrlrange
    is the straight rest length +- this."""
    stroke = float(kinematics.pair_drive(robot.joint_limit, robot))
    if physics.drive != "tensioned":
        return np.full(robot.n_sections, stroke)
    return stroke + physics.pretension / physics.section_stiffness(robot)


def buoyancy_gravcomp(material_density: float, water: WaterOptions | None) -> float:
    """Body ``gravcomp`` that models buoyancy: displaced water's weight over the body's weight.

    A flooded (permeable) body displaces the volume of its own material, so this is
    ``water.density / material_density``; 0 without water or with ``buoyancy=False``.
    """
    if water is None or not water.buoyancy:
        return 0.0
    return water.density / material_density


def apply_water(spec: mujoco.MjSpec, water: WaterOptions | None) -> None:
    """Set the medium of ``spec``'s ``option``: density, viscosity and current (``wind``).

    Drag off (or ``water=None``) sets density and viscosity to 0, which switches MuJoCo's
    fluid forces off. Buoyancy is per body (:func:`buoyancy_gravcomp`).
    """
    drag = water is not None and water.drag
    spec.option.density = water.density if drag else 0.0
    spec.option.viscosity = water.viscosity if drag else 0.0
    spec.option.wind = list(water.current) if drag else [0.0, 0.0, 0.0]


_INTEGRATOR = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


def _robot_geom(body, name, *, type_, size, pos, quat, density, rgba, fluid: bool):
    g = body.add_geom(name=name, type=type_, size=size, pos=pos, quat=quat)
    g.density = density
    g.rgba = rgba
    g.contype, g.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFFINITY
    g.friction = CONTACT_FRICTION
    g.group = ROBOT_GROUP
    if fluid:
        g.fluid_ellipsoid = 1.0
    return g


def _disc(body, name, x, robot, fluid):
    return _robot_geom(body, name, type_=mujoco.mjtGeom.mjGEOM_CYLINDER,
                       size=[robot.disc_diameter / 2, robot.disc_thickness / 2, 0.0],
                       pos=[x, 0.0, 0.0], quat=_Z_TO_X, density=robot.density,
                       rgba=_DISC_RGBA, fluid=fluid)


def _holes(body, k, side, x, robot):
    r = robot.cable_radius
    for c, phi in enumerate(CABLE_ANGLES):
        s = body.add_site(name=f"{cable_name(k, c)}_{side}",
                          pos=[x, r * math.cos(phi), r * math.sin(phi)])
        s.size = [robot.disc_thickness / 4, 0.0, 0.0]
        s.group = HOLE_SITE_GROUP
        s.rgba = _CABLE_RGBA


def _key_site(body, j, x, robot):
    s = body.add_site(name=key_site_name(j), pos=[x, 0.0, 0.0])
    s.size = [robot.link_diameter / 8, 0.0, 0.0]
    s.group = KEY_SITE_GROUP
    s.rgba = (0.1, 0.8, 0.2, 1.0)


def quat_from_axes(x_axis, y_axis) -> np.ndarray:
    """Unit quaternion ``(4,)`` (w, x, y, z) of the frame whose x and y axes are
    ``x_axis`` and ``y_axis`` (world, orthonormal ``(3,)``)."""
    x = np.asarray(x_axis, dtype=np.float64)
    y = np.asarray(y_axis, dtype=np.float64)
    mat = np.stack([x, y, np.cross(x, y)], axis=1)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, mat.ravel())
    return q


def look_at(pos, target) -> np.ndarray:
    """Camera quaternion looking from ``pos`` at ``target`` with world z up."""
    back = np.asarray(pos, float) - np.asarray(target, float)
    back /= np.linalg.norm(back)
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    return quat_from_axes(right, np.cross(back, right))


#: How far behind the guide exit (m) a joint centre may be and still count as free: the feed
#: servo settles a fraction of a millimetre short of its target, and the guide tube ends
#: more than a disc spacing behind the exit (``guide_front``), so a joint that close may bend.
#: The one rule for "in the guide tube": the simulator's ``free_sections`` and the envs'
#: command (the full modes hold the sections in the tube straight) both use it.
PORT_TOLERANCE = 1.0e-3


def guide_exit(robot: RobotConfig) -> float:
    """x (m) of the guide exit, ``-L``: a joint centre that has passed it may bend.

    The paper's tip-following starts with the tip at the entry port (the origin, the path's
    start) and turns the terminal section about K_n, one link length behind the port, from
    the first feed step on (Sect. 3); a section is "entered" once its far end has passed the
    port. So the guide tube holds the joints up to x = -L and leaves free every section
    whose joint lies beyond.
    """
    return -robot.link_length


def guide_front(robot: RobotConfig) -> float:
    """x (m) of the guide tube's front end, a little behind :func:`guide_exit`.

    The tube must not touch disc B of a joint at the exit however that joint bends (up to
    the combined bend ``arccos(cos^2(joint_limit))`` of a universal joint): it ends one wall
    behind the rearmost point at which disc B's rim reaches the bore radius, and at least
    ``h/2 + t/2`` (disc A of that joint) behind the exit.
    """
    h, t = robot.disc_spacing, robot.disc_thickness
    rim = robot.disc_diameter / 2
    bore = rim + GUIDE_CLEARANCE
    beta = np.linspace(0.0, math.acos(math.cos(robot.joint_limit) ** 2), 721)
    x_min = -(h / 2 + t / 2)
    for face in (h / 2 - t / 2, h / 2 + t / 2):
        x = face * np.cos(beta) - rim * np.sin(beta)
        rho = face * np.sin(beta) + rim * np.cos(beta)
        reach = rho >= bore
        if np.any(reach):
            x_min = min(x_min, float(x[reach].min()))
    return guide_exit(robot) + x_min - GUIDE_WALL


def _check_geometry(robot: RobotConfig) -> None:
    h, t, L = robot.disc_spacing, robot.disc_thickness, robot.link_length
    if L <= h + t:
        raise ValueError(f"link_length ({L} m) must exceed disc_spacing + disc_thickness "
                         f"({h + t} m) to leave room for the link tube between the discs")


def build_robot_spec(robot: RobotConfig | None = None, *,
                     water: WaterOptions | None = DEFAULT_WATER,
                     physics: RobotPhysics | None = None,
                     solver: SolverOptions | None = None) -> mujoco.MjSpec:
    """The arm with its feed-in mechanism, without a world (no lights, floor or obstacles).

    What is modelled (lengths from ``robot``, module docstring for frames and names):

    * carriage: the feed-in mechanism's pusher, a tube of ``link_diameter`` and length
      L/2 behind disc A of joint 1 (``base_disc``), sliding on joint ``feed`` with a
      position servo (``feed_stiffness``, ``feed_damping``, ``feed_max_force``);
    * guide tube (body ``guide``, static): ``GUIDE_STAVES`` boxes around the feed line from
      behind the carriage at feed 0 to just behind the guide exit x = -L
      (:func:`guide_exit`, :func:`guide_front`), bore ``disc_diameter / 2 +
      GUIDE_CLEARANCE``: it keeps the sections not yet entered straight (with zero joint
      commands for them, ``CDSLMSim.set_joint_targets``);
    * per section: the universal joint's cross (a sphere, ``cross_k``), the two joint discs
      of link k at h/2 and L - h/2 along it (``link_k_disc_0`` = disc B of joint k,
      ``link_k_disc_1`` = disc A of joint k+1, diameter ``disc_diameter``, thickness
      ``disc_thickness``), the link tube between them (``link_k_tube``, a cylinder of
      ``link_diameter`` whose mass is ``tube_solidity`` of the solid's: the permeable
      tube) and, on the last link, a small end effector up to the tip (``end_effector``).
      All of ``robot.density``; all discs, tubes, crosses collide with the world only;
    * hinges ``joint_i``: range +-joint_limit, ``joint_damping``, ``armature``;
    * cables and drive: see :class:`RobotPhysics` and :func:`motor_cables`.

    Water: ``gravcomp`` of every robot body from :func:`buoyancy_gravcomp`, ellipsoid fluid
    model on every robot geom when ``water.drag`` (:func:`apply_water`).

    Args:
        robot: default ``RobotConfig()``.
        water: default ``WaterOptions()``; ``None`` for a dry arm.
        physics: default ``RobotPhysics()``.
        solver: default ``SolverOptions()``.
    """
    robot = RobotConfig() if robot is None else robot
    if not isinstance(robot, RobotConfig):
        raise TypeError(f"robot must be a RobotConfig, got {type(robot).__name__}")
    physics = RobotPhysics() if physics is None else physics
    solver = SolverOptions() if solver is None else solver
    if water is not None and not isinstance(water, WaterOptions):
        raise TypeError(f"water must be a WaterOptions or None, got {type(water).__name__}")
    if not isinstance(physics, RobotPhysics):
        raise TypeError(f"physics must be a RobotPhysics, got {type(physics).__name__}")
    if not isinstance(solver, SolverOptions):
        raise TypeError(f"solver must be a SolverOptions, got {type(solver).__name__}")
    _check_geometry(robot)

    rho = robot.density
    fluid = water is not None and water.drag
    gravcomp = buoyancy_gravcomp(rho, water)
    spec = _new_spec(robot, water, solver)
    carriage = _add_carriage(spec, robot, physics, gravcomp, fluid)
    _add_guide(spec, robot)
    _add_sections(carriage, robot, physics, gravcomp, fluid)
    _add_drive(spec, robot, physics)
    return spec


def _new_spec(robot: RobotConfig, water: WaterOptions | None,
              solver: SolverOptions) -> mujoco.MjSpec:
    """An empty spec with the compiler, solver, gravity, water and visual settings."""
    n, L = robot.n_sections, robot.link_length
    spec = mujoco.MjSpec()
    spec.modelname = f"cdslm_{n}"
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = solver.timestep
    spec.option.integrator = _INTEGRATOR[solver.integrator]
    spec.option.iterations = solver.iterations
    spec.option.ls_iterations = solver.ls_iterations
    spec.option.tolerance = solver.tolerance
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    apply_water(spec, water)
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960
    spec.stat.extent = 2.0 * n * L
    spec.stat.center = [0.0, 0.0, 0.0]
    return spec


def _add_carriage(spec: mujoco.MjSpec, robot: RobotConfig, physics: RobotPhysics,
                  gravcomp: float, fluid: bool):
    """The feed-in carriage (body ``carriage`` on slide ``feed``, its tube, the base disc,
    the first holes and key site); returns its body."""
    n, L = robot.n_sections, robot.link_length
    h, t, rho = robot.disc_spacing, robot.disc_thickness, robot.density
    carriage_len = L / 2
    carriage = spec.worldbody.add_body(name="carriage", pos=[-n * L, 0.0, 0.0])
    carriage.gravcomp = gravcomp
    feed = carriage.add_joint(name="feed", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    feed.range = [0.0, n * L]
    feed.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    # the feed drive's damping as joint damping: implicit in every integrator (eulerdamp)
    feed.damping = [physics.feed_damping, 0.0, 0.0]
    _robot_geom(carriage, "carriage", type_=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[robot.link_diameter / 2, carriage_len / 2, 0.0],
                pos=[-h / 2 - t / 2 - carriage_len / 2, 0.0, 0.0], quat=_Z_TO_X,
                density=rho, rgba=_ALUMINIUM_RGBA, fluid=fluid)
    _disc(carriage, "base_disc", -h / 2, robot, fluid)
    _holes(carriage, 1, "a", -h / 2, robot)
    _key_site(carriage, 1, 0.0, robot)
    return carriage


def _add_guide(spec: mujoco.MjSpec, robot: RobotConfig) -> None:
    """The static guide tube (body ``guide``): ``GUIDE_STAVES`` boxes around the feed line
    from behind the carriage at feed 0 to :func:`guide_front`."""
    n, L = robot.n_sections, robot.link_length
    h, t = robot.disc_spacing, robot.disc_thickness
    carriage_len = L / 2
    x_back = -n * L - h / 2 - t / 2 - carriage_len - GUIDE_WALL
    x_front = guide_front(robot)
    bore = robot.disc_diameter / 2 + GUIDE_CLEARANCE
    guide = spec.worldbody.add_body(name="guide")
    half_w = (bore + GUIDE_WALL) * math.tan(math.pi / GUIDE_STAVES)
    for j in range(GUIDE_STAVES):
        phi = 2 * math.pi * j / GUIDE_STAVES
        radial = np.array([0.0, math.cos(phi), math.sin(phi)])
        # box axes: x along the feed line, y radial, z tangential
        q = quat_from_axes([1.0, 0.0, 0.0], radial)
        pos = np.array([(x_back + x_front) / 2, 0.0, 0.0]) + radial * (bore + GUIDE_WALL / 2)
        g = guide.add_geom(name=f"guide_{j}", type=mujoco.mjtGeom.mjGEOM_BOX,
                           size=[(x_front - x_back) / 2, GUIDE_WALL / 2, half_w],
                           pos=pos.tolist(), quat=q)
        g.contype, g.conaffinity = WORLD_CONTYPE, WORLD_CONAFFINITY
        g.friction = CONTACT_FRICTION
        g.group = GUIDE_GROUP
        g.rgba = (0.3, 0.3, 0.35, 0.35)


def _add_sections(carriage, robot: RobotConfig, physics: RobotPhysics, gravcomp: float,
                  fluid: bool) -> None:
    """Per section under ``carriage``: the cross with its hinge, the link with its hinge,
    discs, tube, cable holes and key site; the end effector and the tip camera."""
    n, L = robot.n_sections, robot.link_length
    h, t, rho = robot.disc_spacing, robot.disc_thickness, robot.density
    knuckle = physics.knuckle_fraction * (h - t) / 2
    tube_half = (L - h - t) / 2
    parent, parent_x = carriage, 0.0
    lim = robot.joint_limit
    for k in range(1, n + 1):
        cross = parent.add_body(name=f"cross_{k}", pos=[parent_x, 0.0, 0.0])
        cross.gravcomp = gravcomp
        link = cross.add_body(name=link_name(k))
        link.gravcomp = gravcomp
        for body, i, axis in ((cross, 2 * k - 1, [0, 0, 1]), (link, 2 * k, [0, -1, 0])):
            j = body.add_joint(name=joint_name(i), type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis)
            j.range = [-lim, lim]
            j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            j.damping = [physics.joint_damping, 0.0, 0.0]
            j.armature = physics.armature
        _robot_geom(cross, f"cross_{k}", type_=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[knuckle, 0.0, 0.0], pos=[0.0, 0.0, 0.0], quat=[1, 0, 0, 0],
                    density=rho, rgba=_ALUMINIUM_RGBA, fluid=fluid)
        _disc(link, f"{link_name(k)}_disc_0", h / 2, robot, fluid)
        _robot_geom(link, f"{link_name(k)}_tube", type_=mujoco.mjtGeom.mjGEOM_CYLINDER,
                    size=[robot.link_diameter / 2, tube_half, 0.0], pos=[L / 2, 0.0, 0.0],
                    quat=_Z_TO_X, density=rho * physics.tube_solidity, rgba=_ALUMINIUM_RGBA,
                    fluid=fluid)
        _disc(link, f"{link_name(k)}_disc_1", L - h / 2, robot, fluid)
        _holes(link, k, "b", h / 2, robot)
        if k < n:
            _holes(link, k + 1, "a", L - h / 2, robot)
        _key_site(link, k + 1, L, robot)
        parent, parent_x = link, L
    ee_len = h / 2 - t / 2
    _robot_geom(parent, "end_effector", type_=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[robot.link_diameter / 4, ee_len / 2, 0.0],
                pos=[L - ee_len / 2, 0.0, 0.0], quat=_Z_TO_X, density=rho,
                rgba=_ALUMINIUM_RGBA, fluid=fluid)
    # tip camera: at the tip, looking forward along the last link
    cam = parent.add_camera(name="tip", pos=[L, 0.0, 0.0],
                            quat=quat_from_axes([0, -1, 0], [0, 0, 1]))
    cam.fovy = 80.0


def _add_drive(spec: mujoco.MjSpec, robot: RobotConfig, physics: RobotPhysics) -> None:
    """The cables (tendons through their holes), the feed actuator, the cable actuators
    (pull-only position servos on rest length), the motor tuples (Eq. 1), the numeric
    ``cable_rest_straight``, the text ``drive`` and the tip sensors."""
    n, h = robot.n_sections, robot.disc_spacing
    L = robot.link_length
    tensioned = physics.drive == "tensioned"
    rest0 = h - physics.pretension_offset
    per_rad = float(kinematics.motor_to_cable(1.0, robot))  # Eq. 1: m of rack per motor rad
    stroke = float(kinematics.pair_drive(robot.joint_limit, robot))  # largest displacement
    if tensioned:  # per section: the spring in series with a cable of the section's length
        stiffness = physics.section_stiffness(robot)
        rests = physics.section_rest_straight(robot)
        travel = rack_travel(robot, physics)
    for k in range(1, n + 1):
        for c in range(4):
            name = cable_name(k, c)
            ten = spec.add_tendon(name=name)
            ten.wrap_site(f"{name}_a")
            ten.wrap_site(f"{name}_b")
            ten.width = robot.disc_thickness / 8
            ten.rgba = _CABLE_RGBA
    feed_act = spec.add_actuator(name="feed", target="feed",
                                 trntype=mujoco.mjtTrn.mjTRN_JOINT)
    feed_act.set_to_position(kp=physics.feed_stiffness)
    feed_act.ctrlrange = [0.0, n * L]
    feed_act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    feed_act.forcerange = [-physics.feed_max_force, physics.feed_max_force]
    feed_act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    for k in range(1, n + 1):
        for c in range(4):
            name = cable_name(k, c)
            act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_TENDON)
            # ctrl = rest length: force = kp (rest - length) - kv d(length)/dt; a negative
            # force pulls (shortens) the tendon, so the force range [-max_tension, 0] makes
            # the cable pull-only
            if tensioned:
                act.set_to_position(kp=float(stiffness[k - 1]), kv=physics.cable_damping)
                r0, reach = float(rests[k - 1]), float(travel[k - 1])
                act.ctrlrange = [r0 - reach, r0 + reach]
            else:
                act.set_to_position(kp=physics.cable_stiffness, kv=physics.cable_damping)
                act.ctrlrange = [rest0 - stroke, rest0 + stroke]
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-physics.max_tension, 0.0]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    for i in range(1, robot.n_joints + 1):
        k, pulled, released = motor_cables(i)
        tup = spec.add_tuple(name=motor_name(i))
        tup.objtype = [mujoco.mjtObj.mjOBJ_ACTUATOR] * 2
        tup.objname = [cable_name(k, pulled), cable_name(k, released)]
        tup.objprm = [-per_rad, per_rad]  # rest-length change per motor radian, m/rad
    spec.add_numeric(name="cable_rest_straight",
                     data=[float(x) for x in rests] if tensioned else [rest0])
    spec.add_text(name="drive", data=physics.drive)

    tip = key_site_name(n + 1)
    spec.add_sensor(name="tip_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=tip)
    spec.add_sensor(name="tip_quat", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=tip)
