"""`prehension view text|web`: the viewer clients.

``text`` is the terminal monitor (clients/monitor.py). ``web`` is the browser viewer in
``prehension.clients.web``: its options come from ``prehension.clients.web.add_arguments(parser)`` and it runs
``prehension.clients.web.run(args)`` (that package imports nothing heavy, so asking it for its
options costs nothing).
"""

from __future__ import annotations

import argparse
import sys

from prehension.transport.client_keys import add_arguments as add_key_arguments
from prehension.cli import CliError, positive_float

DEFAULT_SERVER = "tcp://127.0.0.1:7302"


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="viewer", metavar="VIEWER", required=True)
    text = sub.add_parser("text", help="a live table: actors, hand phases, held objects, rates, latency",
                          description="Subscribe to the server and print a live table (refreshed in place "
                                      "on a terminal): actors, posture rate, latency from t_ns and from the "
                                      "glove capture, hand phases, held objects, scene and events.")
    text.add_argument("--server", default=DEFAULT_SERVER, metavar="ENDPOINT",
                      help=f"the server's PUB endpoint (default {DEFAULT_SERVER})")
    text.add_argument("--interval", type=positive_float, default=0.5, metavar="S",
                      help="seconds between refreshes (default 0.5)")
    text.add_argument("--window", type=positive_float, default=2.0, metavar="S",
                      help="seconds of history for rates and latencies (default 2)")
    text.add_argument("--once", action="store_true",
                      help="print one snapshot after --window seconds of messages and exit")
    text.add_argument("--timeout", type=positive_float, default=10.0, metavar="S",
                      help="with --once: give up (exit 2) if nothing arrives within S seconds; else show "
                           "what to check after S seconds of silence (default 10)")
    text.add_argument("--duration", type=positive_float, default=None, metavar="S",
                      help="stop after S seconds (default: until Ctrl-C)")
    add_key_arguments(text)
    text.set_defaults(run=run_text)

    web = sub.add_parser("web", help="serve a page that draws the actors in 3-D",
                         description="Subscribe to the server and serve a web page drawing every actor "
                                     "in 3-D (offline, no CDN).")
    import prehension.clients.web  # light: argparse only until run  # MOVE: check uses

    prehension.clients.web.add_arguments(web)
    web.set_defaults(run=run_web)


def run_web(args: argparse.Namespace) -> int:
    import prehension.clients.web  # MOVE: check uses

    return int(prehension.clients.web.run(args) or 0)


def run_text(args: argparse.Namespace) -> int:
    import time

    import zmq

    from prehension import protocol
    from prehension.transport.client_keys import load_client_keys, silence_hint
    from prehension.clients.monitor import MonitorState
    from prehension.clients.recorder import open_subscriber
    from prehension.transport.security import KeysError

    state = MonitorState(window=args.window)
    try:
        keys = load_client_keys(args.keys, args.key_name)
        sock = open_subscriber(args.server, keys=keys)
    except KeysError as exc:
        raise CliError(str(exc)) from None
    tty = sys.stdout.isatty() and not args.once
    start = time.monotonic()
    next_draw = start + args.interval
    invalid = 0
    try:
        while True:
            now = time.monotonic()
            if args.duration is not None and now - start >= args.duration:
                break
            if args.once:
                if state.first_ns is None and now - start >= args.timeout:
                    raise CliError(f"no message from {args.server} within {args.timeout:g} s: no answer: "
                                   f"{silence_hint(keys)}")
                if state.first_ns is not None and time.time_ns() - state.first_ns >= state.window_ns:
                    break
            if sock.poll(50):
                for _ in range(1000):
                    try:
                        frames = sock.recv_multipart(zmq.NOBLOCK)
                    except zmq.Again:
                        break
                    try:
                        state.feed(time.time_ns(), protocol.decode(frames))
                    except protocol.ProtocolError:
                        invalid += 1
            if not args.once and time.monotonic() >= next_draw:
                next_draw += args.interval
                text = state.table(time.time_ns(), args.server)
                if invalid:
                    text += f"\n{invalid} invalid messages dropped"
                if state.messages == 0 and invalid == 0 and time.monotonic() - start >= args.timeout:
                    text += f"\nno answer from {args.server} in {time.monotonic() - start:.1f} s: {silence_hint(keys)}"
                sys.stdout.write(("\x1b[H\x1b[2J" if tty else "") + text + "\n" + ("" if tty else "\n"))
                sys.stdout.flush()
    except KeyboardInterrupt:
        pass
    finally:
        sock.close(0)
    if args.once:
        text = state.table(time.time_ns(), args.server)
        if invalid:
            text += f"\n{invalid} invalid messages dropped"
        print(text)
    return 0


def run(args: argparse.Namespace) -> int:  # pragma: no cover - a viewer is required
    raise CliError("choose a viewer: text or web")
