"""Device specs: ``scheme:path?key=value&key=value`` (pure).

Examples: ``5dt16:/dev/ttyUSB0?baud=19200``, ``cyberglove:/dev/ttyS0?sensors=22``,
``fastrak:/dev/ttyUSB1?station=2``, ``text:/dev/ttyACM0?values=16``,
``sim:?rate=60``, ``replay:session.rec?speed=2``. The options each scheme accepts
are listed in :data:`OPTIONS`; an unknown scheme or option is a SpecError.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from urllib.parse import parse_qsl

from prehension.glove_daemon.errors import SpecError

__all__ = ["DeviceSpec", "parse_spec", "OPTIONS", "GLOVE_SCHEMES", "TRACKER_SCHEMES"]

_SERIAL = {"baud", "timeout"}
_COMMAND = _SERIAL | {"mode", "rate"}
#: scheme -> accepted option names.
OPTIONS: dict[str, set[str]] = {
    "5dt16": _SERIAL,
    "5dt5": _COMMAND,
    "cyberglove": _COMMAND | {"sensors"},
    "fastrak": _COMMAND | {"station"},
    "text": _SERIAL | {"values", "range", "unit"},
    "sim": {"rate", "period"},
    "replay": {"speed", "delay", "loop"},
}
#: Schemes that may drive ``--device`` and ``--tracker``.
GLOVE_SCHEMES = ("5dt16", "5dt5", "cyberglove", "text", "sim", "replay")
TRACKER_SCHEMES = ("fastrak", "text", "sim")
_NEEDS_PATH = {"5dt16", "5dt5", "cyberglove", "fastrak", "text", "replay"}


@dataclass(frozen=True, slots=True)
class DeviceSpec:
    """A parsed spec: ``scheme``, ``path`` (port or file, may be empty for ``sim``) and
    ``options`` (str → str)."""

    scheme: str
    path: str
    options: dict[str, str] = field(default_factory=dict)
    text: str = ""

    def number(self, key: str, default: float, *, minimum: float | None = None,
               maximum: float | None = None) -> float:
        """Option ``key`` as a finite number (default if absent); SpecError otherwise."""
        raw = self.options.get(key)
        if raw is None:
            return default
        try:
            value = float(raw)
        except ValueError:
            raise SpecError(f"{self.text}: option {key}={raw!r} is not a number") from None
        if value != value or value in (float("inf"), float("-inf")):
            raise SpecError(f"{self.text}: option {key} must be finite")
        if minimum is not None and value < minimum or maximum is not None and value > maximum:
            raise SpecError(f"{self.text}: option {key}={raw} is outside [{minimum}, {maximum}]")
        return value

    def choice(self, key: str, default: str, choices: tuple[str, ...]) -> str:
        """Option ``key`` as one of ``choices``."""
        value = self.options.get(key, default)
        if value not in choices:
            raise SpecError(f"{self.text}: option {key}={value!r} must be one of {', '.join(choices)}")
        return value


def parse_spec(text: str) -> DeviceSpec:
    """Parse ``scheme:path?options``. Raises SpecError naming what is wrong."""
    scheme, sep, rest = text.partition(":")
    if not sep:
        raise SpecError(f"device spec {text!r} has no scheme (expected e.g. 5dt16:/dev/ttyUSB0, sim:)")
    scheme = scheme.lower()
    if scheme not in OPTIONS:
        raise SpecError(f"unknown device scheme {scheme!r} in {text!r}; known: {', '.join(OPTIONS)}")
    path, _, query = rest.partition("?")
    try:
        pairs = parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        raise SpecError(f"{text}: options must be key=value joined by &") from None
    options = dict(pairs)
    unknown = sorted(set(options) - OPTIONS[scheme])
    if unknown:
        raise SpecError(f"{text}: unknown option(s) {', '.join(unknown)} for {scheme}; "
                        f"accepted: {', '.join(sorted(OPTIONS[scheme]))}")
    if scheme in _NEEDS_PATH and not path:
        raise SpecError(f"{text}: {scheme} needs a {'file' if scheme == 'replay' else 'serial port'} path")
    return DeviceSpec(scheme, path, options, text)
