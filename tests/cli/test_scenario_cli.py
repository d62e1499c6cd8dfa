"""`prehension scenario run`: real processes; bad files are one line FILE:LINE: reason, exit 2."""

from __future__ import annotations

import json

import pytest

GOOD = """\
name = "tiny"
rate = 30
duration = 1.5

[[actors]]
name = "alice"

[[objects]]
name = "cube"
shape = "cube"
params = { size = 0.3 }
position = [0.45, 0, 1.0]

[[timeline]]
at = 0.1
cmd = "grasp"
actor = "alice"
object = "cube"
hands = "both"
duration = 0.6
"""

BAD = {
    "unknown command": (GOOD.replace('cmd = "grasp"', 'cmd = "grab"'), 16, "unknown command 'grab'"),
    "unknown actor": (GOOD.replace('actor = "alice"', 'actor = "carol"'), 17, "unknown actor 'carol'"),
    "missing field": (GOOD.replace('object = "cube"\n', ''), 14, "field 'object' is missing"),
    "time in the past": (GOOD + '\n[[timeline]]\nat = 0.05\ncmd = "release"\nactor = "alice"\n', 23,
                         "earlier than the previous entry"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_file_is_one_line_with_file_and_line(case, run_cli, tmp_path):
    text, line, reason = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    result = run_cli("scenario", "run", str(path), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    err = result.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert f"{path}:{line}:" in err and reason in err, err
    assert not (tmp_path / "out").exists()


def test_run_writes_recording_and_summary(run_cli, tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    out = tmp_path / "out"
    result = run_cli("scenario", "run", str(path), "--out", str(out), "--rate", "20", "--json")
    assert result.returncode == 0, result.stderr
    figures = result.json()
    assert figures["frames"] == 31 and figures["grasps"] == 1 and figures["errors"] == 0
    assert "frames/s" in result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert [e["kind"] for e in summary["events"]] == ["grasp_started", "grasped"]
    assert summary["rate_hz"] == 20
    assert (out / "recording.rec").read_bytes().startswith(b"PREHENSION-RECORDING 1 ")


def test_refused_command_is_an_error_event_and_exit_1(run_cli, tmp_path):
    path = tmp_path / "far.toml"
    path.write_text(GOOD.replace("position = [0.45, 0, 1.0]", "position = [3, 0, 1.0]"))
    result = run_cli("scenario", "run", str(path), "--out", str(tmp_path / "out"), "--quiet")
    assert result.returncode == 1
    assert f"{path}:14: unreachable" in result.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["events"][0]["kind"] == "error"


def test_check_validates_without_running(run_cli, tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    result = run_cli("scenario", "check", str(path))
    assert result.returncode == 0 and "1 timeline entries" in result.stdout
    path.write_text(GOOD.replace("duration = 0.6", "duration = -1"))
    result = run_cli("scenario", "check", str(path))
    assert result.returncode == 2 and f"{path}:20:" in result.stderr


def test_no_check_skips_the_penetration_figures(run_cli, tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    result = run_cli("scenario", "run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-check")
    assert result.returncode == 0, result.stderr
    assert "not checked" in result.stdout
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["penetration_per_frame_m"] == [] and len(summary["grasps"]) == 1
