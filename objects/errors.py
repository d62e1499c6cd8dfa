"""The objects package's one root exception."""

from __future__ import annotations


class ObjectError(Exception):
    """A broken contract when making or querying an object: unknown shape, bad params, bad
    pose, an unreadable or empty mesh file, points of the wrong shape or non-finite."""
