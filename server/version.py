"""The installed distribution's version: what ``describe`` reports and ``prehension
--version`` prints. Standard library only (no numpy, no zmq), so the CLI can import it
and still answer at once."""

from __future__ import annotations

import functools

#: The distribution whose metadata holds the version (pyproject.toml's project.name).
DISTRIBUTION = "prehension"
#: Reported only when that metadata is missing (the source tree run without installing).
UNKNOWN = "0+unknown"


@functools.cache
def package_version() -> str:
    """``importlib.metadata``'s version of the installed distribution, else :data:`UNKNOWN`."""
    from importlib import metadata

    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return UNKNOWN
