"""Ids and addresses of a built model's named elements (:class:`ModelIndex`), looked up by
name once."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import mujoco
import numpy as np

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.sim.distance import DistanceQuery
from cdslm_gym.sim.robot_spec import (
    cable_name,
    joint_name,
    key_site_name,
    motor_limit,
    motor_name,
)
from cdslm_gym.sim.scene import Scene

__all__ = ["ModelIndex"]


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
    drive: str  # "pair", "ideal" or "tensioned", the model's text element "drive"
    rest_straight: float  # m, numeric "cable_rest_straight" (section 1's for "tensioned")
    pretension_offset: float  # m, h - rest_straight
    motor_limit: float  # rad, motor_limit(robot)
    cable_ctrl_low: np.ndarray  # (n, 4) m, the cable actuators' ctrlrange
    cable_ctrl_high: np.ndarray  # (n, 4)
    robot_geoms: np.ndarray  # geoms of the arm and carriage
    robot_geom_link: tuple[str, ...]  # body name of each robot geom
    world_geoms: np.ndarray  # obstacle and floor geoms
    world_geom_owner: tuple[str, ...]  # obstacle name (or "floor") of each world geom
    guide_geoms: np.ndarray
    section_rest_straight: np.ndarray  # (n,) m, each section's rest length when straight
    section_stiffness: np.ndarray  # (n,) N/m, the kp of each section's cable actuators

    @classmethod
    def from_model(cls, model: mujoco.MjModel, robot: RobotConfig,
                   scene: Scene | None) -> ModelIndex:
        """Look the elements up by name; ``scene=None`` leaves the world geoms out."""
        n = robot.n_sections
        id_ = partial(_name_id, model)
        J, S, T, A, B = (mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_SITE,
                         mujoco.mjtObj.mjOBJ_TENDON, mujoco.mjtObj.mjOBJ_ACTUATOR,
                         mujoco.mjtObj.mjOBJ_BODY)
        feed = id_(J, "feed")
        joints = [id_(J, joint_name(i)) for i in range(1, 2 * n + 1)]
        motors_act, motors_prm = _motor_tuples(model, n)
        cables = np.array([[id_(A, cable_name(k, c)) for c in range(4)]
                           for k in range(1, n + 1)])
        cells, gain = _motor_map(cables, motors_act, motors_prm)
        drive = _text(model, "drive")
        rests = np.asarray(model.numeric("cable_rest_straight").data, dtype=np.float64)
        rest_straight = float(rests[0])
        # robot geoms: every geom in the subtree of the carriage
        carriage = id_(B, "carriage")
        robot_bodies = [b for b in range(model.nbody) if _in_subtree(model, b, carriage)]
        rg = [g for b in robot_bodies for g in _body_geoms(model, b)]
        wg, owner = _world_geoms(model, scene)
        gg = list(_body_geoms(model, id_(B, "guide")))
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
            section_rest_straight=np.broadcast_to(rests, (n,)).copy(),
            section_stiffness=model.actuator_gainprm[cables[:, 0], 0].copy(),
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


def _name_id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    """The id of the element ``name`` of type ``obj``; ValueError where there is none."""
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise ValueError(f"the model has no {obj.name[6:].lower()} named {name!r}; "
                         f"was it built for this RobotConfig and Scene?")
    return i


def _body_geoms(model: mujoco.MjModel, body: int) -> range:
    """The geom ids of body ``body``."""
    return range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body])


def _motor_tuples(model: mujoco.MjModel, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Each motor's tuple: the actuator ids of its (pulled, released) cables (2n, 2) and
    their rest-length rates (2n, 2) m/rad."""
    motors_act = np.zeros((2 * n, 2), dtype=int)
    motors_prm = np.zeros((2 * n, 2))
    for i in range(1, 2 * n + 1):
        tid = _name_id(model, mujoco.mjtObj.mjOBJ_TUPLE, motor_name(i))
        adr, num = model.tuple_adr[tid], model.tuple_size[tid]
        if num != 2:
            raise ValueError(f"tuple {motor_name(i)!r} must list 2 actuators, has {num}")
        motors_act[i - 1] = model.tuple_objid[adr:adr + 2]
        motors_prm[i - 1] = model.tuple_objprm[adr:adr + 2]
    return motors_act, motors_prm


def _motor_map(cables: np.ndarray, motors_act: np.ndarray,
               motors_prm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The motors' cables as flat indices into the (n, 4) cable array (2n, 2), and the
    linear map motors -> cells (4n, 2n) m/rad."""
    cell_of_act = {int(a): j for j, a in enumerate(cables.reshape(-1))}
    cells = np.vectorize(cell_of_act.__getitem__)(motors_act)
    gain = np.zeros((cables.size, len(motors_act)))
    for i in range(len(motors_act)):
        gain[cells[i], i] = motors_prm[i]
    return cells, gain


def _text(model: mujoco.MjModel, name: str) -> str:
    """The model's text element ``name``."""
    tid = _name_id(model, mujoco.mjtObj.mjOBJ_TEXT, name)
    adr, size = model.text_adr[tid], model.text_size[tid]
    return bytes(model.text_data[adr:adr + size - 1]).decode()


def _world_geoms(model: mujoco.MjModel, scene: Scene | None) -> tuple[list, list]:
    """The world geoms (the floor's, then each obstacle's) and the owner name of each."""
    wg, owner = [], []
    scene = Scene(floor=None) if scene is None else scene
    if scene.floor is not None:
        wg.append(_name_id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor"))
        owner.append("floor")
    for obs in scene.obstacles:
        for g in _body_geoms(model, _name_id(model, mujoco.mjtObj.mjOBJ_BODY, obs.name)):
            wg.append(g)
            owner.append(obs.name)
    return wg, owner


def _in_subtree(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return root == 0
