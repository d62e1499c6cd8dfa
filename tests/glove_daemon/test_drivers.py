"""Drivers against the shipped emulators on real pty pairs (in-process threads)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from prehension.glove_daemon import DeviceUnavailable
from prehension.glove_daemon.drivers import hand_frames, open_driver
from prehension.glove_daemon.emulators import make_emulator
from prehension.glove_daemon.spec import parse_spec
from prehension.protocol.recording import RecordingError, RecordingWriter
from tests.support.devices import align


def read_for(driver, seconds: float, limit: int = 10_000):
    out = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and len(out) < limit:
        out += driver.read()
    return out


def _values(reading):
    if reading.channels is not None:
        return tuple(float(v) for v in reading.channels)
    return None


CASES = [
    ("5dt16", "5dt16:{}", {}),
    ("5dt5", "5dt5:{}", {}),
    ("5dt5", "5dt5:{}?mode=poll&rate=80", {}),
    ("5dt5", "5dt5:{}", {"ten_bytes": True}),
    ("cyberglove", "cyberglove:{}", {}),
    ("cyberglove", "cyberglove:{}?sensors=22&mode=poll&rate=80", {"sensors": 22}),
    ("text", "text:{}", {}),
]


@pytest.mark.parametrize("device, spec, kwargs", CASES)
def test_driver_reads_what_the_emulator_sent(device, spec, kwargs):
    with make_emulator(device, rate=80, **kwargs) as em:
        driver = open_driver(parse_spec(spec.format(em.port)))
        driver.open()
        try:
            got = read_for(driver, 0.6, limit=25)
        finally:
            driver.close()
        sent = em.sent_reports()
    assert len(got) >= 15
    # Consecutive, in order, exactly the bytes' values; nothing rejected except the
    # line a text glove was in the middle of when the port opened.
    j0 = align(got, sent, lambda r, s: np.allclose(r.channels, s.values))
    assert j0 is not None
    for i, r in enumerate(got):
        assert r.t_capture_ns >= sent[j0 + i].t_first_ns
    assert set(driver.rejects) <= ({"partial_line"} if device == "text" else set())


def test_fastrak_driver_gives_palm_samples():
    with make_emulator("fastrak", rate=100) as em:
        driver = open_driver(parse_spec(f"fastrak:{em.port}"), "tracker")
        driver.open()
        try:
            got = read_for(driver, 0.4, limit=20)
        finally:
            driver.close()
        assert em.commands.startswith(b"cUfO1,2,11,0\r")
        sent = [s.values for s in em.sent_reports()]
    assert len(got) >= 10
    positions = {tuple(np.float32(v) for v in s[:3]) for s in sent}
    for r in got:
        assert tuple(np.float32(v) for v in r.palm.position) in positions
        assert np.allclose(r.palm.rotation @ r.palm.rotation.T, np.eye(3), atol=1e-5)


def test_unplug_raises_device_unavailable_and_replug_reopens(tmp_path):
    link = tmp_path / "ttyGLOVE"
    with make_emulator("5dt16", rate=50, link=link) as em:
        driver = open_driver(parse_spec(f"5dt16:{link}"))
        driver.open()
        assert read_for(driver, 0.2)
        em.unplug()
        with pytest.raises(DeviceUnavailable):
            read_for(driver, 1.0)
        driver.close()
        with pytest.raises(DeviceUnavailable):
            driver.open()  # the link is gone, like /dev/ttyUSB0 after unplugging
        em.replug()
        driver.open()
        try:
            assert read_for(driver, 0.3)
        finally:
            driver.close()


def test_open_missing_port():
    with pytest.raises(DeviceUnavailable, match="cannot open"):
        open_driver(parse_spec("5dt16:/dev/nonexistent-glove")).open()


def test_garbage_injected_between_reports_is_counted_not_published():
    with make_emulator("5dt16", rate=50) as em:
        driver = open_driver(parse_spec(f"5dt16:{em.port}"))
        driver.open()
        try:
            read_for(driver, 0.1)
            for _ in range(10):
                em.inject(b"\x00\xff<D\x12garbage" * 3)
                time.sleep(0.01)
            got = read_for(driver, 0.3)
        finally:
            driver.close()
        sent = {s.values for s in em.sent_reports()}
    assert got and all(_values(r) in sent for r in got)
    assert driver.rejects["garbage_bytes"] > 0


def test_sim_plays_the_script_at_its_rate():
    driver = open_driver(parse_spec("sim:?rate=200&period=1"))
    driver.open()
    t0 = time.monotonic()
    got = []
    while len(got) < 40:
        got += driver.read()
    elapsed = time.monotonic() - t0
    # paced: 40 readings at 200 Hz cannot come faster than ~0.2 s (the upper bound only
    # says it keeps going; its speed is not this test's business)
    assert 0.15 < elapsed < 10.0
    from prehension.glove_daemon.scripted import reach_grasp_release
    for k, r in enumerate(got):
        pose = reach_grasp_release(k / 200, 1.0)
        assert np.allclose(r.channels, pose.flexion * 1000)
        assert np.allclose(r.palm.position, pose.position)


def test_bad_recordings(tmp_path):
    empty = tmp_path / "empty.rec"
    RecordingWriter(empty).close()
    with pytest.raises(RecordingError, match="no hand frames"):
        hand_frames(empty)
    junk = tmp_path / "junk.hand"
    junk.write_bytes(b"\x93\x01\x02\x03")  # the old bare-msgpack format is not a recording
    with pytest.raises(RecordingError):
        hand_frames(junk)
    with pytest.raises(RecordingError, match="cannot read"):
        hand_frames(tmp_path / "missing.hand")
    with pytest.raises(DeviceUnavailable):
        open_driver(parse_spec(f"replay:{junk}")).open()
