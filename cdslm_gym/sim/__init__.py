"""The MuJoCo model of the CDSLM (DESIGN.md layer 5): feed slide, universal joints,
cable-sheath tendons, gear-rack motors, water and obstacles.

* :func:`build_model` / :func:`build_mjcf` / :func:`build_spec` - the model from a
  :class:`~cdslm_gym.core.robot.RobotConfig` and a :class:`Scene` (robot and world apart:
  :func:`build_robot_spec`, :func:`add_scene`);
* :class:`WaterOptions`, :class:`RobotPhysics`, :class:`SolverOptions` - medium, physics
  beyond the geometry, integration;
* :class:`Scene` with :class:`Sphere`, :class:`Box`, :class:`Cylinder`,
  :class:`PlateWithHole`, :class:`PipeSection`;
* :func:`motors_to_ctrl`, :func:`joints_to_ctrl`, :func:`universal_joint_to_motor`,
  :func:`cable_state` - commands and cables (drives "pair" and "ideal");
* :class:`CDSLMSim` - reset, command, step, read key points, cables, contacts, clearance;
  :class:`SimulationDiverged`;
* :func:`add_path` - draw a reference path into a render.
"""

from cdslm_gym.sim.drive import (
    CableState,
    cable_state,
    joints_to_ctrl,
    motors_to_ctrl,
    universal_joint_to_motor,
)
from cdslm_gym.sim.model import (
    ModelIndex,
    add_scene,
    build_mjcf,
    build_model,
    build_robot_spec,
    build_spec,
    buoyancy_gravcomp,
    guide_exit,
    motor_cables,
    motor_limit,
)
from cdslm_gym.sim.options import DEFAULT_WATER, RobotPhysics, SolverOptions, WaterOptions
from cdslm_gym.sim.render import add_path
from cdslm_gym.sim.scene import (
    OBSTACLE_KINDS,
    Box,
    Cylinder,
    PipeSection,
    PlateWithHole,
    Scene,
    Sphere,
    obstacle_from_dict,
    obstacle_kind,
    obstacle_to_dict,
)
from cdslm_gym.sim.simulator import CDSLMSim, Clearance, Contact, SimulationDiverged

__all__ = [
    "build_model",
    "build_mjcf",
    "build_spec",
    "build_robot_spec",
    "add_scene",
    "ModelIndex",
    "motor_limit",
    "motor_cables",
    "buoyancy_gravcomp",
    "guide_exit",
    "WaterOptions",
    "DEFAULT_WATER",
    "RobotPhysics",
    "SolverOptions",
    "Scene",
    "Sphere",
    "Box",
    "Cylinder",
    "PlateWithHole",
    "PipeSection",
    "obstacle_from_dict",
    "obstacle_to_dict",
    "obstacle_kind",
    "OBSTACLE_KINDS",
    "motors_to_ctrl",
    "joints_to_ctrl",
    "universal_joint_to_motor",
    "cable_state",
    "CableState",
    "CDSLMSim",
    "SimulationDiverged",
    "Contact",
    "Clearance",
    "add_path",
]
