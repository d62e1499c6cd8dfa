"""Encode/decode rates of the wire protocol, against json as a peer.

Run from the checkout root:  python benchmarks/codec.py [--runs 7] [--seconds 0.2]

For a hand frame (16 values) and a posture (100 joints, 40 sensors, 60 DOFs) it times
``protocol.encode`` + ``protocol.decode`` (with every validation) and, as peers on the
same content, ``json.dumps`` + ``json.loads`` (arrays as lists of floats, no
validation at all) and bare ``msgpack.packb`` + ``unpackb`` (no validation). Each figure
is the median over ``--runs`` runs; each run repeats the operation for about
``--seconds``. The ratio column is peer time / protocol time (> 1: protocol faster).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import msgpack  # noqa: E402
import numpy as np  # noqa: E402

from prehension import protocol  # noqa: E402


def sample_hand() -> protocol.Hand:
    now = time.time_ns()
    return protocol.Hand("right", "f3a9c2", 123456, now, now + 80_000, True,
                         np.linspace(0, 90, 16))


def sample_posture() -> protocol.Posture:
    rng = np.random.default_rng(1)
    sensors = rng.normal(size=(40, 4))
    sensors[:, 3] = 0.01
    return protocol.Posture(
        "ann", 987654, time.time_ns(), rng.normal(size=60) * 30, rng.normal(size=(100, 3)),
        sensors, rng.random(40) > 0.5,
        {"left": protocol.HandState("idle"), "right": protocol.HandState("holding", "cup", "wrap")},
        protocol.SourceFrame("right", 123456, time.time_ns()))


def as_json_content(msg: protocol.Message) -> dict:
    """The same content as JSON would carry it: arrays as (nested) lists of floats."""
    out = {}
    for key, value in msg.to_wire().items():
        field = getattr(msg, key, None)
        out[key] = field.tolist() if isinstance(field, np.ndarray) else value
    return out


def per_call_seconds(fn, seconds: float) -> float:
    """Seconds per call of ``fn``, timed over batches for about ``seconds``."""
    n = 1
    while True:  # size a batch to ~1/10 of the run
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > seconds / 10:
            break
        n *= 4
    batches = max(1, round(seconds / dt))
    t0 = time.perf_counter()
    for _ in range(batches):
        for _ in range(n):
            fn()
    return (time.perf_counter() - t0) / (batches * n)


def median_us(ops: dict[str, object], runs: int, seconds: float) -> dict[str, float]:
    """Median microseconds per call of each op. Runs are interleaved (one run of every
    op, then the next round), so a burst of load on a shared machine hits all ops alike
    instead of skewing whichever op happened to be running."""
    samples: dict[str, list[float]] = {name: [] for name in ops}
    for _ in range(runs):
        for name, fn in ops.items():
            samples[name].append(per_call_seconds(fn, seconds))
    return {name: statistics.median(values) * 1e6 for name, values in samples.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--seconds", type=float, default=0.2, help="duration of one run")
    args = parser.parse_args()

    print(f"protocol benchmark: median of {args.runs} runs, python {sys.version.split()[0]}, "
          f"msgpack {'.'.join(map(str, msgpack.version))}, numpy {np.__version__}")
    print(f"{'message':<26}{'operation':<20}{'us/op':>9}{'ops/s':>12}{'json/protocol':>15}")
    for name, msg in (("hand (16 values)", sample_hand()),
                      ("posture (100 joints)", sample_posture())):
        frames = protocol.encode(msg)
        assert protocol.decode(frames) == msg
        content = as_json_content(msg)
        text = json.dumps(content)
        wire = msg.to_wire()
        us = median_us({
            "encode": lambda: protocol.encode(msg),
            "decode": lambda: protocol.decode(frames),
            "encode+decode": lambda: protocol.decode(protocol.encode(msg)),
            "json encode": lambda: json.dumps(content),
            "json decode": lambda: json.loads(text),
            "json encode+decode": lambda: json.loads(json.dumps(content)),
            "bare msgpack e+d": lambda: msgpack.unpackb(msgpack.packb(wire, use_bin_type=True)),
        }, args.runs, args.seconds)
        timings = {op: us[op] for op in ("encode", "decode", "encode+decode")}
        peers = {op: us["json " + op] for op in timings}
        bare = us["bare msgpack e+d"]
        for op, t in timings.items():
            print(f"{name:<26}{op:<20}{t:>9.2f}{1e6 / t:>12,.0f}{peers[op] / t:>14.2f}x")
        print(f"{name:<26}{'json enc+dec':<20}{peers['encode+decode']:>9.2f}"
              f"{1e6 / peers['encode+decode']:>12,.0f}")
        print(f"{name:<26}{'bare msgpack e+d':<20}{bare:>9.2f}{1e6 / bare:>12,.0f}")
        print(f"{name:<26}{'bytes: msgpack/json':<20}{len(frames[1]):>9}{len(text):>12}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
