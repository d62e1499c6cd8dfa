"""transport/logs.py: one warning per key per interval."""

from __future__ import annotations

import logging

from prehension.transport.logs import RateLimitedLog


def test_one_warning_per_key_per_interval(caplog):
    limit = RateLimitedLog(logging.getLogger("test.logs"), interval_s=5.0)
    with caplog.at_level(logging.WARNING, "test.logs"):
        limit.warn("bad", "bad frame %d", 1, now=100.0)
        limit.warn("bad", "bad frame %d", 2, now=104.9)  # held back
        limit.warn("other", "other %d", 3, now=104.9)  # a key of its own
        limit.warn("bad", "bad frame %d", 4, now=105.0)
    assert [r.getMessage() for r in caplog.records] == ["bad frame 1", "other 3", "bad frame 4"]
    assert limit.ready("new") and not limit.ready("new")  # without `now`: the monotonic clock
