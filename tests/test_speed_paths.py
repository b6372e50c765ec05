"""The fast paths give the results of the plain ones: neighbour-search avoidance and nearest
pair vs all pairs, and the compiled core (numba, when installed) vs the numpy stages."""

from __future__ import annotations

import numpy as np
import pytest

import setagg_env as sa
from setagg_env import _fast
from setagg_env import control as ctl
from setagg_env import metrics as mt


def jittered_grid(n: int, spacing: float = 1.0, seed: int = 0, E: int = 1) -> np.ndarray:
    """``(E, n, 2)`` positions on a jittered square grid (pairs > 0.6 spacing apart)."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    g = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1).reshape(-1, 2)
    g = (g[:n] - (side - 1) / 2.0) * spacing
    return g + rng.uniform(-0.2 * spacing, 0.2 * spacing, (E, n, 2))


@pytest.mark.parametrize("n,E", [(8, 3), (150, 1), (300, 2)])
def test_avoidance_pairs_equals_all_pairs(n, E):
    q = jittered_grid(n, spacing=0.8, seed=n, E=E)
    dense = ctl.avoidance(ctl.pair_offsets(q), 2.0, 0.2)
    tree = ctl.avoidance_pairs(q, 2.0, 0.2)
    np.testing.assert_allclose(tree, dense, rtol=1e-12, atol=1e-12 * np.abs(dense).max())
    np.testing.assert_allclose(ctl.avoidance_full(q, 2.0, 0.2), dense, rtol=1e-12, atol=1e-9)


def test_avoidance_pairs_nonfinite_and_isolated():
    q = jittered_grid(200, spacing=5.0)  # nobody within R: no force
    assert np.all(ctl.avoidance_pairs(q, 2.0, 0.2) == 0.0)
    q[0, 3, 0] = np.nan
    dense = ctl.avoidance(ctl.pair_offsets(q), 2.0, 0.2)
    np.testing.assert_array_equal(ctl.avoidance_pairs(q, 2.0, 0.2), dense)


@pytest.mark.parametrize("n,E", [(2, 4), (8, 5), (200, 2)])
def test_min_pair_distance_paths_agree(n, E):
    q = jittered_grid(n, seed=1, E=E)
    s = np.einsum("...ijm,...ijm->...ij", ctl.pair_offsets(q), ctl.pair_offsets(q))
    ref = np.sqrt((s + np.where(np.eye(n, dtype=bool), np.inf, 0.0)).min((-1, -2)))
    np.testing.assert_array_equal(mt.min_pair_distance(q), ref)
    np.testing.assert_array_equal(mt.min_pair_distance_tree(q), ref)
    q[0, 1, 1] = np.inf
    assert np.isnan(mt.min_pair_distance(q)[0]) and np.isnan(mt.min_pair_distance_tree(q)[0])


@pytest.mark.skipif(not _fast.ENABLED, reason="numba not installed")
@pytest.mark.parametrize("name", ["fixed", "collision-complete", "collision-star"])
def test_compiled_core_equals_numpy(name):
    sc = sa.make_scenario(name)
    fast, plain = sc.core(), sc.core()
    plain._fast = None
    assert fast._fast is not None
    law = sc.law
    barrier = (law.R, law.r) if law.avoids_collisions else None
    q = np.broadcast_to(sc.q0, (2, sc.n, sc.m)).copy()
    q[1] += 0.1
    qd = np.broadcast_to(sc.qd0, q.shape).copy()
    a, b = (q, qd), (q, qd)
    for k in range(150):
        a = fast.step_law(law, 0.01 * k, *a, 0.01, barrier)[:2]
        b = plain.step_law(law, 0.01 * k, *b, 0.01, barrier)[:2]
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-7)
    tau = np.random.default_rng(0).uniform(-20, 20, q.shape)
    for x, y in zip(fast.rk4_hold(q, qd, tau, 0.01), plain.rk4_hold(q, qd, tau, 0.01)):
        np.testing.assert_array_equal(x, y)


@pytest.mark.skipif(not _fast.ENABLED, reason="numba not installed")
def test_compiled_cell_list_equals_all_pairs():
    n = 400
    rng = np.random.default_rng(3)
    sets = [sa.sets.Box([-2, -2], [2, 2]) if i % 2 else sa.sets.Ball([0, 0], 3) for i in range(n)]
    edges = [(i, i + 1) for i in range(n - 1)]
    sc = sa.Scenario(
        sa.dynamics.TwoLinkArm(),
        sets,
        sa.graphs.from_edges(n, edges),
        jittered_grid(n, spacing=0.7)[0],
        rng.normal(size=(n, 2)),
        ctl.CollisionAvoiding(k=1.0, R=2.0, r=0.2),
    )
    fast, plain = sc.core(), sc.core()
    plain._fast = None
    q, qd = sc.q0[None], sc.qd0[None]
    a = fast.rk4_law(sc.law, 0.0, q, qd, 1e-3)
    b = plain.rk4_law(sc.law, 0.0, q, qd, 1e-3)
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-10)
