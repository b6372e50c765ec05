"""Scenarios: construction and validation errors, theorem warnings, YAML/TOML files, the registry,
and every docs/spec.md §5 expectation of the paper's seven experiments asserted with numbers.

Long rollouts are module-scoped fixtures; the collision ones run 50 s (20 s for
collision-switching) instead of the paper's 100 s to fit the CI budget: by 50 s the pair minimum
(reached before 0.5 s), the star/complete ordering and the bound are already settled."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

import setagg_env as sa
from setagg_env import control as ctl
from setagg_env import dynamics as dy
from setagg_env import graphs as gr
from setagg_env import metrics as mt
from setagg_env import sets as st
from setagg_env.scenarios import scenario as scn

DATA = Path(__file__).parent / "data"


def _quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fn(*a, **kw)


def _base(**changes):
    kw = dict(
        dynamics=dy.TwoLinkArm(),
        sets=scn.paper_disks(),
        graph=gr.ladder(8),
        q0=scn.Q0_FIXED,
        qd0=scn.QD0_FIXED,
    )
    kw.update(changes)
    return kw


# ----------------------------------------------------------------------------- construction


@pytest.mark.parametrize(
    ("changes", "param"),
    [
        ({"q0": np.zeros((7, 2))}, "q0"),
        ({"q0": np.zeros((8, 3))}, "q0"),
        ({"q0": np.full((8, 2), np.nan)}, "q0"),
        ({"q0": [[0.0, np.inf]] * 8}, "q0"),
        ({"qd0": np.zeros((8, 1))}, "qd0"),
        ({"qd0": np.full((8, 2), np.nan)}, "qd0"),
        ({"sets": scn.paper_disks()[:7]}, "sets"),
        ({"sets": [st.Ball(center=(0, 0, 0), radius=1.0)] * 8}, "sets"),
        ({"dynamics": dy.PointMass(dim=3), "q0": np.zeros((8, 3)), "qd0": None}, "dim"),
        ({"dynamics": dy.TwoLinkArm(theta=np.tile(dy.PAPER_THETA, (7, 1)))}, "theta"),
        ({"dynamics": dy.PointMass(dim=2, mass=np.ones(5))}, "mass"),
        ({"t_final": -1.0}, "t_final"),
        ({"dt": 0.0}, "dt"),
    ],
)
def test_scenario_rejects_bad_input_naming_the_parameter(changes, param):
    with pytest.raises(ValueError, match=param):
        sa.Scenario(**_base(**changes))


def test_scenario_defaults_and_shapes():
    sc = sa.Scenario(**_base(qd0=None))
    assert sc.q0.dtype == np.float64 and sc.q0.shape == (8, 2)
    assert np.array_equal(sc.qd0, np.zeros((8, 2)))
    assert (sc.n, sc.m, sc.law, sc.name) == (8, 2, None, "custom")
    assert isinstance(sc.sets, st.AgentSets)


# ----------------------------------------------------------------------------- validate_for


def test_empty_x0_is_an_error_naming_the_sets():
    far = [st.Ball(center=(0, 0), radius=1.0)] * 4 + [st.Ball(center=(5, 0), radius=1.0)] * 4
    sc = sa.Scenario(**_base(sets=far))
    with pytest.raises(ValueError, match=r"empty") as exc:
        sc.validate_for(ctl.SetAggregation(k=1.0))
    msg = str(exc.value)
    assert "sets[0]" in msg and "sets[4]" in msg
    with pytest.raises(ValueError, match="empty"):  # simulate checks before it integrates
        sa.simulate(sc, ctl.SetAggregation(k=1.0), t_final=0.1)


def test_unbounded_x0_is_an_error():
    sc = sa.Scenario(**_base(sets=[st.HalfSpace(a=(1.0, 0.0), b=1.0)] * 8))
    with pytest.raises(ValueError, match="unbounded"):
        sc.validate_for(ctl.SetAggregation(k=1.0))


def test_initial_pair_within_r_is_an_error_naming_the_agents():
    q0 = np.array(scn.Q0_FIXED, float)
    q0[5] = q0[2] + (0.1, 0.05)
    sc = sa.Scenario(**_base(q0=q0))
    law = ctl.CollisionAvoiding(k=1.0, R=2.0, r=0.2)
    with pytest.raises(ValueError, match=r"agents 2 and 5") as exc:
        sc.validate_for(law)
    assert "r=0.2" in str(exc.value) and "q0" in str(exc.value)
    with pytest.raises(ValueError, match="agents 2 and 5"):
        sa.simulate(sc, law, t_final=0.1)
    # the same start is fine for control1 (no safety radius), and just outside r for control3
    sc.validate_for(ctl.SetAggregation(k=1.0))
    q0[5] = q0[2] + (0.21, 0.0)
    sa.Scenario(**_base(q0=q0)).validate_for(law)


@pytest.mark.parametrize("n", [127, 128, 300])
def test_initial_closest_pair_many_agents(n):
    """The closest-pair check (all pairs below 128 agents, a k-d tree from 128 on) names the
    pair within r, in either order, and passes a start just outside r."""
    side = int(np.ceil(np.sqrt(n)))
    q0 = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * 1.0
    q0[n - 7] = q0[40] + (0.15, 0.0)
    sets = [sa.sets.Ball([0.0, 0.0], 100.0)] * n
    graph = gr.from_edges(n, [(i, i + 1) for i in range(n - 1)])
    law = ctl.CollisionAvoiding(k=1.0, R=2.0, r=0.2)
    sc = sa.Scenario(dy.TwoLinkArm(), sets, graph, q0, None, law)
    with pytest.raises(ValueError, match=rf"agents ({40} and {n - 7}|{n - 7} and {40}) start 0.15"):
        sc.validate_for(law)
    q0[n - 7] = q0[40] + (0.0, 0.25)
    sa.Scenario(dy.TwoLinkArm(), sets, graph, q0, None, law).validate_for(law)


def test_disconnected_graph_warns_theorem_1():
    sc = sa.Scenario(**_base(graph=gr.ladder_rows(8)))
    with pytest.warns(UserWarning, match="Theorem 1"):
        sc.validate_for(ctl.SetAggregation(k=1.0))
    with warnings.catch_warnings():  # the connected ladder does not warn
        warnings.simplefilter("error")
        sa.make_scenario("fixed").validate_for(ctl.SetAggregation(k=1.0))


def test_control2_gain_below_bound_warns():
    sc = sa.make_scenario("switching")  # n = 8, a* = 1: bound 2 + 7/2 = 5.5
    with pytest.warns(UserWarning, match=r"k=1\.0.*5\.5"):
        sc.validate_for(ctl.ModelBased(k=1.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sc.validate_for(ctl.ModelBased(k=6.0))


def test_switching_graph_not_jointly_connected_warns_theorem_2():
    g = gr.Switching([gr.ladder_rows(8), gr.ladder_rows(8)], period=5.0)
    sc = sa.make_scenario("switching").with_(graph=g)
    with pytest.warns(UserWarning, match="Theorem 2"):
        sc.validate_for(ctl.ModelBased(k=6.0))


def test_nonconvex_sets_warn():
    sc = sa.make_scenario("nonconvex")
    assert sc.x0() is None and sc.hull_x0() is not None
    with pytest.warns(UserWarning, match="non-convex"):
        sc.validate_for(sc.law)


# ----------------------------------------------------------------------------- registry


def test_registry_has_the_seven_paper_scenarios(monkeypatch):
    names = [
        "fixed",
        "switching",
        "nonconvex",
        "nonconvex-hull",
        "collision-star",
        "collision-complete",
        "collision-switching",
    ]
    assert list(scn.PAPER_SCENARIOS) == names
    assert set(names) <= set(sa.list_scenarios())
    with pytest.raises(ValueError, match="scenario must be one of"):
        sa.make_scenario("no-such-scenario")
    a, b = sa.make_scenario("fixed"), sa.make_scenario("fixed")
    assert a is not b and a.q0 is not b.q0  # every call builds a fresh scenario
    with pytest.raises(ValueError, match="read-only"):  # a validated start stays valid
        a.q0[0] = 99.0
    assert b.q0[0, 0] == -8.0
    monkeypatch.setattr(scn, "_REGISTRY", dict(scn._REGISTRY))
    with pytest.raises(ValueError, match="already registered"):
        sa.register_scenario("fixed", lambda: None)
    sa.register_scenario("fixed-k2", lambda: sa.make_scenario("fixed").with_(name="fixed-k2"))
    assert sa.make_scenario("fixed-k2").name == "fixed-k2"


def test_paper_values():
    sc = sa.make_scenario("switching")
    X0 = sc.x0()
    assert X0.contains(np.array([[-1, -1], [1, 1], [0, 0], [1, -1]], float)).all()
    assert not X0.contains(np.array([[1.01, 0.0], [0.0, -1.01]])).any()
    cs = sa.make_scenario("collision-star")
    assert cs.n == 16 and np.array_equal(cs.q0[0], [-4.5, -4.5])
    assert np.array_equal(cs.q0[1], [-1.5, -4.5]) and np.array_equal(cs.q0[15], [4.5, 4.5])
    assert (
        cs.graph.num_edges == 15 and sa.make_scenario("collision-complete").graph.num_edges == 120
    )
    assert sa.make_scenario("fixed").graph.num_edges == 10


# ----------------------------------------------------------------------------- files


def test_yaml_full_custom_scenario_loads_and_aggregates():
    sc = sa.load_scenario(DATA / "custom_pointmass.yaml")
    assert sc.name == "custom-pointmass" and sc.n == 4 and isinstance(sc.dynamics, dy.PointMass)
    assert sc.law == ctl.SetAggregation(k=1.5) and (sc.t_final, sc.dt) == (60.0, 0.02)
    roll = sa.simulate(sc)
    assert roll.t[-1] == pytest.approx(60.0) and roll.q.shape == (3001, 4, 2)
    x0 = sc.x0()
    assert mt.dist_to_x0(roll.q[0], x0).max() > 5.0
    assert mt.dist_to_x0(roll.q[-1], x0).max() < 1e-3  # observed 1.5e-4
    assert mt.max_pair_distance(roll.q[-1]) < 1e-3
    assert sa.make_scenario(str(DATA / "custom_pointmass.yaml")).name == "custom-pointmass"


def test_toml_full_custom_scenario_with_switching_graph():
    sc = sa.load_scenario(DATA / "switching_custom.toml")
    assert isinstance(sc.graph, gr.Switching) and sc.dynamics.theta.shape == (3, 3)
    with warnings.catch_warnings():  # k = 5 > 2 + 2/2 and the union graph is connected
        warnings.simplefilter("error")
        roll = sa.simulate(sc)
    d0 = mt.dist_to_x0(roll.q, sc.x0()).max(-1)
    assert d0[0] > 2.5 and d0[-1] < 0.2  # observed 2.9 -> 0.08 at 30 s


def test_toml_base_override():
    sc = sa.load_scenario(DATA / "fixed_override.toml")
    ref = sa.make_scenario("fixed")
    assert (sc.name, sc.t_final, sc.dt, sc.law) == (
        "fixed-short",
        5.0,
        0.02,
        ctl.SetAggregation(2.0),
    )
    assert np.array_equal(sc.q0, ref.q0) and np.array_equal(sc.graph.A, ref.graph.A)
    roll = sa.simulate(sc)
    assert roll.t.shape == (251,)
    same = sa.simulate(ref.with_(law=ctl.SetAggregation(k=2.0)), t_final=5.0, dt=0.02)
    assert np.array_equal(roll.q, same.q)


def test_unknown_keys_are_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match="horizon"):
        sa.load_scenario(DATA / "unknown_key.yaml")
    d = sa.make_scenario("fixed").to_dict()
    d["gains"] = {"k": 1}
    with pytest.raises(ValueError, match="gains"):
        scn.scenario_from_dict(d)
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "fixed"\nstep = 0.1\n')
    with pytest.raises(ValueError, match="step"):
        sa.load_scenario(bad)
    with pytest.raises(ValueError, match="'q0'"):
        scn.scenario_from_dict({"dynamics": {"type": "point_mass"}, "sets": [], "graph": {}})
    with pytest.raises(ValueError, match="does not exist"):
        sa.load_scenario(tmp_path / "missing.yaml")
    (tmp_path / "x.json").write_text("{}")
    with pytest.raises(ValueError, match=r"\.yaml"):
        sa.load_scenario(tmp_path / "x.json")


@pytest.mark.parametrize("name", scn.PAPER_SCENARIOS)
def test_to_dict_round_trip_simulates_identically(name, tmp_path):
    sc = sa.make_scenario(name)
    back = scn.scenario_from_dict(sc.to_dict())
    path = tmp_path / "sc.yaml"
    path.write_text(yaml.safe_dump(sc.to_dict()))
    filed = sa.load_scenario(path)
    assert back.to_dict() == sc.to_dict() == filed.to_dict()
    a = _quiet(sa.simulate, sc, t_final=0.1)
    for other in (back, filed):
        b = _quiet(sa.simulate, other, t_final=0.1)
        assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)


# ------------------------------------------------------------------ docs/spec.md §5 expectations


@pytest.fixture(scope="module")
def rollouts():
    """Rollouts of the paper's scenarios, each made on first use and shared."""
    cache: dict[str, sa.Rollout] = {}
    horizons = {"collision-star": 50.0, "collision-complete": 50.0, "collision-switching": 20.0}

    def get(name: str) -> sa.Rollout:
        if name not in cache:
            sc = sa.make_scenario(name)
            cache[name] = _quiet(sa.simulate, sc, t_final=horizons.get(name))
        return cache[name]

    return get


def _at(roll, t):
    return int(np.argmin(np.abs(roll.t - t)))


def test_fixed_aggregates(rollouts):
    roll = rollouts("fixed")  # 60 s, dt = 0.01
    qf = roll.q[-1]
    x0 = roll.scenario.x0()
    assert mt.dist_to_x0(roll.q[0], x0).max() > 10.0
    assert mt.dist_to_x0(qf, x0).max() < 1e-3  # observed 3.7e-5
    assert mt.max_pair_distance(qf) < 1e-3  # observed 1.7e-5
    assert mt.speeds(roll.qd[-1]).max() < 1e-3  # observed 7e-6


@pytest.mark.slow
def test_switching_aggregates_slowly(rollouts):
    roll = rollouts("switching")  # 200 s, control2, k = 5
    x0 = roll.scenario.x0()
    d0 = mt.dist_to_x0(roll.q, x0).max(-1)
    d100, d200 = d0[_at(roll, 100.0)], d0[_at(roll, 200.0)]
    assert roll.t[-1] == pytest.approx(200.0)
    assert 0.1 < d100 < 0.5  # spec §5: about 0.25 (observed 0.246)
    assert d200 < 0.1 and d200 < 0.5 * d100  # spec §5: about 0.05 (observed 0.055)
    assert mt.max_pair_distance(roll.q[-1]) < 0.1  # observed 0.049
    assert mt.max_pair_distance(roll.q[_at(roll, 100.0)]) > mt.max_pair_distance(roll.q[-1])
    assert mt.speeds(roll.qd[-1]).max() < 0.01  # observed 1.2e-3


def test_nonconvex_does_not_aggregate_but_its_hull_does(rollouts):
    nc, hull = rollouts("nonconvex"), rollouts("nonconvex-hull")
    # annuli: the agents settle (speed ~1e-4) apart and off their own sets
    assert mt.speeds(nc.qd[-1]).max() < 1e-3
    own = mt.dist_to_sets(nc.q, nc.scenario.sets).max(-1)
    spread = mt.max_pair_distance(nc.q)
    last = nc.t >= nc.t[-1] - 10.0
    assert own[last].min() > 0.05  # observed 0.165
    assert spread[last].min() > 0.1  # observed 0.284
    # the convex hulls (the disks): set aggregation again
    qf = hull.q[-1]
    assert mt.dist_to_x0(qf, hull.scenario.x0()).max() < 1e-3
    assert mt.max_pair_distance(qf) < 1e-3
    assert mt.dist_to_sets(qf, hull.scenario.sets).max() < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("name", ["collision-star", "collision-complete", "collision-switching"])
def test_collision_scenarios_keep_every_pair_outside_r(rollouts, name):
    roll = rollouts(name)
    r = roll.law.r
    dmin = mt.min_pair_distance(roll.q).min()
    # observed: star 0.844 (t = 0.1), complete 0.670 (t = 0.47), switching 0.844
    assert dmin > r
    assert dmin > 0.5
    assert np.isfinite(roll.q).all()


@pytest.mark.slow
def test_complete_graph_clusters_tighter_than_star(rollouts):
    star, comp = rollouts("collision-star"), rollouts("collision-complete")
    s_star = mt.max_pair_distance(star.q[-1])
    s_comp = mt.max_pair_distance(comp.q[-1])
    assert s_comp < 0.85 * s_star  # observed 4.19 vs 5.85
    # both settle: the star is at rest, the complete graph's cluster still creeps (slowing)
    assert mt.speeds(star.qd[-1]).max() < 5e-3  # observed 1e-3
    sp = mt.speeds(comp.qd).max(-1)
    assert sp[comp.t >= 40].max() < 0.25 * sp[(comp.t >= 10) & (comp.t <= 20)].max()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["collision-star", "collision-complete"])
def test_theorem3_bound_and_lyapunov(rollouts, name):
    roll = rollouts(name)
    sc = roll.scenario
    V = mt.lyapunov_series(roll)  # Theorem 3's V, with ½ΣΣV_ij
    assert np.max(np.diff(V)) <= 1e-10 * V[0]
    rho = st.regularity_constant(list(sc.sets))
    b_star = ctl.bound_b_star(rho, sc.graph.lambda2, V[0])
    d_final = mt.dist_to_x0(roll.q[-1], sc.x0()).max()
    # observed: star B* ≈ 114 (rho 1.41, lambda2 1, V0 567) vs 2.24;
    #           complete B* ≈ 146 (lambda2 16, V0 2943) vs 1.15
    assert d_final <= b_star
    assert 1.0 <= rho < 2.0


@pytest.mark.slow
def test_collision_switching_keeps_moving(rollouts):
    roll = rollouts("collision-switching")  # 20 s
    sp = mt.speeds(roll.qd).max(-1)
    last = roll.t >= roll.t[-1] - 10.0
    assert sp[last].max() > 1.0  # observed ≈ 17 (each star->complete switch kicks the cluster)
    assert sp[last].mean() > 0.3  # observed ≈ 1.7
    assert sp[-1] > 0.05  # observed 0.49; the fixed-graph star is at 1e-3 by 50 s
