"""Hypothesis fuzz of every serial packetizer (issue 10): any bytes, any chunking, give
valid reports or counted rejects — never an exception, never a hang, bounded memory."""

from __future__ import annotations

import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from prehension.glove_daemon import device_bytes
from prehension.glove_daemon.packetizers import (
    CyberGlovePacketizer,
    FastrakPacketizer,
    FiveDT5Packetizer,
    FiveDT16Packetizer,
    TextPacketizer,
)

FACTORIES = {
    "5dt16": FiveDT16Packetizer,
    "5dt5": FiveDT5Packetizer,
    "cyberglove18": lambda: CyberGlovePacketizer(18),
    "cyberglove22": lambda: CyberGlovePacketizer(22),
    "fastrak": lambda: FastrakPacketizer(stations=(1, 2, 3, 4)),
    "text": TextPacketizer,
}

# Biased towards bytes that matter to the parsers, so hypothesis reaches deep states.
_interesting = st.sampled_from(b"<DI>\x80\x55G\x00\xff0 1234ABCDEF\n\r#,.-e9")
_byte = st.one_of(st.integers(0, 255), _interesting)
streams = st.lists(_byte, max_size=600).map(bytes)
chunkings = st.lists(st.integers(1, 80), max_size=40)
fuzz = settings(max_examples=100, deadline=2000)


def _valid(name: str, report) -> bool:
    v = report.values
    if report.kind == "info":
        return name == "5dt16" and len(v) == 5
    if name == "5dt16":
        return len(v) == 16 and all(0 <= x <= 4095 for x in v)
    if name == "5dt5":
        return len(v) == 7 and all(0 <= x <= 255 for x in v[:5]) and all(0 <= x <= 180 for x in v[5:])
    if name.startswith("cyberglove"):
        return len(v) == int(name[-2:]) and all(1 <= x <= 254 for x in v)
    if name == "fastrak":
        return (len(v) == 7 and all(math.isfinite(x) for x in v) and max(abs(x) for x in v[:3]) <= 400
                and abs(math.sqrt(sum(x * x for x in v[3:])) - 1) <= 0.05)
    if name == "text":
        return len(v) in (10, 16) and all(math.isfinite(x) for x in v) and all(0 <= x <= 1023 for x in v[:10])
    return False


def _run(name: str, data: bytes, chunks: list[int], flush_each: bool = False):
    p = FACTORIES[name]()
    out, i = [], 0
    for n in chunks + [len(data)]:
        out += p.feed(data[i:i + n], i)
        if flush_each:
            out += p.flush()
        i += n
        assert p.buffered <= p.max_report_len + 1
    return p, out


def _check(name: str, data: bytes, chunks: list[int]) -> None:
    p, out = _run(name, data, chunks)
    assert all(_valid(name, r) for r in out)
    # Every byte accounted for: in a report, rejected, ignored (comments) or buffered.
    assert sum(r.size for r in out) + p.rejected_bytes + p.ignored_bytes + p.buffered == p.bytes_in == len(data)
    assert all(isinstance(k, str) and v > 0 for k, v in p.rejects.items())
    # The chunking does not change the result.
    whole, out_whole = _run(name, data, [])
    assert [r.values for r in out] == [r.values for r in out_whole]
    assert p.rejects == whole.rejects


@fuzz
@given(streams, chunkings)
def test_fuzz_5dt16(data, chunks):
    _check("5dt16", data, chunks)


@fuzz
@given(streams, chunkings)
def test_fuzz_5dt5(data, chunks):
    _check("5dt5", data, chunks)
    p, out = _run("5dt5", data, chunks, flush_each=True)  # with idle flushes too
    assert all(_valid("5dt5", r) for r in out)


@fuzz
@given(streams, chunkings)
def test_fuzz_cyberglove18(data, chunks):
    _check("cyberglove18", data, chunks)


@fuzz
@given(streams, chunkings)
def test_fuzz_cyberglove22(data, chunks):
    _check("cyberglove22", data, chunks)


@fuzz
@given(streams, chunkings)
def test_fuzz_fastrak(data, chunks):
    _check("fastrak", data, chunks)


@fuzz
@given(st.one_of(streams, st.binary(max_size=600)), chunkings)
def test_fuzz_text(data, chunks):
    _check("text", data, chunks)


# -- resynchronisation: garbage, then a good report, always gives that report ------------------

def _garbage_without(byte: int):
    return st.binary(max_size=200).map(lambda b: b.replace(bytes([byte]), b""))


@fuzz
@given(_garbage_without(0x3C), st.lists(st.integers(0, 4095), min_size=16, max_size=16))
def test_5dt16_resyncs_after_any_garbage(garbage, values):
    p = FiveDT16Packetizer()
    out = p.feed(garbage + device_bytes.fivedt16_data(values))
    assert [r.values for r in out] == [tuple(map(float, values))]


@fuzz
@given(st.binary(max_size=200), st.lists(st.integers(0, 4095), min_size=16, max_size=16))
def test_5dt16_good_packet_survives_any_prefix(prefix, values):
    # '<' and 'D' are never valid high bytes, so no candidate can swallow the packet.
    p = FiveDT16Packetizer()
    out = p.feed(prefix + device_bytes.fivedt16_data(values))
    assert out and out[-1].values == tuple(map(float, values))


@fuzz
@given(st.binary(max_size=200), st.lists(st.integers(1, 254), min_size=18, max_size=18))
def test_cyberglove_good_record_survives_any_prefix(prefix, values):
    p = CyberGlovePacketizer(18)
    out = p.feed(prefix + device_bytes.cyberglove_record(values))
    assert out and out[-1].values == tuple(map(float, values))


@fuzz
@given(_garbage_without(0x80), st.lists(st.integers(0, 255), min_size=7, max_size=7))
def test_5dt5_resyncs_after_garbage_then_idle(garbage, values):
    p = FiveDT5Packetizer()
    out = p.feed(garbage + device_bytes.fivedt5_report(values[:5], values[5], values[6])) + p.flush()
    assert [r.values[:5] for r in out] == [tuple(map(float, values[:5]))]


@fuzz
@given(_garbage_without(0x30),
       st.lists(st.floats(-100, 100, width=32), min_size=3, max_size=3),
       st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: sum(x * x for x in q) > 0.01))
def test_fastrak_resyncs_after_garbage(garbage, pos, q):
    n = math.sqrt(sum(x * x for x in q))
    rec = device_bytes.fastrak_record(2, pos, [x / n for x in q])
    p = FastrakPacketizer(stations=(2,))
    out = p.feed(garbage + rec)
    assert [r.values for r in out] == [struct.unpack("<7f", rec[3:31])]


@fuzz
@given(st.binary(max_size=300).map(lambda b: b.replace(b"\n", b"")),
       st.lists(st.integers(0, 1023), min_size=10, max_size=10))
def test_text_resyncs_at_the_next_newline(garbage, values):
    p = TextPacketizer(count=10)
    out = p.feed(b"\n" + garbage + b"\n" + device_bytes.text_line(values))
    assert out and out[-1].values == tuple(map(float, values))
