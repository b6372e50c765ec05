"""Every input edge of issue 12 at the library level, as one table.

Each row is a hostile input and what it must end in: a ``ValueError`` whose message names the
parameter (and says what to do), or a documented acceptance. The classes are the issue's
numbering (2 float32/state_bound starts, 3 options decided at construction, 4 seeds, 5 silent
coercions, 6 slots, 7 broken YAML, 8 horizon vs step, 10 NaN and shapes, 11 read-only
scenarios, 12 unknown keys and the one option parser). The env shells' rows (classes 1, 4 at
``reset``, 9) belong to the shells' tests.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import setagg_env as se
from setagg_env import _validate as va
from setagg_env import sets as st
from setagg_env.cli import main
from setagg_env.envs.batch import BatchCore
from setagg_env.options import parse_options
from setagg_env.scenarios.scenario import load_scenario, scenario_from_dict

FIXED = se.make_scenario("fixed")


def _core(**options) -> Callable[[], object]:
    return lambda: BatchCore(**options)


def _sim(**kw) -> Callable[[], object]:
    return lambda: se.simulate(FIXED, **kw)


def _write_q0(value: float) -> Callable[[], object]:
    def make() -> object:
        q0 = np.array(FIXED.q0)
        q0[0] = value
        return BatchCore(scenario=FIXED.with_(q0=q0))

    return make


def _edit_in_place(field: str) -> Callable[[], object]:
    def edit() -> None:
        sc = se.make_scenario("fixed")
        getattr(sc, field)[0, 0] = np.nan

    return edit


# (class, input, expected substring of the ValueError: names the parameter and the fix)
REFUSED: list[tuple[str, Callable[[], object], str]] = [
    # 2. starts beyond float32 or state_bound, refused at construction
    ("2", _core(randomize={"q0_range": 1e39}), "randomize.q0_range + randomize.set_shift"),
    ("2", _core(randomize={"set_shift": 1e39}), "randomize.q0_range + randomize.set_shift"),
    ("2", _core(randomize={"qd0_range": 1e39}), "randomize.qd0_range=1e+39 must be <= state_bound"),
    ("2", _core(randomize={"q0_range": 20.0}, state_bound=10.0), "raise state_bound"),
    ("2", _core(state_bound=1e-3), "q0 of scenario 'fixed' reaches |q0| = 12 > state_bound"),
    ("2", _core(state_bound=1e31), "state_bound must be <= 1e30"),
    ("2", _write_q0(1e39), "q0 of scenario 'fixed' reaches |q0| = 1e+39"),
    # 3. options decided at construction, under the option's own name
    (
        "3",
        _core(randomize={"graph": "erdos_renyi", "graph_param": 5}),
        "randomize.graph_param is the edge probability p of erdos_renyi and must be in (0, 1]",
    ),
    (
        "3",
        _core(randomize={"graph": "random_geometric", "graph_param": 0.01}),
        "randomize.graph_param=0.01 cannot give a connected random_geometric graph",
    ),
    (
        "3",
        _core(scenario="collision-star", randomize={"q0_range": 0.3}),
        "randomize.q0_range=0.3 is too small to place n=16 agents 0.4 apart",
    ),
    (
        "3",
        _core(scenario="collision-star", randomize={"q0_range": 1.0}),
        "randomize.q0_range=1: drawing n=16 agents",
    ),
    (
        "3",
        _core(scenario="collision-star", randomize={"q0_range": 0.5, "min_separation": 0.3}),
        "randomize.q0_range",
    ),
    # 4. seeds (the helper the env shells call)
    ("4", lambda: va.seed_value("seed", -1), "seed must be None or an integer >= 0, got -1"),
    ("4", lambda: va.seed_value("seed", 1.5), "seed must be None or an integer >= 0, got 1.5"),
    ("4", lambda: va.seed_value("seed", "0"), "seed must be None or an integer >= 0, got '0'"),
    ("4", lambda: va.seed_value("seed", True), "seed must be None or an integer >= 0, got True"),
    ("4", lambda: va.seed_value("seed", np.float64(2)), "seed must be None or an integer >= 0"),
    # 5. silent coercions
    ("5", _core(dt=True), "dt must be a number (int or float), got True"),
    ("5", _core(dt="0.05"), "dt must be a number (int or float), got '0.05'"),
    ("5", _core(tau_max=np.bool_(True)), "tau_max must be a number"),
    ("5", _core(randomize={"q0_range": "10"}), "randomize.q0_range must be a number"),
    ("5", _core(reward={"x0": True}), "reward.x0 must be a number"),
    ("5", lambda: st.Ball((0, 0), "1"), "radius must be a number (int or float), got '1'"),
    ("5", lambda: st.Ball((0, 0), True), "radius must be a number (int or float), got True"),
    ("5", lambda: st.Ball(("0", "0"), 1.0), "center must be numeric (not bool or str)"),
    ("5", lambda: st.Ball([True, False], 1.0), "center must be numeric (not bool or str)"),
    ("5", lambda: st.Box([0, 0], "11"), "hi must be numeric (not bool or str)"),
    ("5", _sim(t_final=True), "t_final must be a number"),
    ("5", lambda: FIXED.with_(dt="0.01"), "dt must be a number"),
    # 6. slots beyond n - 1
    ("6", _core(neighbor_slots=10**12), "neighbor_slots must be <= n - 1 = 7"),
    ("6", _core(neighbor_slots=8), "neighbor_slots must be <= n - 1 = 7"),
    ("6", _core(scenario="collision-star", sensed_slots=16), "sensed_slots must be <= n - 1 = 15"),
    ("6", _core(neighbor_slots=True), "neighbor_slots must be an integer >= 0"),
    # 8. horizon and record interval vs step: refused, never silently cut
    ("8", _sim(t_final=1.0, dt=0.4), "t_final=1 must be a whole multiple (>= 1) of dt=0.4"),
    ("8", _sim(t_final=0.1, dt=1.0), "t_final=0.1 must be a whole multiple (>= 1) of dt=1"),
    (
        "8",
        _sim(t_final=1.0, dt=0.01, control_dt=0.3),
        "t_final=1 must be a whole multiple (>= 1) of control_dt=0.3",
    ),
    ("8", _sim(t_final=1.0, dt=0.01, record_dt=0.015), "record_dt=0.015 must be a whole multiple"),
    # 10. NaN at the public set entry points; shapes named
    ("10", lambda: st.Ball((0, 0), 1.0).project([np.nan, 0.0]), "x must be finite"),
    ("10", lambda: st.Box([0, 0], [1, 1]).distance([[0, 0], [np.inf, 0]]), "x must be finite"),
    ("10", lambda: st.Annulus([0, 0], 1, 2).offset([np.nan, 0.0]), "x must be finite"),
    ("10", lambda: FIXED.x0().project([np.nan, 0.0]), "x must be finite"),
    ("10", lambda: FIXED.x0().contains([0.0, np.nan]), "x must be finite"),
    ("10", lambda: st.Ball((0, 0), 1.0).project([1.0, 2.0, 3.0]), "x must have shape (..., 2)"),
    ("10", lambda: FIXED.sets.offset(np.zeros((3, 2))), "q must have shape (..., 8, 2)"),
    (
        "10",
        lambda: va.same_shapes(q=np.zeros((3, 2)), qd=np.zeros((4, 2))),
        "arrays must have the same shape; got q (3, 2), qd (4, 2)",
    ),
    (
        "10",
        lambda: va.law_args(np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), np.eye(4)),
        "A must have shape (..., n, n) with n = q.shape[-2]; got q (3, 2), A (4, 4)",
    ),
    (
        "10",
        lambda: va.law_args(np.zeros((3, 2)), np.zeros((2, 2)), np.zeros((3, 2)), np.eye(3)),
        "arrays must have the same shape; got q (3, 2), qd (2, 2), offset (3, 2)",
    ),
    (  # the example: a law called on q (3, 2) with A (4, 4)
        "10",
        lambda: se.control.SetAggregation()(
            np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), np.eye(4)
        ),
        "A must have shape (..., n, n) with n = q.shape[-2]; got q (3, 2), A (4, 4)",
    ),
    # 11. a validated scenario cannot be edited in place
    ("11", _edit_in_place("q0"), "read-only"),
    ("11", _edit_in_place("qd0"), "read-only"),
    # 12. unknown keys refused, naming the key and the valid ones
    (
        "12",
        lambda: st.set_from_dict({"type": "ball", "center": [0, 0], "radius": 1, "radus": 3}),
        "unknown key(s) ['radus'] in a 'ball' set dict; valid keys are ['type', 'center'",
    ),
    (
        "12",
        lambda: st.set_from_dict({"type": "box", "lo": [0, 0], "hi": [1, 1], "center": 0}),
        "unknown key(s) ['center'] in a 'box' set dict",
    ),
    ("12", _core(randomize={"q0_rnage": 3}), "unknown randomize key(s) ['q0_rnage']"),
    (
        "12",
        lambda: scenario_from_dict({"base": "fixed", "law": {"type": "control1", "k": 1, "kk": 2}}),
        "scenario 'law': SetAggregation.__init__() got an unexpected keyword argument 'kk'",
    ),
    (
        "12",
        lambda: scenario_from_dict(
            {"base": "fixed", "dynamics": {"type": "two_link_arm", "tehta": 1}}
        ),
        "unknown key(s) ['tehta'] in scenario 'dynamics' ('two_link_arm'); valid keys are",
    ),
    ("12", _core(reward={"x_0": 1}), "unknown reward key(s) ['x_0']"),
    (
        "12",
        lambda: parse_options(["dt=[1,"]),
        "--option dt: value '[1,' is not valid YAML (line 1, column 4)",
    ),
    (
        "12",
        lambda: parse_options(["reward.x0=2", "reward=3"]),
        "--option reward: already set as a mapping",
    ),
    ("12", lambda: parse_options(["reward=3", "reward.x0=2"]), "'reward' was already set"),
    ("12", lambda: parse_options(["dt"]), "--option takes key=value (dotted keys nest)"),
]


@pytest.mark.parametrize(
    "cls, make, match", REFUSED, ids=[f"class{c}-{i}" for i, (c, _, _) in enumerate(REFUSED)]
)
def test_refused_with_a_value_error_naming_the_parameter(cls, make, match):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError) as info:
            make()
    assert match in str(info.value), f"class {cls}: {info.value}"


# ------------------------------------------------------------------ documented acceptance


def test_seed_value_takes_python_and_numpy_integers():
    assert va.seed_value("seed", None) is None
    assert va.seed_value("seed", 7) == 7 and type(va.seed_value("seed", 7)) is int
    assert va.seed_value("seed", np.int64(7)) == 7 and type(va.seed_value("seed", 7)) is int
    assert va.seed_value("seed", np.uint32(3)) == 3


def test_numpy_numbers_and_zero_d_arrays_are_numbers():
    assert va.positive("dt", np.float32(0.5)) == 0.5
    assert va.positive("dt", np.array(0.25)) == 0.25
    assert va.positive("dt", np.int64(2)) == 2.0
    assert st.Ball(np.zeros(2), np.float64(2.0)).radius == 2.0


def test_horizon_within_rounding_of_a_whole_number_of_steps_is_accepted():
    """``3.0 / 0.1 = 29.999999999999996``: within a relative 1e-9, so 30 steps."""
    roll = se.simulate(se.make_scenario("switching"), t_final=3.0, dt=0.1)
    assert len(roll.t) == 31 and abs(roll.t[-1] - 3.0) < 1e-12


def test_batched_kernels_pass_nan_through():
    """The documented other half of the NaN rule: ``AgentSets`` (every integrator stage) gives
    NaN rows for NaN agents and leaves the others exact (docs/spec.md §7)."""
    q = np.array(FIXED.q0)
    q[2, 0] = np.nan
    off = FIXED.sets.offset(q)
    assert np.isnan(off[2]).all()
    ok = np.arange(8) != 2
    np.testing.assert_array_equal(off[ok], FIXED.sets.offset(np.array(FIXED.q0))[ok])


def test_valid_randomize_options_still_construct_and_reset():
    """The construction checks refuse nothing the sampler could draw."""
    for opts in (
        dict(scenario="collision-star", randomize=True),
        dict(randomize={"graph": "random_geometric", "graph_param": 0.5}),
        dict(randomize={"graph": "erdos_renyi", "graph_param": 1.0}),
        dict(randomize={"q0_range": 990.0, "set_shift": 10.0}),
        dict(neighbor_slots=7, scenario="fixed"),
        dict(scenario="collision-star", sensed_slots=15),
    ):
        core = BatchCore(num_envs=2, **opts)
        core.reset(seeds=[0, 1])
        assert np.isfinite(core.observe()).all()


def test_with_makes_a_new_valid_scenario_from_a_read_only_one():
    sc = se.make_scenario("fixed")
    moved = sc.with_(q0=sc.q0 + 1.0)
    assert not moved.q0.flags.writeable and moved.q0[0, 0] == sc.q0[0, 0] + 1.0
    user = np.array(sc.q0)
    se.make_scenario("fixed").with_(q0=user)
    assert user.flags.writeable  # the caller's array is copied, never frozen


# ------------------------------------------------------------------ files and the command line


def test_broken_scenario_yaml_names_the_file(tmp_path: Path):
    p = tmp_path / "broken.yaml"
    p.write_text("base: fixed\nq0: [[1, 2], [3\n")
    with pytest.raises(ValueError, match=r"broken\.yaml: not valid YAML \(line \d+"):
        load_scenario(p)
    with pytest.raises(ValueError, match=r"broken\.yaml"):
        BatchCore(scenario=str(p))


def test_broken_scenario_toml_names_the_file(tmp_path: Path):
    p = tmp_path / "broken.toml"
    p.write_text("base = 'fixed\n")
    with pytest.raises(ValueError, match=r"broken\.toml: not valid TOML"):
        load_scenario(p)


def test_unknown_set_key_in_a_scenario_file_is_refused(tmp_path: Path):
    p = tmp_path / "typo.yaml"
    p.write_text(
        "base: fixed\nsets:\n"
        + "".join("  - {type: ball, center: [0, 0], radius: 3, radus: 1}\n" for _ in range(8))
    )
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['radus'\]"):
        load_scenario(p)


@pytest.mark.parametrize(
    "option, match",
    [
        ("dt=[1,", "--option dt: value '[1,' is not valid YAML"),
        ("novalue", "--option takes key=value"),
        ("=3", "--option takes key=value"),
        ("reward..x0=1", "--option takes key=value"),
    ],
)
def test_cli_option_errors_are_one_line_naming_the_option(option, match, capsys):
    assert main(["rollout", "fixed", "--steps", "1", "--option", option]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_cli_options_nest_and_read_yaml_12_floats(capsys):
    """One grammar (``setagg_env.options``): dotted keys nest, ``3e-2`` is a float."""
    code = main(
        ["rollout", "fixed", "--steps", "2", "--option", "dt=2e-2", "--option", "reward.x0=2"]
    )
    assert code == 0
    assert "steps=2 t=0.04s" in capsys.readouterr().out


def test_cli_has_no_private_option_parser_or_formatters():
    import setagg_env.cli as cli

    for name in ("_parse_option", "_fmt", "_json_clean", "_short"):
        assert not hasattr(cli, name), name


def test_intersection_outline_has_no_optional_branch():
    """The shapely branch is gone: the outline is always the exact convex clip."""
    assert not hasattr(st, "_shapely")
    ring = FIXED.x0().outline(256)
    assert np.all(FIXED.x0().contains(ring, tol=1e-8))
