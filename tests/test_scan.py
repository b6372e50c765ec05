"""``training.scan``: a law's gains against the analytic front on the same seeds."""

from __future__ import annotations

import json

import pytest

from training.scan import main

COLL = ["--config", "training/configs/collision.yaml", "--option", "max_cycles=300",
        "--episodes", "2"]  # fmt: skip


def test_a_scan_of_the_fronts_own_points_reads_margin_one_on_its_front(tmp_path, capsys):
    """Scanned against itself on the same seeds, every point is its own rival: the points on
    the time-energy front read margin exactly 1, the dominated ones below 1; the files are
    written and the table sorts by margin."""
    grid = ["--k-grid", "1,2", "--gain-grid", "1", "--law-grid", "R=0.75,2"]
    front = ["--front-k-grid", "1,2", "--front-gain-grid", "1", "--front-law-grid", "R=0.75,2"]
    rc = main([*COLL, "--law", "control3", *grid, *front, "--out", str(tmp_path), "--no-progress"])
    assert rc == 0
    res = json.loads((tmp_path / "table.json").read_text())
    from baselines.evaluate import pareto

    nan = float("nan")  # the JSON's null
    rows = [{**r, "time_to_eps_mean": r["time_to_eps_mean"] or nan} for r in res["front"]]
    on_front = {r["spec"] for r in pareto(rows)}
    assert len(res["points"]) == 4 and on_front
    for p in res["points"]:
        if p["spec"] in on_front:
            assert p["margin"] == pytest.approx(1.0) and p["limiting"] == p["spec"]
        else:
            assert p["margin"] < 1.0
    margins = [p["margin"] for p in res["points"]]
    assert margins == sorted(margins, reverse=True)
    md = (tmp_path / "table.md").read_text()
    assert (tmp_path / "scan.png").is_file() and "| point |" in md
    argv = [*COLL, "--law", "control3", *grid, *front, "--out", str(tmp_path), "--no-progress"]
    assert res["argv"] == argv and f"Written by `python -m training.scan {argv[0]} " in md
    assert "| point |" in capsys.readouterr().out
    (tmp_path / "scan.png").unlink()  # --replot redraws it from table.json alone
    assert main(["--replot", str(tmp_path)]) == 0 and (tmp_path / "scan.png").is_file()


def test_a_bad_parameter_is_refused_before_any_episode(monkeypatch, capsys):
    import baselines.evaluate as ev

    def no_episode(*a, **k):
        raise AssertionError("an episode ran before the parameters were checked")

    monkeypatch.setattr(ev, "run_episodes", no_episode)
    rc = main([*COLL, "--law", "tracking", "--law-grid", "v=2", "--front-law-grid", "Q=1"])
    assert rc == 2 and "unknown parameter(s) ['Q']" in capsys.readouterr().out
    rc = main([*COLL, "--law", "tracking", "--law-grid", "R=0.1"])  # below r = 0.2
    assert rc == 2 and "R must be > r" in capsys.readouterr().out
    rc = main([*COLL, "--law", "tracking", "--law-grid", "v=2", "--law-grid", "v=3"])
    assert rc == 2 and "['v'] given more than once" in capsys.readouterr().out
    rc = main([*COLL, "--law", "nope"])
    assert rc == 2 and "law type must be one of" in capsys.readouterr().out
