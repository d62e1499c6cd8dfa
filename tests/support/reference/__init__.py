"""Numpy twins kept only as test oracles (the library has the real implementation)."""
