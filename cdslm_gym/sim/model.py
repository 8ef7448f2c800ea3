"""The MuJoCo model of the CDSLM, generated from :class:`RobotConfig` and a :class:`Scene`.

Robot and world are built apart, as in MuJoCo Menagerie: :func:`build_robot_spec` makes the
arm with its feed-in mechanism (carriage, guide tube, drive), :func:`add_scene` adds the
world (lights, cameras, floor, obstacles), :func:`build_spec` does both, and
:func:`build_model` compiles the result and checks the scene against the start
configuration. :func:`build_mjcf` returns the MJCF text, to open in MuJoCo's viewer
(``python -m mujoco.viewer --mjcf=file.xml``).

Frames and names (DESIGN.md, kinematics.py):

* world axes = D-H base axes, feed along +x, the entry port at the origin, gravity -z;
* body ``carriage`` slides on joint ``feed`` (qpos = feed position f, range [0, n L]); its
  origin is key point K1 at world ``(f - n L, 0, 0)``;
* section k (1..n): body ``cross_k`` at K_k (at (L, 0, 0) in ``link_(k-1)``, at the origin
  of ``carriage`` for k = 1) with hinge ``joint_(2k-1)`` about (0, 0, 1), and its child
  body ``link_k`` at the same point with hinge ``joint_(2k)`` about (0, -1, 0), so that the
  link frame is ``Q_k = Rz(theta_(2k-1)) R_(-y)(theta_(2k))`` of the previous one
  (:func:`cdslm_gym.core.kinematics.section_rotation`); the link's x axis runs along it and
  site ``K(k+1)`` sits at (L, 0, 0) in it;
* qpos = (feed, theta_1, ..., theta_2n), Table 1's order;
* cables: tendon ``cable_k_c`` (c = 0..3 on +y, +z, -y, -z, :data:`CABLE_ANGLES`) through
  site ``cable_k_c_a`` (disc A, at -h/2 from K_k on the previous link) and site
  ``cable_k_c_b`` (disc B, at +h/2 on link k);
* drive: actuator ``cable_k_c`` is a pull-only position servo on tendon ``cable_k_c``
  whose control is the cable's rest length (m); tuple ``motor_i`` (i = 1..2n) lists the two
  actuators of motor i (pulled, released) with their rest-length change per motor radian
  (m/rad, Eq. 1), numeric ``cable_rest_straight`` the rest length at motor angle 0, text
  ``drive`` the drive ("pair" or "ideal", :mod:`cdslm_gym.sim.drive`); actuator ``feed``
  is the feed drive (control: feed position, m);
* guide tube ``guide`` (static) around the feed line up to the guide exit x = -L;
* keyframe ``home``: feed 0, straight arm, every cable at its straight rest length.

Units: SI, angles in radians (``compiler angle="radian"``).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from cdslm_gym.core import kinematics
from cdslm_gym.core.kinematics import CABLE_ANGLES
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.sim.distance import DistanceQuery
from cdslm_gym.sim.options import (
    DEFAULT_WATER,
    GRAVITY,
    RobotPhysics,
    SolverOptions,
    WaterOptions,
)
from cdslm_gym.sim.scene import GeomShape, Scene

__all__ = [
    "build_robot_spec",
    "add_scene",
    "build_spec",
    "build_model",
    "build_mjcf",
    "ModelIndex",
    "motor_limit",
    "motor_cables",
    "buoyancy_gravcomp",
    "apply_water",
    "joint_name",
    "link_name",
    "cable_name",
    "motor_name",
    "key_site_name",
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


def _quat_from_axes(x_axis, y_axis) -> np.ndarray:
    x = np.asarray(x_axis, dtype=np.float64)
    y = np.asarray(y_axis, dtype=np.float64)
    mat = np.stack([x, y, np.cross(x, y)], axis=1)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, mat.ravel())
    return q


def _look_at(pos, target) -> np.ndarray:
    """Camera quaternion looking from ``pos`` at ``target`` with world z up."""
    back = np.asarray(pos, float) - np.asarray(target, float)
    back /= np.linalg.norm(back)
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    return _quat_from_axes(right, np.cross(back, right))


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

    n, L = robot.n_sections, robot.link_length
    h, t = robot.disc_spacing, robot.disc_thickness
    rho = robot.density
    fluid = water is not None and water.drag
    gravcomp = buoyancy_gravcomp(rho, water)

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

    # --- carriage (feed-in) -------------------------------------------------------------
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

    # --- guide tube ---------------------------------------------------------------------
    x_back = -n * L - h / 2 - t / 2 - carriage_len - GUIDE_WALL
    x_front = guide_front(robot)
    bore = robot.disc_diameter / 2 + GUIDE_CLEARANCE
    guide = spec.worldbody.add_body(name="guide")
    half_w = (bore + GUIDE_WALL) * math.tan(math.pi / GUIDE_STAVES)
    for j in range(GUIDE_STAVES):
        phi = 2 * math.pi * j / GUIDE_STAVES
        radial = np.array([0.0, math.cos(phi), math.sin(phi)])
        # box axes: x along the feed line, y radial, z tangential
        q = _quat_from_axes([1.0, 0.0, 0.0], radial)
        pos = np.array([(x_back + x_front) / 2, 0.0, 0.0]) + radial * (bore + GUIDE_WALL / 2)
        g = guide.add_geom(name=f"guide_{j}", type=mujoco.mjtGeom.mjGEOM_BOX,
                           size=[(x_front - x_back) / 2, GUIDE_WALL / 2, half_w],
                           pos=pos.tolist(), quat=q)
        g.contype, g.conaffinity = WORLD_CONTYPE, WORLD_CONAFFINITY
        g.friction = CONTACT_FRICTION
        g.group = GUIDE_GROUP
        g.rgba = (0.3, 0.3, 0.35, 0.35)

    # --- sections -----------------------------------------------------------------------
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
                            quat=_quat_from_axes([0, -1, 0], [0, 0, 1]))
    cam.fovy = 80.0

    # --- cables, drive, feed actuator ---------------------------------------------------
    rest0 = h - physics.pretension_offset
    per_rad = float(kinematics.motor_to_cable(1.0, robot))  # Eq. 1: m of rack per motor rad
    stroke = float(kinematics.pair_drive(robot.joint_limit, robot))  # largest displacement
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
    spec.add_numeric(name="cable_rest_straight", data=[rest0])
    spec.add_text(name="drive", data=physics.drive)

    tip = key_site_name(n + 1)
    spec.add_sensor(name="tip_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=tip)
    spec.add_sensor(name="tip_quat", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=tip)
    return spec


def _add_obstacle_geom(body, name: str, shape: GeomShape, rgba) -> None:
    g = body.add_geom(name=name, type=shape.type, size=shape.size.tolist(),
                      pos=shape.pos.tolist(), quat=shape.quat.tolist())
    g.contype, g.conaffinity = WORLD_CONTYPE, WORLD_CONAFFINITY
    g.friction = CONTACT_FRICTION
    g.rgba = rgba
    g.group = 0


def add_scene(spec: mujoco.MjSpec, scene: Scene | None, robot: RobotConfig | None = None) -> None:
    """Add the world to a robot spec: lights, cameras ``side``, ``top``, ``overview``, the
    floor (``floor``) and the obstacles (a static body per obstacle, named by it).

    Camera placement scales with the arm's length n L (``robot``, default ``RobotConfig()``).
    """
    scene = Scene() if scene is None else scene
    robot = RobotConfig() if robot is None else robot
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a Scene, got {type(scene).__name__}")
    span = robot.total_length
    world = spec.worldbody
    centre = np.array([0.35 * span, 0.0, 0.0])
    world.add_camera(name="side", pos=(centre + [0.0, -1.6 * span, 0.0]).tolist(),
                     quat=_quat_from_axes([1, 0, 0], [0, 0, 1]), fovy=45.0)
    world.add_camera(name="top", pos=(centre + [0.0, 0.0, 1.6 * span]).tolist(),
                     quat=_quat_from_axes([1, 0, 0], [0, 1, 0]), fovy=45.0)
    over = centre + np.array([-0.6, -1.3, 0.9]) * span
    world.add_camera(name="overview", pos=over.tolist(), quat=_look_at(over, centre), fovy=45.0)
    if scene.lights:
        world.add_light(name="key", pos=[0.0, 0.0, 2.0 * span], dir=[0.0, 0.0, -1.0],
                        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.7, 0.7, 0.7])
        world.add_light(name="fill", pos=[0.0, -2.0 * span, span], dir=[0.0, 1.0, -0.5],
                        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.3, 0.3, 0.3],
                        castshadow=False)
    if scene.floor is not None:
        spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                         rgb1=[0.2, 0.3, 0.4], rgb2=[0.1, 0.2, 0.3])
        mat = spec.add_material(name="grid")
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
        mat.texrepeat = [8, 8]
        floor = world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                               size=[2.0 * span, 2.0 * span, 0.05],
                               pos=[0.0, 0.0, scene.floor], material="grid")
        floor.contype, floor.conaffinity = WORLD_CONTYPE, WORLD_CONAFFINITY
        floor.friction = CONTACT_FRICTION
    for obs in scene.obstacles:
        body = world.add_body(name=obs.name)
        shapes = obs.shapes()
        for j, shape in enumerate(shapes):
            _add_obstacle_geom(body, obs.name if len(shapes) == 1 else f"{obs.name}_{j}",
                               shape, obs.rgba)


def build_spec(robot: RobotConfig | None = None, scene: Scene | None = None, *,
               water: WaterOptions | None = DEFAULT_WATER, physics: RobotPhysics | None = None,
               solver: SolverOptions | None = None) -> mujoco.MjSpec:
    """Robot (:func:`build_robot_spec`) plus world (:func:`add_scene`) and the ``home``
    keyframe, uncompiled. Arguments as :func:`build_model`."""
    robot = RobotConfig() if robot is None else robot
    key = (robot, water, physics, solver)
    spec, keepable = _ROBOT_SPECS.find(key)  # MjSpec.copy: the same model, 10x cheaper
    if spec is None:
        spec = build_robot_spec(robot, water=water, physics=physics, solver=solver)
        if keepable:
            _ROBOT_SPECS.keep(key, spec)
    add_scene(spec, scene, robot)
    physics = RobotPhysics() if physics is None else physics
    rest0 = robot.disc_spacing - physics.pretension_offset
    # actuators: feed, then cable_k_c in (k, c) order
    spec.add_key(name="home", qpos=[0.0] * (1 + robot.n_joints),
                 ctrl=[0.0] + [rest0] * (4 * robot.n_sections))
    return spec


def build_mjcf(robot: RobotConfig | None = None, scene: Scene | None = None, *,
               water: WaterOptions | None = DEFAULT_WATER, physics: RobotPhysics | None = None,
               solver: SolverOptions | None = None) -> str:
    """The MJCF text of :func:`build_spec`'s model (save it and open it in MuJoCo's viewer)."""
    spec = build_spec(robot, scene, water=water, physics=physics, solver=solver)
    spec.compile()
    return spec.to_xml()


def build_model(robot: RobotConfig | None = None, scene: Scene | None = None, *,
                water: WaterOptions | None = DEFAULT_WATER,
                physics: RobotPhysics | None = None,
                solver: SolverOptions | None = None) -> mujoco.MjModel:
    """The compiled model of the arm in its scene.

    Args:
        robot: default ``RobotConfig()``.
        scene: default ``Scene()`` (lights and cameras, no floor, no obstacles).
        water: default ``WaterOptions()`` (buoyancy, drag, no current); ``None`` for a
            dry arm (the comparison in air).
        physics: default ``RobotPhysics()``.
        solver: default ``SolverOptions()``.

    Raises:
        ValueError: an obstacle or the floor overlaps the arm or its guide tube in the
            start configuration (keyframe ``home``: feed 0, straight), naming it.
    """
    robot = RobotConfig() if robot is None else robot
    scene = Scene() if scene is None else scene
    physics = RobotPhysics() if physics is None else physics
    solver = SolverOptions() if solver is None else solver
    key = (robot, scene, water, physics, solver)
    model, keepable = _BUILT.find(key)
    if model is not None:
        return model  # compiled and checked before
    spec = build_spec(robot, scene, water=water, physics=physics, solver=solver)
    model = spec.compile()
    index = ModelIndex.from_model(model, robot, scene)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    index.check_no_overlap(model, data, what="the start configuration (feed 0, straight arm)",
                           include_guide=True)
    if keepable:
        _BUILT.keep(key, model)
    return model


class _Recent:
    """The last ``size`` values built from inputs (tuples of frozen dataclasses, equal by
    value), each kept and handed out as a copy (``copy_``), so that no caller sees
    another's edits."""

    def __init__(self, size: int, copy_):
        self.size, self.copy, self.items = size, copy_, []

    def find(self, key) -> tuple:
        """``(a copy of the value built from inputs equal to key, or None; whether key can
        be kept)``: inputs whose comparison raises TypeError are never kept."""
        try:
            for held, value in self.items:
                if held == key:
                    return self.copy(value), True
        except TypeError:
            return None, False
        return None, True

    def keep(self, key, value) -> None:
        self.items.append((key, self.copy(value)))
        del self.items[:-self.size]


#: The last few compiled models (an obstacle course is built for its check and again for
#: the env), and the last few robot specs before the scene (scenes change far more often
#: than the arm, its water, physics and solver).
_BUILT = _Recent(4, copy.copy)
_ROBOT_SPECS = _Recent(4, mujoco.MjSpec.copy)


@dataclass(frozen=True)
class ModelIndex:
    """Ids and addresses of the model's named elements, looked up by name once.

    Arrays are int arrays; ``(n, 4)`` ones are indexed ``[k - 1, c]``.
    """

    n_sections: int
    feed_qpos: int
    feed_dof: int
    feed_actuator: int
    joint_qpos: np.ndarray  # (2n,) qpos address of theta_1..theta_2n
    joint_dof: np.ndarray  # (2n,)
    key_sites: np.ndarray  # (n+1,) site ids of K1..K(n+1)
    cable_tendons: np.ndarray  # (n, 4)
    cable_actuators: np.ndarray  # (n, 4)
    motor_actuators: np.ndarray  # (2n, 2) actuator ids of motor i's (pulled, released) cable
    motor_cells: np.ndarray  # (2n, 2) the same cables as flat indices into an (n, 4) array
    motor_rest_per_rad: np.ndarray  # (2n, 2) m/rad, from the tuples
    motor_gain: np.ndarray  # (4n, 2n) m/rad: the same as one linear map, motors -> cells
    drive: str  # "pair" or "ideal", the model's text element "drive"
    rest_straight: float  # m, numeric "cable_rest_straight"
    pretension_offset: float  # m, h - rest_straight
    motor_limit: float  # rad, motor_limit(robot)
    cable_ctrl_low: np.ndarray  # (n, 4) m, the cable actuators' ctrlrange
    cable_ctrl_high: np.ndarray  # (n, 4)
    robot_geoms: np.ndarray  # geoms of the arm and carriage
    robot_geom_link: tuple[str, ...]  # body name of each robot geom
    world_geoms: np.ndarray  # obstacle and floor geoms
    world_geom_owner: tuple[str, ...]  # obstacle name (or "floor") of each world geom
    guide_geoms: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel, robot: RobotConfig,
                   scene: Scene | None) -> ModelIndex:
        """Look the elements up by name; ``scene=None`` leaves the world geoms out."""
        n = robot.n_sections

        def id_(obj, name):
            i = mujoco.mj_name2id(model, obj, name)
            if i < 0:
                raise ValueError(f"the model has no {obj.name[6:].lower()} named {name!r}; "
                                 f"was it built for this RobotConfig and Scene?")
            return i

        J, S, T, A, B = (mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_SITE,
                         mujoco.mjtObj.mjOBJ_TENDON, mujoco.mjtObj.mjOBJ_ACTUATOR,
                         mujoco.mjtObj.mjOBJ_BODY)
        feed = id_(J, "feed")
        joints = [id_(J, joint_name(i)) for i in range(1, 2 * n + 1)]
        motors_act = np.zeros((2 * n, 2), dtype=int)
        motors_prm = np.zeros((2 * n, 2))
        for i in range(1, 2 * n + 1):
            tid = id_(mujoco.mjtObj.mjOBJ_TUPLE, motor_name(i))
            adr, num = model.tuple_adr[tid], model.tuple_size[tid]
            if num != 2:
                raise ValueError(f"tuple {motor_name(i)!r} must list 2 actuators, has {num}")
            motors_act[i - 1] = model.tuple_objid[adr:adr + 2]
            motors_prm[i - 1] = model.tuple_objprm[adr:adr + 2]
        cables = np.array([[id_(A, cable_name(k, c)) for c in range(4)]
                           for k in range(1, n + 1)])
        cell_of_act = {int(a): j for j, a in enumerate(cables.reshape(-1))}
        cells = np.vectorize(cell_of_act.__getitem__)(motors_act)
        gain = np.zeros((4 * n, 2 * n))
        for i in range(2 * n):
            gain[cells[i], i] = motors_prm[i]
        drive_id = id_(mujoco.mjtObj.mjOBJ_TEXT, "drive")
        adr, size = model.text_adr[drive_id], model.text_size[drive_id]
        drive = bytes(model.text_data[adr:adr + size - 1]).decode()
        rest_straight = float(model.numeric("cable_rest_straight").data[0])
        # robot geoms: every geom in the subtree of the carriage
        carriage = id_(B, "carriage")
        robot_bodies = [b for b in range(model.nbody) if _in_subtree(model, b, carriage)]
        rg = [g for b in robot_bodies for g in range(model.body_geomadr[b],
                                                     model.body_geomadr[b] + model.body_geomnum[b])]
        wg, owner = [], []
        scene = Scene(floor=None) if scene is None else scene
        if scene.floor is not None:
            wg.append(id_(mujoco.mjtObj.mjOBJ_GEOM, "floor"))
            owner.append("floor")
        for obs in scene.obstacles:
            b = id_(B, obs.name)
            for g in range(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b]):
                wg.append(g)
                owner.append(obs.name)
        guide = id_(B, "guide")
        gg = list(range(model.body_geomadr[guide],
                        model.body_geomadr[guide] + model.body_geomnum[guide]))
        return cls(
            n_sections=n,
            feed_qpos=int(model.jnt_qposadr[feed]),
            feed_dof=int(model.jnt_dofadr[feed]),
            feed_actuator=id_(A, "feed"),
            joint_qpos=np.array([model.jnt_qposadr[j] for j in joints]),
            joint_dof=np.array([model.jnt_dofadr[j] for j in joints]),
            key_sites=np.array([id_(S, key_site_name(j)) for j in range(1, n + 2)]),
            cable_tendons=np.array([[id_(T, cable_name(k, c)) for c in range(4)]
                                    for k in range(1, n + 1)]),
            cable_actuators=cables,
            motor_actuators=motors_act,
            motor_cells=cells,
            motor_rest_per_rad=motors_prm,
            motor_gain=gain,
            drive=drive,
            rest_straight=rest_straight,
            pretension_offset=robot.disc_spacing - rest_straight,
            motor_limit=motor_limit(robot),
            cable_ctrl_low=model.actuator_ctrlrange[cables, 0],
            cable_ctrl_high=model.actuator_ctrlrange[cables, 1],
            robot_geoms=np.array(rg, dtype=int),
            robot_geom_link=tuple(model.body(model.geom_bodyid[g]).name for g in rg),
            world_geoms=np.array(wg, dtype=int),
            world_geom_owner=tuple(owner),
            guide_geoms=np.array(gg, dtype=int),
        )

    def min_distance(self, model: mujoco.MjModel, data: mujoco.MjData, geoms_a: np.ndarray,
                     geoms_b: np.ndarray, distmax: float):
        """Smallest signed distance (m) between any geom of ``geoms_a`` and any of
        ``geoms_b`` in ``data`` (after ``mj_forward`` or ``mj_kinematics``), penetration
        depth included, by :class:`~cdslm_gym.sim.distance.DistanceQuery` (the one home of
        geom clearance; one side must be welded to the world, the other hold no plane).
        Returns ``(distance, ga, gb, fromto (6,))`` (fromto: nearest points on ga, then on
        gb, world m), or ``(distmax, -1, -1, None)`` when no pair is closer than
        ``distmax`` (m). For many states of one model, build one ``DistanceQuery``."""
        geoms_a = np.asarray(geoms_a, dtype=int).reshape(-1)
        geoms_b = np.asarray(geoms_b, dtype=int).reshape(-1)
        if geoms_a.size == 0 or geoms_b.size == 0:
            return distmax, -1, -1, None
        if np.all(model.body_weldid[model.geom_bodyid[geoms_b]] == 0):
            return DistanceQuery(model, geoms_a, geoms_b).min_distance(data, distmax)
        d, gb, ga, ft = DistanceQuery(model, geoms_b, geoms_a).min_distance(data, distmax)
        return d, ga, gb, None if ft is None else np.concatenate([ft[3:], ft[:3]])

    def check_no_overlap(self, model, data, *, what: str, include_guide: bool) -> None:
        """Raise ``ValueError`` if a world geom (floor, obstacle) penetrates the arm or, with
        ``include_guide``, the guide tube in the current ``data`` (after ``mj_forward``)."""
        targets = np.concatenate([self.robot_geoms, self.guide_geoms]) if include_guide \
            else self.robot_geoms
        d, gb, wg, _ = DistanceQuery(model, targets, self.world_geoms).min_distance(data, 1.0)
        if d < 0.0:
            owner = self.world_geom_owner[int(np.flatnonzero(self.world_geoms == wg)[0])]
            field_ = "Scene.floor" if owner == "floor" else f"obstacle {owner!r}"
            raise ValueError(f"{field_} overlaps the arm in {what}: it penetrates geom "
                             f"{model.geom(gb).name!r} by {-d * 1e3:.3f} mm")


def _in_subtree(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return root == 0
