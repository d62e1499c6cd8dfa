"""The monitor's state: rates, latencies, hands, held objects, events (pure, no sockets)."""

from __future__ import annotations

import numpy as np
import pytest

from prehension import protocol
from prehension.clients.monitor import MonitorState
from tests.support.clients import T0_NS, scene_message


def posture(actor, seq, t_ns, source=None, phase="reaching"):
    return protocol.Posture(actor, seq, t_ns, np.zeros(2), np.zeros((2, 3)), np.zeros((3, 4)),
                            np.array([1, 0, 1], bool),
                            {"right": {"phase": phase, "object": "cup", "strategy": "wrap"}}, source)


def test_rates_latencies_hands_and_holds():
    m = MonitorState(window=2.0)
    period = int(1e9 / 60)
    for i in range(180):  # 3 s at 60 Hz, 5 ms transport, glove captured 12 ms before receipt
        t = T0_NS + i * period
        src = protocol.SourceFrame("right", i, t + 5_000_000 - 12_000_000)
        m.feed(t + 5_000_000, posture("ann", i, t, src))
        if i % 30 == 0:
            m.feed(t, posture("bob", i, t - 40_000_000, phase="idle"))
    m.feed(T0_NS + 179 * period, scene_message(T0_NS + 179 * period, ["ann", "bob"], held_by="ann"))
    m.feed(T0_NS + 179 * period, protocol.Event("grasped", T0_NS + 170 * period, {"actor": "ann", "object": "cup"}))
    now = T0_NS + 179 * period + 5_000_000
    rows = {r["actor"]: r for r in m.rows(now)}
    assert rows["ann"]["rate_hz"] == pytest.approx(60, rel=0.03)
    assert rows["bob"]["rate_hz"] == pytest.approx(2, rel=0.3)
    assert rows["ann"]["latency_ms"] == pytest.approx((5.0, 5.0))
    assert rows["bob"]["latency_ms"] == pytest.approx((40.0, 40.0))
    assert rows["ann"]["glove_latency_ms"] == pytest.approx((12.0, 12.0))
    assert rows["bob"]["glove_latency_ms"] is None
    assert rows["ann"]["holds"] == ["cup"] and rows["bob"]["holds"] == []
    assert rows["ann"]["hands"]["right"] == ("reaching", "cup", "wrap")
    assert rows["ann"]["active_sensors"] == 2
    table = m.table(now, "tcp://x")
    assert "reaching cup (wrap)" in table and "cup@ann" in table and "event grasped" in table
    # a quiet actor's rate decays to 0 once its postures leave the window
    assert {r["actor"]: r["rate_hz"] for r in m.rows(now + 3_000_000_000)}["ann"] == 0.0


def test_empty_state_prints():
    table = MonitorState().table(T0_NS)
    assert "(no actor yet)" in table and "scene: (none yet)" in table
