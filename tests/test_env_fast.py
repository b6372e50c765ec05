"""The compiled observation/reward glue (``setagg_env.kernels.env_step``) equals the numpy path."""

from __future__ import annotations

import numpy as np
import pytest

from setagg_env import sets as st
from setagg_env.envs.batch import BatchCore, segment_min_pair_distance
from setagg_env.kernels import env_step as fe
from setagg_env.kernels import rk4 as _fast

needs_numba = pytest.mark.skipif(not fe.ENABLED, reason="numba not installed")

CASES = [
    ("fixed", {}),
    ("fixed", {"randomize": {"set_shift": 2.0, "graph": "erdos_renyi"}}),
    ("switching", {"randomize": True}),
    ("nonconvex", {}),
    ("collision-complete", {}),
    ("collision-switching", {"sensed_slots": 4, "neighbor_slots": 5}),
    ("collision-star", {"randomize": {"q0_range": 4.0}, "reward": {"global_mix": 0.5}}),
]


def _pair(name: str, options: dict, E: int = 3) -> tuple[BatchCore, BatchCore]:
    fast = BatchCore(scenario=name, num_envs=E, backend="numba", **options)
    plain = BatchCore(scenario=name, num_envs=E, backend="numpy", **options)
    for b in (fast, plain):
        b.reset(seeds=list(range(E)))
    return fast, plain


def _close(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype == b.dtype and a.shape == b.shape
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@needs_numba
@pytest.mark.parametrize("name,options", CASES)
def test_compiled_step_equals_numpy(name: str, options: dict) -> None:
    fast, plain = _pair(name, options)
    rng = np.random.default_rng(1)
    for dtype in (np.float32, np.float64):
        _close(fast.observe(dtype=dtype), plain.observe(dtype=dtype))
    for _ in range(12):
        a = rng.uniform(-1.3, 1.3, fast.q.shape)
        out_f, out_p = fast.step(a), plain.step(a)
        for x, y in zip(out_f[:4], out_p[:4], strict=True):
            _close(np.asarray(x), np.asarray(y))
        assert list(out_f[4]) == list(out_p[4])
        for k in out_p[4]:
            _close(np.asarray(out_f[4][k]), np.asarray(out_p[4][k]))
        obs_f, obs_p = out_f[0], out_p[0]
        assert np.array_equal(obs_f, obs_p), name  # slots, masks and float32 rounding alike


def test_polygon_distance_equals_sets() -> None:
    """The env's X₀ polygon distance (numpy and compiled) equals ``ConvexPolygon.distance``."""
    b = BatchCore(scenario="fixed")
    poly = b.x0
    assert isinstance(poly, st.ConvexPolygon)
    rings = fe.polygon_rings(poly.vertices)
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-12, 12, (400, 2)), rng.uniform(-1, 1, (400, 2))])
    x = np.concatenate([x, poly.vertices, 0.5 * (poly.vertices + np.roll(poly.vertices, 1, 0))])
    ref = poly.distance(x)
    np.testing.assert_array_equal(fe.polygon_distance_np(x, rings), ref)
    if fe.ENABLED:
        out = np.empty(len(x))
        fe.polygon_distance(x, *rings, out)
        np.testing.assert_array_equal(out, ref)
        bad = np.array([[np.nan, 0.0], [0.0, np.inf], [-np.inf, 3.0]])
        out = np.empty(3)
        fe.polygon_distance(bad, *rings, out)
        assert np.isnan(out[0]) and np.all(out[1:] == np.inf)


@needs_numba
def test_swept_min_equals_numpy() -> None:
    rng = np.random.default_rng(2)
    q0 = rng.uniform(-2, 2, (5, 9, 2))
    q1 = q0 + rng.uniform(-1, 1, q0.shape)
    q1[0] = q0[0]  # no relative motion
    q1[1, 3] = np.nan  # a NaN pair is ignored, as np.fmin does
    start = np.full((5, 9), np.inf)
    start[2] = 0.01
    ref = np.fmin(start, segment_min_pair_distance(q0, q1, per_agent=True))
    got = start.copy()
    fe.swept_min(q0, q1, got)
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=0)


def test_fresh_arrays_per_step() -> None:
    b = BatchCore(scenario="fixed", num_envs=2)
    b.reset()
    a = np.zeros(b.q.shape)
    o1, r1, *_, i1 = b.step(a)
    o2, r2, *_, i2 = b.step(a)
    assert o1 is not o2 and not np.shares_memory(o1, o2)
    assert not np.shares_memory(r1, r2)
    for k in i1:
        assert not np.shares_memory(np.asarray(i1[k]), np.asarray(i2[k])), k


@needs_numba
def test_fused_substeps_threaded_batch_equals_numpy() -> None:
    """BatchCore.step's one-call substeps + CCD, split across threads (E·n ≥ PARALLEL_MIN_AGENTS),
    equal the numpy substep loop (to rounding: the fused loop uses the vectorised sincos)."""
    E = -(-_fast.PARALLEL_MIN_AGENTS // 16)
    fast, plain = _pair("collision-complete", {"randomize": {"q0_range": 6.0}}, E=E)
    rng = np.random.default_rng(4)
    for _ in range(3):
        a = rng.uniform(-1, 1, fast.q.shape)
        out_f, out_p = fast.step(a), plain.step(a)
        _close(fast.q, plain.q)
        _close(fast.qd, plain.qd)
        _close(out_f[4]["swept_min_pair_dist"], out_p[4]["swept_min_pair_dist"])
        assert np.array_equal(out_f[4]["collided"], out_p[4]["collided"])


@needs_numba
@pytest.mark.parametrize("name", ["fixed", "collision-complete"])
def test_all_slots_equal_paths_and_more_refused(name: str) -> None:
    """``neighbor_slots``/``sensed_slots`` = n − 1 (every other agent): both paths agree, the
    slots beyond the neighbours stay empty; more than n − 1 slots are refused by name."""
    n = 8 if name == "fixed" else 16
    with pytest.raises(ValueError, match="neighbor_slots must be <= n - 1"):
        BatchCore(scenario=name, neighbor_slots=n + 3)
    opts = {"neighbor_slots": n - 1, "sensed_slots": n - 1 if name != "fixed" else 0}
    fast, plain = _pair(name, opts)
    assert np.array_equal(fast.observe(dtype=np.float64), plain.observe(dtype=np.float64))
    d = fast.layout.decode(fast.observe())
    deg = (fast.adjacency() > 0).sum(-1)  # (E, n)
    k = np.arange(n - 1)
    np.testing.assert_array_equal(d["nbr_mask"], k < deg[..., None])
