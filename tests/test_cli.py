"""Tests of the ``setagg`` command line (reproduce, list, rollout, errors)."""

from __future__ import annotations

import json
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pytest  # noqa: E402

from setagg_env.cli import main  # noqa: E402
from setagg_env.scenarios.scenario import PAPER_SCENARIOS  # noqa: E402

METRIC_KEYS = {
    "q_final",
    "max_dist_to_X0",
    "max_pair_dist",
    "min_pair_dist",
    "max_speed_final",
    "lyapunov_max_increase",
    "checks",
}


def test_reproduce_fixed_writes_metrics_and_pngs(tmp_path, capsys):
    out = tmp_path / "tmp"
    assert main(["reproduce", "fixed", "--t-final", "5", "--out", str(out), "-q"]) == 0
    d = out / "fixed"
    text = (d / "metrics.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    m = json.loads(text)
    assert METRIC_KEYS <= set(m)
    assert len(m["q_final"]) == 8 and len(m["q_final"][0]) == 2
    assert m["t_final"] == pytest.approx(5.0)
    assert m["lyapunov_max_increase"] >= 0.0
    for png in ("snapshots", "zoom_final", "velocities", "pair_distances", "lyapunov"):
        data = (d / f"{png}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    s = capsys.readouterr().out
    assert "fixed" in s and "aggregates" in s and ("PASS" in s or "FAIL" in s)


def test_reproduce_all_short(tmp_path, capsys):
    out = tmp_path / "all"
    rc = main(["reproduce", "--all", "--t-final", "2", "--out", str(out), "-q"])
    assert rc == 0
    s = capsys.readouterr().out
    for name in PAPER_SCENARIOS:
        m = json.loads((out / name / "metrics.json").read_text())
        assert m["scenario"] == name
        assert (out / name / "snapshots.png").is_file()
        assert name in s
    assert "theory-check warnings" in s
    summary = json.loads((out / "summary.json").read_text())
    assert [r["name"] for r in summary["scenarios"]] == list(PAPER_SCENARIOS)
    # nonconvex has no X_0: null in JSON, the hull distance instead
    nc = json.loads((out / "nonconvex" / "metrics.json").read_text())
    assert nc["max_dist_to_X0"] is None and nc["max_dist_to_hull_X0"] >= 0


def test_list(capsys):
    assert main(["list"]) == 0
    s = capsys.readouterr().out
    for name in PAPER_SCENARIOS:
        assert name in s


def test_rollout_writes_gif(tmp_path, capsys):
    gif = tmp_path / "tmp" / "x.gif"
    rc = main(["rollout", "fixed", "--policy", "expert", "--steps", "20", "--video", str(gif)])
    assert rc == 0
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    s = capsys.readouterr().out
    assert "return" in s and "max dist to X0" in s


def test_rollout_options_and_random_policy(capsys):
    rc = main(["rollout", "fixed", "--policy", "random", "--steps", "5", "--option", "dt=0.02"])
    assert rc == 0
    assert "steps=5" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["reproduce", "no-such-scenario"], "no-such-scenario"),
        (["rollout", "no-such-scenario"], "no-such-scenario"),
        (["rollout", "fixed", "--option", "bogus=1"], "bogus"),
        (["rollout", "fixed", "--option", "novalue"], "key=value"),
        (["reproduce", "fixed", "--t-final", "-1"], "t_final"),
        (["reproduce"], "--all"),
    ],
)
def test_errors_exit_2_with_message(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert "Traceback" not in err


def test_console_script_entry_point():
    from importlib.metadata import entry_points

    eps = {e.name: e.value for e in entry_points(group="console_scripts")}
    if "setagg" not in eps:
        pytest.skip("package not installed (pip install -e .)")
    assert eps["setagg"] == "setagg_env.cli:main"


def _row(name: str, checks: list[dict], warnings: list[str]) -> dict:
    m = {"max_dist_to_X0": 1.41, "max_pair_dist": 4.22, "min_pair_dist": 0.844}
    return {
        "name": name,
        "metrics": m | {"max_speed_final": 0.47},
        "checks": checks,
        "warnings": warnings,
        "wall": 1.0,
    }


def test_summary_reads_as_what_was_measured_against_the_paper(capsys):
    """Issue 12: a PASS of an expected *non*-aggregation shows the comparison that holds
    ("0.474 > 0.05", "does not aggregate"), never "(<= 0.05)" next to a larger value, and long
    warnings are wrapped at word boundaries, not cut."""
    import types

    import numpy as np

    from setagg_env.cli import _print_summary, check_expectations

    sc = types.SimpleNamespace(
        expect={"aggregates": False, "keeps_moving": True},
        graph=types.SimpleNamespace(is_fixed=False),
        sets=None,
    )
    roll = types.SimpleNamespace(
        law=types.SimpleNamespace(avoids_collisions=True, r=0.2),
        t=np.linspace(0, 10, 11),
        qd=np.ones((11, 2, 2)),
    )
    m = {"max_pair_dist": 4.22, "max_speed_final": 0.474, "max_dist_to_X0": 1.41}
    checks = check_expectations(sc, roll, m)
    assert [c["ok"] for c in checks] == [True, True]
    assert "not settled: final speed 0.474 > 0.05" in checks[0]["value"]
    long = "UserWarning: " + " ".join(f"word{i}" for i in range(80)) + " theend"
    _print_summary([_row("collision-switching", checks, [long])], 1.0)
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "does not aggregate" in ln)
    assert line.split()[0] == "PASS" and "(<=" not in line
    assert "theend" in out and "…" not in out  # the whole warning, wrapped
    assert all(len(ln) <= 100 for ln in out.splitlines() if "word" in ln)


def test_figure_titles_fit_and_oscillating_trails_are_trimmed():
    """Issue 12 figures: a long title is wrapped to the figure's width at word boundaries (no
    clipping at either edge); a path many times the plot's size keeps only its latest part,
    a converging one keeps all of it."""
    import numpy as np

    from setagg_env.rendering.plots import _fit, _trail_start

    title = "nonconvex: control1 (Theorem 1 n/a: non-convex sets): positions and local sets " * 2
    lines = _fit(title, 8.0, 11).splitlines()
    assert len(lines) > 1 and all(len(ln) <= int(8.0 * 72 / (0.56 * 11)) for ln in lines)
    assert " ".join(lines).split() == title.split()
    t = np.linspace(0, 100, 2001)
    wiggle = np.stack([np.cos(7 * t), np.sin(5 * t)], -1)[:, None, :].repeat(3, 1)  # (T, 3, 2)
    assert _trail_start(wiggle, len(t) - 1, span=3.0) > 1500
    straight = np.linspace(0, 1, 2001)[:, None, None] * np.ones((1, 3, 2))
    assert _trail_start(straight, len(t) - 1, span=3.0) == 0
