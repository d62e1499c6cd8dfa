"""The server's compiled (numba) kernels: the only package that imports numba.

One rule: every kernel has a reference it must equal, and one test that says so.

==============  ===========================================================  ========  ==================
kernel          reference                                                    tol.      test
==============  ===========================================================  ========  ==================
fk.py           kinematics/fk.py forward_kinematics, sensor_spheres,         1e-12     test_fk.py
                volume_poses (numpy)
hand.py         kinematics/fk.py (whole-actor FK), numpy all-pairs gaps      1e-12 m   test_hand.py
ik.py           none kept (the solver is the kernel); its answers checked    1e-9      test_ik.py
                by kinematics/fk.py hand_center_pose
primitives.py   objects/primitives.py ``obj.query``                          1e-12 m   test_primitives.py
glove.py        server/live/mapping.py GloveMapping (plain Python)           1e-12     test_glove.py
live.py         server/live/fingers.py blocked_fingers, touching (numpy);    exact     test_live.py
                oracle tests/support/reference/fingers.py
==============  ===========================================================  ========  ==================

Tests are in tests/server/kernels/. Shared arithmetic (Rodrigues rotation, world → local, sphere gap) is written once in
:mod:`._blocks`. Entry points with many tables take ``typing.NamedTuple``\\ s of arrays
(``ArmTables``, ``IKParams``, ``ActorTables``, ``HandTables``, ``GroupTables``,
``WorldArrays``, ``SearchParams``, ``LiveTables``, ``GloveTables``), so two arrays of one
shape cannot be swapped silently. Their field types must stay fixed (int64 indices,
float64 values, Python int/float/bool scalars): another type is another compiled
specialization (tests/server/test_service_gloves.py checks none appears after warm-up).
A public function never switches between a kernel and its reference behind its caller:
the one dispatch by shape ("compiled for primitives, ``obj.query`` otherwise") is
``prehension.server.sensors.proximity``.

Where the compiled code is cached. Every kernel is ``@njit(cache=True)``, and numba keys
a kernel's cache entry on its own file only: after a change in a module it inlines
(:mod:`._blocks`, or another kernel module whose function it calls) it would load stale
machine code. So this package, before any kernel module is imported (importing
``prehension.server.kernels.fk`` runs this file first), points ``numba.config.CACHE_DIR``
at ``<base>/prehension-kernels-<key>``: ``<key>`` hashes every ``server/kernels/*.py``
file and numba's and numpy's versions (:func:`cache_key`), so any change to a kernel
source or to those versions starts a new, empty cache. ``<base>`` is
``$NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/prehension/numba`` or
``~/.cache/prehension/numba``, never the source tree (not writable in every install).
numba reads ``config.CACHE_DIR`` when a kernel is decorated, i.e. when its module is
imported; caches of older keys are left in ``<base>`` (delete them at will).
:data:`CACHE_DIR` is the directory in use (``prehension server --compile-only`` prints it).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numba
import numpy as np

#: Name of a cache directory in the base, before the key.
CACHE_PREFIX = "prehension-kernels-"


def cache_key(paths: Iterable[str | os.PathLike], versions: Mapping[str, str]) -> str:
    """16 hex digits of SHA-256 over the files ``paths`` (their names and bytes, sorted by
    name) and ``versions`` (name -> version, sorted by name): equal inputs, equal key."""
    h = hashlib.sha256()
    for path in sorted((Path(p) for p in paths), key=lambda p: p.name):
        data = path.read_bytes()
        h.update(f"file {path.name} {len(data)}\n".encode())
        h.update(data)
    for name in sorted(versions):
        h.update(f"version {name} {versions[name]}\n".encode())
    return h.hexdigest()[:16]


def cache_base(environ: Mapping[str, str] = os.environ) -> Path:
    """$NUMBA_CACHE_DIR if set, else $XDG_CACHE_HOME/prehension/numba or
    ~/.cache/prehension/numba."""
    if environ.get("NUMBA_CACHE_DIR"):
        return Path(environ["NUMBA_CACHE_DIR"])
    xdg = environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "prehension" / "numba"


def _sources() -> list[Path]:
    return sorted(Path(__file__).resolve().parent.glob("*.py"))


#: The directory numba caches this package's kernels in (set before any kernel module is
#: imported; numba fixes each kernel's cache path when the kernel is decorated).
CACHE_DIR = str(cache_base() / (CACHE_PREFIX + cache_key(
    _sources(), {"numba": numba.__version__, "numpy": np.__version__})))
numba.config.CACHE_DIR = CACHE_DIR
