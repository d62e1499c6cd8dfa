"""The motion server: the only part of `server` that touches ZeroMQ.

One thread, one poller: a ROUTER for commands, one SUB for every glove daemon, a PUB
for `model/<actor>`, `posture/<actor>`, `scene` and `event`. The scene (pure,
server/scene.py) advances at a fixed tick, and also right after each frame of an
attached glove, so a glove frame becomes a published posture within one frame's work.

Faults it survives: malformed or oversized messages on any socket (counted per reason,
logged at a limited rate, a `bad_request` reply where someone waits for one), commands
for unknown actors or objects, unreachable targets, a glove that stops sending
(`glove_stale` after 0.5 s; the hand keeps its posture), a daemon restart (a new
session: `glove_connected`, resume). A slow subscriber never slows the loop: the PUB
socket drops for it past its high-water mark.
"""

from __future__ import annotations

import collections
import contextlib
import gc
import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zmq

from prehension import protocol
from prehension.transport import security
from prehension.transport.security import KeysError
from prehension.protocol import ProtocolError
from prehension.protocol import commands as cs
from prehension.server import snapshot as sn
from prehension.server.errors import REQUEST_ERRORS, ServerError
from prehension.server.live.mapping import GloveMapping, GloveMappingError
from prehension.server.scenario.file import ScenarioError, parse_scenario
from prehension.server.scene import Scene, SceneError

log = logging.getLogger(__name__)

STALE_AFTER_S = 0.5
MODEL_EVERY_S = 1.0
#: An actor that does not move still gets a posture this often (for viewers that join).
POSTURE_EVERY_S = 1.0
SCENE_EVERY_S = 1.0
#: For this long after start, model/ and scene go out every REJOIN_EVERY_S instead: viewers
#: that stayed connected through a restart (ZeroMQ reconnects them within ~0.1-0.2 s)
#: get the whole picture at once, not a second later (a PUB cannot tell who joined).
REJOIN_S = 3.0
REJOIN_EVERY_S = 0.1
MAX_REQUESTS_PER_POLL = 64
MAX_GLOVE_FRAMES_PER_POLL = 512
PUB_HWM = 1000
WAIT_TIMEOUT_S = 30.0
#: The live hand lets go of what it holds when the glove opens past this (0 fist … 1 flat).
RELEASE_OPENNESS = 0.8
_NOBLOCK_MORE = int(zmq.NOBLOCK | zmq.SNDMORE)  # plain ints: no enum arithmetic per send or read
_NOBLOCK = int(zmq.NOBLOCK)
_EVENTS, _POLLIN = int(zmq.EVENTS), int(zmq.POLLIN)


class ServiceError(ServerError):
    """Bad service configuration (an unusable endpoint, a refused bind)."""


class _RateLimitedLog:
    def __init__(self, every_s: float = 5.0):
        self.every_s, self.last = every_s, {}

    def warn(self, key: str, msg: str, *args) -> None:
        now = time.monotonic()
        if now - self.last.get(key, -1e9) >= self.every_s:
            self.last[key] = now
            log.warning(msg, *args)


@dataclass
class _Glove:
    name: str
    session: str | None = None
    last_seq: int = -1
    last_rx: float = 0.0
    stale: bool = False
    frames: int = 0
    attached: tuple[str, str] | None = None  # (actor, side)
    mapping: GloveMapping = field(default_factory=GloveMapping)


@dataclass
class _Wait:
    envelope: list[bytes]
    request_id: Any
    actor: str
    object: str
    deadline: float
    started: float
    result: dict


class MotionServer:
    """The service. ``run()`` blocks until ``stop()`` (or a signal) or ``duration``."""

    def __init__(self, *, bind_pub: str = "tcp://127.0.0.1:7302", bind_cmd: str = "tcp://127.0.0.1:7303",
                 gloves: dict[str, str] | None = None, rate: float = 60.0, insecure: bool = False,
                 max_size: int = protocol.DEFAULT_MAX_SIZE, context: zmq.Context | None = None,
                 keys: Any = None, snapshot: str | None = None):
        """``keys``: a prehension.transport.security.Keys; PUB and ROUTER become CURVE servers that
        accept only the allowed client keys, and glove SUBs connect as CURVE clients.
        ``snapshot``: a file the scene is restored from at start and kept in from then on
        (server/snapshot.py; ServiceError if it cannot be written)."""
        if not rate > 0:
            raise ServiceError("rate must be > 0")
        for ep in (bind_pub, bind_cmd):
            security.check_bind(ep, insecure, keys)
        self.keys = keys
        self.rate = float(rate)
        self.max_size = max_size
        self.scene = Scene(epoch_ns=time.time_ns())
        self.ctx = context or zmq.Context.instance()
        self.pub = self.ctx.socket(zmq.PUB)
        self.pub.setsockopt(zmq.SNDHWM, PUB_HWM)
        self.pub.setsockopt(zmq.LINGER, 0)
        self.router = self.ctx.socket(zmq.ROUTER)
        self.router.setsockopt(zmq.LINGER, 0)
        self.router.setsockopt(zmq.ROUTER_MANDATORY, 0)
        self.sub = self.ctx.socket(zmq.SUB)
        self.sub.setsockopt(zmq.SUBSCRIBE, b"hand/")
        self.sub.setsockopt(zmq.RCVHWM, 1000)
        self.sub.setsockopt(zmq.LINGER, 0)
        try:
            if keys is not None:
                for sock in (self.pub, self.router):
                    security.curve_server(sock, keys)
            self.pub.bind(bind_pub)
            self.router.bind(bind_cmd)
        except zmq.ZMQError as exc:
            self.close()
            raise ServiceError(f"cannot bind: {exc}") from None
        except KeysError as exc:
            self.close()
            raise ServiceError(str(exc)) from None
        self.pub_endpoint = self.pub.getsockopt_string(zmq.LAST_ENDPOINT)
        self.cmd_endpoint = self.router.getsockopt_string(zmq.LAST_ENDPOINT)
        self.gloves: dict[str, _Glove] = {}
        self.glove_endpoints: dict[str, str] = {}
        for name, endpoint in (gloves or {}).items():
            self._subscribe_glove(name, endpoint)
        self.timeline: list[tuple[float, cs.Command]] = []
        self.waits: list[_Wait] = []
        self.drops: collections.Counter = collections.Counter()
        self.counts = collections.Counter()
        self.latency_ns: collections.deque = collections.deque(maxlen=2000)
        self.tick_times: collections.deque = collections.deque(maxlen=int(rate) * 2 + 2)
        self._limit = _RateLimitedLog()
        self._last_model: dict[str, float] = {}
        self._last_scene = -1e9
        self._last_posture: dict[str, tuple[tuple, float]] = {}  # actor -> (posture key, monotonic time sent)
        self._events: list[protocol.Event] = []
        self._outbox: list[tuple[bytes, bytes]] | None = None  # inside _batch: messages to send at its end
        self._outbox_captures: list[int] = []  # ... and the t_capture_ns of the glove frames among them
        self._stopping = False
        self.started = time.monotonic()
        self.snapshots: sn.SnapshotKeeper | None = None
        self.restored: sn.Restored | None = None
        if snapshot is not None:
            self._restore_snapshot(snapshot)

    # -- lifecycle --------------------------------------------------------------------

    def stop(self) -> None:
        self._stopping = True

    def close(self) -> None:
        if getattr(self, "snapshots", None) is not None:  # a clean stop writes the final state
            self.snapshots.close(self.scene, self._glove_records())
            self.snapshots = None
        for s in (self.pub, self.router, self.sub):
            s.close(0)

    @staticmethod
    def warm_up() -> None:
        """Load the compiled kernels (IK, hand sensors, the live glove frame) now, rather
        than at the first grasp or glove frame: ~0.6 s from numba's on-disk cache, and
        on a machine's first start (no cache yet) the compilation itself, tens of
        seconds, which must not freeze a running loop. Pure computations on a
        throw-away scene."""
        from prehension.protocol.commands import parse_command
        from prehension.server.ik import ArmIK
        from prehension.kinematics.model import build_model
        from prehension.server.sensors.closing import hand_kinematics, hand_sensor_centres

        model = build_model()
        ArmIK(model, "right").solve(np.eye(4))
        hk = hand_kinematics(model, "right")
        hand_sensor_centres(hk, model.rest_posture()[None], np.eye(3), np.zeros(3))
        scene = Scene(quality=False)  # one glove frame, fingers closing on a ball
        scene.apply(parse_command("add_actor", {"name": "warm"}))
        hc = scene.actors["warm"].hand_center("right")
        scene.apply(parse_command("add_object", {"name": "ball", "shape": "sphere", "params": {"radius": 0.03},
                                                 "position": (hc[:3, 3] + 0.04 * hc[:3, 2]).tolist()}))
        scene.drive_hand("warm", "right", hc, {"index_fl1": -60.0, "thumb_fl1": -30.0})
        values = np.zeros(16, np.float32)
        values[10:13] = scene.actors["warm"].base_inverse[:3] @ np.append(hc[:3, 3], 1.0)
        # through the wire and back: a decoded Hand's values are a read-only float32 array,
        # a type of its own to numba (a writeable one here would leave the service's
        # specialization of the kernel to compile at the first real glove frame)
        hand = protocol.decode(protocol.encode(protocol.Hand("warm", "warm", 0, 0, 0, True, values)))
        scene.drive_glove("warm", "right", hand.values, GloveMapping())
        # a scripted grasp, planned, reached and closed: the planner's and the closing's
        # kernels, which numba would otherwise load inside the first grasp's tick (~60 ms
        # frozen loop, glove frames waiting)
        scene = Scene(quality=False)
        scene.apply(parse_command("add_actor", {"name": "warm"}))
        scene.apply(parse_command("add_object", {"name": "ball", "shape": "sphere", "params": {"radius": 0.04},
                                                 "position": [0.45, -0.25, 1.0]}))
        scene.apply(parse_command("grasp", {"actor": "warm", "object": "ball", "duration": 0.1}))
        for _ in range(20):
            scene.step(0.05)

    def run(self, duration: float | None = None) -> None:
        # Everything alive now (modules, compiled kernels, the restored scene) stays:
        # moving it out of the collector's generations keeps each collection small, so
        # a glove frame never waits behind a scan of the whole heap (~25 % more glove
        # frames per second, benchmarks/live_drive.py).
        gc.collect()
        gc.freeze()
        poller = zmq.Poller()
        poller.register(self.router, zmq.POLLIN)
        poller.register(self.sub, zmq.POLLIN)
        period = 1.0 / self.rate
        next_tick = time.monotonic()
        last_tick = 0.0
        end = None if duration is None else time.monotonic() + duration
        try:
            while not self._stopping and (end is None or time.monotonic() < end):
                timeout_ms = max(0.0, (next_tick - time.monotonic()) * 1000.0)
                events = dict(poller.poll(timeout_ms))
                if self.router in events:
                    self._drain_requests()
                if self.sub in events:
                    self._drain_gloves()
                now = time.monotonic()
                if now >= next_tick:
                    # the scene advances by the wall time since the last tick (at most 4
                    # periods), so scene time keeps pace with the world when ticks run late
                    self.tick(min(now - last_tick, 4 * period) if last_tick else period)
                    last_tick = now
                    next_tick += period
                    if now - next_tick > 5 * period:  # fell behind: do not try to catch up
                        self.counts["ticks_skipped"] += int((now - next_tick) / period)
                        next_tick = now + period
        finally:
            self.close()

    # -- the tick -----------------------------------------------------------------------

    def tick(self, dt: float) -> None:
        t0 = time.perf_counter()
        now = time.monotonic()
        self._run_timeline()
        try:
            self.scene.step(dt)
        except REQUEST_ERRORS as exc:  # a scene bug must not stop the service
            self._limit.warn("step", "scene step failed: %s", exc)
            self.drops["scene_step_error"] += 1
        self._keep_snapshot()  # before the waits' replies and the events: a hold is on disk first
        self._check_gloves(now)
        self._check_waits(now)
        with self._batch():
            self._publish_all(now)
        self.tick_times.append(now)
        self.counts["ticks"] += 1
        self.counts["tick_us_total"] += int((time.perf_counter() - t0) * 1e6)

    def _publish_all(self, now: float) -> None:
        for event in self._events + self.scene.drain_events():
            self._send(event)
        self._events = []
        rejoin = now - self.started < REJOIN_S
        model_every, scene_every = (REJOIN_EVERY_S, REJOIN_EVERY_S) if rejoin else (MODEL_EVERY_S, SCENE_EVERY_S)
        for name in self.scene.actor_names():
            if now - self._last_model.get(name, -1e9) >= model_every:
                self._send(self.scene.model_message(name))
                self._last_model[name] = now
        for gone in set(self._last_model) - set(self.scene.actor_names()):
            del self._last_model[gone]
        t_ns = time.time_ns()  # messages carry the wall clock: latency is traced across hosts
        if self.scene.take_changed() or now - self._last_scene >= scene_every:
            self._send(self.scene.scene_message(t_ns))
            self._last_scene = now
        for name in self.scene.actor_names():
            # an actor that did not change since its last posture (a glove frame may
            # have sent it already) is not sent again, except once a second for viewers
            # that joined since
            key = self.scene.posture_key(name)
            last = self._last_posture.get(name)
            if last is None or last[0] != key or now - last[1] >= POSTURE_EVERY_S:
                self._send_posture(name, t_ns)
                self._last_posture[name] = (key, now)
        for gone in set(self._last_posture) - set(self.scene.actor_names()):
            del self._last_posture[gone]

    def _event(self, event: protocol.Event) -> None:
        """A service event (gloves, timeline errors), published with the scene's."""
        self._events.append(event)

    def _send_posture(self, actor: str, t_ns: int, source: protocol.SourceFrame | None = None) -> None:
        """Publish the actor's posture now (``protocol.encode_posture``, one pass)."""
        if self._publish(lambda: self.scene.posture_frames(actor, t_ns, source), f"the posture of {actor}"):
            self.counts["postures_out"] += 1

    def _send(self, message) -> None:
        self._publish(lambda: protocol.encode(message), type(message).__name__)

    @contextlib.contextmanager
    def _batch(self):
        """Messages published inside go out together at the end, in order. Sent one by
        one, each posture wakes the PUB's I/O thread for every subscriber pipe (at 32
        glove actors and 16 viewers: a tenth of the loop in the send, more in the I/O
        thread); together, the I/O thread finds them queued. For a tick's messages and
        for the frames of several gloves handled at once (their first posture waits for
        the others' work: only when the loop is behind anyway). The glove frames'
        capture-to-publish latency is taken when they really go out."""
        if self._outbox is not None:  # already inside a batch
            yield
            return
        self._outbox = []
        try:
            yield
        finally:
            outbox, self._outbox = self._outbox, None
            for topic, payload in outbox:
                self._send_frames(topic, payload)
            now_ns = time.time_ns()
            self.latency_ns.extend(now_ns - t for t in self._outbox_captures)
            self._outbox_captures = []

    def _send_frames(self, topic: bytes, payload: bytes) -> None:
        # copy=True: for messages of a few kB pyzmq's zero-copy send (a Frame object and
        # its release callback per part) costs more than the copy (py-spy: 11 % of the loop).
        # Two sends with int flags rather than send_multipart: its Flag-enum arithmetic
        # per part cost more than the sends (1.7 vs 3.2 µs). A PUB never refuses a part
        # (at its high-water mark it drops whole messages), so the pair stays whole.
        self.pub.send(topic, _NOBLOCK_MORE)
        self.pub.send(payload, _NOBLOCK)

    def _publish(self, encode, what: str) -> bool:
        """Encode and send one message on the PUB socket (True when sent); an encoding
        error or a full socket is a counted, logged drop, never an exception."""
        try:
            topic, payload = encode()
            if self._outbox is not None:
                self._outbox.append((topic, payload))
            else:
                self._send_frames(topic, payload)
            self.counts["messages_out"] += 1
            return True
        except zmq.Again:
            self.drops["pub_full"] += 1
        except ProtocolError as exc:
            self.drops["encode_error"] += 1
            self._limit.warn("encode", "cannot encode %s: %s", what, exc)
        return False

    # -- gloves -------------------------------------------------------------------------

    def _subscribe_glove(self, name: str, endpoint: str) -> None:
        if not isinstance(endpoint, str) or "://" not in endpoint:
            raise ServiceError(f"glove {name!r}: bad endpoint {endpoint!r}")
        try:
            if self.keys is not None:  # options apply to the connections made after them
                security.curve_client(self.sub, self.keys, security.SERVER_IDENTITY,
                                      security.daemon_identity(self.keys, name))
            self.sub.connect(endpoint)
        except zmq.ZMQError as exc:
            raise ServiceError(f"glove {name!r}: cannot connect {endpoint}: {exc}") from None
        except KeysError as exc:
            raise ServiceError(f"glove {name!r}: {exc}") from None
        self.glove_endpoints[name] = endpoint
        self.gloves.setdefault(name, _Glove(name))

    def _drain_gloves(self) -> None:
        newest: dict[str, protocol.Hand] = {}
        for _ in range(MAX_GLOVE_FRAMES_PER_POLL):
            # ask before each read instead of reading until zmq.Again: a raised and caught
            # exception per poll cost ~7 % of the loop (py-spy)
            if not self.sub.get(_EVENTS) & _POLLIN:
                break
            try:
                frames = self.sub.recv_multipart(_NOBLOCK, copy=True)
            except zmq.Again:
                break
            self.counts["glove_frames_in"] += 1
            try:
                msg = protocol.decode(frames, max_size=self.max_size)
            except ProtocolError as exc:
                self.drops[f"glove_{exc.reason}"] += 1
                self._limit.warn("glove_bad", "dropped a bad glove frame: %s", exc)
                continue
            if not isinstance(msg, protocol.Hand):
                self.drops["glove_not_hand"] += 1
                continue
            if msg.glove in newest:  # a lagging loop keeps only the newest frame per glove
                self.counts["glove_frames_superseded"] += 1
            newest[msg.glove] = msg
        now = time.monotonic()
        if len(newest) == 1:  # the usual case: the posture goes out as soon as it is made
            for msg in newest.values():
                self._glove_frame(msg, now)
            return
        with self._batch():  # frames of several gloves at once: a busy loop
            for msg in newest.values():
                self._glove_frame(msg, now)

    def _glove_frame(self, msg: protocol.Hand, now: float) -> None:
        g = self.gloves.get(msg.glove)
        if g is None:  # not setdefault: a _Glove (and its mapping) built per frame for nothing
            g = self.gloves[msg.glove] = _Glove(msg.glove)
        if g.session != msg.session:
            g.session, g.last_seq = msg.session, -1
            self._event(protocol.Event("glove_connected", time.time_ns(),
                                                      {"glove": msg.glove, "session": msg.session}))
        elif msg.seq <= g.last_seq:
            self.drops["glove_out_of_order"] += 1
            return
        g.last_seq, g.last_rx, g.frames = msg.seq, now, g.frames + 1
        g.stale = False
        if g.attached is None:
            return
        actor, side = g.attached
        try:
            openness = self.scene.drive_glove(actor, side, msg.values, g.mapping)
            self._live_hold(actor, side, openness)
        except (SceneError, GloveMappingError, KeyError) as exc:
            self.drops["glove_drive_error"] += 1
            self._limit.warn("drive", "glove %s cannot drive %s/%s: %s", msg.glove, actor, side, exc)
            return
        self._send_posture(actor, time.time_ns(), protocol.SourceFrame(msg.glove, msg.seq, msg.t_capture_ns))
        self._last_posture[actor] = (self.scene.posture_key(actor), now)
        if self._outbox is None:
            self.latency_ns.append(time.time_ns() - msg.t_capture_ns)
        else:  # it goes out at the end of the batch
            self._outbox_captures.append(msg.t_capture_ns)
        events = self.scene.drain_events()
        if events:  # a live hold taken or let go: on disk before its event goes out
            self._keep_snapshot()
            for event in events:
                self._send(event)
            self._send(self.scene.scene_message(time.time_ns()))  # new holders now, not at the next tick
            self.scene.take_changed()
        # a held object that only moved goes out with the next tick's scene message

    def _live_hold(self, actor: str, side: str, openness: float) -> None:
        """A live hand whose contacts hold an object grasps it; opening releases it."""
        self.scene.live_hold(actor, side, release=openness >= RELEASE_OPENNESS)

    def _check_gloves(self, now: float) -> None:
        for g in self.gloves.values():
            if g.session is not None and not g.stale and now - g.last_rx > STALE_AFTER_S:
                g.stale = True
                self._event(protocol.Event("glove_stale", time.time_ns(),
                                                          {"glove": g.name, "silent_s": round(now - g.last_rx, 3)}))

    # -- commands ----------------------------------------------------------------------

    def _drain_requests(self) -> None:
        for _ in range(MAX_REQUESTS_PER_POLL):
            try:
                frames = self.router.recv_multipart(zmq.NOBLOCK, copy=True)
            except zmq.Again:
                return
            self.counts["requests_in"] += 1
            if len(frames) < 2:
                self.drops["cmd_no_envelope"] += 1
                continue
            envelope, payload = frames[:-1], frames[-1]
            if len(payload) > self.max_size:
                self.drops["cmd_too_large"] += 1
                self._reply(envelope, protocol.Reply.failure(None, "bad_request", "message too large"))
                continue
            try:
                request = protocol.decode_request(payload, max_size=self.max_size)
            except ProtocolError as exc:
                self.drops[f"cmd_{exc.reason}"] += 1
                self._limit.warn("cmd_bad", "bad request: %s", exc)
                self._reply(envelope, protocol.Reply.from_error(getattr(exc, "request_id", None), exc))
                continue
            reply = self.handle(request, envelope)
            if reply is not None:
                self._reply(envelope, reply)

    def _reply(self, envelope: list[bytes], reply: protocol.Reply) -> None:
        try:
            self.router.send_multipart([*envelope, protocol.encode_reply(reply)], zmq.NOBLOCK)
            self.counts["replies_out"] += 1
        except (zmq.Again, zmq.ZMQError):
            self.drops["reply_undeliverable"] += 1
        except ProtocolError as exc:  # a result we cannot encode is our bug: say so
            self._limit.warn("reply", "cannot encode reply: %s", exc)
            self.router.send_multipart([*envelope, protocol.encode_reply(
                protocol.Reply.failure(reply.id, "internal", "reply could not be encoded"))], zmq.NOBLOCK)

    def handle(self, request: protocol.Request, envelope: list[bytes] | None = None) -> protocol.Reply | None:
        """Carry out one request; None when the reply is deferred (grasp with wait).
        With a snapshot, a change is on disk before this returns (before the reply)."""
        try:
            return self._handle(request, envelope)
        finally:
            self._keep_snapshot()

    def _handle(self, request: protocol.Request, envelope: list[bytes] | None) -> protocol.Reply | None:
        try:
            command = cs.parse_command(request.cmd, _thaw(request.args))
            result = self._dispatch(command, request, envelope)
            if result is None:
                return None
            return protocol.Reply.success(request.id, _wire(result))
        except (cs.CommandError, SceneError, ServiceError) as exc:
            code = getattr(exc, "code", "bad_request")
            self.counts[f"error_{code}"] += 1
            return protocol.Reply.failure(request.id, code, getattr(exc, "message", str(exc)))
        except REQUEST_ERRORS as exc:
            return protocol.Reply.failure(request.id, "bad_request", str(exc))
        except Exception as exc:  # never let one command take the service down
            log.exception("command %s failed", request.cmd)
            return protocol.Reply.failure(request.id, "internal", f"{type(exc).__name__}: {exc}")

    def _dispatch(self, c: cs.Command, request: protocol.Request, envelope) -> dict | None:
        if isinstance(c, cs.Ping):
            return {"pong": True, "t_ns": time.time_ns()}
        if isinstance(c, cs.Stats):
            return self.stats()
        if isinstance(c, cs.Describe):
            return {"actors": self.scene.actor_names(), "objects": self.scene.object_names(),
                    "gloves": {n: {"endpoint": self.glove_endpoints.get(n), "attached": g.attached,
                                   "fl3_per_fl2": g.mapping.fl3_per_fl2 if g.attached else None,
                                   "session": g.session, "stale": g.stale} for n, g in self.gloves.items()},
                    "rate_hz": self.rate, "pub": self.pub_endpoint, "commands": cs.command_catalog()}
        if isinstance(c, cs.AttachGlove):
            if c.actor not in self.scene.actors:
                raise SceneError("unknown_actor", f"unknown actor {c.actor!r}")
            if c.glove not in self.glove_endpoints:
                if c.endpoint is None:
                    raise SceneError("bad_request", f"glove {c.glove!r} is unknown: give its endpoint")
                self._subscribe_glove(c.glove, c.endpoint)
            for g in self.gloves.values():  # one glove per hand
                if g.attached == (c.actor, c.side):
                    g.attached = None
            self.gloves[c.glove].attached = (c.actor, c.side)
            self.gloves[c.glove].mapping = GloveMapping(fl3_per_fl2=c.fl3_per_fl2)
            return {"attached": {"glove": c.glove, "actor": c.actor, "side": c.side, "fl3_per_fl2": c.fl3_per_fl2}}
        if isinstance(c, cs.DetachGlove):
            if c.actor not in self.scene.actors:
                raise SceneError("unknown_actor", f"unknown actor {c.actor!r}")
            detached = []
            for g in self.gloves.values():
                if g.attached and g.attached[0] == c.actor and (c.side is None or g.attached[1] == c.side):
                    detached.append(g.name)
                    g.attached = None
            return {"detached": detached}
        if isinstance(c, cs.RunScenario):
            try:
                scenario = parse_scenario(c.scenario, c.filename)
            except ScenarioError as exc:
                raise ServiceError(f"run_scenario: field 'scenario' is not a valid scenario: {exc}") from None
            for setup in scenario.setup_commands():
                self.scene.apply(setup)
            t0 = self.scene.time
            self.timeline.extend((t0 + at, cmd) for at, cmd in scenario.timeline)
            self.timeline.sort(key=lambda item: item[0])
            return {"scheduled": len(scenario.timeline), "duration_s": scenario.duration}
        if isinstance(c, cs.Reset):
            for g in self.gloves.values():
                g.attached = None
            self.timeline.clear()
        result = self.scene.apply(c)
        if isinstance(c, cs.Grasp) and c.wait:
            self.waits.append(_Wait(envelope or [], request.id, c.actor, c.object,
                                    time.monotonic() + c.duration + WAIT_TIMEOUT_S, time.monotonic(), result))
            return None
        return result

    def _run_timeline(self) -> None:
        while self.timeline and self.timeline[0][0] <= self.scene.time:
            _, command = self.timeline.pop(0)
            try:
                self.scene.apply(command)
            except REQUEST_ERRORS as exc:
                self._event(protocol.Event("error", time.time_ns(),
                                                          {"cmd": command.cmd, "message": str(exc)}))

    def _check_waits(self, now: float) -> None:
        keep = []
        for w in self.waits:
            holders = [a for a, _ in self.scene.holders(w.object)] if w.object in self.scene.object_names() else []
            result = w.result
            if w.actor in holders:
                record = self._grasp_record(w.actor, w.object)
                self._reply(w.envelope, protocol.Reply.success(w.request_id, _wire({**result, "held": True, **record})))
            elif now > w.deadline or (self.scene.idle() and w.actor not in holders and now - w.started > 0.5):
                self._reply(w.envelope, protocol.Reply.failure(w.request_id, "unreachable",
                                                               f"{w.actor} did not get hold of {w.object}"))
            else:
                keep.append(w)
        self.waits = keep

    def _grasp_record(self, actor: str, obj: str) -> dict:
        for record in reversed(getattr(self.scene, "grasps", [])):
            if record.get("actor") == actor and record.get("object") == obj:
                return {"grasp": record}
        return {}

    # -- snapshot (server/snapshot.py, docs/reliability.md) ------------------------------

    def _restore_snapshot(self, path: str) -> None:
        """Restore the scene and the gloves from ``path`` (a corrupt file is moved aside
        and the scene starts empty), then keep the snapshot from now on."""
        for stale in sn.stale_temp_files(path):  # left by a writer killed mid-write
            stale.unlink(missing_ok=True)
        try:
            data = sn.read_snapshot(path)
        except sn.SnapshotError as exc:
            data = None
            try:
                log.error("%s: moved to %s, starting with an empty scene", exc, sn.set_aside(path))
            except OSError as move:
                raise ServiceError(f"{exc}, and it cannot be moved aside: {move.strerror}") from None
        if data is not None:
            try:
                self.restored = sn.restore(self.scene, data)
            except Exception:  # a file this server wrote cannot do this; a hand-made one might
                log.exception("cannot restore %s: moved to %s, starting with an empty scene", path, sn.set_aside(path))
                self.scene = Scene(epoch_ns=self.scene.epoch_ns)
                self.restored = None
        if self.restored is not None:
            for line in self.restored.skipped:
                log.warning("snapshot %s: skipped %s", path, line)
            for g in self.restored.gloves:
                if g.endpoint is not None and g.name not in self.glove_endpoints:
                    try:
                        self._subscribe_glove(g.name, g.endpoint)
                    except ServiceError as exc:
                        log.warning("snapshot %s: %s", path, exc)
                        continue
                if g.attached is not None and g.name in self.gloves:
                    self.gloves[g.name].attached = g.attached
                    if g.fl3_per_fl2 is not None:
                        self.gloves[g.name].mapping = GloveMapping(fl3_per_fl2=g.fl3_per_fl2)
            log.info("snapshot %s: restored %s", path, self.restored.summary())
            for a in list(self.scene.actors.values())[:1]:
                # numba loads the IK kernel at its first call (~0.6 s here): now, not at the
                # first glove frame after the restart (a pure solve: nothing changes)
                a.ik["right"].solve(np.linalg.inv(a.base) @ a.hand_center("right"), a.q)
        self.snapshots = sn.SnapshotKeeper(path)
        self._keep_snapshot(force=True)
        if self.snapshots.errors:
            self.snapshots.close()
            self.snapshots = None
            self.close()
            raise ServiceError(f"cannot write the snapshot {path} (see the log)")

    def _glove_records(self) -> list[sn.GloveRecord]:
        return [sn.GloveRecord(n, self.glove_endpoints.get(n), g.attached, g.mapping.fl3_per_fl2)
                for n, g in self.gloves.items()]

    def _keep_snapshot(self, force: bool = False) -> None:
        """Structure changes on disk now; postures at most every 0.2 s, by a thread."""
        if self.snapshots is None:
            return
        try:
            self.snapshots.update(self.scene, self._glove_records(), time.monotonic(), force=force)
        except Exception as exc:  # keeping the snapshot must never stop the service
            self.drops["snapshot_error"] += 1
            self._limit.warn("snapshot", "cannot take a snapshot: %s", exc)

    # -- stats --------------------------------------------------------------------------

    def stats(self) -> dict:
        times = list(self.tick_times)
        rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 2 and times[-1] > times[0] else 0.0
        lat = np.array(self.latency_ns, dtype=float) / 1e6
        pct = {f"p{p}": float(np.percentile(lat, p)) for p in (50, 90, 99)} if lat.size else {}
        ticks = max(self.counts["ticks"], 1)
        return {"uptime_s": time.monotonic() - self.started, "tick_rate_hz": rate, "rate_hz": self.rate,
                "ticks": self.counts["ticks"], "ticks_skipped": self.counts["ticks_skipped"],
                "tick_ms_mean": self.counts["tick_us_total"] / ticks / 1000,
                "frames_in": self.counts["glove_frames_in"], "postures_out": self.counts["postures_out"],
                # glove frames a newer frame of the same glove replaced before they were
                # used (the loop was behind): load shed, not bad input
                "frames_superseded": self.counts["glove_frames_superseded"],
                "messages_out": self.counts["messages_out"], "requests_in": self.counts["requests_in"],
                "drops": dict(self.drops), "drops_total": sum(self.drops.values()),
                "latency_capture_to_publish_ms": pct, "actors": len(self.scene.actors),
                "gloves": {n: {"frames": g.frames, "stale": g.stale, "attached": g.attached}
                           for n, g in self.gloves.items()},
                "snapshot": None if self.snapshots is None else {
                    **self.snapshots.stats(), "restored": self.restored.summary() if self.restored else None}}


def _thaw(value):
    """protocol's read-only maps and tuples back to plain dicts and lists."""
    if isinstance(value, dict) or hasattr(value, "items"):
        return {k: _thaw(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_thaw(v) for v in value]
    return value


def _wire(value):
    """Results to msgpack-friendly values (numpy to lists, tuples to lists)."""
    if isinstance(value, dict) or hasattr(value, "items"):
        return {str(k): _wire(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_wire(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
