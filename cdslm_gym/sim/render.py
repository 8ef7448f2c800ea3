"""Drawing a reference path into MuJoCo renders.

Usage with MuJoCo's renderer::

    renderer = mujoco.Renderer(model, 480, 640)
    renderer.update_scene(data, camera="side")
    add_path(renderer.scene, points)      # (m, 3) world points, m
    image = renderer.render()
"""

from __future__ import annotations

import mujoco
import numpy as np

from cdslm_gym.core.validation import as_float_array, check_real

__all__ = ["add_path"]


def add_path(scene: mujoco.MjvScene, points, *, radius: float = 0.002,
             rgba=(0.9, 0.1, 0.1, 1.0), markers: bool = False) -> int:
    """Append the polyline through ``points`` to ``scene`` as capsules (``mjv_connector``).

    Args:
        scene: an ``mujoco.MjvScene``, e.g. ``renderer.scene`` after ``update_scene``.
        points: ``(m, 3)`` world points, m >= 2, m.
        radius: capsule radius, m (0, 1].
        rgba: colour, 4 values in [0, 1].
        markers: also put a sphere of 2 * radius on every point.

    Returns:
        The number of geoms added.

    Raises:
        ValueError: bad points, or the scene has no room for the geoms (create the renderer
            with a larger ``max_geom``); nothing is added then.
    """
    if not isinstance(scene, mujoco.MjvScene):
        raise TypeError(f"scene must be a mujoco.MjvScene, got {type(scene).__name__}")
    pts = as_float_array("points", points, last_dim=3, min_ndim=2)
    if pts.ndim != 2 or pts.shape[0] < 2:
        raise ValueError(f"points must have shape (m, 3) with m >= 2, got {pts.shape}")
    radius = check_real("radius", radius, low=0.0, high=1.0, low_open=True)
    colour = as_float_array("rgba", rgba, last_dim=4, min_ndim=1).astype(np.float32)
    if colour.shape != (4,) or np.any(colour < 0) or np.any(colour > 1):
        raise ValueError(f"rgba must be 4 values in [0, 1], got {colour.tolist()}")
    need = (pts.shape[0] - 1) + (pts.shape[0] if markers else 0)
    room = scene.maxgeom - scene.ngeom
    if need > room:
        raise ValueError(f"the scene has room for {room} more geoms but the path needs {need}; "
                         f"create the renderer with max_geom >= {scene.ngeom + need}")
    eye = np.eye(3).ravel()
    zero = np.zeros(3)
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, zero, zero, eye, colour)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, a, b)
        scene.ngeom += 1
    if markers:
        size = np.array([2 * radius, 0.0, 0.0])
        for p in pts:
            g = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, size, p, eye, colour)
            scene.ngeom += 1
    return need
