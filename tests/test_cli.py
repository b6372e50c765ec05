"""Tests of the ``setagg`` command line (reproduce, list, rollout, errors)."""

from __future__ import annotations

import json
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pytest  # noqa: E402

from setagg_env.cli import main  # noqa: E402
from setagg_env.scenarios import PAPER_SCENARIOS  # noqa: E402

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
