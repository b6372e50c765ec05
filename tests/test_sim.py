"""The simulator: Theorem 1's V(t), RK4 against a DOP853 reference and its order, sample-and-hold,
graph switches on step boundaries, step-size control at control3's barrier, the batched core,
the issue's Python interface, point masses in 3-D and per-agent theta.

Rollouts shared by several tests are module-scoped fixtures (the 2-core CI budget)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import setagg_env as sa
from setagg_env import control as ctl
from setagg_env import dynamics as dy
from setagg_env import graphs as gr
from setagg_env import metrics as mt
from setagg_env import sets as st
from setagg_env.scenarios import scenario as scn
from setagg_env.simulation import sim

# ----------------------------------------------------------------------------- fixtures

# The issue's snippet, verbatim apart from the "..." it elides (docs/spec.md §5 fixed / switching).
DISKS = [
    (1.5, 1.5),
    (-1.5, -1.5),
    (1.5, 1.5),
    (0, -1.5),
    (0, -1.5),
    (-1.5, -1.5),
    (1, 1),
    (-1.5, -1.5),
]
LADDER = [(0, 1), (1, 2), (2, 3), (7, 6), (6, 5), (5, 4), (0, 7), (1, 6), (2, 5), (3, 4)]
ROWS = LADDER[:6]
RUNGS = LADDER[6:]


def issue_fixed_scenario() -> sa.Scenario:
    q0 = np.array(scn.Q0_FIXED, dtype=float)
    qd0 = np.array(scn.QD0_FIXED, dtype=float)
    return sa.Scenario(
        dynamics=sa.dynamics.TwoLinkArm(),
        sets=[sa.sets.Ball(center=c, radius=3.0) for c in DISKS],
        graph=sa.graphs.from_edges(8, LADDER),
        q0=q0,
        qd0=qd0,
    )


@pytest.fixture(scope="module")
def fixed():
    return sa.make_scenario("fixed")


@pytest.fixture(scope="module")
def cont100():
    """The issue's ``sa.simulate(sc, law, t_final=100.0, dt=0.01)`` (continuous feedback)."""
    sc = issue_fixed_scenario()
    law = sa.control.SetAggregation(k=1.0)
    return sa.simulate(sc, law, t_final=100.0, dt=0.01)


@pytest.fixture(scope="module")
def hold100():
    """The issue's ``sa.simulate(sc, law, t_final=100.0, dt=0.0025, control_dt=0.01)``."""
    sc = issue_fixed_scenario()
    law = sa.control.SetAggregation(k=1.0)
    return sa.simulate(sc, law, t_final=100.0, dt=0.0025, control_dt=0.01)


@pytest.fixture(scope="module")
def ref20(fixed):
    """DOP853 (rtol 1e-10) reference of ``fixed`` over 20 s, and RK4 at dt = 0.01."""
    ref = sa.simulate(fixed, t_final=20.0, dt=0.01, method="solve_ivp")
    rk4 = sa.simulate(fixed, t_final=20.0, dt=0.01)
    return ref, rk4


def _quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fn(*a, **kw)


# ----------------------------------------------------------------------------- the interface


def test_issue_interface_matches_registered_fixed(fixed, cont100, hold100):
    sc = issue_fixed_scenario()
    assert np.array_equal(sc.graph.adjacency(0.0), fixed.graph.adjacency(0.0))
    assert np.array_equal(sc.q0, fixed.q0) and np.array_equal(sc.qd0, fixed.qd0)
    assert sc.law is None and fixed.law == sa.control.SetAggregation(k=1.0)
    for roll, period in ((cont100, 0.01), (hold100, 0.01)):
        T = int(round(100.0 / period)) + 1
        assert roll.t.shape == (T,)
        assert roll.q.shape == roll.qd.shape == roll.tau.shape == (T, 8, 2)
        assert roll.A.shape == (T, 8, 8)
        assert roll.t[0] == 0.0 and roll.t[-1] == pytest.approx(100.0)
        assert np.allclose(np.diff(roll.t), period)
        assert np.array_equal(roll.q[0], sc.q0) and np.array_equal(roll.qd[0], sc.qd0)
        assert np.isfinite(roll.q).all() and np.isfinite(roll.tau).all()
    # the registered scenario is the same experiment: same first 2 s, bit for bit
    a = sa.simulate(fixed, t_final=2.0, dt=0.01)
    assert np.array_equal(a.q, cont100.q[: a.q.shape[0]])


def test_issue_interface_laws_and_switching_graph():
    law1 = sa.control.SetAggregation(k=1.0)
    law2 = sa.control.ModelBased(k=5.0)
    law3 = sa.control.CollisionAvoiding(k=1.0, R=2.0, r=0.2)
    assert (law1.name, law2.name, law3.name) == ("control1", "control2", "control3")
    g_rows, g_rungs = sa.graphs.from_edges(8, ROWS), sa.graphs.from_edges(8, RUNGS)
    g = sa.graphs.Switching([g_rows, g_rungs], period=5.0)
    sc = sa.Scenario(
        dynamics=sa.dynamics.TwoLinkArm(),
        sets=scn.paper_rectangles(),
        graph=g,
        q0=np.array(scn.Q0_FIXED, float),
        qd0=np.array(scn.QD0_FIXED, float),
    )
    roll = _quiet(sa.simulate, sc, law2, t_final=6.0, dt=0.01)
    ref = _quiet(sa.simulate, sa.make_scenario("switching"), t_final=6.0, dt=0.01)
    assert roll.q.shape == (601, 8, 2)
    assert np.array_equal(roll.q, ref.q)
    with pytest.raises(ValueError, match="law"):
        sa.simulate(sc, None, t_final=1.0)  # no default law on a hand-built scenario


def test_simulate_rejects_bad_arguments(fixed):
    with pytest.raises(ValueError, match="control_dt"):
        sa.simulate(fixed, t_final=1.0, dt=0.003, control_dt=0.01)
    with pytest.raises(ValueError, match="method"):
        sa.simulate(fixed, t_final=1.0, method="euler")
    with pytest.raises(ValueError, match="dt"):
        sa.simulate(fixed, t_final=1.0, dt=-0.01)
    with pytest.raises(ValueError, match="t_final"):
        sa.simulate(fixed, t_final=0.0)


# ----------------------------------------------------------------------------- Theorem 1 on fixed


# V(t) may rise only by round-off: 1e-10·V(0) (V(0) ≈ 1766, so ≈ 1.8e-7 absolute; observed
# max ΔV ≈ −2.7e-12, i.e. strictly decreasing at every recorded step).
V_TOL_REL = 1e-10


def test_lyapunov_never_increases_on_fixed(cont100):
    V = mt.lyapunov_series(cont100)
    assert V.shape == cont100.t.shape
    assert V[0] == pytest.approx(1766.31, rel=1e-4)
    assert np.max(np.diff(V)) <= V_TOL_REL * V[0]
    assert V[-1] < 1e-8 * V[0]  # all of it dissipated


def test_fixed_converges_into_x0(cont100, hold100):
    x0 = cont100.scenario.x0()
    for roll in (cont100, hold100):
        qf = roll.q[-1]
        assert mt.dist_to_x0(qf, x0).max() < 1e-5
        assert mt.max_pair_distance(qf) < 1e-5
        assert mt.speeds(roll.qd[-1]).max() < 1e-5


def test_rk4_agrees_with_dop853_reference(ref20):
    ref, rk4 = ref20
    assert ref.method == "solve_ivp" and np.array_equal(ref.t, rk4.t)
    err = np.abs(rk4.q[-1] - ref.q[-1]).max()
    assert err < 1e-3  # observed ≈ 2.9e-4 at 20 s
    assert np.abs(rk4.q - ref.q).max() < 0.2  # the fast 1-s transient dominates the path error


def test_rk4_error_falls_fourth_order(fixed):
    """Halving dt shrinks the error ≥ 10x (observed ≈ 31x and 33x: fourth order + fast modes)."""
    T = 0.5
    ref = sa.simulate(fixed, t_final=T, dt=0.01, method="solve_ivp")
    errs = [
        np.abs(sa.simulate(fixed, t_final=T, dt=dt).q[-1] - ref.q[-1]).max()
        for dt in (0.02, 0.01, 0.005)
    ]
    assert errs[0] / errs[1] > 10.0
    assert errs[1] / errs[2] > 10.0
    assert errs[2] < 1e-3


# ----------------------------------------------------------------------------- sample-and-hold


def test_sample_and_hold_moves_meeting_point_within_x0(cont100, hold100):
    x0 = cont100.scenario.x0()
    p_cont = cont100.q[-1].mean(0)
    p_hold = hold100.q[-1].mean(0)
    shift = np.linalg.norm(p_hold - p_cont)
    assert 0.1 < shift < 1.0  # docs/spec.md §5: about 0.3 at 100 Hz (observed ≈ 0.36)
    assert x0.contains(p_cont, tol=1e-5) and x0.contains(p_hold, tol=1e-5)


def test_sample_and_hold_torque_is_piecewise_constant(fixed):
    roll = sa.simulate(fixed, t_final=0.2, dt=0.0025, control_dt=0.01)
    sc = roll.scenario
    # the recorded torque at t_k is the law at the sampled state x(t_k)
    k = 7
    tau = fixed.law(roll.q[k], roll.qd[k], sc.sets.offset(roll.q[k]), roll.A[k], sc.dynamics)
    assert np.allclose(roll.tau[k], tau)
    # and holding it for control_dt with 4 RK4 substeps reproduces the next sample
    core = sc.core()
    q, qd = core.step_hold(tau[None], roll.q[k][None], roll.qd[k][None], 0.01, substeps=4)
    assert np.allclose(q[0], roll.q[k + 1], atol=1e-13)
    assert np.allclose(qd[0], roll.qd[k + 1], atol=1e-13)


def test_solve_ivp_hold_agrees_with_rk4_hold(fixed):
    T = 10.0
    ref = sa.simulate(fixed, t_final=T, dt=0.0025, control_dt=0.01, method="solve_ivp")
    rk4 = sa.simulate(fixed, t_final=T, dt=0.0025, control_dt=0.01)
    cont = sa.simulate(fixed, t_final=T, dt=0.01)
    err = np.abs(rk4.q[-1] - ref.q[-1]).max()
    assert err < 1e-4  # observed ≈ 1e-5
    # while the hold path is clearly another trajectory than the continuous one
    assert np.abs(cont.q[-1] - ref.q[-1]).max() > 100 * err


# ----------------------------------------------------------------------------- graph switches


def test_switch_splits_the_step_that_contains_it():
    g = gr.Switching([gr.ladder_rows(8), gr.ladder_rungs(8)], period=5.0)
    core = sim.Core(dy.TwoLinkArm(), st.AgentSets(scn.paper_rectangles()), g)
    segs = core.segments(4.98, 5.01)
    assert len(segs) == 2
    assert segs[0][0] == 4.98 and segs[1][1] == 5.01
    assert segs[0][1] == pytest.approx(5.0, abs=1e-12) and segs[1][0] == segs[0][1]
    assert core.segments(5.01, 5.04) == [(5.01, 5.04)]
    assert len(core.segments(0.0, 12.0)) == 3  # switches at 5 and 10


@pytest.fixture(scope="module")
def switching_ref6():
    sc = sa.make_scenario("switching")
    return sc, _quiet(sa.simulate, sc, t_final=6.0, dt=0.01, method="solve_ivp")


def test_rk4_switch_lands_on_step_boundary(switching_ref6):
    """dt = 0.03 does not divide 5: the step [4.98, 5.01] must be split at t = 5. Observed error
    ≈ 3e-6 split, 1.2e-2 if the step used one adjacency (O(dt) from the misplaced switch)."""
    sc, ref = switching_ref6
    roll = _quiet(sa.simulate, sc, t_final=6.0, dt=0.03)
    assert roll.t[-1] == pytest.approx(6.0)
    assert np.abs(roll.q[-1] - ref.q[-1]).max() < 1e-4
    # the recorded adjacency switches between the samples either side of t = 5
    rows, rungs = gr.ladder_rows(8).A, gr.ladder_rungs(8).A
    before = roll.t < 5.0
    assert np.all(roll.A[before] == rows) and np.all(roll.A[~before] == rungs)
    assert roll.t[before][-1] == pytest.approx(4.98) and roll.t[~before][0] == pytest.approx(5.01)


def test_recorded_adjacency_is_right_continuous_at_the_switch():
    sc = sa.make_scenario("switching")
    roll = _quiet(sa.simulate, sc, t_final=6.0, dt=0.025)
    i = int(np.argmin(np.abs(roll.t - 5.0)))
    assert roll.t[i] == pytest.approx(5.0, abs=1e-12)
    assert np.array_equal(roll.A[i - 1], gr.ladder_rows(8).A)
    assert np.array_equal(roll.A[i], gr.ladder_rungs(8).A)


def test_solve_ivp_respects_switch_times(switching_ref6):
    """solve_ivp with steps of 0.03 (switch inside a step) equals the one with 0.01 (switch on a
    step boundary) to the integrator's tolerance (observed 1.3e-8; 1.2e-2 without the split)."""
    sc, ref = switching_ref6
    coarse = _quiet(sa.simulate, sc, t_final=6.0, dt=0.03, method="solve_ivp")
    assert np.abs(coarse.q[-1] - ref.q[-1]).max() < 1e-6


# ----------------------------------------------------------------------------- control3 barrier


def test_step_size_control_keeps_pair_outside_r():
    """Two point masses closing at 40 m/s: a fixed 0.1-s RK4 step jumps the barrier (and blows
    up); the step-size control must keep them apart and track the DOP853 reference."""
    sc = sa.Scenario(
        dynamics=dy.PointMass(dim=2),
        sets=[st.Ball(center=(0.0, 0.0), radius=5.0)] * 2,
        graph=gr.complete(2),
        q0=[(-1.5, 0.0), (1.5, 0.0)],
        qd0=[(20.0, 0.0), (-20.0, 0.0)],
    )
    law = ctl.CollisionAvoiding(k=1.0, R=2.0, r=0.2)
    roll = sa.simulate(sc, law, t_final=3.0, dt=0.1)
    ref = sa.simulate(sc, law, t_final=3.0, dt=0.01, method="solve_ivp")
    assert roll.info["substeps"] > 30  # more substeps than the 30 steps of 0.1 s
    assert mt.min_pair_distance(roll.q).min() > law.r
    assert mt.min_pair_distance(ref.q).min() > law.r  # observed ≈ 0.50
    assert np.abs(roll.q).max() < 20.0  # they bounce out to ≈ 8.3; unchecked steps reach 1e2-1e29
    assert np.abs(roll.q[-1] - ref.q[-1]).max() < 2e-3  # observed ≈ 6e-4


# ----------------------------------------------------------------------------- batched core


@pytest.mark.parametrize(
    "law",
    [
        ctl.SetAggregation(k=1.0),
        ctl.ModelBased(k=5.0),
        ctl.CollisionAvoiding(k=1.0, R=2.0, r=0.2),
    ],
    ids=["control1", "control2", "control3"],
)
def test_core_rk4_law_batched_equals_separate(law):
    sc = sa.make_scenario("collision-complete")  # 16 agents, boxes, complete graph
    rng = np.random.default_rng(3)
    E = 4
    q = sc.q0[None] + rng.normal(scale=0.3, size=(E, sc.n, 2))
    qd = rng.normal(size=(E, sc.n, 2))
    shift = rng.normal(size=(E, 1, 2))
    for sh in (None, shift):
        core = sc.core(shift=sh)
        A = core.adjacency(0.0)
        qb, qdb = core.rk4_law(law, 0.0, q, qd, 0.01, A)
        assert qb.shape == qdb.shape == (E, sc.n, 2)
        for e in range(E):
            ce = sc.core(shift=None if sh is None else sh[e : e + 1])
            qe, qde = ce.rk4_law(law, 0.0, q[e : e + 1], qd[e : e + 1], 0.01, A)
            assert np.allclose(qb[e], qe[0], rtol=0, atol=1e-13)
            assert np.allclose(qdb[e], qde[0], rtol=0, atol=1e-12)
        # and identical copies stay identical (no cross-talk between envs)
        qc, qdc = core.rk4_law(law, 0.0, np.repeat(q[:1], E, 0), np.repeat(qd[:1], E, 0), 0.01, A)
        if sh is None:
            assert np.all(qc == qc[:1]) and np.all(qdc == qdc[:1])


# ----------------------------------------------------------------------------- other models


def test_point_masses_in_3d_aggregate_under_control1():
    rng = np.random.default_rng(0)
    n = 6
    centers = rng.uniform(-0.5, 0.5, (n, 3))
    sets = [st.Ball(center=c, radius=1.5) for c in centers]
    sc = sa.Scenario(
        dynamics=dy.PointMass(dim=3, mass=rng.uniform(0.5, 2.0, n)),
        sets=sets,
        graph=gr.ring(n),
        q0=rng.uniform(-8, 8, (n, 3)),
        qd0=rng.normal(size=(n, 3)),
        law=ctl.SetAggregation(k=1.0),
        t_final=60.0,
    )
    roll = sa.simulate(sc, dt=0.02)
    assert roll.q.shape[1:] == (n, 3)
    x0 = sc.x0()
    d0 = mt.dist_to_x0(roll.q, x0).max(-1)
    assert d0[0] > 3.0
    assert d0[-1] < 1e-3 and mt.max_pair_distance(roll.q[-1]) < 1e-3
    assert mt.speeds(roll.qd[-1]).max() < 1e-3
    V = mt.lyapunov_series(roll)
    assert np.max(np.diff(V)) <= V_TOL_REL * V[0]


def test_per_agent_theta(fixed):
    theta = np.tile(dy.PAPER_THETA, (8, 1))
    same = fixed.with_(dynamics=dy.TwoLinkArm(theta=theta))
    a = sa.simulate(fixed, t_final=1.0)
    b = sa.simulate(same, t_final=1.0)
    assert np.allclose(a.q, b.q, rtol=0, atol=1e-12)
    # heavier arms for agents 0..3: another path, still Theorem 1
    theta[:4] *= 2.0
    sc = fixed.with_(dynamics=dy.TwoLinkArm(theta=theta))
    roll = sa.simulate(sc, t_final=60.0, dt=0.01)
    assert np.abs(roll.q[100] - a.q[100]).max() > 1e-2
    V = mt.lyapunov_series(roll)
    assert np.max(np.diff(V)) <= V_TOL_REL * V[0]
    qf = roll.q[-1]  # heavier arms settle slower: spread ≈ 1e-3 at 60 s
    assert mt.dist_to_x0(qf, sc.x0()).max() < 1e-3 and mt.max_pair_distance(qf) < 1e-2
    with pytest.raises(ValueError, match="theta"):
        fixed.with_(dynamics=dy.TwoLinkArm(theta=theta[:7]))
