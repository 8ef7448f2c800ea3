"""The world around the arm: :func:`add_scene` adds lights, cameras, the floor and the
obstacles (a static body per obstacle, its geoms from the obstacle's shapes) to a robot
spec (:func:`~cdslm_gym.sim.robot_spec.build_robot_spec`)."""

from __future__ import annotations

import mujoco
import numpy as np

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.sim.robot_spec import (
    CONTACT_FRICTION,
    WORLD_CONAFFINITY,
    WORLD_CONTYPE,
    look_at,
    quat_from_axes,
)
from cdslm_gym.sim.scene import GeomShape, Scene

__all__ = ["add_scene"]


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
                     quat=quat_from_axes([1, 0, 0], [0, 0, 1]), fovy=45.0)
    world.add_camera(name="top", pos=(centre + [0.0, 0.0, 1.6 * span]).tolist(),
                     quat=quat_from_axes([1, 0, 0], [0, 1, 0]), fovy=45.0)
    over = centre + np.array([-0.6, -1.3, 0.9]) * span
    world.add_camera(name="overview", pos=over.tolist(), quat=look_at(over, centre), fovy=45.0)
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
