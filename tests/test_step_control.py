"""control3's step-size control (spec §7, ``Core.step_law``): per-env step sizes (a batch
steps each env as it would step alone), the barrier never jumped, accuracy against DOP853,
and the gap test's displacement bound deciding as the exact test would."""

from __future__ import annotations

import numpy as np
import pytest

import setagg_env as sa
from setagg_env import control as ctl
from setagg_env import dynamics as dy
from setagg_env import graphs as gr
from setagg_env import metrics as mt
from setagg_env import sets as st
from setagg_env.kernels import rk4 as _fast
from setagg_env.simulation import sim

PATHS = ["compiled", "numpy"] if _fast.ENABLED else ["numpy"]


def _core(sc: sa.Scenario, path: str):
    return sc.core(backend="numpy" if path == "numpy" else "numba")


def _jittered(sc: sa.Scenario, E: int, seed: int = 0, amp: float = 0.3):
    rng = np.random.default_rng(seed)
    q = np.broadcast_to(sc.q0, (E, sc.n, sc.m)) + rng.uniform(-amp, amp, (E, sc.n, sc.m))
    return q, np.broadcast_to(sc.qd0, q.shape).copy()


def _head_on(speed: float) -> sa.Scenario:
    """test_sim's two point masses closing at ``2·speed`` (a fixed 0.1-s step jumps r)."""
    return sa.Scenario(
        dynamics=dy.PointMass(dim=2),
        sets=[st.Ball(center=(0.0, 0.0), radius=5.0)] * 2,
        graph=gr.complete(2),
        q0=[(-1.5, 0.0), (1.5, 0.0)],
        qd0=[(speed, 0.0), (-speed, 0.0)],
        law=ctl.CollisionAvoiding(k=1.0, R=2.0, r=0.2),
    )


@pytest.mark.parametrize("path", PATHS)
def test_batch_steps_each_env_as_alone(path):
    """Envs of a batch are no longer coupled: each env's path, and its RK4 work, is the one it
    takes alone, whatever the others do."""
    sc = sa.make_scenario("collision-complete")
    core, law = _core(sc, path), sc.law
    barrier = (law.R, law.r)
    q, qd = _jittered(sc, 5)
    work = [0]
    rk4 = core.rk4_law

    def counted(law, t, x, v, h, A=None):
        work[0] += x.shape[0]  # env-RK4 evaluations
        return rk4(law, t, x, v, h, A)

    core.rk4_law = counted
    qb, qdb = q, qd
    for k in range(25):
        qb, qdb, _ = core.step_law(law, 0.01 * k, qb, qdb, 0.01, barrier)
    batched, alone = work[0], []
    for e in range(5):
        x, v = q[e : e + 1], qd[e : e + 1]
        w0 = work[0]
        for k in range(25):
            x, v, _ = core.step_law(law, 0.01 * k, x, v, 0.01, barrier)
        np.testing.assert_array_equal(qb[e : e + 1], x)
        np.testing.assert_array_equal(qdb[e : e + 1], v)
        alone.append(work[0] - w0)
    assert batched == sum(alone) and len(set(alone)) > 1, alone  # each env pays its own


def test_step_law_shapes_and_inputs_untouched():
    sc = sa.make_scenario("collision-star")
    core, law = sc.core(), sc.law
    q, qd = _jittered(sc, 3, seed=1)
    q0, qd0 = q.copy(), qd.copy()
    qa, qda, ns = core.step_law(law, 0.0, q, qd, 0.01, (law.R, law.r))
    assert qa.shape == q.shape and qda.shape == qd.shape and isinstance(ns, int) and ns >= 1
    np.testing.assert_array_equal(q, q0)
    np.testing.assert_array_equal(qd, qd0)
    q2, qd2, _ = core.step_law(law, 0.0, q[1], qd[1], 0.01, (law.R, law.r))  # (n, m) in, out
    assert q2.shape == (sc.n, sc.m)
    np.testing.assert_array_equal(q2, qa[1])
    with pytest.raises(ValueError, match="max_halvings"):
        core.step_law(law, 0.0, q, qd, 0.01, (law.R, law.r), max_halvings=61)


@pytest.mark.parametrize("path", PATHS)
def test_batched_head_on_pairs_never_cross_r_and_track_dop853(path):
    """Pairs closing at 20-120 m/s in one batch, 0.1-s periods: none jumps the barrier (at 80
    m/s a pair 3 apart would pass through the other in one step, its end gaps both large) and
    each tracks its own DOP853 reference (test_sim's bound for the 40 m/s pair)."""
    speeds = [10.0, 20.0, 40.0, 60.0]
    scs = [_head_on(s) for s in speeds]
    core, law = _core(scs[0], path), scs[0].law
    q = np.stack([s.q0 for s in scs]).astype(float)
    qd = np.stack([s.qd0 for s in scs]).astype(float)
    dmin = np.full(len(speeds), np.inf)
    for k in range(30):
        q, qd, _ = core.step_law(law, 0.1 * k, q, qd, 0.1, (law.R, law.r))
        dmin = np.minimum(dmin, mt.min_pair_distance(q))
    assert np.all(dmin > law.r), dmin
    assert np.abs(q).max() < 50.0
    for e, s in enumerate(scs):
        ref = sa.simulate(s, law, t_final=3.0, dt=0.1, method="solve_ivp")
        assert np.abs(q[e] - ref.q[-1]).max() < 2e-3, (speeds[e], np.abs(q[e] - ref.q[-1]).max())


def test_control3_grid_tracks_dop853():
    """A 16-arm lattice (benchmarks/scaling.py's ``local`` kind, barrier active throughout)
    against DOP853 at rtol 1e-10: the step-size control's error stays at its tolerance's scale."""
    n, side = 16, 4
    rng = np.random.default_rng(0)
    ij = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1).reshape(-1, 2)
    q0 = (ij - 1.5) * 1.65 + rng.uniform(-0.2, 0.2, (n, 2))
    edges = [(k, k + 1) for k in range(n) if (k + 1) % side] + [(k, k + side) for k in range(12)]
    sc = sa.Scenario(
        dy.TwoLinkArm(),
        [st.Box([-1.5, -1.5], [2.0, 2.0]) if i % 2 else st.Ball([0.0, 0.0], 2.5) for i in range(n)],
        gr.from_edges(n, edges),
        q0,
        np.zeros((n, 2)),
        ctl.CollisionAvoiding(k=1.0, R=2.0, r=0.2),
        t_final=2.0,
        dt=0.01,
    )
    rk4 = sa.simulate(sc)
    ref = sa.simulate(sc, method="solve_ivp")
    assert rk4.info["substeps"] > 200  # 200 periods: some were split (observed 235)
    assert mt.min_pair_distance(rk4.q).min() > sc.law.r
    err = np.abs(rk4.q - ref.q).max()
    assert err < 1e-6, err  # observed 9.4e-8


def test_gap_bound_decides_as_the_exact_test():
    """Every try's gap test (``_try``, mostly by the displacement bound) equals the exact test
    ``min gap after > ½ min gap before`` computed from the states."""
    sc = sa.make_scenario("collision-complete")
    core, law = sc.core(), sc.law
    r = law.r
    seen = []
    try_ = core._try

    def checked(law_, tt, q0, qd0, hh, A, lo, hi, barrier):
        out = try_(law_, tt, q0, qd0, hh, A, lo, hi, barrier)
        g0 = mt.min_pair_distance(q0) - r
        gn = mt.min_pair_distance(out[0]) - r
        d = out[0] - q0
        dq = 2.000001 * np.sqrt(np.einsum("...im,...im->...i", d, d).max(-1))
        np.testing.assert_array_equal(out[3], (gn > 0.5 * g0) & (dq < g0 + gn))
        assert np.all(out[4] <= gn + 1e-12) and np.all(gn <= out[5] + 1e-12)  # bounds hold
        seen.append(q0.shape[0])
        return out

    core._try = checked
    q, qd = _jittered(sc, 4, seed=2, amp=0.5)
    qd = -2.0 * (q - q.mean(axis=1, keepdims=True))  # drive them together
    for k in range(30):
        q, qd, _ = core.step_law(law, 0.01 * k, q, qd, 0.01, (law.R, law.r))
    assert len(seen) > 30


def test_time_varying_graph_shares_one_step():
    """Continuously varying weights: stage times matter, so the envs of a batch share one
    step size (each step is the same for all); still no pair crosses r."""
    sc = sa.make_scenario("collision-star")
    graph = gr.sinusoidal_weights(gr.star(sc.n, center=0), 0.5, 1.5, freq=1.0)
    core = sim.Core(sc.core().model, sc.core().sets, graph)
    assert core._time_varying
    law = sc.law
    q, qd = _jittered(sc, 3, seed=3)
    for k in range(20):
        q, qd, ns = core.step_law(law, 0.01 * k, q, qd, 0.01, (law.R, law.r))
        assert ns >= 1
    assert np.all(mt.min_pair_distance(q) > law.r) and np.all(np.isfinite(q))
