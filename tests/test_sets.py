"""Tests for setagg_env.sets: projection properties, independent solvers, batching, checks."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.optimize import minimize

from setagg_env import sets as S
from setagg_env.sets import (
    AgentSets,
    Annulus,
    Ball,
    Box,
    ConvexPolygon,
    Ellipse,
    Ellipsoid,
    HalfSpace,
    Intersection,
    Polygon,
    Polytope,
    check_assumption1,
    convex_hull,
    regularity_constant,
    set_from_dict,
)

PAPER_CENTERS = [
    (1.5, 1.5),
    (-1.5, -1.5),
    (1.5, 1.5),
    (0, -1.5),
    (0, -1.5),
    (-1.5, -1.5),
    (1, 1),
    (-1.5, -1.5),
]
PAPER_BOXES = [
    ((-2, 2), (-1, 3)),
    ((-3, 1), (-2, 2)),
    ((-1, 3), (-2, 2)),
    ((-2, 2), (-3, 1)),
    ((-1.5, 2.5), (-2.5, 1.5)),
    ((-2.5, 1.5), (-1.5, 2.5)),
    ((-1, 2), (-2, 1)),
    ((-2, 1), (-1, 2)),
]


def paper_disks() -> list[Ball]:
    return [Ball(c, 3.0) for c in PAPER_CENTERS]


def paper_boxes() -> list[Box]:
    return [Box([xr[0], yr[0]], [xr[1], yr[1]]) for xr, yr in PAPER_BOXES]


def _rot3(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q


def _ngon(k: int, r: float = 2.0, c=(0.3, -0.2)) -> np.ndarray:
    th = 2 * np.pi * np.arange(k) / k + 0.1
    return np.asarray(c) + r * np.stack([np.cos(th), np.sin(th)], 1)


def _h_ngon(k: int) -> Polytope:
    return ConvexPolygon(_ngon(k)).to_polytope()


_RNG = np.random.default_rng(42)
CONVEX = {
    "ball2": Ball([0.5, -0.2], 1.5),
    "ball3": Ball([0.0, 1.0, -1.0], 2.0),
    "box2": Box([-1, -2], [2, 1]),
    "box3": Box([-1, -1, 0], [1, 2, 0.5]),
    "halfspace": HalfSpace([1.0, 2.0], 0.5),
    "triangle_H": Polytope([[1, 0], [0, 1], [-1, -1]], [1, 1, 1]),
    "wedge_unbounded": Polytope([[1, 1], [1, -1]], [1, 0.5]),
    "ngon48_H": _h_ngon(48),
    "poly3": convex_hull(_RNG.normal(size=(30, 3))),
    "pentagon": ConvexPolygon(_ngon(5)),
    "ellipse": Ellipse([0.3, 0.1], [2.0, 0.5], 0.7),
    "ellipsoid3": Ellipsoid([1, 0, -1], [3.0, 1.0, 0.2], _rot3(1)),
    "ellipsoid_axes": Ellipsoid([0, 0], axes_matrix=[[2.0, 0.5], [0.0, 0.3]]),
    "intersection_balls": Intersection(
        [Ball([0, 0], 2), Ball([1.5, 0.5], 2), Box([-3, -1], [3, 3])]
    ),
}
NONCONVEX = {
    "annulus": Annulus([1.0, -1.0], 2.0, 3.0),
    "annulus3": Annulus([0, 0, 0], 1.0, 1.5),
    "L_polygon": Polygon([[0, 0], [3, 0], [3, 1], [1, 1], [1, 3], [0, 3]]),
    "star": Polygon(
        [
            [np.cos(t) * (2 if i % 2 == 0 else 0.8), np.sin(t) * (2 if i % 2 == 0 else 0.8)]
            for i, t in enumerate(np.linspace(0, 2 * np.pi, 11)[:-1])
        ]
    ),
}
ALL = {**CONVEX, **NONCONVEX}
SETTINGS = settings(max_examples=20, deadline=None)


def points(dim: int, k: int = 6, lim: float = 8.0):
    return hnp.arrays(
        np.float64, (k, dim), elements=st.floats(-lim, lim, allow_nan=False, width=64)
    )


def samples_in(s, k: int = 200, seed: int = 0) -> np.ndarray:
    """Points of s: projections of random points plus random interior points."""
    rng = np.random.default_rng(seed)
    lo, hi = s.bounds()
    lo = np.where(np.isfinite(lo), lo, -6.0)
    hi = np.where(np.isfinite(hi), hi, 6.0)
    x = rng.uniform(lo - 1, hi + 1, size=(4 * k, s.dim))
    inside = x[s.contains(x, tol=0.0)]
    return np.vstack([s.project(x[:k]), inside[:k]])


# --------------------------------------------------------------------------- properties


@pytest.mark.parametrize("name", list(ALL))
@SETTINGS
@given(data=st.data())
def test_projection_idempotent_and_in_set(name, data):
    s = ALL[name]
    x = data.draw(points(s.dim))
    y = s.project(x)
    assert y.shape == x.shape
    assert np.all(s.contains(y, tol=1e-8))
    np.testing.assert_allclose(s.project(y), y, atol=1e-8)
    np.testing.assert_allclose(s.distance(y), 0.0, atol=1e-8)
    np.testing.assert_allclose(s.offset(x), x - y, atol=1e-12)
    np.testing.assert_allclose(s.distance(x), np.linalg.norm(x - y, axis=-1), atol=1e-9)


@pytest.mark.parametrize("name", list(CONVEX))
@SETTINGS
@given(data=st.data())
def test_convex_projection_nonexpansive_and_variational(name, data):
    s = CONVEX[name]
    x = data.draw(points(s.dim))
    z = data.draw(points(s.dim))
    px, pz = s.project(x), s.project(z)
    assert np.all(np.linalg.norm(px - pz, axis=-1) <= np.linalg.norm(x - z, axis=-1) + 1e-8)
    ys = samples_in(s, k=100)
    vi = np.einsum("pi,pqi->pq", px - x, px[:, None, :] - ys[None, :, :])
    assert vi.max() <= 1e-7


@pytest.mark.parametrize("name", list(ALL))
def test_distance_zero_inside_and_contains(name):
    s = ALL[name]
    ys = samples_in(s, k=100, seed=3)
    assert np.all(s.contains(ys, tol=1e-8))
    np.testing.assert_allclose(s.distance(ys), 0.0, atol=1e-8)
    far = s.project(np.zeros(s.dim)) + 1e3 * np.eye(s.dim)[0]
    assert not (s.is_bounded() and s.contains(far))


@pytest.mark.parametrize("name", list(ALL))
def test_batched_shapes(name):
    s = ALL[name]
    x = np.random.default_rng(0).normal(size=(3, 4, s.dim)) * 4
    y = s.project(x)
    assert y.shape == x.shape and s.distance(x).shape == (3, 4) and s.contains(x).shape == (3, 4)
    np.testing.assert_allclose(y[1, 2], s.project(x[1, 2]), atol=1e-10)
    with pytest.raises(ValueError, match="x must have shape"):
        s.project(np.zeros((2, s.dim + 1)))


@pytest.mark.parametrize("name", list(ALL))
def test_translate(name):
    s = ALL[name]
    c = np.arange(1, s.dim + 1) * 0.7
    t = s.translate(c)
    assert type(t) is type(s)
    x = np.random.default_rng(1).normal(size=(20, s.dim)) * 4
    np.testing.assert_allclose(t.project(x), s.project(x - c) + c, atol=1e-8)


@pytest.mark.parametrize("name", list(ALL))
def test_bounds_and_outline(name):
    s = ALL[name]
    lo, hi = s.bounds()
    ys = samples_in(s, k=100)
    assert np.all(ys >= lo - 1e-8) and np.all(ys <= hi + 1e-8)
    if s.dim != 2:
        with pytest.raises(ValueError, match="2-D"):
            s.outline()
        return
    out = s.outline(64)
    assert out.ndim == 2 and out.shape[1] == 2 and len(out) >= 4
    np.testing.assert_allclose(out[0], out[-1])
    if s.is_bounded() and not isinstance(s, Intersection):  # vertices lie on the set
        assert np.all(s.contains(out, tol=1e-8))


# --------------------------------------------------------------------------- independent solvers


def slsqp_project(x: np.ndarray, cons) -> np.ndarray:
    res = minimize(
        lambda y: 0.5 * np.sum((y - x) ** 2),
        x.copy(),
        jac=lambda y: y - x,
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 1000},
    )
    return res.x


def poly_cons(A, b):
    A, b = np.asarray(A, float), np.asarray(b, float)
    return [{"type": "ineq", "fun": lambda y: b - A @ y, "jac": lambda y: -A}]


@pytest.mark.parametrize("name", ["triangle_H", "wedge_unbounded", "ngon48_H", "poly3"])
def test_polytope_matches_slsqp(name):
    P = CONVEX[name]
    x = np.random.default_rng(5).normal(size=(40, P.dim)) * 5
    y = P.project(x)
    ref = np.array([slsqp_project(xi, poly_cons(P.A, P.b)) for xi in x])
    # our answer is never worse than SLSQP's and agrees with it
    assert np.all(np.linalg.norm(y - x, axis=1) <= np.linalg.norm(ref - x, axis=1) + 1e-9)
    np.testing.assert_allclose(y, ref, atol=1e-6)
    # KKT accuracy: feasible to 1e-10
    assert np.max(P._An @ y.T - P._bn[:, None]) <= 1e-10


def test_polytope_high_accuracy_degenerate_vertex():
    # three constraints through the same vertex and nearly parallel faces
    A = [[1, 0], [0, 1], [1, 1], [1, 0.999]]
    P = Polytope(A, [1, 1, 2, 1.999])
    y = P.project(np.array([[5.0, 5.0], [3.0, 0.2]]))
    np.testing.assert_allclose(y, [[1, 1], [1, 0.2]], atol=1e-10)


def test_polytope_random_many_constraints_vs_slsqp():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(25, 2))
    P = Polytope(A, np.ones(25))
    x = rng.normal(size=(30, 2)) * 6
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        y = P.project(x)
    ref = np.array([slsqp_project(xi, poly_cons(A, np.ones(25))) for xi in x])
    np.testing.assert_allclose(y, ref, atol=1e-6)


def test_convex_polygon_matches_polytope_and_brute_force():
    V = _ngon(7, r=1.7, c=(0.2, 0.4))
    C = ConvexPolygon(V)
    P = C.to_polytope()
    x = np.random.default_rng(2).normal(size=(200, 2)) * 4
    np.testing.assert_allclose(C.project(x), P.project(x), atol=1e-9)
    ring = np.vstack([V, V[:1]])
    t = np.linspace(0, 1, 4001)[:, None]
    dense = np.vstack([a + t * (b - a) for a, b in zip(ring[:-1], ring[1:], strict=True)])
    out = ~C.contains(x, tol=0.0)
    brute = np.min(np.linalg.norm(x[out, None] - dense[None], axis=-1), axis=1)
    np.testing.assert_allclose(C.distance(x[out]), brute, atol=2e-3)
    assert np.all(C.distance(x[out]) <= brute + 1e-12)
    # clockwise input, same set
    np.testing.assert_allclose(ConvexPolygon(V[::-1]).project(x), C.project(x), atol=1e-12)


def test_ellipsoid_matches_slsqp():
    for E in (CONVEX["ellipse"], CONVEX["ellipsoid3"], CONVEX["ellipsoid_axes"]):
        R, a, c = E.rotation, E.semi_axes, E.center

        def g(y, R=R, a=a, c=c):
            return 1.0 - np.sum(((R.T @ (y - c)) / a) ** 2)

        x = np.random.default_rng(3).normal(size=(25, E.dim)) * 6
        x = np.vstack([x, x * 1e3, c + 1e-3 * x])  # far away and near the centre
        y = E.project(x)
        ref = np.array([slsqp_project(xi, [{"type": "ineq", "fun": g}]) for xi in x])
        d, dref = np.linalg.norm(y - x, axis=1), np.linalg.norm(ref - x, axis=1)
        assert np.all(d <= dref + 1e-7 * (1 + dref))
        np.testing.assert_allclose(y[:25], ref[:25], atol=1e-5)


def test_ellipsoid_axes_matrix_equals_image_of_ball():
    Sm = np.array([[2.0, 0.5], [0.0, 0.3]])
    E = Ellipsoid([0, 0], axes_matrix=Sm)
    u = _ngon(50, 1.0, (0, 0))
    assert np.all(E.contains(u @ Sm.T, tol=1e-9))
    assert not np.any(E.contains(1.01 * u @ Sm.T))


def test_intersection_boxes_closed_form_and_qp():
    X0 = Intersection(paper_boxes())
    assert len(X0._parts) == 1 and isinstance(X0._parts[0], Box)
    lo, hi = X0.bounds()
    np.testing.assert_allclose(lo, [-1, -1])
    np.testing.assert_allclose(hi, [1, 1])
    x = np.random.default_rng(0).normal(size=(30, 2)) * 5
    np.testing.assert_allclose(X0.project(x), np.clip(x, -1, 1))
    A = np.vstack([np.eye(2), -np.eye(2)])
    for xi, yi in zip(x[:10], X0.project(x[:10]), strict=True):
        cons = []
        for b in paper_boxes():
            cons += poly_cons(A, np.concatenate([b.hi, -b.lo]))
        np.testing.assert_allclose(yi, slsqp_project(xi, cons), atol=1e-7)


@pytest.mark.parametrize("case", ["balls", "balls+polytope", "ellipse+halfspace"])
def test_intersection_dykstra_matches_slsqp(case):
    if case == "balls":
        sets = paper_disks()
    elif case == "balls+polytope":
        sets = [
            Ball([0, 0], 2),
            Ball([1.5, 0.5], 2),
            Polytope([[1, 1], [-1, 2]], [1.5, 2]),
            Box([-3, -1], [3, 3]),
        ]
    else:
        sets = [Ellipse([0, 0], [3, 1], 0.5), HalfSpace([1, 0], 0.5), Ball([0.5, 0], 2)]
    X0 = Intersection(sets)
    cons = []
    for s in sets:
        if isinstance(s, Ball):
            cons.append(
                {"type": "ineq", "fun": lambda y, s=s: s.radius**2 - np.sum((y - s.center) ** 2)}
            )
        elif isinstance(s, Ellipse):
            cons.append(
                {
                    "type": "ineq",
                    "fun": lambda y, s=s: (
                        1 - np.sum(((s.rotation.T @ (y - s.center)) / s.semi_axes) ** 2)
                    ),
                }
            )
        else:
            A, b = s._halfspaces()
            cons += poly_cons(A, b)
    x = np.random.default_rng(4).normal(size=(20, 2)) * 6
    y = X0.project(x)
    assert np.all(X0.contains(y, tol=1e-8))
    ref = np.array([slsqp_project(xi, cons) for xi in x])
    np.testing.assert_allclose(y, ref, atol=1e-6)
    np.testing.assert_allclose(X0.distance(x), np.linalg.norm(x - ref, axis=1), atol=1e-6)
    # batched over leading axes
    np.testing.assert_allclose(X0.project(x.reshape(4, 5, 2)), y.reshape(4, 5, 2))


def test_intersection_misc():
    X0 = Intersection(paper_disks())
    assert not X0.is_empty()
    c = X0.chebyshev_point()
    assert X0.contains(c) and np.all([s.distance(c) == 0 for s in paper_disks()])
    lo, hi = X0.bounds()
    assert np.all(lo <= c) and np.all(c <= hi)
    ring = X0.outline(256)
    np.testing.assert_allclose(ring[0], ring[-1])
    assert np.all(X0.contains(ring, tol=1e-8))
    # the outline is Sutherland-Hodgman's exact clip (no optional shapely branch): two
    # overlapping squares meet in the unit square, a disk pair in a lens of the right area
    sq = Intersection([Box([0, 0], [2, 2]), HalfSpace([-1, -1], -2)]).outline()
    assert abs(S.convex._signed_area(S.intersection._ccw(sq[:-1])) - 2.0) < 1e-12
    lens = Intersection([Ball([0, 0], 1), Ball([1, 0], 1)]).outline(4096)
    area = 2 * np.arccos(0.5) - 0.5 * np.sqrt(3)  # two circular segments of unit disks
    assert abs(S.convex._signed_area(S.intersection._ccw(lens[:-1])) - area) < 1e-3
    assert Intersection([Ball([0, 0], 1), Ball([3, 0], 1)]).is_empty()
    assert Intersection([Box([0, 0], [1, 1]), Box([2, 2], [3, 3])]).is_empty()
    assert Intersection([HalfSpace([1, 0], 0), HalfSpace([-1, 0], -1)]).is_empty()
    P = Intersection([Box([-1, -1], [1, 1]), HalfSpace([1, 1], 0.5)])
    np.testing.assert_allclose(P.chebyshev_point() @ [1, 1] <= 0.5, True)
    np.testing.assert_allclose(P.bounds()[1], [1, 1])
    with pytest.raises(ValueError, match="convex"):
        Intersection([Annulus([0, 0], 1, 2)])


# --------------------------------------------------------------------------- non-convex


def _dense_boundary(s, n: int = 20000) -> np.ndarray:
    if isinstance(s, Annulus):
        th = np.linspace(0, 2 * np.pi, n)
        u = np.stack([np.cos(th), np.sin(th)], 1)
        return np.vstack([s.center + s.r_in * u, s.center + s.r_out * u])
    V = np.vstack([s.vertices, s.vertices[:1]])
    t = np.linspace(0, 1, n // len(s.vertices))[:, None]
    return np.vstack([a + t * (b - a) for a, b in zip(V[:-1], V[1:], strict=True)])


@pytest.mark.parametrize("name", ["annulus", "L_polygon", "star"])
def test_nonconvex_projection_is_nearest_point(name):
    s = NONCONVEX[name]
    lo, hi = s.bounds()
    x = np.random.default_rng(6).normal(size=(300, 2)) * 0.4 * np.max(hi - lo) + (lo + hi) / 2
    y = s.project(x)
    out = ~s.contains(x, tol=0.0)
    assert out.sum() > 20 and (~out).sum() > 20
    np.testing.assert_array_equal(y[~out], x[~out])
    dense = _dense_boundary(s)
    brute = np.min(np.linalg.norm(x[out, None] - dense[None], axis=-1), axis=1)
    d = np.linalg.norm(y[out] - x[out], axis=1)
    assert np.all(d <= brute + 1e-12)
    np.testing.assert_allclose(d, brute, atol=2e-3)


def test_annulus_center_and_hull():
    A = NONCONVEX["annulus"]
    np.testing.assert_allclose(A.project(A.center), A.center + [2.0, 0.0])
    assert isinstance(A.convex_hull(), Ball) and A.convex_hull().radius == 3.0
    assert not A.is_convex and A.convex_hull().is_convex
    assert not A.contains(A.center) and A.contains(A.center + [2.5, 0])


def test_polygon_hull_and_validation():
    L = NONCONVEX["L_polygon"]
    H = L.convex_hull()
    assert isinstance(H, ConvexPolygon) and len(H.vertices) == 5
    assert H.contains([2, 2]) and not L.contains([2, 2])
    with pytest.raises(ValueError, match="simple"):
        Polygon([[0, 0], [1, 1], [1, 0], [0, 1]])
    with pytest.raises(ValueError, match="convex"):
        ConvexPolygon(L.vertices)


# --------------------------------------------------------------------------- AgentSets


def mixed_sets() -> list:
    return [
        Ball([0.5, -0.2], 1.5),
        CONVEX["triangle_H"],
        Box([-1, -2], [2, 1]),
        NONCONVEX["annulus"],
        CONVEX["ngon48_H"],
        ConvexPolygon(_ngon(5)),
        Ball([2, 2], 0.5),
        Ellipse([0.3, 0.1], [2.0, 0.5], 0.7),
        ConvexPolygon(_ngon(9, 1.0, (1, 1))),
        NONCONVEX["L_polygon"],
        HalfSpace([1.0, 2.0], 0.5),
        CONVEX["intersection_balls"],
        Polygon([[0, 0], [2, 0], [1, 2]]),
        Ellipsoid([0, 0], axes_matrix=[[2.0, 0.5], [0.0, 0.3]]),
    ]


@pytest.mark.parametrize("shape", [(), (5,), (3, 4)])
def test_agentsets_matches_loop(shape):
    sets = mixed_sets()
    A = AgentSets(sets)
    n = len(sets)
    assert A.n == n == len(A) and A.dim == 2 and not A.all_convex
    assert len(A._groups) == 9  # one kernel per set type, not per agent
    rng = np.random.default_rng(0)
    q = rng.normal(size=(*shape, n, 2)) * 4
    shift = rng.normal(size=(*shape, n, 2))
    loop = np.stack([s.project(q[..., i, :]) for i, s in enumerate(sets)], axis=-2)
    np.testing.assert_allclose(A.project(q), loop, atol=1e-10)
    np.testing.assert_allclose(A.offset(q), q - loop, atol=1e-10)
    np.testing.assert_allclose(A.distance(q), np.linalg.norm(q - loop, axis=-1), atol=1e-10)
    inside = np.stack([s.contains(q[..., i, :]) for i, s in enumerate(sets)], axis=-1)
    np.testing.assert_array_equal(A.contains(q), inside)
    loop_s = np.stack(
        [s.project(q[..., i, :] - shift[..., i, :]) + shift[..., i, :] for i, s in enumerate(sets)],
        axis=-2,
    )
    np.testing.assert_allclose(A.project(q, shift=shift), loop_s, atol=1e-10)
    np.testing.assert_allclose(A.offset(q, shift=shift), q - loop_s, atol=1e-10)


def test_agentsets_misc():
    A = AgentSets(paper_disks())
    assert len(A._groups) == 1 and A.all_convex
    q = np.random.default_rng(1).normal(size=(1024, 8, 2)) * 5
    loop = np.stack([q[:, i] - s.project(q[:, i]) for i, s in enumerate(paper_disks())], axis=1)
    np.testing.assert_allclose(A.offset(q), loop, atol=1e-12)
    np.testing.assert_allclose(A.offset(np.array(PAPER_CENTERS, float))[[0, 2, 6]], 0.0)
    assert isinstance(A[3], Ball) and len(A[2:5]) == 3
    T = A.translate([1.0, -1.0])
    np.testing.assert_allclose(T[0].center, [2.5, 0.5])
    T2 = A.translate(np.ones((8, 2)))
    np.testing.assert_allclose(T2.offset(q + 1), A.offset(q), atol=1e-12)
    with pytest.raises(ValueError, match="shift"):
        A.translate(np.ones((3, 2)))
    with pytest.raises(ValueError, match="q must have shape"):
        A.offset(np.zeros((4, 7, 2)))
    with pytest.raises(ValueError, match="dim"):
        AgentSets([Ball([0, 0], 1), Ball([0, 0, 0], 1)])
    H = AgentSets(mixed_sets()).convex_hulls()
    assert H.all_convex and isinstance(H[3], Ball)
    B = AgentSets([{"type": "ball", "center": [1.5, 1.5], "radius": 3}])
    assert isinstance(B[0], Ball)


def test_agentsets_3d_mixed():
    sets = [
        CONVEX["ball3"],
        CONVEX["box3"],
        CONVEX["poly3"],
        CONVEX["ellipsoid3"],
        NONCONVEX["annulus3"],
        Ball([1, 1, 1], 0.3),
    ]
    A = AgentSets(sets)
    q = np.random.default_rng(2).normal(size=(7, 6, 3)) * 3
    loop = np.stack([s.project(q[:, i]) for i, s in enumerate(sets)], axis=1)
    np.testing.assert_allclose(A.project(q), loop, atol=1e-10)


# --------------------------------------------------------------------------- Assumption 1


def test_check_assumption1_ok_paper():
    X0 = check_assumption1(paper_disks())
    assert isinstance(X0, Intersection) and not X0.is_empty()
    Xb = check_assumption1(AgentSets(paper_boxes()))
    np.testing.assert_allclose(Xb.bounds()[0], [-1, -1])
    np.testing.assert_allclose(Xb.bounds()[1], [1, 1])


def test_check_assumption1_empty_names_pair():
    sets = [Ball([0, 0], 3), Ball([10, 0], 1), Ball([1, 0], 2), Ball([-10, 0], 1)]
    with pytest.raises(ValueError, match=r"empty") as ei:
        check_assumption1(sets)
    msg = str(ei.value)
    assert "sets[0]" in msg and "sets[1]" in msg and "Ball(center=[10.0, 0.0]" in msg
    assert "sets[3]" not in msg


def test_check_assumption1_empty_triple():
    # three half-planes pairwise intersecting, jointly empty, plus a big box
    sets = [
        Box([-9, -9], [9, 9]),
        HalfSpace([0, -1], 0),
        HalfSpace([1, 1], 1),
        HalfSpace([-1, 1], 1 - 3),
    ]
    with pytest.raises(ValueError, match="3-wise") as ei:
        check_assumption1(sets)
    assert "sets[0]" not in str(ei.value)


def test_check_assumption1_unbounded_and_nonconvex():
    with pytest.raises(ValueError, match="bounded"):
        check_assumption1([HalfSpace([1, 0], 1), HalfSpace([0, 1], 1)])
    # halfspaces only but bounded (a triangle): fine
    check_assumption1([HalfSpace([1, 0], 1), HalfSpace([0, 1], 1), HalfSpace([-1, -1], 1)])
    with pytest.raises(ValueError, match=r"agent 1 .*convex_hull\(\)"):
        check_assumption1([Ball([0, 0], 3), Annulus([0, 0], 2, 3)])


# --------------------------------------------------------------------------- validation, dicts


@pytest.mark.parametrize(
    "make, pattern",
    [
        (lambda: Ball([0, 0], 0.0), "radius"),
        (lambda: Ball([0, 0], -1), "radius"),
        (lambda: Ball([np.nan, 0], 1), "center"),
        (lambda: Box([0, 2], [1, 1]), "lo must be <= hi"),
        (lambda: Box([0, 0], [1, 1, 1]), "hi"),
        (lambda: HalfSpace([0, 0], 1), "a must be"),
        (lambda: Polytope([[1, 0], [-1, 0]], [0, -1]), "non-empty"),
        (lambda: Polytope([[1, 0], [0, 0]], [1, 1]), "non-zero rows"),
        (lambda: Polytope([[1, 0]], [1], tol=0), "tol"),
        (lambda: Ellipsoid([0, 0], [1, -1]), "semi_axes"),
        (lambda: Ellipsoid([0, 0], [1, 1], [[1, 1], [0, 1]]), "rotation"),
        (lambda: Annulus([0, 0], 3, 2), "r_out"),
        (lambda: Annulus([0, 0], -1, 2), "r_in"),
        (lambda: ConvexPolygon([[0, 0], [1, 1], [2, 2]]), "vertices"),
        (lambda: set_from_dict({"type": "blob"}), "type"),
        (lambda: set_from_dict({"type": "ball", "center": [0, 0]}), "radius"),
    ],
)
def test_validation_errors_name_parameter(make, pattern):
    with pytest.raises(ValueError, match=pattern):
        make()


@pytest.mark.parametrize("name", list(ALL))
def test_dict_round_trip(name):
    s = ALL[name]
    d = s.to_dict()
    t = set_from_dict(d)
    assert type(t) is type(s) and t.to_dict() == d
    x = np.random.default_rng(0).normal(size=(10, s.dim)) * 4
    np.testing.assert_allclose(t.project(x), s.project(x), atol=1e-12)
    assert repr(t) == repr(s) and type(s).__name__ in repr(s)


def test_dict_examples_and_hull():
    b = set_from_dict({"type": "ball", "center": [1.5, 1.5], "radius": 3})
    assert isinstance(b, Ball) and b.radius == 3.0
    h = set_from_dict({"type": "hull", "set": NONCONVEX["annulus"].to_dict()})
    assert isinstance(h, Ball)
    h2 = set_from_dict({"type": "hull", "points": [[0, 0], [1, 0], [0, 1], [0.2, 0.2]]})
    assert isinstance(h2, ConvexPolygon) and len(h2.vertices) == 3
    h3 = convex_hull(np.random.default_rng(0).normal(size=(20, 3)))
    assert isinstance(h3, Polytope)


# --------------------------------------------------------------------------- regularity


def test_regularity_constant_paper_disks():
    rho, per = regularity_constant(paper_disks(), return_scales=True)
    assert np.isfinite(rho) and 1.0 <= rho < 10.0
    assert len(per) == 5 and max(per.values()) == rho


def test_regularity_constant_paper_boxes():
    X0 = check_assumption1(paper_boxes())
    np.testing.assert_allclose(X0.bounds()[0], [-1, -1])
    np.testing.assert_allclose(X0.bounds()[1], [1, 1])
    x = np.array([[0.5, 0.5], [-1, 1], [1.0, -0.2]])
    assert np.all(X0.contains(x)) and not X0.contains([1.01, 0])
    rho = regularity_constant(paper_boxes(), samples=1000, seed=1)
    assert np.isfinite(rho) and 1.0 <= rho < 10.0


def test_regularity_constant_detects_tangency():
    # two tangent disks: X0 is a point and the sets are not linearly regular (rho -> inf)
    tight = regularity_constant([Ball([0, 0], 1), Ball([1.99, 0], 1)], samples=500)
    loose = regularity_constant([Ball([0, 0], 1), Ball([1.0, 0], 1)], samples=500)
    assert tight > 3 * loose >= 3.0
