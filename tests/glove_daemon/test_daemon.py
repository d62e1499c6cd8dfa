"""The publishing core without sockets: frames, seq, tracker staleness, recording, binds."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

import protocol
from glove_daemon import GloveDaemonError, profiles
from glove_daemon.calibration import PalmSample, default_calibration
from glove_daemon.daemon import GloveDaemon, check_bind
from glove_daemon.drivers import Reading, open_driver
from glove_daemon.spec import parse_spec


def make(tracker: bool = False, record=None):
    sent = []
    glove = open_driver(parse_spec("5dt16:/dev/null"))
    trk = open_driver(parse_spec("fastrak:/dev/null"), "tracker") if tracker else None
    cal = default_calibration(glove.profile, trk.profile if trk else None)
    return GloveDaemon(glove, trk, cal, "left", sent.append, record, tracker_stale_s=STALE_S), sent


#: The daemon's default (docs/glove_daemon.md's --tracker-stale): wide enough that the
#: pause between two statements of a test never makes a fresh sample stale.
STALE_S = 0.25


def test_each_reading_is_one_frame_with_seq_and_times():
    daemon, sent = make()
    raw = [4095.0] * 16
    for i in range(3):
        daemon.publish_reading(Reading(1000 + i, channels=raw))
    hands = [protocol.decode(f) for f in sent]
    assert [h.seq for h in hands] == [0, 1, 2]
    assert all(h.topic == "hand/left" and h.session == daemon.session and not h.tracked for h in hands)
    assert [h.t_capture_ns for h in hands] == [1000, 1001, 1002]
    assert all(h.t_send_ns >= time.time_ns() - 5e9 for h in hands)
    assert hands[0].values.tolist() == [90.0] * 10 + [0.0] * 6


def test_sessions_differ_per_start():
    assert make()[0].session != make()[0].session


def test_tracker_sample_used_while_fresh_then_fixed_pose():
    daemon, sent = make(tracker=True)
    daemon._on_tracker(Reading(0, palm=PalmSample(np.array([10.0, 0.0, 0.0]), np.eye(3))))
    daemon.publish_reading(Reading(1, channels=[0.0] * 16))
    time.sleep(STALE_S + 0.05)  # older than tracker_stale_s (a sleep never ends early)
    daemon.publish_reading(Reading(2, channels=[0.0] * 16))
    fresh, stale = (protocol.decode(f) for f in sent)
    assert fresh.tracked and fresh.values[10:13] == pytest.approx([0.254, 0, 0])
    assert not stale.tracked and stale.values[10:].tolist() == [0.0] * 6
    assert daemon.stats["frames_untracked_stale"] == 1


def test_recording_holds_exactly_the_published_payloads():
    buf = io.BytesIO()
    daemon, sent = make(record=buf)
    for i in range(5):
        daemon.publish_reading(Reading(i, channels=[float(100 * i)] * 16))
    assert buf.getvalue() == b"".join(f[1] for f in sent)


def test_summary_counts():
    daemon, _ = make()
    daemon.publish_reading(Reading(1, channels=[0.0] * 16))
    summary = daemon.summary()
    assert summary["frames"] == 1 and summary["glove_rejects"] == {}


@pytest.mark.parametrize("endpoint", ["tcp://127.0.0.1:7301", "tcp://localhost:7301", "tcp://[::1]:7301",
                                      "tcp://127.0.0.2:7301", "ipc:///tmp/glove", "inproc://glove"])
def test_loopback_binds_allowed(endpoint):
    check_bind(endpoint, insecure=False)


@pytest.mark.parametrize("endpoint", ["tcp://0.0.0.0:7301", "tcp://*:7301", "tcp://192.168.1.5:7301",
                                      "tcp://eth0:7301"])
def test_other_binds_need_insecure(endpoint):
    with pytest.raises(GloveDaemonError, match="--insecure"):
        check_bind(endpoint, insecure=False)
    check_bind(endpoint, insecure=True)


def test_malformed_bind():
    with pytest.raises(GloveDaemonError, match="must look like"):
        check_bind("127.0.0.1:7301", insecure=False)


def test_bad_glove_name_refused():
    glove = open_driver(parse_spec("sim:"))
    with pytest.raises(protocol.ProtocolError):
        GloveDaemon(glove, None, default_calibration(profiles.SIM), "no spaces", lambda f: None)
