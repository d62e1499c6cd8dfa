"""Pure packetizer tests: golden bytes, any chunking, timestamps, rejects, noisy streams."""

from __future__ import annotations

import random
import struct

import pytest

from prehension.glove_daemon import device_bytes
from prehension.glove_daemon.packetizers import (
    CyberGlovePacketizer,
    FastrakPacketizer,
    FiveDT5Packetizer,
    FiveDT16Packetizer,
    TextPacketizer,
)


def feed_all(p, data: bytes, chunks: list[int] | None = None, t_ns: int = 0):
    out = []
    if chunks is None:
        return p.feed(data, t_ns)
    i = 0
    for n in chunks:
        out += p.feed(data[i:i + n], t_ns)
        i += n
    out += p.feed(data[i:], t_ns)
    return out


def byte_by_byte(p, data: bytes):
    out = []
    for i in range(len(data)):
        out += p.feed(data[i:i + 1], i)
    return out


# -- golden bytes ----------------------------------------------------------------------

def test_5dt16_golden_packet():
    pkt = bytes.fromhex("3c44" + ("0000 0fff 0800 0001 0002 0003 0004 0005 0006 0007 0008 0009 000a 000b 000c 0abc"
                                  .replace(" ", ""))
                        + "00" + "3e")
    assert len(pkt) == 36
    p = FiveDT16Packetizer()
    (r,) = p.feed(pkt, 7)
    assert r.kind == "data" and r.size == 36 and r.t_capture_ns == 7
    assert r.values == (0, 4095, 2048, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 0xABC)
    assert not p.rejects


def test_5dt16_info_then_data_and_value_range():
    p = FiveDT16Packetizer()
    good = device_bytes.fivedt16_data(range(16))
    over = b"<D" + struct.pack(">16H", *([4096] + [0] * 15)) + b"\x00>"
    out = p.feed(b"<I\x01\x01\x01\x00\x00" + over + good)
    assert [r.kind for r in out] == ["info", "data"]
    assert out[1].values == tuple(range(16))
    assert p.rejects["out_of_range"] == 1


def test_5dt16_bad_trailer_rejected():
    p = FiveDT16Packetizer()
    bad = device_bytes.fivedt16_data([1] * 16)[:-1] + b"]"
    good = device_bytes.fivedt16_data([2] * 16)
    out = p.feed(bad + good)
    assert [r.values for r in out] == [(2.0,) * 16]
    assert p.rejects["bad_trailer"] == 1


def test_5dt5_framing_by_next_header_or_idle():
    p = FiveDT5Packetizer()
    a = device_bytes.fivedt5_report([1, 2, 3, 4, 5], 0, 255)
    b = device_bytes.fivedt5_report([6, 7, 8, 9, 10], 51, 0)
    assert p.feed(a) == []  # nothing follows yet: not framed
    (ra,) = p.feed(b[:1])
    assert ra.values == (1, 2, 3, 4, 5, 0.0, 180.0)
    assert p.feed(b[1:]) == []
    (rb,) = p.flush()  # the line went idle after b
    assert rb.values[:5] == (6, 7, 8, 9, 10) and rb.values[5] == pytest.approx(36.0)


def test_5dt5_ten_byte_reports_and_unframed_reject():
    p = FiveDT5Packetizer()
    a = device_bytes.fivedt5_report([1, 2, 3, 4, 5], ten_bytes=True)
    out = p.feed(a + a + b"\x80\x01\x02" + a)
    out += p.flush()
    assert len(out) == 3 and all(r.size == 10 for r in out)
    assert p.rejects["unframed"] == 1


def test_cyberglove_18_and_22():
    for n in (18, 22):
        p = CyberGlovePacketizer(n)
        rec = b"G" + bytes(range(1, n + 1)) + b"\x00"
        assert len(rec) == n + 2
        (r,) = p.feed(rec)
        assert r.values == tuple(float(v) for v in range(1, n + 1))
    with pytest.raises(ValueError):
        CyberGlovePacketizer(20)


def test_cyberglove_truncated_record_rejected_early():
    p = CyberGlovePacketizer(18)
    good = device_bytes.cyberglove_record([100] * 18)
    out = p.feed(good[:7] + b"\x00" + good)  # a record cut short by a 0
    assert [r.values for r in out] == [(100.0,) * 18]
    assert p.rejects["truncated"] == 1


def test_fastrak_golden_and_validation():
    rec = b"01 " + struct.pack("<7f", 10.0, -5.5, 20.25, 1.0, 0.0, 0.0, 0.0) + b" "
    assert len(rec) == 32
    p = FastrakPacketizer()
    (r,) = p.feed(rec)
    assert r.values == (10.0, -5.5, 20.25, 1.0, 0.0, 0.0, 0.0) and r.station == 1
    not_unit = b"01 " + struct.pack("<7f", 1, 2, 3, 2.0, 0, 0, 0) + b" "
    far = b"01 " + struct.pack("<7f", 1e6, 2, 3, 1, 0, 0, 0) + b" "
    nan = b"01 " + struct.pack("<7f", float("nan"), 2, 3, 1, 0, 0, 0) + b" "
    status = b"01B" + rec[3:]
    station2 = b"02 " + rec[3:]
    assert p.feed(not_unit + far + nan + status + station2) == []
    assert p.rejects["out_of_range"] == 2 and p.rejects["non_finite"] == 1
    assert p.rejects["device_status"] == 1 and p.rejects["other_station"] == 1


def test_text_lines_comments_crlf_and_lock():
    p = TextPacketizer()
    lines = (b"3, 4\n"                      # partial first line (port opened mid-line)
             b"# a comment\r\n"
             b"\n"
             b"1,2,3,4,5,6,7,8,9,10\r\n"
             b"1 2 3 4 5 6 7 8 9 10 0.1 0.2 0.3 10 20 30\n"  # 16 after locking on 10: rejected
             b"10 20, 30 40 50 60 70 80 90 100\n")
    out = p.feed(lines)
    assert [r.values for r in out] == [tuple(range(1, 11)), tuple(range(10, 101, 10))]
    assert p.rejects == {"partial_line": 1, "wrong_count": 1}
    assert p.comments == 1


def test_text_16_values_and_ranges():
    p = TextPacketizer(count=16, flex_range=(0, 100))
    p.feed(b"\n")
    good = b"1 2 3 4 5 6 7 8 9 10 0.1 -0.2 0.3 90 -45 170\n"
    out = p.feed(good + b"1 2 3 4 5 6 7 8 9 999 0 0 0 0 0 0\n" + b"1 2 3 4 5 6 7 8 9 10 0 0 0 0 0 400\n"
                 + b"1 2 3 4 5 6 7 8 9 nan 0 0 0 0 0 0\n" + b"1 2 x 4 5 6 7 8 9 10 0 0 0 0 0 0\n")
    assert len(out) == 1 and out[0].values[10:] == (0.1, -0.2, 0.3, 90.0, -45.0, 170.0)
    assert p.rejects == {"out_of_range": 2, "non_finite": 1, "bad_line": 1}


def test_text_too_long_line_dropped_to_its_end():
    p = TextPacketizer(max_line=40)
    out = p.feed(b"\n" + b"1," * 100 + b"\n" + b"1 2 3 4 5 6 7 8 9 10\n")
    assert [r.values for r in out] == [tuple(float(i) for i in range(1, 11))]
    assert p.rejects["too_long"] >= 1 and p.buffered == 0


# -- chunking and timestamps -------------------------------------------------------------

def _stream(kind: str, n: int, rng: random.Random) -> tuple[bytes, list[tuple[float, ...]]]:
    """n good reports of a device and their expected values."""
    data, values = b"", []
    for _ in range(n):
        if kind == "5dt16":
            v = [rng.randrange(4096) for _ in range(16)]
            data += device_bytes.fivedt16_data(v)
            values.append(tuple(map(float, v)))
        elif kind == "5dt5":
            # Body bytes avoid 0x80 and 0x55: without a checksum they would be
            # indistinguishable from framing (FiveDT5Packetizer docstring).
            allowed = [b for b in range(256) if b not in (0x80, 0x55)]
            f = [rng.choice(allowed) for _ in range(5)]
            pr = [rng.choice(allowed) for _ in range(2)]
            rep = device_bytes.fivedt5_report(f, *pr)
            if rep[-1] in (0x80, 0x55):
                rep = rep[:-1] + b"\x00"
            data += rep
            values.append(tuple(map(float, f)) + (pr[0] * 180 / 255, pr[1] * 180 / 255))
        elif kind == "cyberglove":
            v = [rng.randrange(1, 255) for _ in range(18)]
            data += device_bytes.cyberglove_record(v)
            values.append(tuple(map(float, v)))
        elif kind == "fastrak":
            pos = [rng.uniform(-100, 100) for _ in range(3)]
            q = [rng.gauss(0, 1) for _ in range(4)]
            norm = sum(x * x for x in q) ** 0.5
            q = [x / norm for x in q]
            rec = device_bytes.fastrak_record(1, pos, q)
            data += rec
            values.append(struct.unpack("<7f", rec[3:31]))
        elif kind == "text":
            v = [rng.randrange(1024) for _ in range(10)]
            data += device_bytes.text_line(v, rng.choice([", ", " ", ",", "\t"]))
            values.append(tuple(map(float, v)))
    return data, values


KINDS = {
    "5dt16": FiveDT16Packetizer,
    "5dt5": FiveDT5Packetizer,
    "cyberglove": lambda: CyberGlovePacketizer(18),
    "fastrak": FastrakPacketizer,
    "text": TextPacketizer,
}
START = {"5dt16": 0x3C, "5dt5": 0x80, "cyberglove": 0x47, "fastrak": 0x30, "text": 0x0A}


def _prime(kind: str) -> bytes:
    return b"\n" if kind == "text" else b""  # text packetizers start mid-line


def _results(kind, out):
    return [r.values for r in out if r.kind == "data"]


@pytest.mark.parametrize("kind", KINDS)
def test_byte_by_byte_and_chunks_give_the_same_reports(kind):
    rng = random.Random(1)
    data, expected = _stream(kind, 30, rng)
    data = _prime(kind) + data
    whole = KINDS[kind]()
    out_whole = _results(kind, whole.feed(data) + whole.flush())
    single = KINDS[kind]()
    out_single = _results(kind, byte_by_byte(single, data) + single.flush())
    for seed in range(5):
        r = random.Random(seed)
        chunked = KINDS[kind]()
        out_chunked = _results(kind, feed_all(chunked, data, [r.randint(1, 50) for _ in range(40)]) + chunked.flush())
        assert out_chunked == expected
    assert out_whole == expected and out_single == expected
    assert not whole.rejects and not single.rejects


@pytest.mark.parametrize("kind", KINDS)
def test_capture_time_is_the_chunk_of_the_first_byte(kind):
    data, _ = _stream(kind, 3, random.Random(2))
    data = _prime(kind) + data
    p = KINDS[kind]()
    reports = []
    # The second report starts in the chunk stamped 100 and ends in the one stamped 200.
    tmp = KINDS[kind]()
    sizes = [r.size for r in tmp.feed(data) + tmp.flush()]
    second_start = len(_prime(kind)) + sizes[0]
    reports += p.feed(data[:second_start + 1], 100)
    reports += p.feed(data[second_start + 1:], 200)
    reports += p.flush()
    assert [r.t_capture_ns for r in reports] == [100, 100, 200]


@pytest.mark.parametrize("kind", KINDS)
def test_buffer_stays_bounded_under_garbage(kind):
    p = KINDS[kind]()
    rng = random.Random(3)
    report_bytes = 0
    for _ in range(200):
        report_bytes += sum(r.size for r in p.feed(bytes(rng.randrange(256) for _ in range(97))))
        assert p.buffered <= p.max_report_len + 1
    # Every byte is accounted for: in a report, rejected, ignored, or still buffered.
    assert report_bytes + p.rejected_bytes + p.ignored_bytes + p.buffered == p.bytes_in


# -- noise: every good report arrives, no bad one does ------------------------------------

WRONG_BAUD = bytes([0x00, 0x80, 0xC0, 0xE0, 0xF0, 0xF8, 0xFC, 0xFE, 0xFF, 0x78, 0x06])


def _noisy(kind: str, seed: int) -> tuple[list[bytes], list[tuple[float, ...]]]:
    """Segments of (corruption, good report): garbage, truncated reports and wrong-baud
    bursts between good reports; and the good reports' values."""
    rng = random.Random(seed)
    segments, expected = [_prime(kind)], []
    for _ in range(60):
        out = bytearray()
        data, values = _stream(kind, 1, rng)
        corruption = rng.choice(["none", "garbage", "truncated", "wrong_baud", "none"])
        if kind == "text":
            if corruption == "garbage":
                out += bytes(rng.choice(b"0123456789,. x-e#") for _ in range(rng.randint(1, 30))) + b"\n"
            elif corruption == "truncated":
                bad, _ = _stream(kind, 1, rng)
                cut = bad.rfind(b",") if b"," in bad else bad.rfind(b" ")
                out += bad[:rng.randint(1, max(1, cut))] + b"\n"  # lost at least its last field
            elif corruption == "wrong_baud":
                out += bytes(rng.choice(WRONG_BAUD) for _ in range(rng.randint(1, 20))) + b"\n"
        else:
            if corruption == "garbage":
                junk = bytes(rng.randrange(256) for _ in range(rng.randint(1, 40)))
                if kind == "5dt5":  # see _stream: 0x80 is indistinguishable from a header
                    junk = junk.replace(b"\x80", b"\x81")
                out += junk
            elif corruption == "truncated":
                bad, _ = _stream(kind, 1, rng)
                out += bad[:rng.randint(1, len(bad) - 1)]
            elif corruption == "wrong_baud":
                junk = bytes(rng.choice(WRONG_BAUD) for _ in range(rng.randint(1, 20)))
                if kind == "5dt5":
                    junk = junk.replace(b"\x80", b"\xc0")
                out += junk
        out += data
        segments.append(bytes(out))
        expected += values
    return segments, expected


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(4))
def test_noise_every_good_report_arrives_and_no_bad_one(kind, seed):
    segments, expected = _noisy(kind, seed)
    r = random.Random(seed + 100)
    p = KINDS[kind]()
    if kind == "5dt5":
        # The 5DT-5 report has no usable checksum: a report is framed by the next
        # header or by the idle gap that follows it on the line (FiveDT5Packetizer).
        # Feed each burst, then say the line went idle, as the driver does.
        out = []
        for seg in segments:
            out += feed_all(p, seg, [r.randint(1, 16) for _ in range(len(seg) // 4)]) + p.flush()
        got = _results(kind, out)
    else:
        data = b"".join(segments)
        got = _results(kind, feed_all(p, data, [r.randint(1, 64) for _ in range(len(data) // 8)]) + p.flush())
    assert got == expected
    assert sum(p.rejects.values()) > 0  # the corruption was seen and counted
