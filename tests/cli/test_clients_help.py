"""The clients' subcommands answer --help without importing numpy, zmq or matplotlib."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.support.processes import ROOT, cli_env


@pytest.mark.parametrize("argv", [["record"], ["render"], ["ctl"], ["view"], ["view", "text"], ["export", "bvh"]])
def test_help_is_light(argv):
    code = ("import sys, runpy; sys.argv = ['prehension'] + %r + ['--help']\n"
            "try:\n    from prehension.cli import main; main()\n"
            "except SystemExit: pass\n"
            "heavy = [m for m in ('numpy', 'zmq', 'matplotlib', 'trimesh') if m in sys.modules]\n"
            "print('HEAVY', heavy)" % argv)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(), cwd=ROOT,
                         timeout=30)
    assert "usage:" in out.stdout
    assert out.stdout.strip().endswith("HEAVY []"), out.stdout[-300:]
