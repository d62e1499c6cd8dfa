"""Scene helpers shared by the scene, snapshot and scenario tests."""

from __future__ import annotations

from prehension.server.scene import Scene


def run(scene: Scene, seconds: float, dt: float = 1 / 30) -> None:
    """Step ``scene`` for ``seconds`` of simulated time in steps of ``dt``."""
    end = scene.time + seconds
    while scene.time < end - 1e-9:
        scene.step(dt)
