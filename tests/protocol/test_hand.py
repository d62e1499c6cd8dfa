"""Hand frames: construction, round trip, wire forms of `values`, rejections."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from prehension import protocol
from prehension.protocol.codec import pack_map


def make_hand(**overrides):
    fields = dict(glove="right", session="s1", seq=3, t_capture_ns=10, t_send_ns=11,
                  tracked=True, values=np.arange(16, dtype=np.float32))
    fields.update(overrides)
    return protocol.Hand(**fields)


def test_round_trip_keeps_every_field():
    hand = make_hand(values=np.linspace(-1.5, 90, 16), seq=2**64 - 1)
    back = protocol.decode(protocol.encode(hand))
    assert back == hand
    assert back.values.dtype == np.float32 and back.values.shape == (16,)
    assert not back.values.flags.writeable
    assert back.seq == 2**64 - 1


def test_topic_is_hand_slash_glove():
    assert protocol.encode(make_hand(glove="left"))[0] == b"hand/left"


def test_values_as_a_list_of_16_numbers_is_accepted():
    wire = make_hand().to_wire()
    wire["values"] = [float(i) for i in range(15)] + [15]
    assert protocol.decode([b"hand/right", pack_map(wire)]) == make_hand()


def test_values_are_copied_and_frozen():
    src = np.zeros(16, dtype=np.float32)
    hand = make_hand(values=src)
    src[0] = 5.0
    assert hand.values[0] == 0.0
    with pytest.raises(ValueError):
        hand.values[0] = 1.0


@pytest.mark.parametrize("values", [np.zeros(15), np.zeros(17), np.zeros(32),
                                    b"\x00" * 60, [0.0] * 15])
def test_wrong_length_is_rejected(values):
    wire = make_hand().to_wire()
    if isinstance(values, np.ndarray):
        values = values.astype("<f4").tobytes()
    wire["values"] = values
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode([b"hand/right", pack_map(wire)])
    assert info.value.field == "values" and info.value.code == "bad_request"


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_value_inside_the_bin_is_rejected(bad):
    values = np.zeros(16, dtype="<f4")
    values[7] = bad
    wire = make_hand().to_wire()
    wire["values"] = values.tobytes()
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode([b"hand/right", pack_map(wire)])
    assert info.value.reason == "non_finite"


def test_float64_beyond_float32_range_is_non_finite():
    wire = make_hand().to_wire()
    wire["values"] = [1e39] + [0.0] * 15
    with pytest.raises(protocol.ValidationError, match="non-finite"):
        protocol.decode([b"hand/right", pack_map(wire)])


@pytest.mark.parametrize("key,value", [
    ("seq", -1), ("seq", True), ("seq", 1.0), ("seq", "1"),
    ("t_capture_ns", -5), ("t_send_ns", None),
    ("tracked", 1), ("tracked", "yes"),
    ("glove", 7), ("glove", ""), ("glove", "a/b"), ("session", 3),
    ("values", [True] * 16), ("values", ["1"] * 16), ("values", "x" * 64),
])
def test_wrong_types_are_rejected(key, value):
    wire = make_hand().to_wire()
    wire[key] = value
    topic = b"hand/right"
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode([topic, pack_map(wire)])
    assert info.value.field == key


@pytest.mark.parametrize("key", ["glove", "session", "seq", "t_capture_ns", "t_send_ns",
                                 "tracked", "values", "type"])
def test_missing_key_is_rejected(key):
    wire = make_hand().to_wire()
    del wire[key]
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode([b"hand/right", pack_map(wire)])
    assert info.value.reason == "missing_key" and info.value.field == key


def test_unknown_keys_are_ignored():
    wire = make_hand().to_wire()
    wire["future_field"] = {"anything": [1, 2, float("nan")]}
    assert protocol.decode([b"hand/right", pack_map(wire)]) == make_hand()


def test_topic_must_match_glove():
    frames = protocol.encode(make_hand())
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode([b"hand/left", frames[1]])
    assert info.value.reason == "topic_mismatch"


def test_constructor_rejects_like_decode():
    with pytest.raises(protocol.ValidationError):
        make_hand(seq=-1)
    with pytest.raises(protocol.ValidationError):
        make_hand(values=np.full(16, np.nan))
    with pytest.raises(protocol.ValidationError):
        make_hand(values=np.zeros((4, 4)))  # 16 numbers, but not the (16,) shape


def test_memoryview_and_bytearray_frames_decode():
    topic, payload = protocol.encode(make_hand())
    assert protocol.decode([bytearray(topic), memoryview(payload)]) == make_hand()


def test_payload_is_plain_msgpack():
    payload = protocol.encode(make_hand())[1]
    data = msgpack.unpackb(payload, raw=False)
    assert data["v"] == 1 and data["type"] == "hand"
    assert np.frombuffer(data["values"], "<f4").tolist() == list(range(16))


def test_extreme_finite_values_are_accepted():
    # The finiteness check sums the values in float64; float32 extremes must not
    # overflow it into a false "non-finite".
    big = np.finfo(np.float32).max
    for values in (np.full(16, big), np.full(16, -big), np.tile([big, -big], 8),
                   np.full(16, np.finfo(np.float32).tiny)):
        hand = make_hand(values=values)
        assert protocol.decode(protocol.encode(hand)) == hand


@pytest.mark.parametrize("position", range(16))
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_is_found_at_every_position(position, bad):
    values = np.zeros(16, "<f4")
    values[position] = bad
    wire = make_hand().to_wire()
    wire["values"] = values.tobytes()
    with pytest.raises(protocol.ValidationError):
        protocol.decode([b"hand/right", pack_map(wire)])


def test_inf_and_minus_inf_together_are_rejected():
    values = np.zeros(16, "<f4")
    values[2], values[9] = np.inf, -np.inf
    with pytest.raises(protocol.ValidationError):
        make_hand(values=values.tobytes())
