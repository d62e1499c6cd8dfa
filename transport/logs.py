"""One warning per key at most every few seconds: for the faults a loop meets at the
rate of its input (a bad frame per glove frame would otherwise flood the log)."""

from __future__ import annotations

import logging
import time


class RateLimitedLog:
    """Logs a warning on ``logger`` at most once per ``interval_s`` seconds per ``key``
    (a kind of fault: ``"glove_bad"``, ``"open"``); the ones held back are not logged.
    ``now`` (monotonic seconds) may be given by a caller that has the time already, or
    that must not read the clock itself."""

    def __init__(self, logger: logging.Logger, interval_s: float = 5.0) -> None:
        self.logger = logger
        self.interval_s = interval_s
        self._last: dict[str, float] = {}

    def ready(self, key: str, now: float | None = None) -> bool:
        """True (and the key's clock restarts) when ``key`` may be logged now."""
        if now is None:
            now = time.monotonic()
        if now - self._last.get(key, -1e9) >= self.interval_s:
            self._last[key] = now
            return True
        return False

    def warn(self, key: str, msg: str, *args, now: float | None = None, exc_info: bool = False) -> None:
        """``logger.warning(msg, *args)`` when ``key`` is :meth:`ready`; ``exc_info``:
        with the traceback of the exception being handled."""
        if self.ready(key, now):
            self.logger.warning(msg, *args, exc_info=exc_info)
