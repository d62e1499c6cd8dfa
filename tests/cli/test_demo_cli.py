"""``prehension demo --headless``: the README's main job, without the web page, as a
real process: glove daemon, server, scenario, recorder, GIF. Run twice into the same
directory (the second run replaces the first's files)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from prehension.protocol.recording import read_recording
from tests.support.processes import ROOT, cli_env

pytestmark = pytest.mark.e2e


def _demo(out) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "prehension", "demo", "--headless", "--out", str(out),
                           "--duration", "4"], env=cli_env(), cwd=ROOT, capture_output=True, text=True, timeout=180)


def test_headless_demo_runs_records_renders_and_runs_again(tmp_path):
    out = tmp_path / "demo"
    for attempt in range(2):
        r = _demo(out)
        assert r.returncode == 0, (attempt, r.stdout[-2000:], r.stderr[-2000:])
        summary = json.loads((out / "summary.json").read_text())
        stats = summary["stats"]
        assert stats["frames_in"] > 100 and stats["drops_total"] == 0, stats  # the glove drove its actor
        assert stats["gloves"]["right"]["attached"] == ["glover", "right"]
        assert (out / "demo.gif").stat().st_size > 10_000
        messages = [m for _, _, m in read_recording(out / "demo.rec")]
        actors = {m.actor for m in messages if type(m).__name__ == "Posture"}
        assert {"alice", "bob", "glover"} <= actors, actors
        assert any(type(m).__name__ == "Posture" and m.source is not None for m in messages)
