"""Sets from and to scenario-file dicts: ``set_from_dict`` (the inverse of ``Set.to_dict``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .convex import (
    Ball,
    Box,
    ConvexPolygon,
    ConvexSet,
    Ellipse,
    Ellipsoid,
    HalfSpace,
    Polytope,
    Set,
    convex_hull,
)
from .intersection import Intersection
from .nonconvex import Annulus, Polygon

# --------------------------------------------------------------------------------------------
# dict round trip, Assumption 1, regularity
# --------------------------------------------------------------------------------------------


def _hull_from_dict(d: Mapping[str, Any]) -> ConvexSet:
    if "points" in d:
        return convex_hull(d["points"])
    if "set" in d:
        s = set_from_dict(d["set"])
        return s if s.is_convex else s.convex_hull()  # type: ignore[return-value,attr-defined]
    raise ValueError(f"a hull dict needs 'points' or 'set', got keys {sorted(d)}")


_FROM_DICT: dict[str, Any] = {
    "ball": lambda d: Ball(d["center"], d["radius"]),
    "circle": lambda d: Ball(d["center"], d["radius"]),
    "disk": lambda d: Ball(d["center"], d["radius"]),
    "box": lambda d: Box(d["lo"], d["hi"]),
    "halfspace": lambda d: HalfSpace(d["a"], d["b"]),
    "polytope": lambda d: Polytope(d["A"], d["b"], d.get("tol", 1e-10), d.get("max_iter", 5000)),
    "polygon": lambda d: ConvexPolygon(d["vertices"]),
    "ellipsoid": lambda d: Ellipsoid(
        d["center"], d.get("semi_axes"), d.get("rotation"), axes_matrix=d.get("axes_matrix")
    ),
    "ellipse": lambda d: Ellipse(d["center"], d["semi_axes"], d.get("angle", 0.0)),
    "annulus": lambda d: Annulus(d["center"], d["r_in"], d["r_out"]),
    "nonconvex_polygon": lambda d: Polygon(d["vertices"]),
    "hull": _hull_from_dict,
    "intersection": lambda d: Intersection([set_from_dict(s) for s in d["sets"]]),
}


_BALL_KEYS = ("center", "radius")
_KEYS: dict[str, tuple[str, ...]] = {  # the keys each type reads (besides "type")
    "ball": _BALL_KEYS,
    "circle": _BALL_KEYS,
    "disk": _BALL_KEYS,
    "box": ("lo", "hi"),
    "halfspace": ("a", "b"),
    "polytope": ("A", "b", "tol", "max_iter"),
    "polygon": ("vertices",),
    "ellipsoid": ("center", "semi_axes", "rotation", "axes_matrix"),
    "ellipse": ("center", "semi_axes", "angle"),
    "annulus": ("center", "r_in", "r_out"),
    "nonconvex_polygon": ("vertices",),
    "hull": ("points", "set"),
    "intersection": ("sets",),
}


def set_from_dict(d: Mapping[str, Any]) -> Set:
    """Build a set from ``to_dict()`` output, e.g. ``{"type": "ball", "center": [0, 0], "radius": 3}``.

    Types: ball (alias circle, disk), box, halfspace, polytope, polygon (convex), ellipsoid,
    ellipse, annulus, nonconvex_polygon, hull (``points`` or ``set``), intersection.
    """
    if isinstance(d, Set):
        return d
    if not isinstance(d, Mapping) or "type" not in d:
        raise ValueError(f"d must be a mapping with a 'type' key, got {d!r}")
    kind = str(d["type"]).lower()
    if kind not in _FROM_DICT:
        raise ValueError(f"d['type'] must be one of {sorted(_FROM_DICT)}, got {d['type']!r}")
    unknown = sorted(str(k) for k in d if k != "type" and k not in _KEYS[kind])
    if unknown:
        raise ValueError(
            f"unknown key(s) {unknown} in a {kind!r} set dict; valid keys are "
            f"{['type', *_KEYS[kind]]}"
        )
    try:
        return _FROM_DICT[kind](d)
    except KeyError as exc:
        raise ValueError(
            f"a {kind!r} set dict needs key {exc.args[0]!r}, got keys {sorted(d)}"
        ) from exc
