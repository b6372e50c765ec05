"""Evaluation: the analytic front and the 20 % target test, the policy spec on the command
line, and figures that show what a NaN means."""

from __future__ import annotations

import json
import math
import warnings

import pytest

from baselines.evaluate import analytic_front, beats_front, main, pareto, split_seeds

ENV = dict(scenario="fixed", randomize={"q0_range": 5.0}, max_cycles=60)


def _row(t, e, s=1.0, spec="x"):
    return {"time_to_eps_mean": t, "energy_mean": e, "success_rate": s, "spec": spec}


def test_pareto_keeps_the_undominated_points():
    rows = [_row(10, 100, spec="a"), _row(8, 200, spec="b"), _row(12, 150, spec="c"),
            _row(5, 50, s=0.5, spec="d"), _row(math.nan, 10, spec="e")]  # fmt: skip
    assert [r["spec"] for r in pareto(rows, min_success=1.0)] == ["a", "b"]
    assert [r["spec"] for r in pareto(rows)] == ["d", "a", "b"]  # d: lower success


def test_beats_front_by_margin():
    grid = [_row(10, 100, spec="a"), _row(8, 200, spec="b"), _row(4, 30, s=0.5, spec="weak")]
    # 6 s at 70: a is 1.67x slower, b 1.33x slower: margin min(max(1.67, 1.43), max(1.33, 2.86))
    r = beats_front(_row(6, 70), grid)
    assert r["beats"] and r["worst"]["spec"] == "a" and r["factor"] == pytest.approx(10 / 6)
    # 9 s at 95: a is 1.11x slower and 1.05x the energy: short of 1.2
    r = beats_front(_row(9, 95), grid)
    assert not r["beats"] and r["worst"]["spec"] == "a" and r["factor"] == pytest.approx(10 / 9)
    # the weaker-success point does not count against a policy of success 1
    assert beats_front(_row(6, 70), grid)["rivals"] == 2
    assert not beats_front(_row(math.nan, 70, s=0.0), grid)["beats"]


def test_a_groups_row_is_tested_on_its_mean():
    """The report's mean row: mean success, time and energy over seeds against the grid; one
    seed that beats the front does not carry a group whose mean does not."""
    from training.report import mean_target

    grid = [_row(10, 100, spec="a")]
    per = [_row(6, 70), _row(9.6, 95)]  # 1.67x and 1.04x: the mean (7.8 s, 82.5) is 1.28x
    m = mean_target(per, grid)
    assert m["time_to_eps_mean"] == pytest.approx(7.8) and m["energy_mean"] == pytest.approx(82.5)
    assert m["target"]["beats"] and m["target"]["factor"] == pytest.approx(10 / 7.8)
    assert not mean_target([_row(6, 70), _row(11, 99)], grid)["target"]["beats"]  # 8.5 s, 84.5


def test_front_grid_and_expert_spec_on_the_command_line(tmp_path, capsys):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*sufficient condition.*")
        rows = analytic_front(ENV, split_seeds("train", 2), k_grid=(1.0, 2.0), gain_grid=(1.0,))
        assert [(r["law"], r["k"]) for r in rows] == [
            ("control1", 1.0), ("control1", 2.0), ("control2", 1.0), ("control2", 2.0)
        ]  # fmt: skip
        assert rows[2]["spec"] == "expert:law=control2,k=1,position_gain=1"
        rc = main(["--policy", "expert:law=control2,k=2,position_gain=4", "--policy", "zero",
                   "--option", "randomize.q0_range=5", "--option", "max_cycles=60",
                   "--episodes", "2", "--out", str(tmp_path)])  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    assert "| expert:law=control2,k=2,position_gain=4 | " in out and "| zero | 0 |" in out
    assert (tmp_path / "metrics.png").is_file() and (tmp_path / "trajectories.png").is_file()
    # episodes.csv: one row per policy and seed, whose means are the table's
    import csv
    import json

    import numpy as np

    eps = list(csv.DictReader(open(tmp_path / "episodes.csv")))
    table = json.loads((tmp_path / "results.json").read_text())
    assert [(r["policy"], int(r["seed"])) for r in eps] == [
        (p, s) for p in table for s in split_seeds("test", 2)
    ]
    for name, s in table.items():
        rows = [r for r in eps if r["policy"] == name]
        assert np.mean([float(r["final_dist"]) for r in rows]) == pytest.approx(
            s["final_dist_mean"]
        )
        assert np.mean([r["success"] == "True" for r in rows]) == s["success_rate"]
    assert all(
        r["time_to_eps"] == "" and r["diverged"] == "False" for r in eps if r["policy"] == "zero"
    )


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--policy", "expert:k=-1"], "k must be a positive number"),
        (["--policy", "expert:law=control9"], "law type must be one of"),
        (["--policy", "zero:k=1"], "takes no parameters"),
        (["--option", "dt=[1,"], "not valid YAML"),
        (["--option", "action.type=gain"], "action.type must be one of"),
        (["--option", "action.gain_range=8"], "an action option replaces the whole action"),
    ],
)
def test_bad_cli_input_is_refused_naming_it(argv, match, capsys, tmp_path):
    assert main([*argv, "--episodes", "1", "--out", str(tmp_path)]) == 2
    assert match in capsys.readouterr().out


COLL = dict(scenario="collision-star", randomize=True, max_cycles=40)


def test_filter_rows_side_by_side_and_the_swept_closest_pair(tmp_path, capsys):
    """``--safety-filter both``: every policy unfiltered, then filtered; the filtered expert
    keeps r while the unfiltered one does not (seeded), and the closest pair reported is the
    swept one (≤ the end-of-period distances a manual rollout sees)."""

    from baselines.evaluate import make_core, make_policy, run_episodes

    rc = main(["--scenario", "collision-star", "--randomize", "--option", "max_cycles=40",
               "--policy", "expert", "--safety-filter", "both", "--episodes", "3",
               "--out", str(tmp_path)])  # fmt: skip
    assert rc == 0
    rows = capsys.readouterr().out
    names = [ln.split("|")[1].strip() for ln in rows.splitlines() if ln.startswith("| expert")]
    assert names == ["expert", "expert + filter"]
    seeds = split_seeds("test", 3)
    pol = make_policy("expert", COLL)
    on = run_episodes(pol, seeds, {**COLL, "safety_filter": True}).summary()
    off = run_episodes(pol, seeds, COLL).summary()
    assert on["collisions_mean"] == 0 and on["min_pair_dist"] >= 0.2
    assert off["collisions_mean"] > 0 and off["min_pair_dist"] < 0.2
    assert 0 < on["filter_active_frac"] <= 1 and math.isnan(off["filter_active_frac"])
    b = make_core({**COLL, "action": "torque"}, 3)
    b.reset(seeds=seeds)
    pol.reset(seeds[0])
    obs, ends, swept = b.observe(), [], []
    for _ in range(40):
        obs, *_, info = b.step(pol.act_batch(obs))
        ends.append(info["min_pair_dist"].min())
        swept.append(info["swept_min_pair_dist"].min())
    assert off["min_pair_dist"] == min(swept) < min(ends)


def test_filter_mode_is_checked():
    from baselines.evaluate import filter_variants

    with pytest.raises(ValueError, match="safety_filter mode must be one of"):
        filter_variants(COLL, "maybe")
    assert [s for s, _ in filter_variants({**COLL, "safety_filter": {"v_max": 1.5}}, "both")] == [
        "",
        " + filter",
    ]
    assert filter_variants({**COLL, "safety_filter": {"v_max": 1.5}}, "on")[0][1][
        "safety_filter"
    ] == {"v_max": 1.5}


def test_a_law_grid_adds_control3s_barrier_radius_to_the_front():
    """``law_grid={"R": …}``: one row per barrier radius, each named by a spec that rebuilds it
    (the scenario's own R stays out of the name), and a shorter barrier behind the filter is a
    different law (here: it reaches ε sooner on the same seeds)."""
    from baselines.evaluate import front_params, make_policy, run_episodes
    from training.config import load_config

    env = {**load_config("training/configs/collision.yaml")["env"], "max_cycles": 400}  # 8 s
    seeds = split_seeds("validation", 4)
    rows = analytic_front(env, seeds, k_grid=(2.0,), gain_grid=(1.0,), law_grid={"R": (0.75, 2.0)})
    assert [r["law_params"] for r in rows] == [{"R": 0.75}, {"R": 2.0}]
    assert [r["spec"] for r in rows] == [
        "expert:law=control3,k=2,position_gain=1,R=0.75",
        "expert:law=control3,k=2,position_gain=1",
    ]
    assert front_params(rows[0]) == {"law": "control3", "k": 2.0, "position_gain": 1.0, "R": 0.75}
    again = run_episodes(make_policy(rows[0]["spec"], env), seeds, env).summary()
    assert again["energy_mean"] == rows[0]["energy_mean"]
    assert rows[0]["success_rate"] == 1.0 and rows[0]["collisions_mean"] == 0
    assert rows[0]["time_to_eps_mean"] < rows[1]["time_to_eps_mean"]


def _same(a, b) -> bool:
    import numpy as np

    return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


def test_the_front_in_one_batch_is_each_point_run_alone(monkeypatch):
    """``analytic_front`` runs its grid points side by side (an ``ExpertGrid`` over blocks of
    envs); each block's episodes are exactly the point's own run — here with episodes that end
    early (a collision terminates them) at different steps, split over two batches."""
    import baselines.evaluate as ev
    from baselines.policies import ExpertGrid, expert_from_params

    env = dict(scenario="collision-star", randomize=True, terminate_on_collision=True,
               max_cycles=120)  # fmt: skip
    seeds = split_seeds("validation", 4)
    monkeypatch.setattr(ev, "FRONT_BATCH_ENVS", 12)  # 3 points per batch: batches of 3 and 1
    rows = analytic_front(env, seeds, k_grid=(1.0, 3.0), gain_grid=(1.0, 4.0))
    core = ev.make_core(env, 1)
    alone = []
    for r in rows:
        pol = expert_from_params(core, ev.front_params(r))
        pol.env_action = "torque"
        alone.append((pol, ev.run_episodes(pol, seeds, env)))
        assert {k: r[k] for k in alone[-1][1].summary()} == pytest.approx(
            alone[-1][1].summary(), nan_ok=True, rel=0, abs=0
        ), r["spec"]
    lengths = {len(eb.t) for _, eb in alone}
    assert len(lengths) > 1, "the check needs points whose episodes end at different steps"
    grid = ExpertGrid([p for p, _ in alone], len(seeds))
    grid.env_action = "torque"
    for (_, eb), got in zip(alone, ev.run_blocks(grid, seeds, env, len(alone)), strict=True):
        for field in eb.__dataclass_fields__:
            assert _same(getattr(got, field), getattr(eb, field)), field


def test_an_expert_grid_takes_experts_that_differ_in_k_and_gain_only():
    from baselines.evaluate import make_core
    from baselines.policies import ExpertGrid, expert_from_params

    core = make_core({"scenario": "collision-star"}, 1)
    a = expert_from_params(core, {"law": "control3", "k": 1})
    b = expert_from_params(core, {"law": "control3", "k": 2, "R": 0.5})
    with pytest.raises(ValueError, match="differs from .* in more than k and position_gain"):
        ExpertGrid([a, b], 2)
    with pytest.raises(ValueError, match="obs has 3 envs, expected 1 experts × 2"):
        ExpertGrid([a], 2).act_batch(core.observe().repeat(3, 0))


def test_policies_side_by_side_are_each_policy_run_alone():
    """``PolicyBlocks`` (a validation's two passes in one batch): each block's episodes are the
    policy's own run, a seeded random policy's draws included; one action space for all."""
    import baselines.evaluate as ev
    from baselines.policies import PolicyBlocks

    seeds = split_seeds("validation", 3)
    pols = [ev.make_policy(s, ENV) for s in ("expert:law=control2,k=2,position_gain=2", "random",
                                              "zero")]  # fmt: skip
    for got, p in zip(ev.run_blocks(PolicyBlocks(pols, 3), seeds, ENV, 3), pols, strict=True):
        alone = ev.run_episodes(p, seeds, ENV)
        for field in alone.__dataclass_fields__:
            assert _same(getattr(got, field), getattr(alone, field)), (p.name, field)
    pols[0].env_action = "gains"
    with pytest.raises(ValueError, match="one action space for all"):
        PolicyBlocks(pols, 3)


def test_run_many_groups_by_action_space_and_keeps_each_run_and_the_order():
    """``run_many`` (evaluate's, the report's and validation's policies side by side): a learned
    model in its gains space and the torque-space policies run in their own batches, each
    result the policy's run alone, in the order given."""
    import baselines.evaluate as ev
    from baselines.policies import model_config

    model = "docs/results/models/fixed-default-80M"
    env = {**model_config(model)["env"], "max_cycles": 80}
    seeds = split_seeds("test", 3)
    pols = [ev.make_policy(s, env) for s in ("random", model, "expert", "zero")]
    assert len({json.dumps(ev.policy_env_options(p, env), sort_keys=True) for p in pols}) == 2
    pols.append(pols[0])  # one seeded random policy twice: each time as alone
    for p, got in zip(pols, ev.run_many(pols, seeds, env), strict=True):
        alone = ev.run_episodes(p, seeds, env)
        for field in alone.__dataclass_fields__:
            assert _same(getattr(got, field), getattr(alone, field)), (p.name, field)


def test_report_refuses_a_malformed_law_grid(capsys):
    from training.report import main as report_main

    with pytest.raises(SystemExit):
        report_main(["--law-grid", "R0.5,1"])
    assert "NAME=V1,V2" in capsys.readouterr().err
    assert report_main(["--law-grid", "Q=1,2", "--episodes", "1", "--tune-episodes", "1",
                        "--config", "training/configs/collision.yaml"]) == 2  # fmt: skip
    assert "unknown parameter(s) ['Q']" in capsys.readouterr().out
    assert report_main(["--law-grid", "R=0.5", "--law-grid", "R=1", "--episodes", "1",
                        "--config", "training/configs/collision.yaml"]) == 2  # fmt: skip
    assert "--law-grid: ['R'] given more than once" in capsys.readouterr().out


def test_no_policy_beats_the_filters_speed_limit_bound():
    """Behind the filter every agent keeps ‖q̇ᵢ‖ ≤ v_max, so each successful episode's time to ε
    is at least ``speed_limit_bound``; the bound is not vacuous (> 0 where agents start outside
    ε) and needs a filter."""
    from baselines.evaluate import make_policy, run_episodes, speed_limit_bound
    from training.config import load_config

    env = {**load_config("training/configs/collision.yaml")["env"], "max_cycles": 400}
    seeds = split_seeds("test", 4)
    lb = speed_limit_bound(env, seeds)
    assert (lb > 0.5).all()
    for spec in ("expert:law=control3,k=2,position_gain=1,R=0.5", "expert"):
        r = run_episodes(make_policy(spec, env), seeds, env)
        ok = r.success
        assert ok.any() and (r.time_to_eps[ok] >= lb[ok]).all()
    with pytest.raises(ValueError, match="no safety filter"):
        speed_limit_bound({**env, "safety_filter": False}, seeds)
