"""The fast paths give the results of the plain ones: neighbour-search avoidance and nearest
pair vs all pairs, and the compiled core (numba, when installed) vs the numpy stages."""

from __future__ import annotations

import numpy as np
import pytest

import setagg_env as sa
from setagg_env import control as ctl
from setagg_env import metrics as mt
from setagg_env.kernels import rk4 as _fast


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
    fast, plain = sc.core(backend="numba"), sc.core(backend="numpy")
    assert fast.compiled and not plain.compiled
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
    fast, plain = sc.core(backend="numba"), sc.core(backend="numpy")
    q, qd = sc.q0[None], sc.qd0[None]
    a = fast.rk4_law(sc.law, 0.0, q, qd, 1e-3)
    b = plain.rk4_law(sc.law, 0.0, q, qd, 1e-3)
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-10)


@pytest.mark.skipif(not _fast.ENABLED, reason="numba not installed")
def test_vectorised_sincos_matches_libm():
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [
            rng.uniform(-10, 10, 20000),
            rng.uniform(-_fast.SINCOS_MAX, _fast.SINCOS_MAX, 20000),
            np.arange(-400, 400) * (np.pi / 4),  # quadrant boundaries
            np.arange(-400, 400) * (np.pi / 2) + 1e-9,
            [0.0, -0.0, 1e-300, 5e-324, np.pi, -np.pi, _fast.SINCOS_MAX],
        ]
    )
    s, c = np.vectorize(_fast.sincos)(x)
    np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=5e-16)
    np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=5e-16)
    with np.errstate(invalid="ignore"):
        bad = np.vectorize(_fast.sincos)(np.array([np.nan, np.inf, -np.inf]))
    assert np.isnan(bad).all()


def _mixed_collision_scenario(n: int = 8) -> sa.Scenario:
    """Balls and boxes, a ring graph and control3: every branch of the compiled stages."""
    sets = [
        sa.sets.Box([-2, -1], [2, 3]) if i % 2 else sa.sets.Ball([0.5, 0], 2.5) for i in range(n)
    ]
    return sa.Scenario(
        sa.dynamics.TwoLinkArm(),
        sets,
        sa.graphs.from_edges(n, [(i, (i + 1) % n) for i in range(n)]),
        jittered_grid(n, spacing=1.0)[0] * 3.0,
        np.zeros((n, 2)),
        ctl.CollisionAvoiding(k=1.0, R=2.0, r=0.2),
    )


@pytest.mark.skipif(not _fast.ENABLED, reason="numba not installed")
@pytest.mark.parametrize("E", [_fast.BLOCK_MIN_E, 300])
@pytest.mark.parametrize("case", ["fixed", "collision-complete", "mixed"])
def test_block_kernel_equals_numpy_and_scalar_kernel(case, E):
    """The vectorised block kernel (E ≥ BLOCK_MIN_E; 300 envs = 2 full blocks and a ragged one)
    gives the numpy stages' step and the per-env compiled kernel's, over many envs."""
    sc = _mixed_collision_scenario() if case == "mixed" else sa.make_scenario(case)
    fast, plain = sc.core(backend="numba"), sc.core(backend="numpy")
    rng = np.random.default_rng(1)
    jitter = 3.0 if case == "fixed" else 0.3  # collision cases: pairs stay > r apart
    q = sc.q0 + rng.uniform(-jitter, jitter, (E, sc.n, 2))
    qd = rng.normal(0, 2, (E, sc.n, 2))
    q[:, :, 1] += rng.choice([0.0, 40.0, -60.0], size=(E, sc.n), p=[0.8, 0.1, 0.1])  # far turns
    A = fast.adjacency(0.0)
    blk = fast.rk4_law(sc.law, 0.0, q, qd, 0.01, A)
    ref = plain.rk4_law(sc.law, 0.0, q, qd, 0.01, A)
    scalar = _fast._rk4_serial  # the per-env kernel, as taken for E < BLOCK_MIN_E
    one = [fast.rk4_law(sc.law, 0.0, q[e : e + 1], qd[e : e + 1], 0.01, A) for e in range(3)]
    for got, want in zip(blk, ref):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-11)
    for e, (qe, qde) in enumerate(one):
        np.testing.assert_allclose(blk[0][e], qe[0], rtol=1e-12, atol=1e-11)
        np.testing.assert_allclose(blk[1][e], qde[0], rtol=1e-12, atol=1e-11)
    assert callable(scalar)


@pytest.mark.skipif(not _fast.ENABLED, reason="numba not installed")
def test_block_kernel_keeps_envs_apart_and_propagates_nan():
    sc = sa.make_scenario("collision-complete")
    core = sc.core()
    E = 40
    q = sc.q0 + np.random.default_rng(2).uniform(-0.3, 0.3, (E, sc.n, 2))
    qd = np.zeros_like(q)
    clean = core.rk4_law(sc.law, 0.0, q, qd, 0.01)
    q[7, 3, 1] = np.nan
    dirty = core.rk4_law(sc.law, 0.0, q, qd, 0.01)
    others = np.arange(E) != 7
    np.testing.assert_array_equal(dirty[0][others], clean[0][others])
    assert np.isnan(dirty[0][7]).any() and np.isnan(dirty[1][7, 3]).all()


@pytest.mark.skipif(not _fast.ENABLED, reason="numba not installed")
def test_compiled_offset_equals_sets_offset():
    sc = _mixed_collision_scenario(12)
    x = np.random.default_rng(5).uniform(-6, 6, (7, 12, 2))
    x[0, 0] = sc.sets.sets[0].center  # the ball's centre: factor 0, finite
    np.testing.assert_array_equal(
        _fast.offset(_fast.plan(sc.dynamics, sc.sets), x), sc.sets.offset(x)
    )


_CACHE_ORDER_SCRIPT = """
import numpy as np, setagg_env as sa
sc = sa.make_scenario("fixed")
core = sc.core(backend="numba")
if {block_first}:  # compile (and cache) the fastmath block kernel's helpers first
    q = np.broadcast_to(sc.q0, (256, sc.n, sc.m)).copy()
    core.step_law(sc.law, 0.0, q, np.zeros_like(q), 0.01)
q = np.broadcast_to(sc.q0, (2, sc.n, sc.m)).copy()
tau = np.random.default_rng(0).uniform(-20, 20, q.shape)
qd = np.random.default_rng(1).normal(size=q.shape)
x = core.rk4_hold(q, qd, tau, 0.01)
y = sc.core(backend="numpy").rk4_hold(q, qd, tau, 0.01)
assert all(np.array_equal(a, b) for a, b in zip(x, y)), "libm kernel differs from numpy"
"""


@pytest.mark.skipif(not _fast.ENABLED, reason="numba not installed")
def test_numba_cache_keeps_fastmath_and_exact_compilations_apart(tmp_path):
    """numba's on-disk cache keys a function by name and signature, not by its fastmath flags:
    the block kernel's fastmath helpers must not be served to the exact (libm, bitwise numpy)
    kernel in a later process sharing the cache."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    for block_first in (True, False):  # the second process loads what the first one cached
        code = _CACHE_ORDER_SCRIPT.format(block_first=block_first)
        subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=600)
