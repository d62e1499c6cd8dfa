"""Frame-level decoding: frame shape, topics, size limit, msgpack limits, versions, types."""

from __future__ import annotations

import struct

import msgpack
import numpy as np
import pytest

from prehension import protocol
from prehension.protocol.codec import pack_map
from tests.support import samples

HAND_FRAMES = protocol.encode(samples.hand())


@pytest.mark.parametrize("frames", [[], [b"hand/right"], HAND_FRAMES + [b""], None, 5,
                                    [b"hand/right", 7], [3, HAND_FRAMES[1]],
                                    ["hand/right", HAND_FRAMES[1]], {"a": 1, "b": 2},
                                    b"ab"])
def test_malformed_frame_lists(frames):
    with pytest.raises(protocol.DecodeError):
        protocol.decode(frames)


def test_tuple_of_frames_is_fine():
    assert protocol.decode(tuple(HAND_FRAMES)) == samples.hand()
    assert protocol.decode(iter(HAND_FRAMES)) == samples.hand()


def test_topic_must_be_ascii_and_short():
    with pytest.raises(protocol.DecodeError) as info:
        protocol.decode([b"hand/r\xc3\xa9", HAND_FRAMES[1]])
    assert info.value.reason == "bad_topic"
    with pytest.raises(protocol.MessageTooLarge):
        protocol.decode([b"h" * (protocol.MAX_TOPIC_LEN + 1), HAND_FRAMES[1]])


def test_size_limit_is_checked_before_parsing():
    payload = pack_map({**samples.event().to_wire(), "pad": b"\x00" * 2000})
    assert protocol.decode([b"event", payload], max_size=len(payload)) == samples.event()
    with pytest.raises(protocol.MessageTooLarge) as info:
        protocol.decode([b"event", payload], max_size=len(payload) - 1)
    assert info.value.code == "bad_request" and info.value.reason == "too_large"
    with pytest.raises(protocol.MessageTooLarge):  # the 1 MiB default
        protocol.decode([b"event", b"\x00" * (protocol.DEFAULT_MAX_SIZE + 1)])


@pytest.mark.parametrize("payload", [
    b"\xdd\xff\xff\xff\xff",  # array32 claiming 4 Gi elements
    b"\xdf\xff\xff\xff\xff",  # map32 claiming 4 Gi entries
    b"\xc6\xff\xff\xff\xff",  # bin32 claiming 4 GiB
    b"\xdb\xff\xff\xff\xff",  # str32 claiming 4 GiB
    b"\xc9\xff\xff\xff\xff\x01",  # ext32 claiming 4 GiB
    b"\x81\xa1v" + b"\xdd\x00\x10\x00\x00" + b"\xc0" * 64,  # 1 Mi-element array, 64 present
], ids=["array32", "map32", "bin32", "str32", "ext32", "array_short"])
def test_declared_lengths_beyond_the_payload_are_rejected(payload):
    with pytest.raises(protocol.DecodeError):
        protocol.decode([b"event", payload])


def test_deep_nesting_is_rejected_by_msgpack():
    payload = b"\x91" * 200_000 + b"\xc0"  # 200k nested one-element arrays
    with pytest.raises(protocol.DecodeError):
        protocol.decode([b"event", payload])


def test_nesting_below_msgpack_stack_is_rejected_by_the_depth_limit():
    payload = b"\x83\xa1v\x01\xa4type\xa5event\xa4kind" + b"\x91" * 500 + b"\xc0"
    with pytest.raises(protocol.ValidationError):
        protocol.decode([b"event", payload])
    details = b"\x81\xa1d" + b"\x91" * 500 + b"\xc0"
    payload = (b"\x85\xa1v\x01\xa4type\xa5event\xa4kind\xa1x\xa4t_ns\x01\xa7details" + details)
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode([b"event", payload])
    assert info.value.reason == "too_deep"


def test_trailing_bytes_invalid_utf8_and_truncation():
    payload = HAND_FRAMES[1]
    for bad in (payload + b"\x00", payload[:-1], payload[:1], b"", b"\xc1"):
        with pytest.raises(protocol.DecodeError):
            protocol.decode([b"hand/right", bad])
    with pytest.raises(protocol.DecodeError):
        protocol.decode([b"event", b"\x81\xa1v\xa2\xff\xfe"])  # str with invalid UTF-8


def test_non_str_map_keys_are_rejected():
    with pytest.raises(protocol.DecodeError):
        protocol.decode([b"event", b"\x81\x01\x01"])  # {1: 1}
    with pytest.raises(protocol.ValidationError) as info:  # {b"v": 1}: bytes keys never match
        protocol.decode([b"event", pack_map({b"v": 1, "type": "event"})])
    assert info.value.field == "v"


@pytest.mark.parametrize("payload", [pack_map([1, 2]), pack_map("event"), pack_map(None),
                                     pack_map(3)])
def test_payload_must_be_a_map(payload):
    with pytest.raises(protocol.DecodeError) as info:
        protocol.decode([b"event", payload])
    assert info.value.reason == "not_a_map"


@pytest.mark.parametrize("typ,reason", [("sound", "unknown_type"), (None, "missing_key"),
                                        (3, "wrong_type"), ("request", "unknown_type")])
def test_message_type(typ, reason):
    wire = samples.event().to_wire()
    if typ is None:
        del wire["type"]
    else:
        wire["type"] = typ
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode([b"event", pack_map(wire)])
    assert info.value.reason == reason and info.value.field == "type"


def test_topic_mismatch_across_types():
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode([b"scene", protocol.encode(samples.event())[1]])
    assert info.value.reason == "topic_mismatch"
    with pytest.raises(protocol.ValidationError):
        protocol.decode([b"posture/bob", protocol.encode(samples.posture())[1]])


def test_ext_types_are_rejected_where_read_and_ignored_where_not():
    ext = msgpack.ExtType(5, b"xyz")
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode([b"event", pack_map({**samples.event().to_wire(), "details": {"e": ext}})])
    assert info.value.reason == "wrong_type"
    stamp = msgpack.packb(msgpack.Timestamp(1, 0))
    payload = pack_map({**samples.event().to_wire(), "details": {}})[:-1] + b"\x81\xa1t" + stamp
    with pytest.raises(protocol.ValidationError):
        protocol.decode([b"event", payload])
    assert protocol.decode([b"event", pack_map({**samples.event().to_wire(), "later": ext})]) \
        == samples.event()


def test_every_error_is_a_protocol_error_with_a_code():
    for cls in (protocol.DecodeError, protocol.ValidationError, protocol.UnsupportedVersion,
                protocol.MessageTooLarge):
        assert issubclass(cls, protocol.ProtocolError)
        assert cls("x").code in ("bad_request", "unsupported_version")


def test_encode_refuses_non_messages():
    with pytest.raises(TypeError):
        protocol.encode({"v": 1})
    with pytest.raises(TypeError):
        protocol.encode(protocol.HandState("idle"))


def test_stream_unpacker_reads_a_recording():
    stream = b"".join(protocol.encode(m)[1] for m in samples.all_messages())
    unpacker = protocol.stream_unpacker()
    unpacker.feed(stream)
    assert [protocol.decode_map(obj) for obj in unpacker] == samples.all_messages()


def test_stream_unpacker_buffer_is_bounded():
    unpacker = protocol.stream_unpacker(max_size=1024)
    # An incomplete 4-KiB bin can never be buffered whole.
    with pytest.raises(msgpack.BufferFull):
        unpacker.feed(b"\xc6" + struct.pack(">I", 4096) + b"\x00" * 2000)


def test_protocol_is_sans_io():
    # The package must import without zmq (sans-I/O): check in a fresh interpreter.
    import subprocess
    import sys

    from tests.support.processes import ROOT, cli_env

    code = ("import sys, protocol; print(sorted(m for m in sys.modules"
            " if m.split('.')[0] in ('zmq', 'socket', 'serial')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=cli_env(), cwd=ROOT, timeout=60, check=True).stdout
    assert out.strip() == "[]"


# -- encode_posture: the one-pass encoder of the server's postures -----------------------


def _posture_args(rng, m=7, k=5, n=9):
    sensors = rng.uniform(-1, 1, (m, 4))
    sensors[:, 3] = rng.uniform(0.001, 0.02, m)
    hands = {"right": protocol.HandState("contact", "ball", None), "left": protocol.HandState("idle")}
    return ("ann", int(rng.integers(0, 2**40)), int(rng.integers(0, 2**62)), rng.uniform(-180, 180, n),
            rng.uniform(-2, 2, (k, 3)), sensors, rng.uniform(0, 1, m) > 0.5, hands)


@pytest.mark.parametrize("seed", range(8))
def test_encode_posture_gives_the_bytes_of_encode_posture_message(seed):
    rng = np.random.default_rng(seed)
    args = _posture_args(rng)
    source = protocol.SourceFrame("g0", 12, 345) if seed % 2 else None
    expected = protocol.encode(protocol.Posture(*args, source=source))
    assert protocol.encode_posture(*args, source=source) == expected
    decoded = protocol.decode(expected)
    assert decoded.actor == "ann" and decoded.source == source


@pytest.mark.parametrize("change, reason", [
    (lambda a: a.__setitem__(3, np.array([1.0, np.nan])), "non_finite"),
    (lambda a: a.__setitem__(4, np.full((5, 3), np.inf)), "non_finite"),
    (lambda a: a.__setitem__(3, np.array([1e39])), "non_finite"),
    (lambda a: a.__setitem__(4, np.zeros((5, 2))), "bad_shape"),
    (lambda a: a.__setitem__(5, np.zeros((7, 3))), "bad_shape"),
    (lambda a: a.__setitem__(6, np.ones(6, bool)), "bad_shape"),
    (lambda a: a.__setitem__(0, "no spaces allowed"), "bad_name"),
    (lambda a: a.__setitem__(1, -1), "out_of_range"),
    (lambda a: a.__setitem__(7, {"right": ("contact", None, None)}), "wrong_type"),
])
def test_encode_posture_refuses_what_posture_refuses(change, reason):
    args = list(_posture_args(np.random.default_rng(0)))
    change(args)
    with pytest.raises(protocol.ValidationError) as exc:
        protocol.encode_posture(*args)
    assert exc.value.reason == reason
    with pytest.raises(protocol.ValidationError):
        protocol.Posture(*args)


def test_encode_posture_takes_only_float_arrays_and_bool_flags():
    """Stricter than Posture, which also takes lists and 0/1 integers: the fast path is
    for producers of numpy arrays, and says so rather than converting."""
    for index, value in ((3, [1.0, 2.0]), (6, np.ones(7, np.int64)), (3, np.arange(9))):
        args = list(_posture_args(np.random.default_rng(2)))
        args[index] = value
        with pytest.raises(protocol.ValidationError) as exc:
            protocol.encode_posture(*args)
        assert exc.value.reason == "bad_shape"


def test_encode_posture_refuses_a_negative_radius():
    args = list(_posture_args(np.random.default_rng(1)))
    args[5] = args[5].copy()
    args[5][2, 3] = -0.01
    with pytest.raises(protocol.ValidationError) as exc:
        protocol.encode_posture(*args)
    assert exc.value.reason == "out_of_range"
