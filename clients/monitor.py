"""The terminal monitor's state: feed it messages with their receive times, ask it for a
table. Pure (no sockets, no clock): ``prehension view text`` owns the socket and time.

Per actor it shows the posture rate (messages per second over the last ``window``
seconds of receive times), the latency from the posture's ``t_ns`` to its receipt
(median and max over the window, milliseconds; meaningful across hosts only with
synchronised clocks), the glove-to-screen latency from ``source.t_capture_ns`` when a
glove drives the actor, each hand's phase, object and strategy, and what it holds
(objects whose ``held_by`` is the actor in the latest scene). Then the scene (objects,
rate) and the last events.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from prehension import protocol

__all__ = ["MonitorState"]


@dataclass
class _ActorRow:
    model: protocol.Model | None = None
    posture: protocol.Posture | None = None
    received: deque = field(default_factory=deque)  # (t_recv_ns, latency_ns, glove_latency_ns | None)
    count: int = 0


class MonitorState:
    """Live statistics of a server stream. ``window`` seconds for rates and latencies."""

    def __init__(self, window: float = 2.0, max_events: int = 5) -> None:
        self.window_ns = int(window * 1e9)
        self.actors: dict[str, _ActorRow] = {}
        self.scene: protocol.Scene | None = None
        self.scene_times: deque = deque()
        self.events: deque = deque(maxlen=max_events)
        self.messages = 0
        self.first_ns: int | None = None

    def feed(self, t_recv_ns: int, msg: protocol.Message) -> None:
        """Account one decoded message received at ``t_recv_ns`` (time.time_ns())."""
        self.messages += 1
        if self.first_ns is None:
            self.first_ns = t_recv_ns
        if isinstance(msg, protocol.Posture):
            row = self.actors.setdefault(msg.actor, _ActorRow())
            row.posture = msg
            row.count += 1
            glove = None if msg.source is None else t_recv_ns - msg.source.t_capture_ns
            row.received.append((t_recv_ns, t_recv_ns - msg.t_ns, glove))
            self._trim(row.received, t_recv_ns)
        elif isinstance(msg, protocol.Model):
            self.actors.setdefault(msg.actor, _ActorRow()).model = msg
        elif isinstance(msg, protocol.Scene):
            self.scene = msg
            self.scene_times.append((t_recv_ns,))
            self._trim(self.scene_times, t_recv_ns)
        elif isinstance(msg, protocol.Event):
            self.events.append(msg)

    def _trim(self, times: deque, now_ns: int) -> None:
        while times and times[0][0] < now_ns - self.window_ns:
            times.popleft()

    def _rate(self, times: deque, now_ns: int) -> float:
        self._trim(times, now_ns)
        if not times:
            return 0.0
        span = min(self.window_ns, now_ns - (self.first_ns or now_ns))
        return len(times) / max(span / 1e9, 1e-3)

    def rows(self, now_ns: int) -> list[dict]:
        """One dict per actor (sorted by name): the numbers the table shows."""
        held: dict[str, list[str]] = {}
        if self.scene is not None:
            for obj in self.scene.objects:
                if obj.held_by:
                    held.setdefault(obj.held_by, []).append(obj.name)
        if self.scene is not None:
            for name in self.scene.actors:
                self.actors.setdefault(name, _ActorRow())
        out = []
        for name in sorted(self.actors):
            row = self.actors[name]
            rate = self._rate(row.received, now_ns)
            lat = np.array([r[1] for r in row.received], float) / 1e6
            glove = np.array([r[2] for r in row.received if r[2] is not None], float) / 1e6
            hands = {} if row.posture is None else {
                side: (s.phase, s.object, s.strategy) for side, s in row.posture.hands.items()}
            out.append({
                "actor": name, "rate_hz": rate, "postures": row.count,
                "latency_ms": (float(np.median(lat)), float(lat.max())) if len(lat) else None,
                "glove_latency_ms": (float(np.median(glove)), float(glove.max())) if len(glove) else None,
                "hands": hands, "holds": sorted(held.get(name, [])),
                "active_sensors": None if row.posture is None else int(np.count_nonzero(row.posture.active)),
                "model": row.model is not None,
            })
        return out

    def table(self, now_ns: int, source: str = "") -> str:
        """The text the monitor prints (fixed-width columns, no colour)."""
        lines = [f"prehension monitor  {source}  messages {self.messages}"]
        head = (f"{'actor':<12} {'Hz':>6} {'latency ms':>13} {'glove ms':>13} {'touch':>5}  "
                f"{'right hand':<26} {'left hand':<26} holds")
        lines += [head, "-" * len(head)]
        for r in self.rows(now_ns):
            lines.append(
                f"{r['actor'][:12]:<12} {r['rate_hz']:>6.1f} {_pair(r['latency_ms']):>13} "
                f"{_pair(r['glove_latency_ms']):>13} {'-' if r['active_sensors'] is None else r['active_sensors']:>5}  "
                f"{_hand(r['hands'].get('right')):<26} {_hand(r['hands'].get('left')):<26} "
                f"{', '.join(r['holds']) or '-'}" + ("" if r["model"] else "  (no model yet)"))
        if not self.actors:
            lines.append("(no actor yet)")
        if self.scene is None:
            lines.append("scene: (none yet)")
        else:
            objects = ", ".join(f"{o.name}" + (f"@{o.held_by}" if o.held_by else "") for o in self.scene.objects)
            lines.append(f"scene: {len(self.scene.objects)} objects ({objects or '-'}), "
                         f"{self._rate(self.scene_times, now_ns):.1f} Hz")
        for e in self.events:
            details = " ".join(f"{k}={v}" for k, v in e.details.items())
            ago = (now_ns - e.t_ns) / 1e9
            lines.append(f"event {e.kind} {details} ({ago:.1f} s ago)")
        return "\n".join(lines)


def _pair(values) -> str:
    return "-" if values is None else f"{values[0]:.1f}/{values[1]:.1f}"


def _hand(state) -> str:
    if state is None:
        return "-"
    phase, obj, strategy = state
    text = phase + (f" {obj}" if obj else "") + (f" ({strategy})" if strategy else "")
    return text[:26]
