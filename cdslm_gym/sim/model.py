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

import mujoco

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.sim import robot_spec
from cdslm_gym.sim.index import ModelIndex
from cdslm_gym.sim.options import DEFAULT_WATER, RobotPhysics, SolverOptions, WaterOptions
from cdslm_gym.sim.robot_spec import (  # noqa: F401  (re-exported: this module's names)
    CONTACT_FRICTION,
    GUIDE_CLEARANCE,
    GUIDE_GROUP,
    GUIDE_STAVES,
    GUIDE_WALL,
    HOLE_SITE_GROUP,
    KEY_SITE_GROUP,
    ROBOT_CONAFFINITY,
    ROBOT_CONTYPE,
    ROBOT_GROUP,
    WORLD_CONAFFINITY,
    WORLD_CONTYPE,
    apply_water,
    build_robot_spec,
    buoyancy_gravcomp,
    cable_name,
    guide_exit,
    guide_front,
    joint_name,
    key_site_name,
    link_name,
    motor_cables,
    motor_limit,
    motor_name,
    rack_travel,
)
from cdslm_gym.sim.scene import Scene
from cdslm_gym.sim.world_spec import add_scene

#: the builders here and the names of robot_spec (but its frame helpers), world_spec, index
__all__ = ["build_spec", "build_model", "build_mjcf", "add_scene", "ModelIndex",
           *(n for n in robot_spec.__all__ if n not in ("quat_from_axes", "look_at"))]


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
    if physics.drive == "tensioned":  # every section its own rest length
        rests = [float(x) for x in physics.section_rest_straight(robot) for _ in range(4)]
    else:
        rests = [robot.disc_spacing - physics.pretension_offset] * (4 * robot.n_sections)
    # actuators: feed, then cable_k_c in (k, c) order
    spec.add_key(name="home", qpos=[0.0] * (1 + robot.n_joints), ctrl=[0.0] + rests)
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
