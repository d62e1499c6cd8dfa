"""What `pip install .` puts into site-packages: exactly one import package,
``prehension`` (and its dist-info), with every part and its data files.

The wheel is built offline from a copy of the sources (``--no-build-isolation``: the
venv has setuptools >= 77, the Makefile installs it), so the checkout stays clean.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGE_DIRS: dict[str, str] = CONFIG["tool"]["setuptools"]["package-dir"]


@pytest.fixture(scope="module")
def wheel_names(tmp_path_factory) -> list[str]:
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for folder in PACKAGE_DIRS.values():
        shutil.copytree(ROOT / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                           "-w", str(out), str(src)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    (whl,) = out.glob("prehension-*.whl")
    return zipfile.ZipFile(whl).namelist()


def test_only_prehension_is_installed(wheel_names):
    tops = {name.split("/")[0] for name in wheel_names}
    assert tops == {"prehension", f"prehension-{CONFIG['project']['version']}.dist-info"}
    assert not any(name.endswith(".pth") for name in wheel_names)


def test_every_package_folder_is_in_the_wheel(wheel_names):
    """A sub-package missing from pyproject.toml's `packages` list would install without
    its modules: every folder with an __init__.py under a mapped folder is listed."""
    installed = {n.rsplit("/", 1)[0] for n in wheel_names if n.endswith("/__init__.py")}
    for package, folder in PACKAGE_DIRS.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).parts
            assert "/".join(package.split(".") + list(rel)) in installed, f"{init.parent} is not packaged"


def test_the_web_page_ships_with_the_viewer(wheel_names):
    for asset in ("index.html", "viewer.js", "viewer.css"):
        assert f"prehension/clients/web/{asset}" in wheel_names


def test_the_example_scenarios_ship_for_the_demo(wheel_names):
    for scenario in (ROOT / "examples").glob("*.toml"):
        assert f"prehension/examples/{scenario.name}" in wheel_names


def test_the_command_is_the_cli_entry_point():
    assert CONFIG["project"]["scripts"] == {"prehension": "prehension.cli:main"}
    assert PACKAGE_DIRS["prehension"] == "cli" and not (ROOT / "prehension").exists()
