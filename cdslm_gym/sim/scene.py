"""The world around the arm: a plain, validated scene description.

A :class:`Scene` holds obstacles (:class:`Sphere`, :class:`Box`, :class:`Cylinder`,
:class:`PlateWithHole`, :class:`PipeSection`), an optional floor, lights and cameras.
Obstacles are frozen dataclasses or plain dicts with a ``"type"`` key (for YAML), e.g.
``{"type": "sphere", "center": [0.3, 0, 0], "radius": 0.05}``. Every size must be
positive; a bad value raises ``ValueError`` naming the field (``"Sphere.radius must be
> 0.0, got -0.1"``). Whether an obstacle overlaps the arm's start configuration is
checked when the model is built (:func:`cdslm_gym.sim.build_model`).

All positions in the world frame (m): the entry port at the origin, feed along +x,
gravity along -z. Each obstacle becomes one static body of its name holding its geoms
(``name`` for a single geom, ``name_0``, ``name_1``, ... for a composite one).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import mujoco
import numpy as np

from cdslm_gym.core.validation import as_float_array, check_int, check_real

__all__ = [
    "Sphere",
    "Box",
    "Cylinder",
    "PlateWithHole",
    "PipeSection",
    "Obstacle",
    "Scene",
    "obstacle_from_dict",
    "obstacle_to_dict",
    "obstacle_kind",
    "OBSTACLE_KINDS",
    "to_plain",
]

_MAX_SIZE = 100.0  # m, the largest obstacle dimension accepted


class GeomShape(NamedTuple):
    """One primitive of an obstacle: MuJoCo type, size, position and orientation (world)."""

    type: mujoco.mjtGeom
    size: np.ndarray  # (3,) MuJoCo size parameters, m
    pos: np.ndarray  # (3,) m
    quat: np.ndarray  # (4,) w, x, y, z


def _vec3(name: str, value) -> tuple[float, float, float]:
    arr = as_float_array(name, value, last_dim=3, min_ndim=1)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    return tuple(float(v) for v in arr)


def _unit(name: str, value) -> tuple[float, float, float]:
    arr = np.asarray(_vec3(name, value))
    norm = float(np.linalg.norm(arr))
    if norm < 1e-12:
        raise ValueError(f"{name} must be a non-zero vector, got {arr.tolist()}")
    return tuple(float(v) for v in arr / norm)


def _size(name: str, value) -> float:
    return check_real(name, value, low=0.0, high=_MAX_SIZE, low_open=True)


def _name(cls: str, value) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise TypeError(f"{cls}.name must be a non-empty string or None, got {value!r}")
    return value


def _rgba(cls: str, value) -> tuple[float, float, float, float]:
    arr = as_float_array(f"{cls}.rgba", value, last_dim=4, min_ndim=1)
    if arr.shape != (4,) or np.any(arr < 0.0) or np.any(arr > 1.0):
        raise ValueError(f"{cls}.rgba must be 4 values in [0, 1], got {arr.tolist()}")
    return tuple(float(v) for v in arr)


def _quat_z_to(axis) -> np.ndarray:
    """Unit quaternion that turns the local z axis into ``axis`` (unit)."""
    q = np.zeros(4)
    mujoco.mju_quatZ2Vec(q, np.asarray(axis, dtype=np.float64))
    return q


def _quat_from_matrix(mat: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=np.float64).ravel())
    return q


def _perpendicular(axis: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to the unit vector ``axis`` (deterministic)."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    v = np.cross(helper, axis)
    return v / np.linalg.norm(v)


_DEFAULT_RGBA = (0.55, 0.45, 0.35, 1.0)

#: The obstacle kinds, by their ``"type"`` name in a dict (:func:`obstacle_from_dict`),
#: in the order registered: each kind is one class, registered once with
#: :func:`obstacle_kind` beside its code.
OBSTACLE_KINDS: dict[str, type] = {}


def obstacle_kind(name: str):
    """Class decorator: register an obstacle kind as ``name`` (its dict ``"type"``).

    The class is a frozen dataclass with ``name`` and ``rgba`` fields and ``shapes()`` (its
    MuJoCo geoms, :class:`GeomShape`); a classmethod ``from_fields(**fields)`` may take the
    dict's other entries where they are not just the dataclass's fields (``PipeSection``'s
    ``straight`` and ``bend``). The registry gives :func:`obstacle_from_dict`,
    :func:`obstacle_to_dict`, :class:`Scene`'s type check and the ``Obstacle`` union.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"obstacle kind name must be a non-empty str, got {name!r}")

    def register(cls: type) -> type:
        if name in OBSTACLE_KINDS:
            raise ValueError(f"obstacle kind {name!r} is registered twice "
                             f"({OBSTACLE_KINDS[name].__name__}, {cls.__name__})")
        OBSTACLE_KINDS[name] = cls
        cls.kind = name
        return cls

    return register


def to_plain(obj):
    """Tuples -> lists and numpy scalars/arrays -> Python floats/lists, recursively (a plain,
    YAML- and JSON-friendly value)."""
    if isinstance(obj, Mapping):
        return {str(k): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_plain(obj.tolist())
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj


@obstacle_kind("sphere")
@dataclass(frozen=True)
class Sphere:
    """A sphere. ``center`` (3,) m; ``radius`` m."""

    center: tuple[float, float, float]
    radius: float
    name: str | None = None
    rgba: tuple[float, float, float, float] = _DEFAULT_RGBA

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3("Sphere.center", self.center))
        object.__setattr__(self, "radius", _size("Sphere.radius", self.radius))
        object.__setattr__(self, "name", _name("Sphere", self.name))
        object.__setattr__(self, "rgba", _rgba("Sphere", self.rgba))

    def shapes(self) -> list[GeomShape]:
        """The MuJoCo primitives of this obstacle."""
        return [GeomShape(mujoco.mjtGeom.mjGEOM_SPHERE, np.array([self.radius, 0.0, 0.0]),
                          np.array(self.center), np.array([1.0, 0.0, 0.0, 0.0]))]


@obstacle_kind("box")
@dataclass(frozen=True)
class Box:
    """A box. ``center`` (3,) m; ``half_size`` (3,) m, half the side lengths along the box's
    own axes; ``quat`` (w, x, y, z) its orientation in the world (normalised here)."""

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    name: str | None = None
    rgba: tuple[float, float, float, float] = _DEFAULT_RGBA

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3("Box.center", self.center))
        hs = _vec3("Box.half_size", self.half_size)
        for axis, v in zip("xyz", hs, strict=True):
            _size(f"Box.half_size[{axis}]", v)
        object.__setattr__(self, "half_size", hs)
        q = as_float_array("Box.quat", self.quat, last_dim=4, min_ndim=1)
        if q.shape != (4,) or np.linalg.norm(q) < 1e-12:
            raise ValueError(f"Box.quat must be a non-zero (w, x, y, z), got {q.tolist()}")
        object.__setattr__(self, "quat", tuple(float(v) for v in q / np.linalg.norm(q)))
        object.__setattr__(self, "name", _name("Box", self.name))
        object.__setattr__(self, "rgba", _rgba("Box", self.rgba))

    def shapes(self) -> list[GeomShape]:
        """The MuJoCo primitives of this obstacle."""
        return [GeomShape(mujoco.mjtGeom.mjGEOM_BOX, np.array(self.half_size),
                          np.array(self.center), np.array(self.quat))]


@obstacle_kind("cylinder")
@dataclass(frozen=True)
class Cylinder:
    """A solid cylinder. ``center`` (3,) m; ``radius`` m; ``length`` m (full length);
    ``axis`` (3,) its direction (normalised here), default vertical."""

    center: tuple[float, float, float]
    radius: float
    length: float
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    name: str | None = None
    rgba: tuple[float, float, float, float] = _DEFAULT_RGBA

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3("Cylinder.center", self.center))
        object.__setattr__(self, "radius", _size("Cylinder.radius", self.radius))
        object.__setattr__(self, "length", _size("Cylinder.length", self.length))
        object.__setattr__(self, "axis", _unit("Cylinder.axis", self.axis))
        object.__setattr__(self, "name", _name("Cylinder", self.name))
        object.__setattr__(self, "rgba", _rgba("Cylinder", self.rgba))

    def shapes(self) -> list[GeomShape]:
        """The MuJoCo primitives of this obstacle."""
        return [GeomShape(mujoco.mjtGeom.mjGEOM_CYLINDER,
                          np.array([self.radius, self.length / 2, 0.0]),
                          np.array(self.center), _quat_z_to(self.axis))]


@obstacle_kind("plate_with_hole")
@dataclass(frozen=True)
class PlateWithHole:
    """A flat rectangular plate (a wall) with a circular hole through its centre.

    The plate lies in the plane through ``center`` with normal ``normal`` (the hole's
    axis); its ``height`` runs along the world z axis projected onto that plane (the world
    x axis where the normal is vertical) and its ``width`` along the third axis. Built from
    ``n_segments`` boxes around the hole, whose inner faces form a regular polygon with
    inradius ``hole_radius`` (the free opening contains the circle of that radius), and
    four boxes filling the rest of the plate.

    Attributes:
        center: (3,) m, the hole's centre.
        normal: (3,) the plate's normal (normalised here). Default +x (a wall across the feed).
        width, height: plate size, m; each must exceed ``2 * hole_radius * sqrt(2) /
            cos(pi / n_segments)`` so that the ring of boxes fits inside the plate.
        thickness: m.
        hole_radius: m.
        n_segments: boxes around the hole, 6..128. Default 16.
    """

    center: tuple[float, float, float]
    width: float
    height: float
    thickness: float
    hole_radius: float
    normal: tuple[float, float, float] = (1.0, 0.0, 0.0)
    n_segments: int = 16
    name: str | None = None
    rgba: tuple[float, float, float, float] = _DEFAULT_RGBA

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "center", _vec3("PlateWithHole.center", self.center))
        set_(self, "normal", _unit("PlateWithHole.normal", self.normal))
        for f in ("width", "height", "thickness", "hole_radius"):
            set_(self, f, _size(f"PlateWithHole.{f}", getattr(self, f)))
        set_(self, "n_segments", check_int("PlateWithHole.n_segments", self.n_segments,
                                           low=6, high=128))
        need = 2.0 * self._ring_outer()
        for f in ("width", "height"):
            if getattr(self, f) <= need:
                raise ValueError(
                    f"PlateWithHole.{f} must be > {need:.6g} m for hole_radius "
                    f"{self.hole_radius} m and n_segments {self.n_segments}, "
                    f"got {getattr(self, f)} m")
        set_(self, "name", _name("PlateWithHole", self.name))
        set_(self, "rgba", _rgba("PlateWithHole", self.rgba))

    def _ring_outer(self) -> float:
        # ring boxes reach from the hole to the corners of the square opening of half side
        # hole_radius, i.e. to hole_radius * sqrt(2) in the middle of their outer face
        return self.hole_radius * math.sqrt(2.0) / math.cos(math.pi / self.n_segments)

    def _frame(self) -> np.ndarray:
        """Columns: width axis, height axis, normal."""
        n = np.asarray(self.normal)
        up = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
        v = up - np.dot(up, n) * n
        v /= np.linalg.norm(v)
        u = np.cross(v, n)
        return np.stack([u, v, n], axis=1)

    def axial_groups(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """``[(origin (3,) m, unit normal (3,), shape indices)]``: every box of the plate
        (the ring and the frame) lies in the slab about this axis outside the hole, which
        lets a distance query bound them together
        (:class:`~cdslm_gym.sim.distance.DistanceQuery`)."""
        n = np.asarray(self.normal, dtype=float)
        return [(np.asarray(self.center, dtype=float), n / np.linalg.norm(n),
                 np.arange(self.n_segments + 4))]

    def shapes(self) -> list[GeomShape]:
        """The MuJoCo primitives of this obstacle."""
        frame = self._frame()
        c = np.asarray(self.center)
        t2 = self.thickness / 2
        rh, nseg = self.hole_radius, self.n_segments
        sq = rh  # half side of the square opening that the ring fills
        out = []
        # ring: box j spans radially [rh, rh*sqrt(2)] at angle phi_j, tangential half width
        # rh*sqrt(2)*tan(pi/n) so that neighbours meet at the outer radius
        r_out = rh * math.sqrt(2.0)
        half_t = r_out * math.tan(math.pi / nseg)
        for j in range(nseg):
            phi = 2.0 * math.pi * j / nseg
            radial = np.array([math.cos(phi), math.sin(phi), 0.0])
            tangent = np.array([-math.sin(phi), math.cos(phi), 0.0])
            local = np.stack([radial, tangent, [0.0, 0.0, 1.0]], axis=1)
            mat = frame @ local
            pos = c + frame @ (radial * (rh + r_out) / 2)
            out.append(GeomShape(mujoco.mjtGeom.mjGEOM_BOX,
                                 np.array([(r_out - rh) / 2, half_t, t2]), pos,
                                 _quat_from_matrix(mat)))
        # frame of four boxes around the square opening [-sq, sq]^2
        hw, hh = self.width / 2, self.height / 2
        qf = _quat_from_matrix(frame)
        for sign in (1.0, -1.0):
            # top / bottom strips over the full width
            pos = c + frame @ np.array([0.0, sign * (sq + hh) / 2, 0.0])
            out.append(GeomShape(mujoco.mjtGeom.mjGEOM_BOX,
                                 np.array([hw, (hh - sq) / 2, t2]), pos, qf))
        for sign in (1.0, -1.0):
            # left / right strips between them
            pos = c + frame @ np.array([sign * (sq + hw) / 2, 0.0, 0.0])
            out.append(GeomShape(mujoco.mjtGeom.mjGEOM_BOX,
                                 np.array([(hw - sq) / 2, sq, t2]), pos, qf))
        return out


@obstacle_kind("pipe_section")
@dataclass(frozen=True)
class PipeSection:
    """A pipe along a polyline centre line, straight or bent, built from wall staves.

    Each segment of the centre line carries ``n_staves`` boxes whose inner faces form a
    regular polygon of inradius ``inner_radius`` around it; the staves are lengthened at
    each end by ``e = (inner_radius + wall_thickness) * tan(turn / 2)``, ``turn`` the angle
    between neighbouring segments, to close the wall on the outside of a bend. On its
    inside, near a corner, a stave then reaches into the neighbouring segment's bore by up
    to ``inner_radius * (1 - cos(turn)) + e * sin(turn)`` (0.9 mm for a 50 mm bore and
    7.5 deg per segment, :meth:`bore_loss`). Frames are carried along the line by parallel
    transport, so the staves line up.
    Use :meth:`straight` and :meth:`bend` to build the centre line.

    Attributes:
        centerline: (m, 3) points, m >= 2, m; consecutive points distinct, turns below 45 deg.
        inner_radius: bore radius, m.
        wall_thickness: m.
        n_staves: staves around the bore, 6..64. Default 12.
    """

    centerline: tuple[tuple[float, float, float], ...]
    inner_radius: float
    wall_thickness: float
    n_staves: int = 12
    name: str | None = None
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.65, 0.6)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        pts = as_float_array("PipeSection.centerline", self.centerline, last_dim=3, min_ndim=2)
        if pts.ndim != 2 or pts.shape[0] < 2:
            raise ValueError(f"PipeSection.centerline must have shape (m, 3) with m >= 2, "
                             f"got {pts.shape}")
        seg = np.diff(pts, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        if np.any(lengths < 1e-9):
            raise ValueError(f"PipeSection.centerline has coincident consecutive points "
                             f"at index {int(np.argmin(lengths))}")
        dirs = seg / lengths[:, None]
        cos_turn = np.clip(np.sum(dirs[1:] * dirs[:-1], axis=1), -1.0, 1.0)
        if cos_turn.size and np.any(cos_turn < math.cos(math.radians(45.0))):
            i = int(np.argmin(cos_turn))
            raise ValueError(
                f"PipeSection.centerline turns by {math.degrees(math.acos(cos_turn[i])):.1f} "
                f"deg at point {i + 1}; at most 45 deg per point (add points)")
        set_(self, "centerline", tuple(tuple(float(v) for v in p) for p in pts))
        set_(self, "inner_radius", _size("PipeSection.inner_radius", self.inner_radius))
        set_(self, "wall_thickness", _size("PipeSection.wall_thickness", self.wall_thickness))
        set_(self, "n_staves", check_int("PipeSection.n_staves", self.n_staves, low=6, high=64))
        set_(self, "name", _name("PipeSection", self.name))
        set_(self, "rgba", _rgba("PipeSection", self.rgba))

    def bore_loss(self) -> float:
        """Largest reach (m) of a stave into a neighbouring segment's bore at a bend's inside,
        ``inner_radius (1 - cos(turn)) + (inner_radius + wall_thickness) tan(turn / 2)
        sin(turn)`` at the sharpest turn of the centre line; 0 for a straight pipe."""
        dirs = np.diff(np.asarray(self.centerline), axis=0)
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        if len(dirs) < 2:
            return 0.0
        turn = float(np.arccos(np.clip(np.sum(dirs[1:] * dirs[:-1], axis=1), -1, 1)).max())
        r, t = self.inner_radius, self.wall_thickness
        return r * (1 - math.cos(turn)) + (r + t) * math.tan(turn / 2) * math.sin(turn)

    @classmethod
    def from_fields(cls, **fields) -> PipeSection:
        """From a dict's entries (:func:`obstacle_from_dict`): the dataclass's fields, or
        ``straight={start, end}`` (:meth:`straight`) or ``bend={...}`` (:meth:`bend`) with
        the other fields."""
        if "straight" in fields:
            return cls.straight(**fields.pop("straight"), **fields)
        if "bend" in fields:
            return cls.bend(**fields.pop("bend"), **fields)
        return cls(**fields)

    @classmethod
    def straight(cls, start, end, *, inner_radius: float, wall_thickness: float,
                 **kwargs) -> PipeSection:
        """A straight pipe from ``start`` (3,) to ``end`` (3,), m."""
        return cls((tuple(start), tuple(end)), inner_radius, wall_thickness, **kwargs)

    @classmethod
    def bend(cls, start, direction, toward, *, bend_radius: float, bend_angle: float,
             inner_radius: float, wall_thickness: float, before: float = 0.0,
             after: float = 0.0, n_segments: int | None = None, **kwargs) -> PipeSection:
        """A pipe bend: ``before`` m straight from ``start`` along ``direction``, then an arc
        of ``bend_radius`` m through ``bend_angle`` rad turning toward ``toward`` (its
        component across ``direction``), then ``after`` m straight.

        ``n_segments`` chords on the arc, default one per 7.5 deg.
        """
        p0 = np.asarray(_vec3("PipeSection.start", start))
        d = np.asarray(_unit("PipeSection.direction", direction))
        t = np.asarray(_vec3("PipeSection.toward", toward))
        t = t - np.dot(t, d) * d
        if np.linalg.norm(t) < 1e-12:
            raise ValueError("PipeSection.toward must not be parallel to direction")
        t /= np.linalg.norm(t)
        rb = _size("PipeSection.bend_radius", bend_radius)
        ang = check_real("PipeSection.bend_angle", bend_angle, low=0.0, high=math.pi,
                         low_open=True)
        if rb <= inner_radius + wall_thickness:
            raise ValueError(f"PipeSection.bend_radius must be > inner_radius + wall_thickness "
                             f"= {inner_radius + wall_thickness} m, got {rb} m")
        before = check_real("PipeSection.before", before, low=0.0, high=_MAX_SIZE)
        after = check_real("PipeSection.after", after, low=0.0, high=_MAX_SIZE)
        if n_segments is None:
            n_segments = max(2, math.ceil(ang / math.radians(7.5)))
        n_segments = check_int("PipeSection.n_segments", n_segments, low=1, high=1000)
        pts = [p0] if before > 0.0 else []
        a0 = p0 + before * d
        phi = np.linspace(0.0, ang, n_segments + 1)
        arc = a0 + rb * np.sin(phi)[:, None] * d + rb * (1.0 - np.cos(phi))[:, None] * t
        pts.extend(arc)
        if after > 0.0:
            d_end = np.cos(ang) * d + np.sin(ang) * t
            pts.append(arc[-1] + after * d_end)
        return cls(tuple(tuple(p) for p in pts), inner_radius, wall_thickness, **kwargs)

    def axial_groups(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """``[(origin (3,) m, unit direction (3,), shape indices)]``, one per centre-line
        segment: the segment's start and direction and its ``n_staves`` staves (shapes
        ``i n_staves .. (i + 1) n_staves - 1`` of :meth:`shapes`), which lie around that
        axis and let a distance query bound them together
        (:class:`~cdslm_gym.sim.distance.DistanceQuery`)."""
        pts = np.asarray(self.centerline)
        seg = np.diff(pts, axis=0)
        dirs = seg / np.linalg.norm(seg, axis=1)[:, None]
        nst = self.n_staves
        return [(pts[i].copy(), dirs[i].copy(), np.arange(i * nst, (i + 1) * nst))
                for i in range(len(dirs))]

    def shapes(self) -> list[GeomShape]:
        """The MuJoCo primitives of this obstacle."""
        pts = np.asarray(self.centerline)
        seg = np.diff(pts, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        dirs = seg / lengths[:, None]
        r, t, nst = self.inner_radius, self.wall_thickness, self.n_staves
        half_w = (r + t) * math.tan(math.pi / nst)
        # turn angle at each interior point, the stave extension either side
        cos_turn = np.clip(np.sum(dirs[1:] * dirs[:-1], axis=1), -1.0, 1.0)
        ext_at = (r + t) * np.tan(np.arccos(cos_turn) / 2)
        ext = np.zeros((len(dirs), 2))
        ext[1:, 0] = ext_at
        ext[:-1, 1] = ext_at
        e1 = _perpendicular(dirs[0])
        out = []
        phis = [2.0 * math.pi * j / nst for j in range(nst)]
        cos_phi = np.array([math.cos(phi) for phi in phis])[:, None]  # (nst, 1)
        sin_phi = np.array([math.sin(phi) for phi in phis])[:, None]
        box = mujoco.mjtGeom.mjGEOM_BOX
        for i, a in enumerate(dirs):
            if i > 0:
                # parallel transport of e1 from dirs[i-1] to a (Rodrigues)
                b = dirs[i - 1]
                v = np.cross(b, a)
                s, c = np.linalg.norm(v), float(np.dot(b, a))
                if s > 1e-12:
                    k = v / s
                    e1 = e1 * c + np.cross(k, e1) * s + k * np.dot(k, e1) * (1 - c)
                e1 = e1 - np.dot(e1, a) * a
                e1 /= np.linalg.norm(e1)
            e2 = np.cross(a, e1)
            lo, hi = -ext[i, 0], lengths[i] + ext[i, 1]
            mid = pts[i] + a * (lo + hi) / 2
            # the segment's nst staves at once: radial (nst, 3), frames (nst, 3, 3)
            radial = cos_phi * e1 + sin_phi * e2
            tangent = np.cross(radial, a)  # (tangent, radial, a) right-handed
            mats = np.stack([tangent, radial, np.broadcast_to(a, radial.shape)], axis=2)
            centres = mid + radial * (r + t / 2)
            size = np.array([half_w, t / 2, (hi - lo) / 2])
            for j in range(nst):
                out.append(GeomShape(box, size.copy(), centres[j], _quat_from_matrix(mats[j])))
        return out


Obstacle = Sphere | Box | Cylinder | PlateWithHole | PipeSection  # the type hint


def obstacle_from_dict(spec: dict) -> Obstacle:
    """An obstacle from a plain dict: ``{"type": <a name of OBSTACLE_KINDS: "sphere" |
    "box" | "cylinder" | "plate_with_hole" | "pipe_section">, <the dataclass's fields>}``. A
    pipe may instead give ``"straight": {start, end}`` or ``"bend": {<PipeSection.bend's
    arguments>}``."""
    if not isinstance(spec, dict):
        raise TypeError(f"an obstacle must be a dataclass or a dict, got {type(spec).__name__}")
    spec = dict(spec)
    kind = spec.pop("type", None)
    if kind not in OBSTACLE_KINDS:
        raise ValueError(f"obstacle type must be one of {sorted(OBSTACLE_KINDS)}, got "
                         f"{kind!r}")
    cls = OBSTACLE_KINDS[kind]
    try:
        return getattr(cls, "from_fields", cls)(**spec)
    except TypeError as exc:
        raise TypeError(f"bad fields for obstacle type {kind!r}: {exc}") from exc


def obstacle_to_dict(obstacle) -> dict:
    """An obstacle as a plain YAML-friendly dict with a ``"type"`` key, the inverse of
    :func:`obstacle_from_dict`."""
    if not isinstance(obstacle, tuple(OBSTACLE_KINDS.values())):
        raise TypeError(f"obstacle must be one of "
                        f"{[c.__name__ for c in OBSTACLE_KINDS.values()]}, "
                        f"got {type(obstacle).__name__}")
    return {"type": obstacle.kind, **to_plain(dataclasses.asdict(obstacle))}


@dataclass(frozen=True)
class Scene:
    """The world part of the model (the robot part is built from :class:`RobotConfig`).

    Attributes:
        obstacles: obstacles (dataclasses or dicts, see :func:`obstacle_from_dict`); each
            gets a unique name, ``obstacle_{i}`` where none is given.
        floor: height z (m) of a floor plane, or None for none (default).
        lights: add a key light and a fill light. Default True.
    """

    obstacles: tuple[Obstacle, ...] = field(default_factory=tuple)
    floor: float | None = None
    lights: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.obstacles, dict | str) or not hasattr(self.obstacles, "__iter__"):
            raise TypeError(f"Scene.obstacles must be a sequence of obstacles, "
                            f"got {type(self.obstacles).__name__}")
        obs = []
        seen = set()
        for i, o in enumerate(self.obstacles):
            if isinstance(o, dict):
                o = obstacle_from_dict(o)
            elif not isinstance(o, tuple(OBSTACLE_KINDS.values())):
                raise TypeError(f"Scene.obstacles[{i}] must be an obstacle or a dict, "
                                f"got {type(o).__name__}")
            if o.name is None:
                o = replace(o, name=f"obstacle_{i}")
            if o.name in seen:
                raise ValueError(f"Scene.obstacles[{i}].name {o.name!r} is used twice")
            seen.add(o.name)
            obs.append(o)
        object.__setattr__(self, "obstacles", tuple(obs))
        if self.floor is not None:
            object.__setattr__(self, "floor", check_real("Scene.floor", self.floor,
                                                         low=-_MAX_SIZE, high=_MAX_SIZE))
        if not isinstance(self.lights, bool):
            raise TypeError(f"Scene.lights must be a bool, got {self.lights!r}")
