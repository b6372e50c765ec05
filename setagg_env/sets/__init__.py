"""Local sets X_i, their projections, and the group target X_0 = ∩ X_i.

Every set ``S`` has ``dim``, ``is_convex``, ``project(x)`` ``(..., dim) -> (..., dim)`` (a nearest
point), ``offset(x) = x - project(x)``, ``distance(x)``, ``contains(x, tol)``, ``translate(shift)``,
``outline(num)`` (2-D), ``bounds()`` and ``to_dict()``; :func:`set_from_dict` inverts ``to_dict``.

Each set type has a *kernel* that projects ``(..., k, dim)`` points onto ``k`` sets of that type at
once, from stacked parameters. A single set uses its kernel with ``k = 1``; :class:`AgentSets`
groups the agents' sets by type and runs one kernel per type, so nothing loops over agents or
points (only over set types, iterations and constraints).

NaN rule (docs/spec.md §7): the methods of a set (``project``, ``offset``, ``distance``,
``contains``, X_0's included) are public entry points and refuse NaN/inf points with a
``ValueError`` naming ``x``; :class:`AgentSets` and the kernels are the batched inner loop of
every integrator and pass NaN through (NaN in, NaN out), checking only shapes.
"""

from __future__ import annotations

from .agent_sets import AgentSets
from .convex import (
    Ball,
    Box,
    ConvexPolygon,
    ConvexSet,
    Ellipse,
    Ellipsoid,
    HalfSpace,
    NonConvexSet,
    Polytope,
    Set,
    convex_hull,
)
from .intersection import Intersection, check_assumption1, regularity_constant
from .io import set_from_dict
from .kernels import ball_offset_factor, box_project, edge_cross, segment_param
from .nonconvex import Annulus, Polygon

__all__ = [
    "Set",
    "ConvexSet",
    "NonConvexSet",
    "Ball",
    "Box",
    "HalfSpace",
    "Polytope",
    "ConvexPolygon",
    "Ellipsoid",
    "Ellipse",
    "Annulus",
    "Polygon",
    "Intersection",
    "AgentSets",
    "convex_hull",
    "set_from_dict",
    "check_assumption1",
    "regularity_constant",
    "ball_offset_factor",
    "box_project",
    "edge_cross",
    "segment_param",
]
