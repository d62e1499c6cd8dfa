"""The suite's fixtures. Nothing imports this module: shared helpers are the package
tests/support/ (tests/README.md)."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from prehension.kinematics.model import build_model
from tests.support.processes import ROOT, CliResult, cli_env


@pytest.fixture
def run_cli():
    """run_cli(*args, timeout=60, input=None) -> CliResult (stdout, stderr, returncode, json())."""

    def _run(*args: str, timeout: float = 60, input: str | None = None) -> CliResult:
        proc = subprocess.run(
            [sys.executable, "-m", "prehension", *map(str, args)],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=cli_env(),
            cwd=ROOT,
            input=input,
        )
        return CliResult(proc)

    return _run


@pytest.fixture
def free_tcp_port():
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def model():
    """The default actor model (1.75 m): frozen, so one for the whole session."""
    return build_model()
