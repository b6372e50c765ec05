"""The safety filter (issue 13, docs/safety.md): every guarantee as a seeded test that can fail.

Episodes are stepped with ``BatchCore.step`` (the env's own held-torque RK4 substeps and its
swept collision detection), applying the filtered torque as the normalized action.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from setagg_env import dynamics as dy
from setagg_env.envs import safety
from setagg_env.envs.batch import BatchCore

SCENARIOS = ("collision-star", "collision-complete", "collision-switching")


def _filter(b: BatchCore, option=True) -> safety.SafetyFilter:
    return safety.make_safety_filter(
        option, model=b.model, tau_max=b.tau_max, dt=b.dt, substeps=b.substeps, R=b.R, r=b.r
    )


def _ram(b: BatchCore) -> np.ndarray:
    """Full torque toward the nearest neighbour."""
    dq = b.q[:, None, :, :] - b.q[:, :, None, :]
    d = np.linalg.norm(dq, axis=-1)
    d[:, np.arange(b.n), np.arange(b.n)] = np.inf
    u = np.take_along_axis(dq, d.argmin(-1)[..., None, None], axis=2)[:, :, 0, :]
    return b.tau_max * u / np.abs(u).max(-1, keepdims=True).clip(1e-12)


def _law(b: BatchCore) -> np.ndarray:
    tau = b.law(b.q, b.qd, b.offset(b.q), b.adjacency(), b.model)
    return np.clip(np.nan_to_num(tau), -b.tau_max, b.tau_max)


def _pull(b: BatchCore) -> np.ndarray:
    """Every agent pulled at full torque to the centroid (the complete graph's consensus)."""
    u = b.q.mean(1, keepdims=True) - b.q
    return b.tau_max * u / np.abs(u).max(-1, keepdims=True).clip(1e-12)


def _run(b: BatchCore, propose, steps: int, filtered: bool = True) -> dict:
    """Step ``b`` for ``steps`` periods; the closest swept pair, collisions, flags."""
    filt = _filter(b) if filtered else None
    closest, collided, infeasible, inbox = np.inf, 0, 0, True
    for _ in range(steps):
        tau = propose(b)
        if filt is not None:
            res = filt(b.q, b.qd, tau)
            assert np.isfinite(res.tau).all()
            inbox &= bool((np.abs(res.tau) <= b.tau_max).all())
            infeasible += int(res.infeasible.sum())
            tau = res.tau
        _, _, _, _, info = b.step(tau / b.tau_max)
        closest = min(closest, float(info["swept_min_pair_dist"].min()))
        collided += int(info["collided"].sum())
    return {"closest": closest, "collided": collided, "infeasible": infeasible, "inbox": inbox}


def _rng_policy(seed: int):
    rng = np.random.default_rng(seed)
    return lambda b: rng.uniform(-b.tau_max, b.tau_max, b.q.shape)


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("policy", ["zero", "random", "ram", "control3"])
def test_randomized_episodes_never_collide(scenario: str, policy: str) -> None:
    b = BatchCore(num_envs=4, scenario=scenario, randomize=True)
    b.reset(seeds=[11, 12, 13, 14])
    assert _filter(b).admissible(b.q, b.qd).all()
    propose = {
        "zero": lambda b: np.zeros_like(b.q),
        "random": _rng_policy(0),
        "ram": _ram,
        "control3": _law,
    }[policy]
    out = _run(b, propose, 120)
    assert out["collided"] == 0 and out["closest"] >= b.r, out
    assert out["infeasible"] == 0 and out["inbox"], out


def test_unfiltered_expert_collides_in_the_same_setting() -> None:
    """The check above can fail: without the filter control3 collides on these starts."""
    b = BatchCore(num_envs=4, scenario="collision-complete", randomize=True)
    b.reset(seeds=[11, 12, 13, 14])
    out = _run(b, _law, 120, filtered=False)
    assert out["collided"] > 0 and out["closest"] < b.r


def test_training_config_ramming() -> None:
    b = BatchCore(
        num_envs=3, scenario="collision-complete", randomize={"q0_range": 6.0}, dt=0.02,
        substeps=2, tau_max=50.0,
    )  # fmt: skip
    b.reset(seeds=[1, 2, 3])
    out = _run(b, _ram, 200)
    assert out["collided"] == 0 and out["closest"] >= b.r and out["infeasible"] == 0, out


def _pair_state(b: BatchCore, f: safety.SafetyFilter, v: float, extra: float) -> None:
    """Agents 0 and 1 head-on along the first axis at speed ``v`` each, at the admissible
    boundary (gap ``r_s + 2ρ(v)``) plus ``extra``; the others parked far away at rest."""
    d = f.r_s + 2 * f.rho(v) + extra
    q = np.zeros((b.num_envs, b.n, 2))
    q[:, 2:, 0] = 50.0 + 3.0 * np.arange(b.n - 2)
    q[:, 0, 0], q[:, 1, 0] = -d / 2, d / 2
    q[:, 0, 1] = q[:, 1, 1] = np.linspace(0, 3, b.num_envs)  # several arm configurations
    qd = np.zeros_like(q)
    qd[:, 0, 0], qd[:, 1, 0] = v, -v
    b.q, b.qd = q, qd


@pytest.mark.parametrize("direction", [0.0, 0.7, 1.9])
def test_head_on_at_top_speed_from_the_admissible_boundary(direction: float) -> None:
    b = BatchCore(num_envs=4, scenario="collision-complete", randomize=True)
    b.reset(seeds=[0, 1, 2, 3])
    f = _filter(b)
    _pair_state(b, f, f.p.v_max, 1e-6)
    rot = np.array(
        [[np.cos(direction), -np.sin(direction)], [np.sin(direction), np.cos(direction)]]
    )
    b.q[:, :2] = b.q[:, :2] @ rot.T
    b.qd[:, :2] = b.qd[:, :2] @ rot.T
    assert f.admissible(b.q, b.qd).all()
    out = _run(b, _ram, 60)
    assert out["collided"] == 0 and out["closest"] >= b.r and out["infeasible"] == 0, out


def test_sixteen_agents_pulled_to_one_point() -> None:
    b = BatchCore(num_envs=3, scenario="collision-complete", randomize={"q0_range": 2.5})
    b.reset(seeds=[5, 6, 7])
    assert _filter(b).admissible(b.q, b.qd).all()
    out = _run(b, _pull, 200)
    assert out["collided"] == 0 and out["closest"] >= b.r and out["infeasible"] == 0, out
    # they did get packed (the test exercises the constraint, not an idle filter)
    assert out["closest"] < 0.25


def test_minimum_separation_with_inward_speeds() -> None:
    """A ring of 16 agents at the admissible boundary, every agent moving to the centre."""
    b = BatchCore(num_envs=2, scenario="collision-complete", randomize=True)
    b.reset(seeds=[0, 1])
    f = _filter(b)
    v = 0.8 * f.p.v_max
    ang = 2 * np.pi * np.arange(b.n) / b.n
    chord = 2 * np.sin(np.pi / b.n)  # neighbour distance on the unit circle
    rad = (f.r_s + 2 * f.rho(v)) / chord + 1e-6
    u = np.stack([np.cos(ang), np.sin(ang)], -1)
    b.q = np.broadcast_to(rad * u + np.array([0.0, 1.0]), b.q.shape).copy()
    b.qd = np.broadcast_to(-v * u, b.q.shape).copy()
    assert f.admissible(b.q, b.qd).all()
    out = _run(b, _pull, 80)
    assert out["collided"] == 0 and out["closest"] >= b.r and out["infeasible"] == 0, out


def test_one_period_keeps_the_admissible_set() -> None:
    """The induction step of the theorem: from admissible random states, any proposal's filtered
    period ends in the admissible set again, with the swept pairs ≥ r_s."""
    rng = np.random.default_rng(3)
    b = BatchCore(num_envs=64, scenario="collision-complete", randomize={"q0_range": 2.0})
    b.reset(seeds=list(range(64)))
    f = _filter(b)
    b.qd = rng.uniform(-1, 1, b.q.shape) * 0.3
    ok = f.admissible(b.q, b.qd).all(-1)
    assert ok.sum() > 10
    for _ in range(5):
        res = f(b.q, b.qd, rng.uniform(-b.tau_max, b.tau_max, b.q.shape))
        _, _, _, _, info = b.step(res.tau / b.tau_max)
        assert (info["swept_min_pair_dist"][ok] >= f.r_s - 1e-9).all()
        assert not res.infeasible[ok].any()
        assert f.admissible(b.q, b.qd)[ok].all()


def test_infeasible_state_gives_finite_backup_and_flag() -> None:
    b = BatchCore(num_envs=2, scenario="collision-complete", randomize=True)
    b.reset(seeds=[0, 1])
    f = _filter(b)
    _pair_state(b, f, f.p.v_max, 0.02 - 2 * f.rho(f.p.v_max))  # 0.02 beyond r_s, at v_max
    b.qd[1, 2] = [80.0, -60.0]  # far too fast
    assert not f.admissible(b.q, b.qd)[:, :2].any()
    tau = np.full(b.q.shape, b.tau_max)
    res = f(b.q, b.qd, tau)
    assert res.infeasible[:, :2].all() and res.infeasible[1, 2]
    assert np.isfinite(res.tau).all() and (np.abs(res.tau) <= b.tau_max).all()
    assert res.active[res.infeasible].all()
    assert np.allclose(res.tau[res.infeasible], f.backup(b.q, b.qd)[res.infeasible])
    assert np.isfinite(res.correction).all()


def test_certified_proposal_passes_unchanged() -> None:
    b = BatchCore(num_envs=2, scenario="collision-star", randomize=True)
    b.reset(seeds=[0, 1])
    f = _filter(b)
    res = f(b.q, b.qd, np.zeros_like(b.q))
    assert not res.active.any() and (res.correction == 0).all()
    assert (res.tau == 0).all() and not res.infeasible.any()


def test_decentralized_agents_outside_R_do_not_matter() -> None:
    b = BatchCore(num_envs=4, scenario="collision-complete", randomize={"q0_range": 6.0})
    b.reset(seeds=[0, 1, 2, 3])
    f = _filter(b)
    rng = np.random.default_rng(0)
    qd = rng.uniform(-1, 1, b.q.shape)
    tau = rng.uniform(-b.tau_max, b.tau_max, b.q.shape)
    base = f(b.q, qd, tau)
    k = 5
    q2, qd2 = b.q.copy(), qd.copy()
    q2[:, k] += rng.uniform(-0.5, 0.5, (4, 2))
    qd2[:, k] = rng.uniform(-1, 1, (4, 2))
    moved = f(q2, qd2, tau)
    far = (np.linalg.norm(b.q - b.q[:, k : k + 1], axis=-1) >= f.R) & (
        np.linalg.norm(b.q - q2[:, k : k + 1], axis=-1) >= f.R
    )
    assert far.sum() > 20
    assert (moved.tau[far] == base.tau[far]).all()
    assert (moved.active[far] == base.active[far]).all()
    near = ~far
    near[:, k] = False
    assert (moved.tau[near] != base.tau[near]).any()  # the moved agent does matter nearby


def test_numba_and_numpy_paths_agree() -> None:
    b = BatchCore(num_envs=6, scenario="collision-complete", randomize={"q0_range": 3.0})
    b.reset(seeds=list(range(6)))
    f_nb = _filter(b)
    f_np = _filter(b, {"backend": "numpy"})
    if not f_nb.numba:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(1)
    qd = rng.uniform(-2.5, 2.5, b.q.shape)
    tau = rng.uniform(-b.tau_max, b.tau_max, b.q.shape)
    r1, r2 = f_nb(b.q, qd, tau), f_np(b.q, qd, tau)
    assert r1.active.any() and r1.infeasible.any()
    np.testing.assert_allclose(r1.tau, r2.tau, atol=1e-9)
    assert (r1.active == r2.active).all() and (r1.infeasible == r2.infeasible).all()


def test_per_agent_theta_and_point_mass() -> None:
    th = np.tile(dy.PAPER_THETA, (16, 1)) * np.linspace(0.8, 1.3, 16)[:, None]
    model = dy.TwoLinkArm(th)
    b = BatchCore(num_envs=2, scenario="collision-star", randomize=True)
    b.reset(seeds=[0, 1])
    f = safety.make_safety_filter(True, model=model, tau_max=20, dt=0.05, substeps=5, R=2, r=0.2)
    res = f(b.q, b.qd, np.full(b.q.shape, 20.0))
    assert res.active.any() and np.isfinite(res.tau).all()
    assert f.A <= 0.6 * safety.box_deceleration(dy.TwoLinkArm(), 20, 2.0) + 1e-12
    pm = safety.make_safety_filter(
        True, model=dy.PointMass(2, 1.0), tau_max=5, dt=0.05, substeps=5, R=2, r=0.2
    )
    assert pm.A == pytest.approx(0.6 * 5.0) and not pm.numba
    q = np.zeros_like(b.q)
    q[..., 1] = 10.0 * np.arange(b.n)  # far apart: only the speed limit binds
    qd = np.zeros_like(b.q)
    qd[..., 0] = 1.95  # at the speed limit, pushed further
    res = pm(q, qd, np.full(b.q.shape, 5.0))
    assert np.isfinite(res.tau).all() and res.active.all() and not res.infeasible.any()


def test_braking_lemma_on_a_grid() -> None:
    for tau_max, dt, sub in [(20.0, 0.05, 5), (50.0, 0.02, 2)]:
        f = safety.make_safety_filter(
            True, model=dy.TwoLinkArm(), tau_max=tau_max, dt=dt, substeps=sub, R=2.0, r=0.2
        )
        qy, sp, ang = np.meshgrid(
            np.linspace(0, 2 * np.pi, 37), np.linspace(1e-4, f.p.v_max, 25),
            np.linspace(0, 2 * np.pi, 25), indexing="ij",
        )  # fmt: skip
        q = np.stack([np.zeros(qy.size), qy.ravel()], -1)[None]
        v = np.stack([sp.ravel() * np.cos(ang.ravel()), sp.ravel() * np.sin(ang.ravel())], -1)
        assert (f.braking_lemma_slack(q, v[None]) > 0).all()


def test_option_errors() -> None:
    kw = {"model": dy.TwoLinkArm(), "tau_max": 20.0, "dt": 0.05, "substeps": 5, "R": 2.0, "r": 0.2}
    assert safety.make_safety_filter(False, **kw) is None
    assert safety.make_safety_filter(None, **kw) is None
    with pytest.raises(ValueError, match=r"safety_filter\.speed.*safety_filter\.v_max"):
        safety.make_safety_filter({"speed": 1}, **kw)
    with pytest.raises(ValueError, match=r"safety_filter\.v_max"):
        safety.make_safety_filter({"v_max": -1.0}, **kw)
    with pytest.raises(ValueError, match=r"safety_filter\.accel_fraction"):
        safety.make_safety_filter({"accel_fraction": 1.5}, **kw)
    with pytest.raises(ValueError, match=r"safety_filter\.iters"):
        safety.make_safety_filter({"iters": 0}, **kw)
    with pytest.raises(ValueError, match="sensing_radius and safety_radius"):
        safety.make_safety_filter(True, **{**kw, "R": None})
    with pytest.raises(ValueError, match="sensing_radius and safety_radius"):
        safety.make_safety_filter(True, **{**kw, "r": None})
    with pytest.raises(ValueError, match=r"too small.*safety_filter\.v_max"):
        safety.make_safety_filter({"v_max": 6.0}, **{**kw, "R": 0.5})
    with pytest.raises(ValueError, match=r"safety_filter\.v_max or raise tau_max"):
        safety.make_safety_filter({"v_max": 12.0}, **{**kw, "R": 50.0})
    with pytest.raises(ValueError, match="safety_filter must be"):
        safety.make_safety_filter("yes", **kw)
    f = safety.make_safety_filter(True, **kw)
    with pytest.raises(ValueError, match=r"shape \(E, n, m\)"):
        f(np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)))


def test_through_the_env_option() -> None:
    """``parallel_env(..., safety_filter=True)``: random actions, the pipeline's info fields, no
    collision; the reset says the start is admissible."""
    import setagg_env

    env = setagg_env.parallel_env(
        scenario="collision-switching", randomize=True, safety_filter=True
    )
    _, info = env.reset(seed=3)
    assert all(bool(info[a]["filter_admissible"]) for a in env.agents)
    rng = np.random.default_rng(0)
    closest, active = np.inf, 0
    for _ in range(60):
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        _, _, _, _, info = env.step(acts)
        for a in env.agents:
            closest = min(closest, float(info[a]["swept_min_pair_dist"]))
            active += bool(info[a]["filter_active"])
            assert not info[a]["filter_infeasible"] and not info[a]["collided"]
            assert np.all(np.abs(info[a]["tau"]) <= 20.0)
    assert closest >= 0.2 and active > 0


def test_env_option_errors() -> None:
    with pytest.raises(ValueError, match=r"safety_filter\.bogus"):
        BatchCore(scenario="collision-star", safety_filter={"bogus": 1})
    with pytest.raises(ValueError, match="sensing_radius and safety_radius"):
        BatchCore(scenario="fixed", safety_filter=True)


@pytest.mark.skipif(not safety._fast.ENABLED, reason="numba not installed")
def test_kernel_substep_points_are_the_envs() -> None:
    """The kernel's lane simulation (the env's RK4 step of a held torque, recompiled inline so
    that it vectorises) gives bitwise the env's substep points (``hold_steps``)."""
    from setagg_env.kernels import env_step as fe

    rng = np.random.default_rng(7)
    E, n, K, h = 5, 16, 5, 0.01
    q = rng.uniform(-4, 4, (E, n, 2))
    qd = rng.uniform(-3, 3, q.shape)
    tau = rng.uniform(-20, 20, q.shape)
    theta = np.ascontiguousarray(np.tile(dy.PAPER_THETA, (n, 1)) * rng.uniform(0.8, 1.2, (n, 1)))
    W = np.zeros((safety._P + 2 * K, E * n))
    for row, a in zip((safety._X0, safety._Y0, safety._VX0, safety._VY0), (*q.T, *qd.T)):
        W[row] = a.T.ravel()
    W[safety._TX], W[safety._TY] = tau[..., 0].ravel(), tau[..., 1].ravel()
    for r in range(3):
        W[safety._T1 + r] = np.tile(theta[:, r], E)
    safety._simulate(W, E * n, h, K)
    for k in range(1, K + 1):
        x, v = np.empty_like(q), np.empty_like(q)
        fe.hold_steps_serial(q, qd, tau, h, k, theta, False, x, v, np.full((E, n), np.inf))
        p = W[safety._P + 2 * (k - 1) : safety._P + 2 * k].T.reshape(E, n, 2)
        np.testing.assert_array_equal(p, x)
    end = W[[safety._VX, safety._VY]].T.reshape(E, n, 2)
    np.testing.assert_array_equal(end, v)


def _lattice_states(n: int, E: int, R: float, seed: int) -> tuple[np.ndarray, ...]:
    """``(q, qd, tau)`` of ``E`` envs of ``n`` arms: env 0 on a square lattice of spacing exactly
    R (lattice neighbours exactly R apart: not sensed) with agent 1 moved to just inside R of
    agent 0; the others jittered by up to 0.4R (pairs within R across cell borders), the last
    one with a NaN agent when ``E > 2`` (its env takes all pairs). A quarter of the agents is fast (3–6 rad/s, outside S): their
    long braking reach makes even pairs near R bind."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1)
    grid = grid.reshape(-1, 2)[:n].astype(np.float64)
    q = R * grid + rng.uniform(-0.4 * R, 0.4 * R, (E, n, 2))
    q[0] = R * grid
    q[0, 1, 1] = np.nextafter(R, 0.0)  # agent 1 at (0, R⁻): sensed by agent 0, 2R⁻ from agent 2
    if E > 2:
        q[-1, 3] = np.nan
    qd = rng.uniform(-1.5, 1.5, q.shape)
    ang = rng.uniform(0.0, 2 * np.pi, (E, n))
    fast = rng.uniform(3.0, 6.0, (E, n, 1)) * np.stack([np.cos(ang), np.sin(ang)], -1)
    qd = np.where(rng.random((E, n, 1)) < 0.25, fast, qd)
    tau = rng.uniform(-20.0, 20.0, q.shape)
    return q, qd, tau


def _fields(res: safety.FilterResult) -> tuple[np.ndarray, ...]:
    return res.tau, res.active, res.correction, res.infeasible


@pytest.mark.parametrize("n,E", [(64, 6), (200, 12)])  # one thread; E·n ≥ 2048: the threaded kernel
def test_cell_list_candidates_equal_all_pairs(n: int, E: int, monkeypatch) -> None:
    """Pair candidates from the core's cell list (the kernel) and the k-d tree (the numpy path)
    give bitwise the filtered torques of all pairs: the same ``d < R`` test on the same pairs,
    and the certificate is a min over them."""
    kw = {"model": dy.TwoLinkArm(), "tau_max": 20.0, "dt": 0.05, "substeps": 5, "R": 2.0, "r": 0.2}
    f_nb = safety.make_safety_filter(True, **kw)
    f_np = safety.make_safety_filter({"backend": "numpy"}, **kw)
    q, qd, tau = _lattice_states(n, E, 2.0, seed=n)
    d = np.linalg.norm(q[:, :, None] - q[:, None], axis=-1)
    off = ~np.eye(n, dtype=bool)
    assert (d[0][off] == 2.0).sum() > 100 and (d[0][off] < 2.0).sum() == 2  # exactly R, R⁻
    assert ((d[1:] < 2.0) & off).sum(-1).max() >= 3  # sensed pairs, across cell borders
    out = {}
    for name, threshold in (("all pairs", 10**9), ("search", 1)):
        monkeypatch.setattr(safety, "PAIR_SEARCH_MIN_N", threshold)
        out[name] = [_fields(f(q, qd, tau)) for f in ((f_nb, f_np) if f_nb.numba else (f_np,))]
    for got, want in zip(out["search"], out["all pairs"]):
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a, b)
    tau_f, active, _, infeasible = out["search"][0]
    assert active.any() and np.isfinite(tau_f).all()
    if f_nb.numba:  # the kernel (cell list) and the numpy path (k-d tree) agree
        np.testing.assert_allclose(out["search"][0][0], out["search"][1][0], atol=1e-9)
        assert (active == out["search"][1][1]).all() and (infeasible == out["search"][1][3]).all()


LEARNED = Path(__file__).resolve().parents[1] / "docs/results/models/collision-star-final"


@pytest.mark.parametrize("filtered", [True, False])
def test_shipped_learned_collision_policy_behind_the_filter(filtered: bool) -> None:
    """The shipped learned collision policy (its final model, high gains on control3) through the
    env option, seeded episodes at the env defaults: 0 collisions with the filter; without it
    the same starts collide (so the check can fail)."""
    pytest.importorskip("stable_baselines3")
    from baselines.evaluate import make_policy

    pol = make_policy(str(LEARNED), {"scenario": "collision-star"})
    b = BatchCore(
        num_envs=3, scenario="collision-star", randomize=True, action=pol.env_action,
        safety_filter=filtered,
    )  # fmt: skip
    b.reset(seeds=[21, 22, 23])
    pol.reset(21)
    obs, closest, collided = b.observe(), np.inf, 0
    for _ in range(150):
        obs, _, _, _, info = b.step(pol.act_batch(obs))
        closest = min(closest, float(info["swept_min_pair_dist"].min()))
        collided += int(info["collided"].sum())
        if filtered:
            assert not info["filter_infeasible"].any()
    if filtered:
        assert collided == 0 and closest >= b.r, (collided, closest)
    else:
        assert collided > 0 and closest < b.r, (collided, closest)


def test_speed_tracking_behind_the_filter_is_safe_and_cheaper_than_control3() -> None:
    """Our tracking law (control.SpeedTracking) behind the filter on the collision config's
    randomized collision-star, 6 test seeds: every episode reaches ε without a collision (closest
    swept pair ≥ r); against control3's fastest point of the dense front of docs/learning/
    collision.md (k=2.5, gain 0.85, R=0.5) on the same starts it uses less energy on every seed
    and is no slower on average ("A speed-tracking law behind the filter" there: 2.08 s at 113
    against 2.34 s at 464 on 50 seeds)."""
    from baselines.evaluate import make_policy, run_episodes, split_seeds
    from training.config import load_config

    env = load_config(Path(__file__).resolve().parents[1] / "training/configs/collision.yaml")[
        "env"
    ]
    seeds = split_seeds("test", 6)
    specs = ("expert:law=tracking,k=2,position_gain=2,v=2.4,R=0.75",
             "expert:law=control3,k=2.5,position_gain=0.85,R=0.5")  # fmt: skip
    trk, c3 = (run_episodes(make_policy(s, env), seeds, env) for s in specs)
    assert trk.success.all() and (trk.collisions == 0).all() and trk.min_pair.min() >= 0.2
    assert c3.success.all()
    assert (trk.energy < c3.energy).all(), (trk.energy, c3.energy)
    assert trk.time_to_eps.mean() <= c3.time_to_eps.mean(), (trk.time_to_eps, c3.time_to_eps)
