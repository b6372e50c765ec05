"""Fuzz (issue 6): random scenarios and inputs, valid and invalid. Every outcome is a finite
episode or a ``ValueError`` / documented ``UserWarning``: never another exception, never a NaN."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as hs

import setagg_env as se
from setagg_env import control as ctl
from setagg_env import dynamics as dy
from setagg_env import graphs as gr
from setagg_env import sets as st
from setagg_env.scenarios.scenario import Scenario

FUZZ = settings(
    max_examples=80,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    derandomize=True,
)

BAD_FLOATS = [0.0, -1.0, np.nan, np.inf, -np.inf]
coord = hs.floats(-5, 5, allow_nan=False)


def maybe_bad(good, one_in=40):
    """``good`` most of the time, one time in ``one_in`` one of the classic bad values."""
    return hs.integers(0, one_in - 1).flatmap(
        lambda i: hs.sampled_from(BAD_FLOATS) if i == 0 else good
    )


@hs.composite
def a_set(draw, m):
    kinds = ["ball"] * 4 + ["box"] * 4 + ["ellipsoid"] * 3 + ["halfspace", "annulus", "far_ball"]
    kind = draw(hs.sampled_from(kinds))
    c = np.array(draw(hs.lists(hs.floats(-0.5, 0.5), min_size=m, max_size=m)))
    if draw(hs.integers(0, 30)) == 0:  # a wrong-dimensional or NaN centre
        c = draw(hs.sampled_from([np.full(m, np.nan), np.zeros(m + 1)]))
    size = draw(maybe_bad(hs.floats(1.0, 6)))
    if kind == "ball":
        return st.Ball(c, size)
    if kind == "far_ball":  # usually makes X_0 empty
        return st.Ball(c + 100.0, size)
    if kind == "box":
        return st.Box(c - size, c + abs(size) * draw(hs.floats(0.5, 2)))
    if kind == "halfspace":  # alone, X_0 is unbounded
        a = np.zeros(m)
        a[draw(hs.integers(0, m - 1))] = draw(hs.sampled_from([1.0, -1.0]))
        return st.HalfSpace(a, size)
    if kind == "annulus":  # non-convex: warns; its hull is the ball
        return st.Annulus(c, 0.5 * size, size)
    return st.Ellipsoid(c, semi_axes=np.full(m, size) * draw(hs.floats(0.5, 2)))


@hs.composite
def a_graph(draw, n):
    kind = draw(hs.sampled_from(["complete", "path", "star", "edges", "switching"]))
    w = draw(maybe_bad(hs.floats(0.2, 2)))
    if kind == "complete":
        return gr.complete(n, weight=w)
    if kind == "path":
        return gr.path(n, weight=w)
    if kind == "star":
        return gr.star(n, weight=w)
    if kind == "edges":  # often disconnected
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        chosen = draw(hs.lists(hs.sampled_from(pairs), unique=True)) if pairs else []
        return gr.from_edges(n, chosen, weights=w)
    a = draw(a_graph(n))
    b = draw(a_graph(n))
    return gr.Switching([a, b], period=draw(hs.sampled_from([0.05, 0.1, -1.0])))


@hs.composite
def a_law(draw):
    k = draw(maybe_bad(hs.floats(0.1, 5)))
    kind = draw(hs.sampled_from(["control1", "control2", "control3"]))
    if kind == "control1":
        return ctl.SetAggregation(k=k)
    if kind == "control2":
        return ctl.ModelBased(k=k)
    r = draw(maybe_bad(hs.floats(0.05, 0.5)))
    R = draw(maybe_bad(hs.floats(0.1, 3)))
    return ctl.CollisionAvoiding(k=k, R=R, r=r)


@hs.composite
def a_scenario(draw):
    """Builds a scenario (the build may itself raise ``ValueError``: part of the fuzz)."""
    m = draw(hs.sampled_from([1, 2, 3]))
    n = draw(hs.integers(1, 6))
    if n == 1 and draw(hs.booleans()):
        n = 2
    arm = m == 2 and draw(hs.booleans())
    model = dy.TwoLinkArm() if arm else dy.PointMass(m, draw(maybe_bad(hs.floats(0.5, 3))))
    sets = [draw(a_set(m)) for _ in range(n)]
    graph = gr.complete(1) if n == 1 else draw(a_graph(n))
    q0 = np.array(draw(hs.lists(coord, min_size=n * m, max_size=n * m))).reshape(n, m)
    spoil = draw(hs.integers(0, 20))
    if spoil == 0:
        q0 = q0[:, :1] if m > 1 else np.zeros((n, 2))  # wrong shape
    elif spoil == 1:
        q0 = q0.copy()
        q0[0, 0] = np.nan
    elif spoil == 2 and n > 1:
        q0 = q0.copy()
        q0[1] = q0[0]  # a pair at distance 0 (an error under control3)
    qd0 = np.array(draw(hs.lists(hs.floats(-2, 2), min_size=n * m, max_size=n * m))).reshape(n, m)
    return Scenario(
        model,
        sets,
        graph,
        q0,
        qd0,
        draw(a_law()),
        t_final=draw(hs.floats(0.05, 0.2)),
        dt=0.01,
        name="fuzz",
    )


def _outcome(fn):
    """Run ``fn``; a ValueError is fine; a warning must be a UserWarning; anything else fails."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            out = fn()
        except ValueError as exc:
            assert str(exc), "a ValueError must say what is wrong"
            out = None
    for w in caught:
        assert issubclass(w.category, UserWarning | RuntimeWarning), w
    return out


@FUZZ
@given(data=hs.data())
def test_fuzz_simulate(data):
    def run():
        sc = data.draw(a_scenario())
        return se.simulate(sc)

    roll = _outcome(run)
    event("simulate: finite rollout" if roll is not None else "simulate: ValueError")
    if roll is not None:
        for arr in (roll.q, roll.qd, roll.tau):
            assert np.all(np.isfinite(arr))
        if roll.law.avoids_collisions and roll.scenario.n > 1:
            from setagg_env.model.metrics import min_pair_distance

            assert min_pair_distance(roll.q).min() > roll.law.r


@FUZZ
@given(data=hs.data())
def test_fuzz_env_episode(data):
    def run():
        sc = data.draw(a_scenario())
        opts = data.draw(
            hs.fixed_dictionaries(
                {},
                optional={
                    "dt": maybe_bad(hs.floats(0.01, 0.05)),
                    "tau_max": maybe_bad(hs.floats(1, 50)),
                    "randomize": hs.sampled_from(
                        [True, False, {"q0_range": 3.0}, True, False, {"foo": 1}]
                    ),
                    "state_bound": hs.sampled_from([5.0, 1e3, 1e3, 1e3, -1.0]),
                    "max_cycles": hs.sampled_from([3, 3, 3, 3, 0]),
                },
            )
        )
        opts.setdefault("max_cycles", 3)
        env = se.parallel_env(scenario=sc, **opts)
        obs, _ = env.reset(seed=data.draw(hs.integers(0, 2**31)))
        steps = 0
        while env.agents:
            for o in obs.values():
                assert np.all(np.isfinite(o)), "a NaN observation"
            kind = data.draw(hs.sampled_from(["ok"] * 12 + ["big", "big", "nan", "shape"]))
            acts = {
                a: np.array(data.draw(hs.lists(hs.floats(-3, 3), min_size=sc.m, max_size=sc.m)))
                for a in env.agents
            }
            if kind == "big":
                acts[env.agents[0]] = np.full(sc.m, 1e6)
            elif kind == "nan":
                acts[env.agents[-1]] = np.full(sc.m, np.nan)
            elif kind == "shape":
                acts[env.agents[-1]] = np.zeros(sc.m + 1)
            obs, rew, term, trunc, info = env.step(acts)
            for a in rew:
                assert np.isfinite(rew[a]) and np.all(np.isfinite(obs[a]))
            steps += 1
            assert steps <= 3
        return True

    event("env: finite episode" if _outcome(run) else "env: ValueError")


@pytest.mark.parametrize("n_bad", [0, 1])
def test_fuzz_helpers_cover_valid_and_invalid(n_bad):
    """The generators produce valid scenarios and ValueErrors (not only one kind)."""
    ok = err = 0
    rng = np.random.default_rng(n_bad)
    for _ in range(30):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = rng.uniform(0.1, 3) if not n_bad else -rng.uniform(0.1, 3)
                st.Ball(rng.uniform(-1, 1, 2), r)
            ok += 1
        except ValueError:
            err += 1
    assert (ok, err) == ((30, 0) if not n_bad else (0, 30))


# ------------------------------------------------------------------ issue 12: the number rule

ANY_SCALAR = hs.one_of(
    hs.booleans(),
    hs.integers(-(10**6), 10**6),
    hs.floats(allow_nan=True, allow_infinity=True),
    hs.text(max_size=6),
    hs.sampled_from([None, [], [1.0], {}, np.bool_(True), np.float32(0.5), np.int64(3)]),
)


@FUZZ
@given(value=ANY_SCALAR)
@example(value=2.2250738585072014e-308)  # t_final/dt overflowed int() (found by this test)
def test_fuzz_number_options_refuse_bools_and_strings(value):
    """Every scalar option of the env: a finite real > 0 builds (or fails naming the option for
    another reason), anything else — bool, str, None, containers, NaN, <= 0 — is a ValueError
    naming ``dt``; never a coercion."""
    from setagg_env.envs.batch import BatchCore

    real = isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )
    good = real and np.isfinite(float(value)) and float(value) > 0
    event("good" if good else "refused")
    if good:
        try:
            core = BatchCore(dt=value)
        except ValueError as exc:  # e.g. dt beyond what the horizon allows
            assert "dt" in str(exc) or "max_cycles" in str(exc)
        else:
            assert core.dt == float(value)
        return
    with pytest.raises(ValueError, match="dt must be"):
        BatchCore(dt=value)


@FUZZ
@given(seed=ANY_SCALAR)
def test_fuzz_seed_value(seed):
    """``seed_value``: None and integers >= 0 (numpy's too) pass as int; all else names seed."""
    from setagg_env._validate import seed_value

    ok = seed is None or (
        isinstance(seed, int | np.integer) and not isinstance(seed, bool | np.bool_) and seed >= 0
    )
    if ok:
        out = seed_value("seed", seed)
        assert out is None if seed is None else (type(out) is int and out == seed)
    else:
        with pytest.raises(ValueError, match="seed must be None or an integer >= 0"):
            seed_value("seed", seed)
