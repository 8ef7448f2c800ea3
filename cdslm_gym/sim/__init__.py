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
  :func:`cable_state` - commands and cables (drives "pair", "ideal" and "tensioned";
  the tensioned drive's chain and closed forms in :mod:`cdslm_gym.sim.tensioned`);
* :class:`CDSLMSim` - reset, command, step, read key points, cables, contacts, clearance;
  :class:`SimulationDiverged`;
* :func:`add_path` - draw a reference path into a render.
"""

from cdslm_gym.sim.drive import (
    CableState,
    balanced_rest,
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
    rack_travel,
)
from cdslm_gym.sim.options import (
    DEFAULT_WATER,
    DRIVES,
    PAPER_CONTROL_PERIOD,
    RobotPhysics,
    SolverOptions,
    WaterOptions,
)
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
from cdslm_gym.sim.simulator import CDSLMSim, Clearance, Contact, SimulationDiverged, substeps_for
from cdslm_gym.sim.tensioned import preload_torque, stiffness_at_zero

__all__ = [
    "build_model",
    "build_mjcf",
    "build_spec",
    "build_robot_spec",
    "add_scene",
    "ModelIndex",
    "motor_limit",
    "motor_cables",
    "rack_travel",
    "buoyancy_gravcomp",
    "guide_exit",
    "WaterOptions",
    "DEFAULT_WATER",
    "RobotPhysics",
    "DRIVES",
    "PAPER_CONTROL_PERIOD",
    "SolverOptions",
    "substeps_for",
    "stiffness_at_zero",
    "preload_torque",
    "balanced_rest",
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
