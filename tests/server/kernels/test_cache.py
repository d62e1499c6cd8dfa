"""The kernels' disk cache is keyed by the kernel sources and numba's and numpy's versions
(server/kernels/__init__.py), so a change in an inlined module cannot load stale code."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import prehension.server.kernels as kernels
from prehension.server.kernels import CACHE_PREFIX, cache_base, cache_key

SOURCES = Path(kernels.__file__).resolve().parent
VERSIONS = {"numba": "0.1", "numpy": "2.0"}


def _copy_sources(tmp_path: Path) -> list[Path]:
    out = []
    for src in sorted(SOURCES.glob("*.py")):
        dst = tmp_path / src.name
        shutil.copyfile(src, dst)
        out.append(dst)
    return out


def test_key_changes_with_one_byte_of_one_source_only(tmp_path):
    paths = _copy_sources(tmp_path)
    assert len(paths) > 2 and any(p.name == "_blocks.py" for p in paths)
    key = cache_key(paths, VERSIONS)
    assert len(key) == 16 and int(key, 16) >= 0
    assert cache_key(paths, VERSIONS) == key  # nothing changed
    assert cache_key(reversed(paths), dict(reversed(list(VERSIONS.items())))) == key  # order is not content
    blocks = tmp_path / "_blocks.py"
    data = bytearray(blocks.read_bytes())
    data[len(data) // 2] ^= 1
    blocks.write_bytes(bytes(data))
    changed = cache_key(paths, VERSIONS)
    assert changed != key
    data[len(data) // 2] ^= 1
    blocks.write_bytes(bytes(data))
    assert cache_key(paths, VERSIONS) == key  # back to the same bytes, back to the same key
    assert cache_key(paths, {**VERSIONS, "numba": "0.2"}) != key


def test_key_of_the_installed_package_is_the_one_in_use():
    import numba
    import numpy as np

    key = cache_key(SOURCES.glob("*.py"), {"numba": numba.__version__, "numpy": np.__version__})
    assert Path(kernels.CACHE_DIR) == cache_base() / (CACHE_PREFIX + key)
    assert numba.config.CACHE_DIR == kernels.CACHE_DIR


def test_cache_base_follows_the_environment(tmp_path):
    assert cache_base({"NUMBA_CACHE_DIR": str(tmp_path)}) == tmp_path
    assert cache_base({"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "prehension" / "numba"
    assert cache_base({}) == Path.home() / ".cache" / "prehension" / "numba"


_CHILD = """
import json, numba
import prehension.server.kernels._blocks as b
from prehension.server.kernels import CACHE_DIR
b.axis_rotation(0.0, 0.0, 1.0, 0.5)
print(json.dumps({"config": numba.config.CACHE_DIR, "package": CACHE_DIR}))
"""


def test_a_kernel_compiles_into_the_keyed_directory(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    env.pop("NUMBA_DISABLE_JIT", None)
    proc = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    assert seen["config"] == seen["package"]
    where = Path(seen["config"])
    assert where.parent == tmp_path and where.name == Path(kernels.CACHE_DIR).name  # same sources, same key
    files = {p.suffix for p in where.rglob("*")}
    assert {".nbi", ".nbc"} <= files, sorted(str(p) for p in where.rglob("*"))
