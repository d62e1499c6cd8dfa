"""The command channel: Request/Reply round trips, envelope checks, error replies."""

from __future__ import annotations

import json

import msgpack
import pytest

from prehension import protocol
from prehension.protocol.codec import pack_map


def test_request_round_trip_with_args_at_top_level():
    req = protocol.Request("c-1", "add_actor", {"name": "ann", "position": [0, 1, 0],
                                                 "yaw": 90.0, "height": 1.7})
    payload = protocol.encode_request(req)
    assert type(payload) is bytes
    wire = msgpack.unpackb(payload)
    assert wire == {"v": 1, "type": "request", "id": "c-1", "cmd": "add_actor", "name": "ann",
                    "position": [0, 1, 0], "yaw": 90.0, "height": 1.7}
    back = protocol.decode_request(payload)
    assert back == req and back.args["position"] == (0, 1, 0)


def test_request_without_type_is_accepted():
    # docs/protocol.md "Command channel"'s example request has no "type"; hand-written clients may omit it.
    back = protocol.decode_request(pack_map({"v": 1, "id": 3, "cmd": "ping"}))
    assert back == protocol.Request(3, "ping") and back.args == {}


def test_request_ids_of_any_small_type():
    for req_id in (None, 0, 2**63, "abc", b"\x00", [1, "x"], {"k": 1}, 1.5):
        back = protocol.decode_request(protocol.encode_request(protocol.Request(req_id, "ping")))
        expected = tuple(req_id) if isinstance(req_id, list) else req_id
        assert back.id == expected


def test_request_args_are_read_only():
    req = protocol.decode_request(protocol.encode_request(
        protocol.Request(1, "grasp", {"actor": "ann", "object": "cup"})))
    with pytest.raises(TypeError):
        req.args["actor"] = "bob"
    assert json.loads(json.dumps(req.args)) == {"actor": "ann", "object": "cup"}


@pytest.mark.parametrize("wire,field,reason", [
    ({"v": 1, "cmd": "ping"}, "id", "missing_key"),
    ({"v": 1, "id": 1}, "cmd", "missing_key"),
    ({"v": 1, "id": 1, "cmd": 5}, "cmd", "wrong_type"),
    ({"v": 1, "id": 1, "cmd": ""}, "cmd", "bad_name"),
    ({"v": 1, "id": 1, "cmd": "x" * 65}, "cmd", "bad_name"),
    ({"id": 1, "cmd": "ping"}, "v", "missing_key"),
    ({"v": "1", "id": 1, "cmd": "ping"}, "v", "wrong_type"),
    ({"v": 1, "type": "reply", "id": 1, "cmd": "ping"}, "type", "unknown_type"),
    ({"v": 1, "id": float("nan"), "cmd": "ping"}, "id", "non_finite"),
    ({"v": 1, "id": 1, "cmd": "move_object", "pose": [[float("inf")]]}, "args.pose[0][0]",
     "non_finite"),
])
def test_request_envelope_rejections(wire, field, reason):
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode_request(pack_map(wire))
    assert (info.value.field, info.value.reason, info.value.code) == (field, reason, "bad_request")


def test_failed_request_carries_its_id_for_the_error_reply():
    with pytest.raises(protocol.ProtocolError) as info:
        protocol.decode_request(pack_map({"v": 1, "id": "abc", "cmd": 3}))
    assert info.value.request_id == "abc"
    reply = protocol.Reply.from_error(info.value.request_id, info.value)
    assert reply.error.code == "bad_request" and "cmd" in reply.error.message
    back = protocol.decode_reply(protocol.encode_reply(reply))
    assert back.id == "abc" and not back.ok


def test_unsupported_version_reply():
    with pytest.raises(protocol.UnsupportedVersion) as info:
        protocol.decode_request(pack_map({"v": 9, "id": 4, "cmd": "ping"}))
    assert info.value.request_id == 4
    reply = protocol.Reply.from_error(4, info.value)
    assert reply.error.code == "unsupported_version"


def test_undecodable_request_has_no_id():
    with pytest.raises(protocol.DecodeError) as info:
        protocol.decode_request(b"\xc1garbage")
    assert info.value.request_id is None


def test_too_deep_args_are_rejected():
    deep: object = 0
    for _ in range(protocol.MAX_DEPTH):
        deep = {"d": deep}
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode_request(pack_map({"v": 1, "id": 1, "cmd": "x", "deep": deep}))
    assert info.value.reason == "too_deep"


def test_reserved_keys_cannot_be_args():
    for key in ("v", "type", "id", "cmd"):
        with pytest.raises(protocol.ValidationError):
            protocol.Request(1, "ping", {key: 1})


def test_reply_round_trips():
    ok = protocol.Reply.success(7, {"decision": {"type": "wrap", "hands": ["right"]}})
    payload = protocol.encode_reply(ok)
    assert msgpack.unpackb(payload) == {"v": 1, "type": "reply", "id": 7, "ok": True,
                                        "result": {"decision": {"type": "wrap",
                                                                "hands": ["right"]}}}
    assert protocol.decode_reply(payload) == ok
    bad = protocol.Reply.failure(7, "unknown_actor", "no actor 'zed'")
    payload = protocol.encode_reply(bad)
    assert msgpack.unpackb(payload) == {"v": 1, "type": "reply", "id": 7, "ok": False,
                                        "error": {"code": "unknown_actor",
                                                  "message": "no actor 'zed'"}}
    assert protocol.decode_reply(payload) == bad
    assert protocol.Reply.success(1).result == {}


@pytest.mark.parametrize("wire,field", [
    ({"v": 1, "id": 1, "ok": True}, "result"),
    ({"v": 1, "id": 1, "ok": 1, "result": {}}, "ok"),
    ({"v": 1, "id": 1, "ok": True, "result": [1]}, "result"),
    ({"v": 1, "id": 1, "ok": True, "result": {"x": float("nan")}}, "result.x"),
    ({"v": 1, "id": 1, "ok": False}, "error"),
    ({"v": 1, "id": 1, "ok": False, "error": "busy"}, "error"),
    ({"v": 1, "id": 1, "ok": False, "error": {"code": "busy"}}, "error.message"),
    ({"v": 1, "id": 1, "ok": False, "error": {"code": 1, "message": "m"}}, "error.code"),
    ({"v": 1, "ok": True, "result": {}}, "id"),
    ({"v": 1, "type": "request", "id": 1, "ok": True, "result": {}}, "type"),
])
def test_reply_rejections(wire, field):
    with pytest.raises(protocol.ValidationError) as info:
        protocol.decode_reply(pack_map(wire))
    assert info.value.field == field


def test_reply_constructor_consistency():
    with pytest.raises(protocol.ValidationError):
        protocol.Reply(1, True, {}, protocol.ErrorInfo("busy", "x"))
    with pytest.raises(protocol.ValidationError):
        protocol.Reply(1, False, {"a": 1})
    with pytest.raises(protocol.ValidationError):
        protocol.Reply(1, False)


def test_command_payload_limit():
    big = protocol.encode_request(protocol.Request(1, "run_scenario", {"text": "x" * 5000}))
    with pytest.raises(protocol.MessageTooLarge):
        protocol.decode_request(big, max_size=4096)
    assert protocol.decode_request(big, max_size=len(big)).args["text"] == "x" * 5000
