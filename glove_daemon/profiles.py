"""What each glove or tracker reports: channel count, raw scale, default flex mapping.

Pure data. A calibration file can override the flex mapping (``channels``) when a
glove's sensor order differs from the documented default (docs/glove_daemon.md).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["DeviceProfile", "FIVEDT16", "FIVEDT5", "CYBERGLOVE18", "CYBERGLOVE22", "FASTRAK",
           "SIM", "text_profile", "LENGTH_UNITS"]

#: Metres per unit for tracker positions.
LENGTH_UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254}


@dataclass(frozen=True, slots=True)
class DeviceProfile:
    """A device's readings.

    Attributes:
        name: driver scheme (``5dt16``, ``cyberglove``…).
        channels: number of raw glove channels per reading (0 for a tracker only).
        raw_range: (lowest, highest) raw value of a flex channel, device units.
        flex_channels: 10 indices into the raw channels, in the hand frame's order (thumb
            proximal, thumb distal, index proximal, … pinky distal).
        palm: readings carry a palm position and orientation.
        length_unit: unit of palm positions, a key of :data:`LENGTH_UNITS`.
    """

    name: str
    channels: int
    raw_range: tuple[float, float]
    flex_channels: tuple[int, ...]
    palm: bool = False
    length_unit: str = "m"


# 5DT-16 order: thumb near, thumb far, thumb-index abd, index near, index far, ...
FIVEDT16 = DeviceProfile("5dt16", 16, (0.0, 4095.0), (0, 1, 3, 4, 6, 7, 9, 10, 12, 13))
# 5DT-5: one sensor per finger feeds both flex values; channels 5, 6 are pitch, roll.
FIVEDT5 = DeviceProfile("5dt5", 7, (0.0, 255.0), (0, 0, 1, 1, 2, 2, 3, 3, 4, 4))
# CyberGlove 18: thumb rot, thumb MCP, thumb IP, thumb abd, index MCP, index PIP,
# middle MCP, middle PIP, mid-index abd, ring MCP, ring PIP, ring-mid abd, pinky MCP,
# pinky PIP, pinky-ring abd, palm arch, wrist flex, wrist abd.
CYBERGLOVE18 = DeviceProfile("cyberglove", 18, (1.0, 254.0), (1, 2, 4, 5, 6, 7, 9, 10, 12, 13))
# CyberGlove 22 adds a DIP sensor per finger after each PIP.
CYBERGLOVE22 = DeviceProfile("cyberglove", 22, (1.0, 254.0), (1, 2, 4, 5, 7, 8, 11, 12, 15, 16))
FASTRAK = DeviceProfile("fastrak", 0, (0.0, 1.0), (), palm=True, length_unit="inch")
# sim: flex on a 0..1000 scale so it goes through calibration like a real glove.
SIM = DeviceProfile("sim", 10, (0.0, 1000.0), tuple(range(10)), palm=True, length_unit="m")


def text_profile(count: int, raw_range: tuple[float, float], unit: str) -> DeviceProfile:
    """Profile of a text glove printing ``count`` (10 or 16) numbers per line."""
    return DeviceProfile("text", 10, raw_range, tuple(range(10)), palm=count == 16, length_unit=unit)
