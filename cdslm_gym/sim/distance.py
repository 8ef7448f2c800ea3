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
  starts from a small best distance and prunes before sorting;
* static boxes around one axis (a pipe segment's staves, a plate's ring and frame) are
  bounded as a group first, from the solid of revolution around the axis that holds them,
  so a robot sphere far from a pipe segment or a plate costs one test instead of 16 or 28
  (:meth:`DistanceQuery.nearest`, :mod:`cdslm_gym.sim._distance_kernels` in numba).

Why not MuJoCo's collision pipeline with a margin (contacts with ``dist`` up to the
margin)? For cylinder-box and cylinder-cylinder pairs MuJoCo's convex collider with a
margin inflates the shapes and reports distances that differ from ``mj_geomDistance`` by
up to 0.4 mm, and with a 5 cm margin a pipe course makes 300-700 contacts (0.3 ms per
step), so it is neither exact nor fast here (measured with MuJoCo 4.0.1).
"""

from __future__ import annotations

import ctypes
import functools
import glob
import math
import os

import mujoco
import numpy as np

from cdslm_gym.sim import _distance_kernels as _k

__all__ = ["DistanceQuery", "GEOMETRY_FIELDS", "c_geom_distance", "new_hints"]

_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)


@functools.cache
def c_geom_distance() -> int:
    """The address of MuJoCo's C function ``mj_geomDistance`` in the library that the
    ``mujoco`` bindings load, for the compiled search
    (:func:`_distance_kernels.geom_distance <cdslm_gym.sim._distance_kernels.geom_distance>`);
    0 where the library cannot be found, is another version than the bindings', or gives
    another distance than ``mujoco.mj_geomDistance`` on a test pair (the search then calls
    MuJoCo from Python; the same result, slower). Looked up once per process."""
    here = os.path.dirname(mujoco.__file__)
    names = [p for pat in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")
             for p in sorted(glob.glob(os.path.join(here, pat)))]
    for path in names:
        try:
            lib = ctypes.CDLL(path)
            lib.mj_versionString.restype = ctypes.c_char_p
            if lib.mj_versionString().decode() != mujoco.mj_versionString():
                continue
            fn = ctypes.cast(lib.mj_geomDistance, ctypes.c_void_p).value
        except (OSError, AttributeError):
            continue
        model = mujoco.MjModel.from_xml_string(
            '<mujoco><worldbody><geom type="cylinder" size=".1 .2"/><body pos="1 .3 0" '
            'euler="10 20 30"><geom type="box" size=".1 .2 .3"/></body></worldbody>'
            '</mujoco>')
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        want = mujoco.mj_geomDistance(model, data, 0, 1, 10.0, None)
        if fn and _k.probe(fn, model._address, data._address, 0, 1, 10.0) == want:
            return fn
    return 0


#: The names of a query's fixed arrays (:attr:`DistanceQuery.geometry`'s fields).
GEOMETRY_FIELDS: tuple[str, ...] = _k.Geometry._fields


def new_hints() -> np.ndarray:
    """Empty hint pairs for :meth:`DistanceQuery.nearest_two`: ``(2, 2)`` int64, all -1."""
    return np.full((2, 2), -1, dtype=np.int64)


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


def _axial_ring(box: np.ndarray, o: np.ndarray, u: np.ndarray):
    """Per box (rows in the kernels' layout, not planes), about the line ``o + z u`` of its
    group (``o``, ``u``: ``(b, 3)``, u unit): ``(z0, z1, r0, r1, aligned)``, each ``(b,)``:
    axial and radial ranges (m) that hold the box, and whether it has an axis along ``u``
    (within 1e-6 rad; r0 is only a bound for those).

    z is linear and rho convex over a box, so their largest values and z's smallest are at
    corners. rho's smallest, for a box with axis ``e`` at angle t from ``u``: the distance
    of the line's foot point to the box's cross-section rectangle across ``e`` (exact for
    t = 0), less ``sin t (|h| + |d|)`` (h: half sizes; d: centre to line), since the two
    projections across ``u`` and across ``e`` differ by ``sin t`` in norm."""
    c, axes, h = box[:, :3], box[:, 3:12].reshape(-1, 3, 3), box[:, 12:]
    rows = np.arange(len(box))
    dots = np.einsum("bij,bj->bi", axes, u)  # (b, 3): each box axis along u
    k = np.argmax(np.abs(dots), axis=1)
    e = axes[rows, k]
    sin_t = np.linalg.norm(np.cross(e, u), axis=1)
    w = c - o
    zc = np.einsum("bi,bi->b", w, u)
    ext = np.sum(h * np.abs(dots), axis=1)
    d = w - zc[:, None] * u
    q = np.abs(np.einsum("bij,bj->bi", axes, d)) - h
    q[rows, k] = 0.0
    flat = np.sqrt(np.sum(np.maximum(q, 0.0) ** 2, axis=1))
    r0 = flat - sin_t * (np.linalg.norm(h, axis=1) + np.linalg.norm(d, axis=1))
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                     dtype=float)
    corners = w[:, None] + np.einsum("ck,bk,bkj->bcj", signs, h, axes)  # (b, 8, 3)
    cz = np.einsum("bcj,bj->bc", corners, u)
    rho = np.linalg.norm(corners - cz[..., None] * u[:, None], axis=-1)
    return zc - ext, zc + ext, r0, rho.max(axis=1), sin_t <= 1e-6


_SPHERES: dict = {}  # the covering spheres of a set of moving geoms, by their shapes


def _spheres(model: mujoco.MjModel, moving: np.ndarray, pieces_per_radius: float):
    """The covering spheres of the ``moving`` geoms (:func:`_cover`): ``sph`` ``(S, 4)``
    (centre in its geom's frame, radius; m), ``sph_start`` ``(A + 1,)`` int64 and
    ``outer`` ``(A, 4)``: each geom's bounding sphere, its covering sphere or, for a
    cylinder cut in several, the sphere about its centre through its rims. Made once per
    geoms' types, sizes and bounds (the arm's, the same in every course's model) and shared
    (read-only use)."""
    key = (float(pieces_per_radius), model.geom_type[moving].tobytes(),
           model.geom_size[moving].tobytes(), model.geom_aabb[moving].tobytes(),
           model.geom_rbound[moving].tobytes())
    found = _SPHERES.get(key)
    if found is None:
        if len(_SPHERES) >= 64:
            _SPHERES.clear()
        found = _SPHERES[key] = _cover_all(model, moving, pieces_per_radius)
    return found


def _cover_all(model: mujoco.MjModel, moving: np.ndarray, pieces_per_radius: float):
    """:func:`_spheres`, computed."""
    centres, radii, counts = [np.zeros((0, 3))], [np.zeros(0)], []
    for g in moving.tolist():
        c, r = _cover(model, g, pieces_per_radius)
        centres.append(c)
        radii.append(r)
        counts.append(len(r))
    sph = np.ascontiguousarray(np.column_stack([np.concatenate(centres),
                                                np.concatenate(radii)]))
    sph_start = np.concatenate([[0], np.cumsum(counts, dtype=int)]).astype(np.int64)
    outer = np.zeros((moving.size, 4))
    for i, gid in enumerate(moving.tolist()):
        if counts[i] == 1:
            outer[i] = sph[sph_start[i]]
        else:
            r, h = float(model.geom_size[gid, 0]), float(model.geom_size[gid, 1])
            outer[i, 3] = math.sqrt(r * r + h * h)
    return sph, sph_start, outer


def _static_boxes(model: mujoco.MjModel, data: mujoco.MjData, static: np.ndarray):
    """The ``static`` geoms' oriented bounding boxes in ``data``'s poses: ``box``
    ``(B, 15)`` (centre, axes as rows, half sizes; a plane's point and normal) and
    ``is_plane`` ``(B,)`` bool (layouts: :mod:`cdslm_gym.sim._distance_kernels`)."""
    g, nb = static, static.size
    rot = data.geom_xmat[g].reshape(-1, 3, 3)  # columns: box axes in world
    half = np.asarray(model.geom_aabb[g, 3:], dtype=float)
    centre = data.geom_xpos[g] + np.einsum("bij,bj->bi", rot, model.geom_aabb[g, :3])
    box = np.zeros((nb, 15))
    box[:, :3] = centre
    box[:, 3:12] = np.transpose(rot, (0, 2, 1)).reshape(nb, 9)  # rows: box axes
    box[:, 12:] = half
    plane = model.geom_type[g] == _PLANE
    box[plane, :3] = data.geom_xpos[g[plane]]
    box[plane, 3:6] = rot[plane, :, 2]
    return box, plane.astype(np.bool_)


def _group_rows(groups, nb: int):
    """``groups`` (:class:`DistanceQuery`'s argument) checked: ``[(origin (3,), unit
    direction (3,), positions into static (int))]``; TypeError/ValueError naming the
    group on a malformed one, a position outside ``[0, nb)`` or a repeated geom."""
    seen = np.zeros(nb, dtype=bool)
    out = []
    for k, item in enumerate(groups):
        try:
            origin, direction, pos = item
        except (TypeError, ValueError) as exc:
            raise TypeError(f"groups[{k}] must be (origin (3,), direction (3,), static "
                            f"positions), got {item!r}") from exc
        o = np.asarray(origin, dtype=float).reshape(-1)
        u = np.asarray(direction, dtype=float).reshape(-1)
        pos = np.asarray(pos, dtype=int).reshape(-1)
        if o.shape != (3,) or u.shape != (3,) or not np.all(np.isfinite(o)) or \
                not np.isfinite(u).all() or np.linalg.norm(u) < 1e-12:
            raise ValueError(f"groups[{k}] needs a finite origin (3,) and a non-zero "
                             f"direction (3,), got {o.tolist()}, {u.tolist()}")
        if pos.size and (pos.min() < 0 or pos.max() >= nb):
            raise ValueError(f"groups[{k}] positions must be in [0, {nb}), got "
                             f"{pos.tolist()}")
        if np.any(seen[pos]) or np.unique(pos).size != pos.size:
            raise ValueError(f"groups[{k}] repeats a static geom: {pos.tolist()}")
        seen[pos] = True
        out.append((o, u / np.linalg.norm(u), pos))
    return out


def _group_rings(box: np.ndarray, plane: np.ndarray, group_rows):
    """The axial groups' rings (:func:`_axial_ring` over their boxes, widened by 1e-12 m):
    ``(grp (G, 10), grp_start (G + 1,), members, single)`` (layouts:
    :mod:`cdslm_gym.sim._distance_kernels`). A group with a plane or a box not along its
    axis is left out: its boxes are bounded one by one (in ``single``)."""
    in_group = np.zeros(box.shape[0], dtype=bool)
    grp, starts, members = [], [0], []
    if group_rows:
        sizes = np.array([p.size for _, _, p in group_rows])
        allpos = np.concatenate([p for _, _, p in group_rows])
        o_b = np.repeat(np.array([o for o, _, _ in group_rows]), sizes, axis=0)
        u_b = np.repeat(np.array([u for _, u, _ in group_rows]), sizes, axis=0)
        z0, z1, r0, r1, aligned = _axial_ring(box[allpos], o_b, u_b)
        aligned &= ~plane[allpos]
        tol = 1e-12
        at = 0
        for o, u, pos in group_rows:
            sl = slice(at, at + pos.size)
            at += pos.size
            if pos.size == 0 or not aligned[sl].all():
                continue
            in_group[pos] = True
            grp.append(np.concatenate([o, u, [z0[sl].min() - tol, z1[sl].max() + tol,
                                              max(float(r0[sl].min()) - tol, 0.0),
                                              float(r1[sl].max()) + tol]]))
            members.extend(pos.tolist())
            starts.append(len(members))
    return (np.array(grp, dtype=float).reshape(-1, 10), np.array(starts, dtype=np.int64),
            np.array(members, dtype=np.int64), np.flatnonzero(~in_group).astype(np.int64))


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
        groups: axial groups of static geoms, each ``(origin (3,) m, direction (3,),
            positions into static)``: boxes around one axis (a pipe segment's staves, a
            plate around its hole; :meth:`for_scene` finds them). A group is bounded as a
            whole first (the distance to the solid of revolution ``{z0 <= z <= z1, r0 <=
            rho <= r1}`` about the axis that holds its boxes, computed here from their
            poses); a group whose boxes have no axis along its direction is bounded box
            by box. Default none.

    Raises:
        ValueError: a moving plane, a static geom on a moving body, or ids out of range.
    """

    def __init__(self, model: mujoco.MjModel, moving, static, *,
                 pieces_per_radius: float = 1.5, groups=None):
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
        self._set_geoms(model, moving, static)
        data0 = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data0)
        self._kernel_arrays(data0, [] if groups is None else groups, pieces_per_radius)

    def _set_geoms(self, model: mujoco.MjModel, moving: np.ndarray, static: np.ndarray) -> None:
        self.model = model
        self.moving = moving
        self.static = static
        self._moving_list = moving.tolist()
        self._static_list = static.tolist()

    @classmethod
    def from_geometry(cls, model: mujoco.MjModel, geometry: _k.Geometry) -> DistanceQuery:
        """The query whose fixed arrays are ``geometry``: the :attr:`geometry` of a query
        built for this same compiled model (e.g. stored beside it in a course cache), so
        that nothing is computed again (about 1.5 ms for a course's scene). Its answers are
        that query's to the bit.

        Raises:
            TypeError: ``geometry`` is not a ``Geometry``.
            ValueError: its geom ids or array shapes do not fit ``model``."""
        if not isinstance(geometry, _k.Geometry):
            raise TypeError(f"geometry must be a Geometry (a DistanceQuery's .geometry), got "
                            f"{type(geometry).__name__}")
        g = geometry
        a, nb = g.moving.shape[0], g.static.shape[0]
        shapes_ok = (
            g.moving.ndim == 1 and g.static.ndim == 1 and g.sph.ndim == 2
            and g.sph.shape[1:] == (4,) and g.sph_start.shape == (a + 1,)
            and g.outer.shape == (a, 4) and g.box.shape[0] == nb and g.is_plane.shape == (nb,)
            and g.grp_start.ndim == 1 and g.grp_start.shape[0] == g.grp.shape[0] + 1
            and g.sph_start[-1] == g.sph.shape[0])
        ids = np.concatenate([g.moving, g.static])
        if not shapes_ok or (ids.size and (ids.min() < 0 or ids.max() >= model.ngeom)):
            raise ValueError(f"geometry does not fit this model ({model.ngeom} geoms): "
                             f"{a} moving, {nb} static geoms, spheres {g.sph.shape}")
        q = cls.__new__(cls)
        q._set_geoms(model, g.moving.astype(int), g.static.astype(int))
        q.geometry = g
        q._scratch_arrays()
        return q

    @classmethod
    def for_scene(cls, model: mujoco.MjModel, index, scene, **kwargs) -> DistanceQuery:
        """The query between a model's robot geoms and its world geoms
        (``index``: its :class:`~cdslm_gym.sim.model.ModelIndex`), with the axial groups of
        ``scene``'s obstacles (:meth:`PipeSection.axial_groups
        <cdslm_gym.sim.scene.PipeSection.axial_groups>`, one per centre-line segment;
        :meth:`PlateWithHole.axial_groups <cdslm_gym.sim.scene.PlateWithHole.axial_groups>`).
        ``kwargs`` as the constructor's."""
        static = np.asarray(index.world_geoms, dtype=int)
        owner = list(index.world_geom_owner)
        groups = []
        if scene is not None:
            for obs in scene.obstacles:
                make = getattr(obs, "axial_groups", None)
                if make is None or obs.name not in owner:
                    continue
                first = owner.index(obs.name)
                count = owner.count(obs.name)
                for origin, direction, shapes in make():
                    shapes = np.asarray(shapes, dtype=int)
                    if shapes.size and shapes.max() >= count:
                        raise ValueError(f"obstacle {obs.name!r} has {count} geoms, its axial "
                                         f"group names shape {int(shapes.max())}")
                    groups.append((origin, direction, first + shapes))
        return cls(model, index.robot_geoms, static, groups=groups, **kwargs)

    def _kernel_arrays(self, data: mujoco.MjData, groups, pieces_per_radius: float) -> None:
        """The named structures of :mod:`cdslm_gym.sim._distance_kernels` (layouts there):
        ``geometry`` (fixed) and ``scratch`` (working arrays), from the static geoms' poses
        in ``data``."""
        m = self.model
        sph, sph_start, outer = _spheres(m, self.moving, pieces_per_radius)
        box, plane = _static_boxes(m, data, self.static)
        group_rows = _group_rows(groups, self.static.size)
        grp, grp_start, members, single = _group_rings(box, plane, group_rows)
        #: the kernels' fixed arrays, as a named structure (read-only use)
        self.geometry = _k.Geometry(self.moving.astype(np.int64), self.static.astype(np.int64),
                                    sph, sph_start, outer, box, plane, grp, grp_start,
                                    members, single)
        self._scratch_arrays()

    def _scratch_arrays(self) -> None:
        """The kernels' working arrays, fresh, for :attr:`geometry`."""
        g = self.geometry
        a, nb, n_sph = g.moving.shape[0], g.static.shape[0], g.sph.shape[0]
        grp, single = g.grp, g.single
        self._all_rows = np.arange(a, dtype=np.int64)
        #: the kernels' working arrays: per call, the memo of each moving geom's bounds to
        #: the groups and single boxes (kept from call to call), the candidates' outputs
        self.scratch = _k.Scratch(np.zeros((n_sph, 3)), np.zeros(n_sph),
                                  np.full((a, 3), np.nan),
                                  np.zeros((a, grp.shape[0] + single.size)),
                                  np.zeros(max(1, a * nb)),
                                  np.zeros((max(1, a * nb), 2), dtype=np.int64))
        self._hint = np.full(2, -1, dtype=np.int64)

    def candidates(self, data: mujoco.MjData, rows: np.ndarray | None, cutoff: float):
        """The pairs a search below ``cutoff`` (m) must measure: every (moving, static) pair
        of the moving geoms ``rows`` (indices into ``moving``, int64; None: all) whose lower
        bound is below ``max(cutoff, 0)``, nearest bound first, as ``(bounds (n,) m, pairs
        (n, 2) indices into moving and static)`` (views of buffers reused by the next
        call). A pair's bound is the larger of its moving geom's bounding sphere's and its
        smallest covering sphere's to the static box (``tests/oracles_sim.py`` computes them
        for all pairs in numpy); an axial group (a pipe segment's staves, a plate) is first
        bounded as a whole, from the solid of revolution around its axis that holds its
        boxes, and its boxes only where that bound is below the cutoff."""
        n = _k.candidates(data.geom_xpos, data.geom_xmat,
                          self._all_rows if rows is None else rows, float(cutoff),
                          *self.geometry, *self.scratch)
        return self.scratch.out_bound[:n], self.scratch.out_pair[:n]

    def nearest(self, data: mujoco.MjData, rows: np.ndarray | None, distmax: float,
                hint: tuple[int, int] | None = None):
        """The best-first search: ``(distance, (i, j))``, the smallest
        ``mj_geomDistance`` (m) between the moving geoms ``rows`` (indices into ``moving``;
        None: all) and the static geoms, or ``(distmax, None)`` if no pair is nearer than
        ``distmax``. The ``hint`` pair (indices into moving and static; a moving geom of
        ``rows``) is measured first; then the :meth:`candidates` below the best so far,
        nearest bound first, until a bound reaches it (or, for negative bounds, all of
        them). Compiled, MuJoCo called from the kernel (:func:`_distance_kernels.nearest
        <cdslm_gym.sim._distance_kernels.nearest>`), where :func:`c_geom_distance` finds
        MuJoCo's library; otherwise the same search with MuJoCo called from Python."""
        rows = self._all_rows if rows is None else np.ascontiguousarray(rows, dtype=np.int64)
        h = self._hint
        h[:] = (-1, -1) if hint is None else hint
        fn = c_geom_distance()
        if fn:
            # MjModel._address / MjData._address: the mujoco bindings' pointers to the C
            # structs (a third-party API, the only way to hand them to the C call)
            best = _k.nearest(fn, self.model._address, data._address, data.geom_xpos,
                              data.geom_xmat, rows, float(distmax), h, *self.geometry,
                              *self.scratch)
        else:
            best = self._nearest_py(data, rows, float(distmax), h)
        return (best, (int(h[0]), int(h[1]))) if best < distmax else (distmax, None)

    def nearest_two(self, data: mujoco.MjData, rows_a: np.ndarray, rows_b: np.ndarray,
                    distmax: float, hints: np.ndarray):
        """:meth:`nearest` of ``rows_a`` below ``distmax``, then of ``rows_b`` below what
        that found (both int64 arrays of indices into ``moving``), in one call of the
        compiled search: ``(d_a, d_b)`` (m; ``d_b`` is ``min(d_a, distmax)`` if no pair of
        ``rows_b`` is nearer). ``hints`` ``(2, 2)`` int64: the hint pairs of ``rows_a`` and
        of ``rows_b`` (``-1``: none), measured first and replaced by the nearest pairs
        found (:func:`new_hints`)."""
        fn = c_geom_distance()
        if fn:
            return _k.nearest_two(fn, self.model._address, data._address, data.geom_xpos,
                                  data.geom_xmat, rows_a, rows_b, float(distmax), hints,
                                  *self.geometry, *self.scratch)
        d_a = self._nearest_py(data, rows_a, float(distmax), hints[0])
        return d_a, self._nearest_py(data, rows_b, min(d_a, float(distmax)), hints[1])

    def _nearest_py(self, data, rows: np.ndarray, distmax: float, hint: np.ndarray) -> float:
        """:func:`_distance_kernels.nearest <cdslm_gym.sim._distance_kernels.nearest>` with
        ``mj_geomDistance`` called from Python (where :func:`c_geom_distance` is 0)."""
        m, ml, sl = self.model, self._moving_list, self._static_list
        best, found = distmax, None
        hi, hj = int(hint[0]), int(hint[1])
        if hi >= 0:
            d = mujoco.mj_geomDistance(m, data, ml[hi], sl[hj], best, None)
            if d < best:
                best, found = d, (hi, hj)
        bounds, pairs = self.candidates(data, rows, best)
        for b, (i, j) in zip(bounds.tolist(), pairs.tolist(), strict=True):
            if b >= best and b >= 0.0:
                break
            if i == hi and j == hj:
                continue  # measured above
            d = mujoco.mj_geomDistance(m, data, ml[i], sl[j], best, None)
            if d < best:
                best, found = d, (i, j)
        if found is not None:
            hint[:] = found
        return best

    def min_distance(self, data: mujoco.MjData, distmax: float):
        """Smallest signed distance (m) between the moving and the static geoms in ``data``
        (after ``mj_kinematics``), capped at ``distmax``, penetration depth included (the
        brute-force minimum of ``mj_geomDistance`` over all pairs, by :meth:`nearest`):
        ``(distance, moving geom id, static geom id, fromto (6,))`` (fromto: the nearest
        points on the moving geom, then on the static one, world m), or ``(distmax, -1,
        -1, None)`` if no pair is nearer."""
        if self.moving.size == 0 or self.static.size == 0:
            return distmax, -1, -1, None
        best, pair = self.nearest(data, None, distmax)
        if pair is None:
            return distmax, -1, -1, None
        ga, gb = self._moving_list[pair[0]], self._static_list[pair[1]]
        ft = np.zeros(6)
        d = mujoco.mj_geomDistance(self.model, data, ga, gb, distmax, ft)
        return d, ga, gb, ft
