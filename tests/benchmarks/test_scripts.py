"""The benchmark scripts run as ``python benchmarks/X.py``, which puts benchmarks/ first
on sys.path: a script named like the project's one import package would shadow it for
every other script (benchmarks/protocol.py once broke e2e.py and stress.py)."""

import tomllib
from pathlib import Path

import prehension

ROOT = Path(__file__).resolve().parents[2]


def test_the_import_package_is_the_installed_one():
    folders = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    assert Path(prehension.__file__).parent.name in {"prehension", folders["prehension"]}


def test_no_benchmark_shadows_the_package():
    scripts = {p.stem for p in (ROOT / "benchmarks").glob("*.py")} | {
        p.name for p in (ROOT / "benchmarks").iterdir() if p.is_dir()}
    assert "prehension" not in scripts
