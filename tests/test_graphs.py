"""Tests for setagg_env.graphs (docs/spec.md §3, §5 graphs)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from setagg_env import graphs as G

PAPER_LADDER = {(0, 1), (1, 2), (2, 3), (6, 7), (5, 6), (4, 5), (0, 7), (1, 6), (2, 5), (3, 4)}
PAPER_ROWS = {(0, 1), (1, 2), (2, 3), (6, 7), (5, 6), (4, 5)}
PAPER_RUNGS = {(0, 7), (1, 6), (2, 5), (3, 4)}


def edge_set(g: G.Graph) -> set[tuple[int, int]]:
    return {(i, j) for i, j, _ in g.edges}


def paper_switching() -> G.Switching:
    return G.Switching([G.ladder_rows(8), G.ladder_rungs(8)], period=5.0)


# ----------------------------------------------------------------------------- ladder


def test_paper_ladder_edges() -> None:
    g = G.ladder(8)
    assert g.n == 8
    assert g.num_edges == 10
    assert len(g.edges) == 10
    assert edge_set(g) == PAPER_LADDER
    assert all(i < j and w == 1.0 for i, j, w in g.edges)
    assert g.is_connected


def test_rows_rungs_modes() -> None:
    rows, rungs = G.ladder_rows(8), G.ladder_rungs(8)
    assert edge_set(rows) == PAPER_ROWS
    assert edge_set(rungs) == PAPER_RUNGS
    assert not rows.is_connected and not rungs.is_connected
    assert rows.components == [[0, 1, 2, 3], [4, 5, 6, 7]]
    assert rungs.num_components == 4
    u = rows.union(rungs)
    assert u.is_connected
    np.testing.assert_array_equal(u.A, G.ladder(8).A)


@pytest.mark.parametrize("n", [2, 4, 6, 10])
def test_general_ladder(n: int) -> None:
    g = G.ladder(n)
    h = n // 2
    assert g.num_edges == 3 * h - 2
    assert {(c, n - 1 - c) for c in range(h)} <= edge_set(g)
    assert g.is_connected


def test_ladder_odd_n_rejected() -> None:
    with pytest.raises(ValueError, match="n must be even"):
        G.ladder(7)


# ----------------------------------------------------------------------------- algebra


@pytest.mark.parametrize(
    "g",
    [G.ladder(8), G.star(5), G.ring(6), G.path(4), G.complete(5, weight=2.5), G.ladder_rows(8)],
    ids=repr,
)
def test_laplacian_zero_rows_psd(g: G.Graph) -> None:
    L = g.laplacian
    np.testing.assert_allclose(L.sum(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(L, L.T)
    assert np.linalg.eigvalsh(L).min() > -1e-10
    np.testing.assert_allclose(np.diag(L), g.degree)


@pytest.mark.parametrize("n", [2, 3, 5, 8, 13])
def test_lambda2_closed_forms(n: int) -> None:
    assert G.path(n).lambda2 == pytest.approx(2 * (1 - np.cos(np.pi / n)), abs=1e-10)
    assert G.complete(n).lambda2 == pytest.approx(n, abs=1e-10)


def test_lambda2_zero_iff_disconnected() -> None:
    assert G.ladder_rows(8).lambda2 == pytest.approx(0.0, abs=1e-12)
    assert G.ladder(8).lambda2 > 0.1


@pytest.mark.parametrize("n", [3, 5, 9])
def test_edge_counts(n: int) -> None:
    assert G.star(n).num_edges == n - 1
    assert G.ring(n).num_edges == n
    assert G.complete(n).num_edges == n * (n - 1) // 2
    assert G.path(n).num_edges == n - 1
    assert edge_set(G.star(n, center=2)) == {tuple(sorted((2, j))) for j in range(n) if j != 2}


def test_A_readonly_and_copied() -> None:
    M = G.ring(4).A.copy()
    g = G.Graph(M)
    M[0, 1] = 9.0
    assert g.A[0, 1] == 1.0
    with pytest.raises(ValueError):
        g.A[0, 1] = 3.0
    assert g.adjacency(7.0) is g.A
    assert g.is_fixed and g.dwell_time == np.inf
    assert g.switch_times(0, 100).size == 0


def test_weights_bounds_and_from_edges_weights() -> None:
    g = G.from_edges(4, [(0, 1), (2, 1), (3, 2)], weights=[0.5, 2.0, 1.0])
    assert g.a_min == 0.5 and g.a_max == 2.0
    assert g.A[1, 2] == 2.0 and g.A[2, 1] == 2.0
    assert g.edges == [(0, 1, 0.5), (1, 2, 2.0), (2, 3, 1.0)]


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "A, match",
    [
        ([[0, 1], [2, 0]], "A must be symmetric"),
        ([[0, -1], [-1, 0]], "A must be nonnegative"),
        ([[1, 1], [1, 0]], "A must have a zero diagonal"),
        ([[0, np.nan], [np.nan, 0]], "A must be finite"),
        ([[0, 1, 0], [1, 0, 1]], "A must be a square"),
    ],
)
def test_graph_validation(A, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        G.Graph(A)


def test_symmetry_tolerance() -> None:
    G.Graph([[0, 1], [1 + 1e-13, 0]])  # within 1e-12: accepted and symmetrized
    with pytest.raises(ValueError, match="symmetric"):
        G.Graph([[0, 1], [1 + 1e-9, 0]])


@pytest.mark.parametrize(
    "edges, weights, match",
    [
        ([(0, 0)], 1.0, "self loops"),
        ([(0, 4)], 1.0, r"edges must have indices in \[0, 3\]"),
        ([(-1, 2)], 1.0, "edges must have indices"),
        ([(0, 1), (1, 0)], 1.0, "duplicates"),
        ([(0, 1), (1, 2)], [1.0], "weights must be a scalar or have shape"),
        ([(0, 1)], 0.0, "weights must be > 0"),
        ([(0, 1.5)], 1.0, "integer"),
    ],
)
def test_from_edges_validation(edges, weights, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        G.from_edges(4, edges, weights)


def test_switching_validation() -> None:
    rows, rungs = G.ladder_rows(8), G.ladder_rungs(8)
    with pytest.raises(ValueError, match="period must be > 0"):
        G.Switching([rows, rungs], period=-1.0)
    with pytest.raises(ValueError, match="period must be > 0"):
        G.Switching([rows, rungs], period=0)
    with pytest.raises(ValueError, match="exactly one of period or times"):
        G.Switching([rows, rungs])
    with pytest.raises(ValueError, match="exactly one of period or times"):
        G.Switching([rows, rungs], period=1.0, times=[1.0])
    with pytest.raises(ValueError, match="times must be strictly increasing"):
        G.Switching([rows, rungs, rows], times=[3.0, 3.0])
    with pytest.raises(ValueError, match="times must be strictly increasing and > t0"):
        G.Switching([rows, rungs], times=[0.0])
    with pytest.raises(ValueError, match="times must be a 1-D sequence of len"):
        G.Switching([rows, rungs], times=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"graphs\[1\] must match"):
        G.Switching([rows, G.ring(5)], period=1.0)
    with pytest.raises(ValueError, match="graphs must be a non-empty"):
        G.Switching([], period=1.0)


def test_other_validation_names_parameter() -> None:
    with pytest.raises(ValueError, match="radius must be > 0"):
        G.random_geometric(5, -0.1, rng=0)
    with pytest.raises(ValueError, match="p must be a probability"):
        G.erdos_renyi(5, 1.5, rng=0)
    with pytest.raises(ValueError, match="center must be an agent index"):
        G.star(4, center=4)
    with pytest.raises(ValueError, match="T must be > 0"):
        paper_switching().jointly_connected(0.0, 0.0)
    with pytest.raises(ValueError, match="a_max must be >= a_min"):
        G.TimeVarying(G.ring(4), lambda t: 1.0, 2.0, 1.0)


# ----------------------------------------------------------------------------- switching


def test_switching_period_modes() -> None:
    s = paper_switching()
    rows, rungs = G.ladder_rows(8).A, G.ladder_rungs(8).A
    for t in [0.0, 1.0, 4.999999]:
        assert s.mode(t) == 0
        np.testing.assert_array_equal(s.adjacency(t), rows)
    assert s.mode(5.0) == 1  # right-continuous
    np.testing.assert_array_equal(s.adjacency(5.0), rungs)
    assert s.mode(9.9) == 1
    assert s.mode(10.0) == 0
    assert s.mode(15.0) == 1
    np.testing.assert_array_equal(s.mode(np.array([0.0, 5.0, 10.0, 12.5])), [0, 1, 0, 0])
    np.testing.assert_array_equal(s.switch_times(0, 12), [5.0, 10.0])
    np.testing.assert_array_equal(s.switch_times(5.0, 10.0), [])  # open interval
    np.testing.assert_array_equal(s.switch_times(4.0, 16.0), [5.0, 10.0, 15.0])
    assert s.dwell_time == 5.0
    assert s.a_min == 1.0 and s.a_max == 1.0
    assert not s.is_fixed
    assert not s.is_connected_at(0.0) and not s.is_connected_at(5.0)


def test_switching_t0_offset_and_float_period() -> None:
    s = G.Switching([G.path(3), G.star(3, 0), G.complete(3)], period=0.1, t0=0.3)
    st_ = s.switch_times(0.3, 1.0)
    assert len(st_) == 6
    np.testing.assert_array_equal([s.mode(t) for t in st_], [1, 2, 0, 1, 2, 0])
    assert s.mode(0.3) == 0


def test_switching_explicit_times() -> None:
    a, b, c = G.path(4), G.star(4), G.ring(4)
    s = G.Switching([a, b, c], times=[2.0, 7.0])
    assert s.mode(-1.0) == 0 and s.mode(1.99) == 0
    assert s.mode(2.0) == 1 and s.mode(6.0) == 1
    assert s.mode(7.0) == 2 and s.mode(1e6) == 2
    np.testing.assert_array_equal(s.adjacency(3.0), b.A)
    np.testing.assert_array_equal(s.switch_times(0, 100), [2.0, 7.0])
    np.testing.assert_array_equal(s.switch_times(2.0, 100), [7.0])
    assert s.dwell_time == 2.0
    assert s.graph_at(8.0) is c


def test_switching_skips_non_changes() -> None:
    s = G.Switching([G.path(4), G.path(4), G.star(4)], period=1.0)
    np.testing.assert_array_equal(s.switch_times(0.0, 4.5), [2.0, 3.0])


def test_uniform_joint_connectivity_paper() -> None:
    s = paper_switching()
    assert s.jointly_connected(0.0, 10.0)
    assert s.jointly_connected(4.0, 2.0)  # straddles the switch at 5
    assert not s.jointly_connected(0.0, 5.0)  # [0, 5) holds the rows only
    assert s.uniformly_jointly_connected(10.0, 100.0)
    assert not s.uniformly_jointly_connected(4.0, 100.0)
    assert not s.uniformly_jointly_connected(5.0, 100.0)
    assert s.uniformly_jointly_connected(5.0 + 1e-6, 100.0)


def test_fixed_graph_joint_connectivity() -> None:
    assert G.ladder(8).uniformly_jointly_connected(1.0, 10.0)
    assert not G.ladder_rows(8).jointly_connected(0.0, 100.0)


# ----------------------------------------------------------------------------- time-varying


def test_time_varying_clips_and_keeps_edges() -> None:
    g = G.ladder(8)
    tv = G.TimeVarying(g, lambda t: 10.0 * np.sin(t), a_min=0.5, a_max=2.0)
    assert not tv.is_fixed
    assert tv.switch_times(0, 100).size == 0
    for t in np.linspace(0, 10, 23):
        A = tv.adjacency(t)
        assert np.all((A[g.A > 0] >= 0.5) & (A[g.A > 0] <= 2.0))
        assert np.all(A[g.A == 0] == 0)
        np.testing.assert_array_equal(A, A.T)
    assert tv.a_min == 0.5 and tv.a_max == 2.0
    assert tv.is_connected_at(3.0)


def test_sinusoidal_weights_and_bad_weight_fn() -> None:
    tv = G.sinusoidal_weights(G.ring(5), 0.5, 1.5, freq=0.2)
    ws = np.array([tv.adjacency(t)[0, 1] for t in np.linspace(0, 5, 101)])
    assert ws.min() == pytest.approx(0.5, abs=1e-3) and ws.max() == pytest.approx(1.5, abs=1e-3)
    assert tv.adjacency(1.0)[0, 1] != tv.adjacency(1.0)[1, 2]  # spread phases
    bad = G.TimeVarying(G.ring(4), lambda t: np.ones((3, 3)), 0.5, 1.5)
    with pytest.raises(ValueError, match="weight_fn"):
        bad.adjacency(0.0)
    with pytest.raises(ValueError, match="weight_fn must come from sinusoidal_weights"):
        G.TimeVarying(G.ring(4), lambda t: 1.0, 0.5, 1.5).to_dict()


# ----------------------------------------------------------------------------- check_connectivity


def test_check_connectivity_warnings() -> None:
    with pytest.warns(UserWarning, match="Theorem 1 needs a connected fixed graph"):
        assert G.check_connectivity(G.ladder_rows(8), "Theorem 1") is False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert G.check_connectivity(G.ladder(8), "Theorem 1") is True
        assert G.check_connectivity(paper_switching(), "Theorem 2", horizon=100.0, T=10.0)
        assert G.check_connectivity(paper_switching(), "Theorem 2")  # default T: one cycle
    with pytest.warns(UserWarning, match="Theorem 2 needs a uniformly jointly connected graph"):
        assert G.check_connectivity(paper_switching(), "Theorem 2", horizon=100.0, T=4.0) is False
    with pytest.warns(UserWarning, match="Theorem 3 needs a fixed graph"):
        G.check_connectivity(paper_switching(), "Theorem 3")
    with pytest.raises(ValueError, match="T must be given"):
        G.check_connectivity(G.Switching([G.path(3), G.star(3)], times=[1.0]), "Theorem 2")


# ----------------------------------------------------------------------------- io


@pytest.mark.parametrize(
    "g",
    [
        G.ladder(8),
        G.from_edges(4, [(0, 1), (1, 3)], [0.5, 2.0]),
        G.from_edges(3, []),
        paper_switching(),
        G.Switching([G.path(3), G.star(3), G.ring(3)], times=[1.0, 2.5], t0=-1.0),
        G.sinusoidal_weights(G.ring(4), 0.5, 1.5, 0.3),
        G.erdos_renyi(5, 0.5, rng=1, batch=3),
    ],
    ids=repr,
)
def test_round_trip(g: G.GraphProcess) -> None:
    d = json.loads(json.dumps(g.to_dict()))  # plain data
    h = G.graph_from_dict(d)
    assert type(h) is type(g)
    assert h.to_dict() == d
    for t in [0.0, 1.7, 5.0, 12.3]:
        np.testing.assert_array_equal(h.adjacency(t), g.adjacency(t))
    np.testing.assert_array_equal(h.switch_times(-3, 30), g.switch_times(-3, 30))
    assert repr(h) == repr(g)


def test_graph_from_dict_families_and_errors() -> None:
    np.testing.assert_array_equal(G.graph_from_dict({"type": "ladder", "n": 8}).A, G.ladder(8).A)
    g1 = G.graph_from_dict({"type": "random_geometric", "n": 6, "radius": 0.6, "seed": 4})
    np.testing.assert_array_equal(g1.A, G.random_geometric(6, 0.6, rng=4).A)
    with pytest.raises(ValueError, match=r"d\['type'\] must be one of"):
        G.graph_from_dict({"type": "hypercube"})
    with pytest.raises(ValueError, match="bad keys"):
        G.graph_from_dict({"type": "ring", "n": 4, "colour": "red"})
    with pytest.raises(ValueError, match="missing"):
        G.graph_from_dict({"type": "graph", "edges": []})


# ----------------------------------------------------------------------------- random


def test_random_geometric_reproducible_connected() -> None:
    a = G.random_geometric(10, 0.4, rng=123)
    b = G.random_geometric(10, 0.4, rng=np.random.default_rng(123))
    np.testing.assert_array_equal(a.A, b.A)
    assert a.is_connected
    c = G.random_geometric(10, 0.4, rng=124)
    assert not np.array_equal(a.A, c.A)


def test_random_geometric_positions_and_failure() -> None:
    pos = np.array([[0.0, 0.0], [0.3, 0.0], [0.6, 0.0], [5.0, 5.0]])
    g = G.random_geometric(4, 0.35, positions=pos, connected=False)
    assert edge_set(g) == {(0, 1), (1, 2)}
    with pytest.raises(ValueError, match="disconnected"):
        G.random_geometric(4, 0.35, positions=pos)
    with pytest.raises(ValueError, match="max_tries=5"):
        G.random_geometric(30, 0.01, rng=0, max_tries=5)


def test_erdos_renyi_connected() -> None:
    g = G.erdos_renyi(12, 0.3, rng=7)
    assert g.is_connected
    np.testing.assert_array_equal(g.A, G.erdos_renyi(12, 0.3, rng=7).A)


# ----------------------------------------------------------------------------- batched


def test_batched_graph() -> None:
    A = np.stack([G.ladder(8).A, G.ladder_rows(8).A, G.complete(8).A])
    g = G.Graph(A)
    assert g.is_batched and g.batch_shape == (3,) and g.n == 8
    assert g.laplacian.shape == (3, 8, 8) and g.degree.shape == (3, 8)
    np.testing.assert_array_equal(g.is_connected, [True, False, True])
    np.testing.assert_array_equal(g.num_edges, [10, 6, 28])
    np.testing.assert_allclose(g.lambda2, [G.ladder(8).lambda2, 0.0, 8.0], atol=1e-10)
    assert g.components[1] == [[0, 1, 2, 3], [4, 5, 6, 7]]
    assert len(g.edges) == 3 and len(g.edges[0]) == 10
    np.testing.assert_array_equal(g.is_connected_at(1.0), [True, False, True])
    assert g.adjacency().shape == (3, 8, 8)
    with pytest.warns(UserWarning, match="Theorem 1"):
        assert not G.check_connectivity(g, "Theorem 1")


def test_batched_random_and_switching() -> None:
    g = G.random_geometric(8, 0.5, rng=0, batch=16)
    assert g.A.shape == (16, 8, 8) and np.all(g.is_connected)
    assert len({g.A[k].tobytes() for k in range(16)}) > 1
    h = G.erdos_renyi(8, 0.4, rng=0, batch=16)
    s = G.Switching([g, h], period=2.0)
    assert s.adjacency(2.5).shape == (16, 8, 8)
    np.testing.assert_array_equal(s.adjacency(2.5), h.A)
    assert s.uniformly_jointly_connected(4.0, 10.0).shape == (16,)


# ----------------------------------------------------------------------------- properties

sym_matrices = st.integers(1, 7).flatmap(
    lambda n: arrays(np.float64, (n, n), elements=st.just(0.0) | st.floats(0.01, 10.0))
)


@settings(max_examples=60, deadline=None)
@given(sym_matrices)
def test_laplacian_psd_kernel_property(M: np.ndarray) -> None:
    A = np.triu(M, 1)
    A = A + A.T
    g = G.Graph(A)
    L = g.laplacian
    n = g.n
    np.testing.assert_allclose(L @ np.ones(n), 0.0, atol=1e-9)
    assert np.linalg.eigvalsh(L).min() > -1e-9 * max(1.0, A.max())
    assert (g.lambda2 > 1e-9) == g.is_connected or n == 1
    assert g.lambda2 >= 0.0
    # components partition the agents and no edge crosses two components
    lab = g.component_labels
    assert sorted(sum(g.components, [])) == list(range(n))
    i, j = np.nonzero(A > 0)
    assert np.all(lab[i] == lab[j])


@settings(max_examples=40, deadline=None)
@given(
    period=st.floats(0.05, 10.0),
    t0=st.floats(-20.0, 20.0),
    a=st.floats(-50.0, 50.0),
    span=st.floats(0.01, 60.0),
)
def test_switch_times_match_mode_changes(period: float, t0: float, a: float, span: float) -> None:
    s = G.Switching([G.path(4), G.star(4), G.ring(4)], period=period, t0=t0)
    ts = s.switch_times(a, a + span)
    assert np.all((ts > a) & (ts < a + span)) and np.all(np.diff(ts) > 0)
    assert len(ts) <= span / period + 1
    # the mode is constant between consecutive switch times and changes at each of them
    pts = np.concatenate([[a], ts])
    for lo, hi in zip(pts, np.concatenate([ts, [a + span]]), strict=True):
        mids = np.linspace(lo, hi, 5)[:-1]
        assert len({int(m) for m in s.mode(mids)}) == 1
    for k, t in enumerate(ts):
        prev = ts[k - 1] if k else a
        if t - prev > 1e-8 * period:  # mode() rounds within 1e-10 periods of a switch up
            assert s.mode(t) != s.mode(0.5 * (prev + t))


def test_graph_kind_and_topologies():
    """A graph says what it is (no attribute sniffing): kind and the edge sets it takes."""
    g = G.ring(5)
    s = G.Switching([G.ring(5), G.complete(5)], period=1.0)
    tv = G.TimeVarying(G.path(5), lambda t: 1.0, 0.5, 2.0)
    assert (g.kind, s.kind, tv.kind) == ("fixed", "switching", "time_varying")
    assert g.topologies() == [g] and tv.topologies()[0] is tv.graph
    assert [x.A.sum() for x in s.topologies()] == [10.0, 20.0]
