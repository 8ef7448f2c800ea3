"""Reference paths with arc-length parametrisation (Sect. 3.1).

Every path is a smooth (or piecewise-linear) curve ``P(t)``, ``t`` in a closed
range, evaluated exactly wherever the library needs a point on it: the dense
polyline kept by each path only brackets roots and nearest points, which are
then refined on ``P`` itself. Lengths in metres.

* :class:`Path` - the base class (:mod:`cdslm_gym.core.path_base`);
* :class:`ParametricPath` - any vectorised ``func(t) -> (m, 3)``;
* :func:`spiral_path` - the paper's spiral, Eq. 12, in metres;
* :func:`helix_path`, :func:`line_path`, :func:`arc_path`, :func:`sine_path`;
* :class:`SplinePath` - a C2 cubic spline through waypoints;
* :class:`PolylinePath` - straight segments through vertices
  (the shapes: :mod:`cdslm_gym.core.path_shapes`).

Arc length ``s`` runs from 0 at ``P(t0)`` to :attr:`Path.length`. The library's
tip-following expects a path that starts at the entry port, the origin
(:meth:`Path.shifted` moves one there).
"""

from __future__ import annotations

from cdslm_gym.core import path_shapes
from cdslm_gym.core.path_base import ParametricPath, Path, with_recipe
from cdslm_gym.core.path_shapes import *  # noqa: F403  (the shapes, by their __all__)

# the shapes' names from their module's own list, so that the two lists cannot drift apart
__all__ = ["Path", "ParametricPath", *path_shapes.__all__, "with_recipe"]

#: The old private name, still imported by :mod:`cdslm_gym.courses.design` until it switches
#: to :func:`with_recipe`.
_with_recipe = with_recipe
