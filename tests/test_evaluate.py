"""Evaluation: the analytic front and the 20 % target test, the policy spec on the command
line, and figures that show what a NaN means."""

from __future__ import annotations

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


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--policy", "expert:k=-1"], "k must be a positive number"),
        (["--policy", "expert:law=control9"], "law type must be one of"),
        (["--policy", "zero:k=1"], "takes no parameters"),
        (["--option", "dt=[1,"], "not valid YAML"),
        (["--option", "action.type=gain"], "action.type must be one of"),
    ],
)
def test_bad_cli_input_is_refused_naming_it(argv, match, capsys, tmp_path):
    assert main([*argv, "--episodes", "1", "--out", str(tmp_path)]) == 2
    assert match in capsys.readouterr().out
