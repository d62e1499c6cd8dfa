"""prehension.transport.client_keys: loading ``--keys DIR --key-name NAME`` and setting a socket's CURVE options."""

from __future__ import annotations

import argparse
import time

import pytest
import zmq

from prehension.options import add_key_arguments as add_arguments
from prehension.transport.client_keys import load_client_keys, silence_hint
from prehension.transport.security import KeysError, generate_keys, load_keys


@pytest.fixture
def keys_dir(tmp_path):
    d = tmp_path / "keys"
    generate_keys(d, ["viewer"])
    return d


def test_options_default_to_no_keys_and_client():
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args([])
    assert args.keys is None and args.key_name == "client"
    assert load_client_keys(args.keys, args.key_name) is None
    args = parser.parse_args(["--keys", "D", "--key-name", "viewer"])
    assert (args.keys, args.key_name) == ("D", "viewer")


def test_load_checks_pair_and_server_key(keys_dir):
    ck = load_client_keys(str(keys_dir), "viewer")
    assert ck.name == "viewer" and ck.directory == str(keys_dir)
    with pytest.raises(KeysError, match="no key pair .*nobody.key_secret"):
        load_client_keys(str(keys_dir), "nobody")
    (keys_dir / "server.key").unlink()
    (keys_dir / "server.key_secret").unlink()
    with pytest.raises(KeysError, match="no server.key"):
        load_client_keys(str(keys_dir), "viewer")


def test_a_public_only_file_is_not_a_key_pair(keys_dir):
    (keys_dir / "viewer.key_secret").write_bytes((keys_dir / "viewer.key").read_bytes())
    with pytest.raises(KeysError, match="no secret key"):
        load_client_keys(str(keys_dir), "viewer")


def test_apply_makes_a_curve_client_of_the_named_binder(keys_dir, free_tcp_port):
    """A PUB bound as CURVE server ``glove``: a SUB applied with server_identity="glove"
    receives; the same key aimed at ``server`` (the wrong public key) receives nothing."""
    from prehension.transport.security import curve_server, stop_authenticator

    keys = load_keys(keys_dir)
    ck = load_client_keys(str(keys_dir), "viewer")
    endpoint = f"tcp://127.0.0.1:{free_tcp_port}"
    ctx = zmq.Context()
    try:
        pub = ctx.socket(zmq.PUB)
        pub.setsockopt(zmq.LINGER, 0)
        curve_server(pub, keys, "glove")
        pub.bind(endpoint)
        subs = {}
        for target in ("glove", None):
            sub = ctx.socket(zmq.SUB)
            sub.setsockopt(zmq.LINGER, 0)
            ck.apply(sub, server_identity=target)
            assert sub.getsockopt(zmq.MECHANISM) == zmq.CURVE and sub.getsockopt(zmq.CURVE_SERVER) == 0
            sub.setsockopt(zmq.SUBSCRIBE, b"")
            sub.connect(endpoint)
            subs[target] = sub
        got = {target: 0 for target in subs}
        for _ in range(150):  # ~1.5 s at most
            pub.send(b"hello")
            for target, sub in subs.items():
                while sub.poll(0):
                    assert sub.recv() == b"hello"
                    got[target] += 1
            if got["glove"] >= 20:
                break
            time.sleep(0.01)
        assert got["glove"] >= 20 and got[None] == 0, got
    finally:
        stop_authenticator(ctx)
        ctx.destroy(0)


def test_silence_hint_names_the_files_to_check(keys_dir):
    assert "--keys DIR" in silence_hint(None)
    hint = silence_hint(load_client_keys(str(keys_dir), "viewer"))
    assert f"{keys_dir}/viewer.key" in hint and f"{keys_dir}/clients/" in hint and f"{keys_dir}/server.key" in hint
