"""The kinematics package's one root exception."""

from __future__ import annotations


class KinematicsError(Exception):
    """Root of every error the kinematics package raises on a broken contract."""


class ModelError(KinematicsError):
    """An actor model that cannot be built, or a posture or frame that does not fit it."""
