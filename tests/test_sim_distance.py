"""The compiled distance search's entry points take the named structures' arrays in the
order of their fields (DistanceQuery passes ``*geometry, *scratch``), and a query made
from a stored geometry is the query that made it."""

import inspect

import mujoco
import numpy as np
import pytest

from cdslm_gym.sim import _distance_kernels as k
from cdslm_gym.sim.distance import DistanceQuery


def test_kernel_entry_arguments_follow_the_named_structures():
    fields = list(k.Geometry._fields) + list(k.Scratch._fields)
    for kernel, head in ((k.candidates, ["xpos", "xmat", "rows", "cutoff"]),
                         (k.nearest, ["fn", "model", "data", "xpos", "xmat", "rows",
                                      "distmax", "hint"]),
                         (k.nearest_two, ["fn", "model", "data", "xpos", "xmat", "rows_a",
                                          "rows_b", "distmax", "hints"])):
        params = list(inspect.signature(kernel.py_func).parameters)
        assert params == head + fields, kernel.py_func.__name__


def test_a_query_from_its_stored_geometry_answers_to_the_bit():
    """DistanceQuery.from_geometry of a query's own geometry (as a course cache stores it,
    each array copied) measures every state as that query does, to the bit; a geometry
    of another model is refused."""
    from cdslm_gym.courses import make_obstacle_course
    from cdslm_gym.sim import CDSLMSim
    from cdslm_gym.sim._distance_kernels import Geometry

    rng = np.random.default_rng(3)
    course = make_obstacle_course(np.random.default_rng(2), kind="plates", verify=False)
    sim = CDSLMSim(scene=course.scene)
    q = DistanceQuery.for_scene(sim.model, sim.index, course.scene)
    stored = Geometry(**{k: np.array(v) for k, v in q.geometry._asdict().items()})
    r = DistanceQuery.from_geometry(sim.model, stored)
    tip = np.arange(2, dtype=np.int64)
    rest = np.arange(2, q.moving.size, dtype=np.int64)
    for _ in range(20):
        sim.data.qpos[sim.index.feed_qpos] = rng.uniform(0.0, 0.5)
        sim.data.qpos[sim.index.joint_qpos] = rng.uniform(-0.3, 0.3, sim.robot.n_joints)
        mujoco.mj_kinematics(sim.model, sim.data)
        a = q.nearest_two(sim.data, tip, rest, 0.05, np.full((2, 2), -1, dtype=np.int64))
        b = r.nearest_two(sim.data, tip, rest, 0.05, np.full((2, 2), -1, dtype=np.int64))
        assert a == b
    other = CDSLMSim()
    with pytest.raises(ValueError, match="does not fit"):
        DistanceQuery.from_geometry(other.model, stored._replace(
            static=np.arange(other.model.ngeom + 5, other.model.ngeom + 5
                             + stored.static.size)))
    with pytest.raises(TypeError, match="must be a Geometry"):
        DistanceQuery.from_geometry(sim.model, q.geometry._asdict())
