"""The benchmark scripts run as ``python benchmarks/X.py``, which puts benchmarks/ first
on sys.path: a script named like one of the project's packages would shadow it for
every other script (benchmarks/protocol.py once broke e2e.py and stress.py)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = sorted(p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file() and p.name != "tests")


def test_the_project_packages_are_found():
    assert {"protocol", "server", "glove_daemon", "clients", "prehension"} <= set(PACKAGES)


def test_no_benchmark_shadows_a_package():
    scripts = {p.stem for p in (ROOT / "benchmarks").glob("*.py")} | {
        p.name for p in (ROOT / "benchmarks").iterdir() if p.is_dir()}
    assert not scripts & set(PACKAGES), f"rename benchmarks/{sorted(scripts & set(PACKAGES))}"
