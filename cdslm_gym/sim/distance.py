"""Smallest distance between moving geoms and static ones, with MuJoCo's own distance.

:class:`DistanceQuery` answers "how near is the arm to the obstacles" with
``mujoco.mj_geomDistance`` (MuJoCo's exact convex distance) on as few geom pairs as a
lower bound allows: a best-first search (pairs in the order of a lower bound on their
distance; the search stops once the bound reaches the best distance found), the same
result as :meth:`ModelIndex.min_distance <cdslm_gym.sim.model.ModelIndex.min_distance>`,
at a fraction of the cost:

* the static geoms' oriented bounding boxes (``model.geom_aabb`` about their world pose)
  are computed once, not per query;
* each moving geom is covered by spheres (one for a sphere or a short cylinder, several
  along the axis of a long cylinder such as a link tube, whose single bounding sphere is
  three times its radius): the bound is the distance of each covering sphere to each
  box, much tighter than the bounding sphere, so far fewer pairs reach
  ``mj_geomDistance``;
* a hint pair (the nearest pair of the previous query) is measured first, so the search
  starts from a small best distance and prunes before sorting.

Why not MuJoCo's collision pipeline with a margin (contacts with ``dist`` up to the
margin)? For cylinder-box and cylinder-cylinder pairs MuJoCo's convex collider with a
margin inflates the shapes and reports distances that differ from ``mj_geomDistance`` by
up to 0.4 mm, and with a 5 cm margin a pipe course makes 300-700 contacts (0.3 ms per
step), so it is neither exact nor fast here (measured with MuJoCo 4.0.1).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

__all__ = ["DistanceQuery"]

_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)


def _cover(model: mujoco.MjModel, g: int, pieces_per_radius: float):
    """Spheres covering geom ``g``: local centres ``(k, 3)`` (geom frame) and radii
    ``(k,)`` (m). A cylinder of radius r and half-length h is cut along its axis (local z)
    into k slabs of half-length a = h / k, each inside the sphere of radius
    sqrt(r^2 + a^2) about its centre; any other geom is inside its bounding sphere."""
    gtype = int(model.geom_type[g])
    if gtype == _CYLINDER:
        r, h = float(model.geom_size[g, 0]), float(model.geom_size[g, 1])
        k = max(1, math.ceil(pieces_per_radius * h / r - 1e-9))
        a = h / k
        z = -h + a * (2 * np.arange(k) + 1)
        centres = np.zeros((k, 3))
        centres[:, 2] = z
        return centres, np.full(k, math.sqrt(r * r + a * a))
    if gtype == _SPHERE:
        return np.zeros((1, 3)), np.array([float(model.geom_size[g, 0])])
    # geom_aabb is about the geom frame's point geom_aabb[:3]: its bounding sphere is about
    # that centre (rbound is about the frame's origin; take the smaller)
    c = np.asarray(model.geom_aabb[g, :3], dtype=float)
    half = np.asarray(model.geom_aabb[g, 3:], dtype=float)
    rb = float(model.geom_rbound[g])
    if float(np.linalg.norm(half)) < rb:
        return c[None].copy(), np.array([float(np.linalg.norm(half))])
    return np.zeros((1, 3)), np.array([rb])


class DistanceQuery:
    """Smallest signed distance between any of ``moving`` geoms and any of ``static``
    geoms, by ``mujoco.mj_geomDistance``, for one model and many states.

    Args:
        model: the ``mujoco.MjModel``.
        moving: ``(A,)`` geom ids (the arm's); none may be a plane.
        static: ``(B,)`` geom ids whose bodies are welded to the world (obstacles, floor):
            their poses are computed once (``mj_kinematics`` of a fresh ``MjData``).
        pieces_per_radius: covering spheres per radius of cylinder length (more: tighter
            bound, more pairs to bound); default 1.5.

    Raises:
        ValueError: a moving plane, a static geom on a moving body, or ids out of range.
    """

    def __init__(self, model: mujoco.MjModel, moving, static, *,
                 pieces_per_radius: float = 1.5):
        moving = np.asarray(moving, dtype=int).reshape(-1)
        static = np.asarray(static, dtype=int).reshape(-1)
        for name, ids in (("moving", moving), ("static", static)):
            if ids.size and (ids.min() < 0 or ids.max() >= model.ngeom):
                raise ValueError(f"{name} geom ids must be in [0, {model.ngeom}), got "
                                 f"{ids.tolist()}")
        if np.any(model.geom_type[moving] == _PLANE):
            raise ValueError("moving geoms must not be planes")
        welded = model.body_weldid[model.geom_bodyid[static]] if static.size else static
        if np.any(welded != 0):
            bad = static[welded != 0]
            raise ValueError(f"static geoms must be on bodies welded to the world, got geoms "
                             f"{[model.geom(int(g)).name for g in bad]} on moving bodies")
        if not (isinstance(pieces_per_radius, int | float) and 0 < pieces_per_radius <= 10):
            raise ValueError(f"pieces_per_radius must be in (0, 10], got {pieces_per_radius!r}")
        self.model = model
        self.moving = moving
        self.static = static
        centres, radii, owner = [], [], []
        for i, g in enumerate(moving.tolist()):
            c, r = _cover(model, g, pieces_per_radius)
            centres.append(c)
            radii.append(r)
            owner += [i] * len(r)
        self._local = np.concatenate(centres) if centres else np.zeros((0, 3))  # (S, 3)
        self._radius = np.concatenate(radii) if radii else np.zeros(0)  # (S,)
        owner = np.asarray(owner, dtype=int)
        self._owner = owner
        self._starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]]) if owner.size \
            else np.zeros(0, dtype=int)
        self._is_plane = model.geom_type[static] == _PLANE
        data0 = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data0)
        self._prepare_static(data0)
        self._moving_list = moving.tolist()
        self._static_list = static.tolist()
        self._fromto = np.zeros(6)

    def _prepare_static(self, data: mujoco.MjData) -> None:
        m = self.model
        g = self.static
        rot = data.geom_xmat[g].reshape(-1, 3, 3)  # columns: box axes in world
        box = m.geom_aabb[g]
        centre = data.geom_xpos[g] + np.einsum("bij,bj->bi", rot, box[:, :3])
        rt = np.transpose(rot, (0, 2, 1))  # rows: box axes
        # (3, 3B), coordinate-major: p @ axes -> [local x of every box | y | z]
        self._axes = np.concatenate([rot[:, :, k].T for k in range(3)], axis=1)
        self._offset = np.einsum("bij,bj->bi", rt, centre).T.reshape(-1)  # (3B,)
        self._half = box[:, 3:].T.reshape(-1)  # (3B,)
        self._plane_n = rot[:, :, 2]  # (B, 3) plane normals (z)
        self._plane_p = data.geom_xpos[g].copy()

    def bounds(self, data: mujoco.MjData) -> np.ndarray:
        """Lower bounds ``(A, B)`` (m) on the distance of every (moving, static) pair in
        ``data`` (after ``mj_kinematics``): each moving geom's covering spheres to each
        static geom's oriented bounding box (signed distance for a plane)."""
        rot = data.geom_xmat[self.moving].reshape(-1, 3, 3)[self._owner]  # (S, 3, 3)
        p = data.geom_xpos[self.moving][self._owner] + np.einsum("sij,sj->si", rot,
                                                                 self._local)
        nb = self.static.size
        out = p @ self._axes  # (S, 3B): each sphere centre in each box's frame, by axis
        out -= self._offset
        np.abs(out, out=out)
        out -= self._half
        np.maximum(out, 0.0, out=out)  # outside the box along each axis
        out *= out
        bound = out[:, :nb] + out[:, nb:2 * nb]
        bound += out[:, 2 * nb:]
        np.sqrt(bound, out=bound)
        bound -= self._radius[:, None]
        if self._is_plane.any():
            j = np.flatnonzero(self._is_plane)
            bound[:, j] = np.einsum("sk,bk->sb", p, self._plane_n[j]) - np.einsum(
                "bk,bk->b", self._plane_p[j], self._plane_n[j])[None] - self._radius[:, None]
        if len(self._starts) == len(self._owner):
            return bound
        return np.minimum.reduceat(bound, self._starts, axis=0)

    def search(self, data: mujoco.MjData, bound: np.ndarray, rows: np.ndarray | None,
               distmax: float, hint: tuple[int, int] | None = None):
        """Best-first search over the pairs of ``rows`` (indices into ``moving``; None: all)
        given their ``bound`` (from :meth:`bounds`). Returns ``(distance, (i, j))``: the
        smallest ``mj_geomDistance`` (m) and the pair's indices into ``moving`` and
        ``static``, or ``(distmax, None)`` if no pair is nearer than ``distmax``."""
        m = self.model
        best, pair = distmax, None
        sub = bound if rows is None else bound[rows]
        nb = self.static.size
        ml, sl = self._moving_list, self._static_list
        if hint is not None and (rows is None or hint[0] in rows):
            i, j = hint
            if bound[i, j] < best or bound[i, j] < 0.0:
                d = mujoco.mj_geomDistance(m, data, ml[i], sl[j], best, None)
                if d < best:
                    best, pair = d, (i, j)
        flat = sub.reshape(-1)
        # a bound is a lower bound on a non-negative distance only: a pair whose bound is
        # negative may penetrate by more than it says, so every such pair is measured
        cand = np.flatnonzero((flat < best) | (flat < 0.0))
        if cand.size == 0:
            return best, pair
        cand = cand[np.argsort(flat[cand], kind="stable")]
        row_ids = None if rows is None else np.asarray(rows)
        for k in cand.tolist():
            if flat[k] >= best and flat[k] >= 0.0:
                break
            r, j = divmod(k, nb)
            i = r if row_ids is None else int(row_ids[r])
            if pair is not None and (i, j) == pair:
                continue
            d = mujoco.mj_geomDistance(m, data, ml[i], sl[j], best, None)
            if d < best:
                best, pair = d, (i, j)
        return best, pair

    def min_distance(self, data: mujoco.MjData, distmax: float):
        """Smallest signed distance (m) between the moving and the static geoms in ``data``,
        capped at ``distmax``, as :meth:`ModelIndex.min_distance
        <cdslm_gym.sim.model.ModelIndex.min_distance>`: ``(distance, moving geom id, static
        geom id, fromto (6,))``, or ``(distmax, -1, -1, None)`` if no pair is nearer."""
        if self.moving.size == 0 or self.static.size == 0:
            return distmax, -1, -1, None
        best, pair = self.search(data, self.bounds(data), None, distmax)
        if pair is None:
            return distmax, -1, -1, None
        ga, gb = self._moving_list[pair[0]], self._static_list[pair[1]]
        ft = np.zeros(6)
        d = mujoco.mj_geomDistance(self.model, data, ga, gb, distmax, ft)
        return d, ga, gb, ft
