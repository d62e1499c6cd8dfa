"""Golden bytes: the exact wire form, spelled out from the msgpack spec by hand.

If one of these fails, the wire format changed: every peer (daemons, servers, viewers,
recordings) would need the change too. That is a protocol version bump, not a fix to
the test.
"""

from __future__ import annotations

import struct

import numpy as np

from prehension import protocol
from tests.support import samples


def s(text: str) -> bytes:
    """msgpack fixstr (< 32 bytes)."""
    raw = text.encode()
    assert len(raw) < 32
    return bytes([0xA0 | len(raw)]) + raw


def u64(n: int) -> bytes:
    return b"\xcf" + struct.pack(">Q", n)


def bin8(raw: bytes) -> bytes:
    return b"\xc4" + bytes([len(raw)]) + raw


T_CAPTURE = 1_733_000_000_123_456_789
T_SEND = 1_733_000_000_123_999_000
HAND_VALUES = [0.0, 12.5, 30.0, 45.0, 60.0, 75.0, 90.0, 1.0, 2.0, 3.0,
               0.25, -0.5, 1.125, 180.0, -45.0, 7.5]


def test_hand_golden_bytes():
    hand = protocol.Hand(glove="right", session="a1b2", seq=258, t_capture_ns=T_CAPTURE,
                         t_send_ns=T_SEND, tracked=True, values=HAND_VALUES)
    expected_payload = b"".join([
        b"\x89",  # fixmap, 9 entries, in this order
        s("v"), b"\x01",
        s("type"), s("hand"),
        s("glove"), s("right"),
        s("session"), s("a1b2"),
        s("seq"), b"\xcd\x01\x02",  # uint16 258
        s("t_capture_ns"), u64(T_CAPTURE),
        s("t_send_ns"), u64(T_SEND),
        s("tracked"), b"\xc3",
        s("values"), bin8(struct.pack("<16f", *HAND_VALUES)),  # 64-byte bin of LE f4
    ])
    assert protocol.encode(hand) == [b"hand/right", expected_payload]
    assert protocol.decode([b"hand/right", expected_payload]) == hand
    assert len(expected_payload) == 169  # the size docs/protocol.md quotes


def test_hand_values_as_a_msgpack_float_array_decode_the_same():
    # A client without numpy may send values as an array of 16 float64 (0xcb).
    payload = b"".join([
        b"\x89", s("v"), b"\x01", s("type"), s("hand"), s("glove"), s("right"),
        s("session"), s("a1b2"), s("seq"), b"\xcd\x01\x02",
        s("t_capture_ns"), u64(T_CAPTURE), s("t_send_ns"), u64(T_SEND), s("tracked"), b"\xc3",
        s("values"), b"\xdc\x00\x10" + b"".join(b"\xcb" + struct.pack(">d", v)
                                                 for v in HAND_VALUES),
    ])
    hand = protocol.decode([b"hand/right", payload])
    assert hand.values.tolist() == HAND_VALUES and hand.seq == 258


def test_posture_golden_bytes():
    posture = protocol.Posture(
        actor="ann", seq=1, t_ns=T_CAPTURE, dofs=[10.0, -20.0],
        joints=[[0.0, 0.5, 1.0]], sensors=[[0.25, 0.5, 1.0, 0.01], [0.0, 0.0, 1.5, 0.02]],
        active=[True, False],
        hands={"right": protocol.HandState("holding", "cup", "wrap")},
        source=protocol.SourceFrame("right", 7, T_SEND))
    expected_payload = b"".join([
        b"\x8b",  # fixmap, 11 entries
        s("v"), b"\x01",
        s("type"), s("posture"),
        s("actor"), s("ann"),
        s("seq"), b"\x01",
        s("t_ns"), u64(T_CAPTURE),
        s("dofs"), bin8(struct.pack("<2f", 10.0, -20.0)),
        s("joints"), bin8(struct.pack("<3f", 0.0, 0.5, 1.0)),
        s("sensors"), bin8(struct.pack("<8f", 0.25, 0.5, 1.0, 0.01, 0.0, 0.0, 1.5, 0.02)),
        s("active"), bin8(b"\x01\x00"),
        s("hands"), b"\x81", s("right"),
        b"\x83", s("phase"), s("holding"), s("object"), s("cup"), s("strategy"), s("wrap"),
        s("source"), b"\x83", s("glove"), s("right"), s("seq"), b"\x07",
        s("t_capture_ns"), u64(T_SEND),
    ])
    assert protocol.encode(posture) == [b"posture/ann", expected_payload]
    assert protocol.decode([b"posture/ann", expected_payload]) == posture


def test_reply_and_request_golden_bytes():
    assert protocol.encode_request(protocol.Request(7, "grasp", {"actor": "ann"})) == b"".join([
        b"\x85", s("v"), b"\x01", s("type"), s("request"), s("id"), b"\x07",
        s("cmd"), s("grasp"), s("actor"), s("ann")])
    assert protocol.encode_reply(protocol.Reply.failure(7, "busy", "hand busy")) == b"".join([
        b"\x85", s("v"), b"\x01", s("type"), s("reply"), s("id"), b"\x07", s("ok"), b"\xc2",
        s("error"), b"\x82", s("code"), s("busy"), s("message"), s("hand busy")])


def test_event_golden_bytes():
    frames = protocol.encode(protocol.Event("grasped", 5, {"actor": "ann"}))
    assert frames == [b"event", b"".join([
        b"\x85", s("v"), b"\x01", s("type"), s("event"), s("kind"), s("grasped"),
        s("t_ns"), b"\x05", s("details"), b"\x81", s("actor"), s("ann")])]


def test_model_pose_is_row_major_f4():
    base = np.arange(16, dtype=np.float64).reshape(4, 4)
    wire = samples.model(base=base).to_wire()
    assert wire["base"] == struct.pack("<16f", *range(16))  # row by row
    assert wire["dof_limits"] == struct.pack("<6f", 0, 145, -70, 80, -20, 30)


def f8(x: float) -> bytes:
    return b"\xcb" + struct.pack(">d", x)


def test_model_with_its_kinematic_tree_golden_bytes():
    # The tree keys (optional, docs/protocol.md) follow the nine base keys, in this order.
    eye = struct.pack("<16f", *np.eye(4).ravel())
    model = protocol.Model(
        "ann", ["a"], [[-10.0, 20.0]], ["j"], [-1], [], [], 1.75, np.eye(4),
        joint_offsets=[[0.0, 0.5, 1.0]], joint_axes=[[0.0, 0.0, 1.0]], joint_rotations=np.eye(3)[None],
        joint_dof=[0], sensor_offsets=np.zeros((0, 3)), sensor_radii=np.zeros(0),
        volumes=[protocol.BodyVolume("head", "sphere", {"radius": 0.25}, 0, np.eye(4))], hand_length=0.5)
    expected_payload = b"".join([
        b"\xde\x00\x13",  # map16, 19 entries
        s("v"), b"\x01", s("type"), s("model"), s("actor"), s("ann"),
        s("dof_names"), b"\x91" + s("a"), s("dof_limits"), bin8(struct.pack("<2f", -10, 20)),
        s("joint_names"), b"\x91" + s("j"), s("joint_parents"), b"\x91\xff",
        s("sensor_names"), b"\x90", s("sensor_joint"), b"\x90",
        s("height"), f8(1.75), s("base"), bin8(eye),
        s("joint_offsets"), bin8(struct.pack("<3f", 0, 0.5, 1)),
        s("joint_axes"), bin8(struct.pack("<3f", 0, 0, 1)),
        s("joint_rotations"), bin8(struct.pack("<9f", *np.eye(3).ravel())),
        s("joint_dof"), b"\x91\x00",
        s("sensor_offsets"), b"\xc4\x00", s("sensor_radii"), b"\xc4\x00",
        s("volumes"), b"\x91\x85", s("name"), s("head"), s("shape"), s("sphere"),
        s("params"), b"\x81" + s("radius") + f8(0.25), s("joint"), b"\x00", s("pose"), bin8(eye),
        s("hand_length"), f8(0.5),
    ])
    assert protocol.encode(model) == [b"model/ann", expected_payload]
    assert protocol.decode([b"model/ann", expected_payload]) == model
