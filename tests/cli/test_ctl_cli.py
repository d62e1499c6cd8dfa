"""`prehension ctl` as a real process against a real ROUTER socket that answers."""

from __future__ import annotations

import threading

import pytest
import zmq

from prehension import protocol


class FakeServer:
    """A ROUTER on 127.0.0.1 answering like the motion server: ping -> ok with the args it
    got, grasp -> unknown_actor, 'mute' mode -> never answers. Bounded: stops itself."""

    def __init__(self, port: int, mute: bool = False) -> None:
        self.endpoint = f"tcp://127.0.0.1:{port}"
        self.mute = mute
        self.requests: list[protocol.Request] = []
        self._sock = zmq.Context.instance().socket(zmq.ROUTER)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.bind(self.endpoint)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        for _ in range(2000):  # at most ~20 s
            if self._stop.is_set() or not self._sock.poll(10):
                continue
            ident, empty, payload = self._sock.recv_multipart()
            req = protocol.decode_request(payload)
            self.requests.append(req)
            if self.mute:
                continue
            if req.cmd == "grasp":
                reply = protocol.Reply.failure(req.id, "unknown_actor", f"no actor {req.args['actor']!r}")
            else:
                reply = protocol.Reply.success(req.id, {"cmd": req.cmd, "args": dict(req.args), "blob": b"\x01\x02"})
            self._sock.send_multipart([ident, empty, protocol.encode_reply(reply)])
        self._sock.close(0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(25)


@pytest.fixture
def server(free_tcp_port):
    s = FakeServer(free_tcp_port)
    yield s
    s.close()


def test_ok_reply_prints_json_and_exits_0(run_cli, server):
    res = run_cli("ctl", "--server", server.endpoint, "add_actor", "--name", "ann",
                  "--position", "[1, 0, 0]", "--hand-length", "0.2", "--timeout", "5")
    assert res.returncode == 0, res.stderr
    out = res.json()
    assert out["ok"] is True and out["v"] == 1
    args = out["result"]["args"]
    # validated and normalised by the command schema before sending
    assert args["name"] == "ann" and args["position"] == [1.0, 0.0, 0.0] and args["hand_length"] == 0.2
    assert args["yaw"] == 0 and args["height"] == 1.75
    assert out["result"]["blob"] == "0102"
    assert server.requests[0].id == out["id"]


def test_error_reply_exits_1(run_cli, server):
    res = run_cli("ctl", "grasp", "--actor", "zed", "--object", "cup", "--wait", "--server", server.endpoint)
    assert res.returncode == 1
    assert res.json()["error"]["code"] == "unknown_actor"
    assert "unknown_actor" in res.stderr
    assert server.requests[0].args["wait"] is True


def test_bad_input_is_refused_before_sending(run_cli, server):
    for argv, message in ((("grasp", "--actor", "ann", "--object", "cup", "--duration", "-1"), "duration"),
                          (("hug", "--actor", "ann"), "unknown_command"),
                          (("ping", "stray"), "expected --FIELD VALUE"),
                          (("add_object", "--name", "b", "--shape", "sphere", "--params", "{\"radius\": 0}"),
                           "radius")):
        res = run_cli("ctl", "--server", server.endpoint, *argv)
        assert res.returncode == 2 and message in res.stderr and "Traceback" not in res.stderr
    assert server.requests == []


def test_file_argument_for_run_scenario(run_cli, server, tmp_path):
    text = '[[actors]]\nname = "ann"\n'
    (tmp_path / "s.toml").write_text(text)
    res = run_cli("ctl", "run_scenario", f"--scenario=@{tmp_path / 's.toml'}", "--server", server.endpoint)
    assert res.returncode == 0, res.stderr
    assert server.requests[0].args["scenario"] == text
    assert server.requests[0].args["filename"] == str(tmp_path / "s.toml")


def test_no_answer_exits_2_within_the_timeout(run_cli, free_tcp_port):
    mute = FakeServer(free_tcp_port, mute=True)
    try:
        res = run_cli("ctl", "ping", "--server", mute.endpoint, "--timeout", "0.5", timeout=20)
    finally:
        mute.close()
    assert res.returncode == 2 and "no answer" in res.stderr
    assert len(mute.requests) == 1


def test_malformed_endpoint_is_one_line(run_cli, tmp_path):
    res = run_cli("ctl", "ping", "--server", "tcp://127.0.0.1")
    assert res.returncode == 2 and "cannot connect" in res.stderr and "Traceback" not in res.stderr
    res = run_cli("record", "--server", "tcp://127.0.0.1", "--out", tmp_path / "x.rec", "--duration", "0.2")
    assert res.returncode == 2 and "cannot connect" in res.stderr
    assert not (tmp_path / "x.rec").exists()
