"""`prehension record`: subscribe to the motion server and write a crash-safe recording."""

from __future__ import annotations

import argparse
import signal
import sys

from prehension.cli import CliError, positive_float, print_json
from prehension.options import add_key_arguments

DEFAULT_SERVER = "tcp://127.0.0.1:7302"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Record every model, posture, scene and event message of the server's "
                          "PUB stream to an append-only file (at most the last 100 ms are lost "
                          "if the recorder is killed). Stops after --duration, on Ctrl-C or SIGTERM.")
    parser.add_argument("--server", default=DEFAULT_SERVER, metavar="ENDPOINT",
                        help=f"the server's PUB endpoint (default {DEFAULT_SERVER})")
    parser.add_argument("--out", "-o", required=True, metavar="FILE", help="recording file to create")
    parser.add_argument("--duration", type=positive_float, default=None, metavar="S",
                        help="stop after S seconds (default: until interrupted)")
    parser.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on exit")
    add_key_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from prehension.clients.recorder import record
    from prehension.protocol.recording import RecordingError
    from prehension.transport.client_keys import load_client_keys, silence_hint
    from prehension.transport.security import KeysError

    stop = {"flag": False}

    def on_term(signum, frame) -> None:  # noqa: ARG001 - signal handler signature
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_term)
    if not args.server.startswith(("tcp://", "ipc://", "inproc://")):
        raise CliError(f"--server must be an endpoint like tcp://HOST:PORT, got {args.server!r}")
    try:
        keys = load_client_keys(args.keys, args.key_name)
        stats = record(args.server, args.out, duration=args.duration, overwrite=args.force,
                       should_stop=lambda: stop["flag"], keys=keys)
    except (RecordingError, KeysError) as exc:
        raise CliError(str(exc)) from None
    except KeyboardInterrupt:
        return 130
    if args.json:
        print_json(stats.to_dict())
    else:
        by_type = ", ".join(f"{n} {t}" for t, n in sorted(stats.written.items())) or "nothing"
        print(f"recorded {stats.total} messages ({by_type}) in {stats.seconds:.1f} s to {args.out}"
              + (f"; {stats.invalid} invalid dropped" if stats.invalid else "")
              + ("" if stats.total or stats.invalid else f"; no answer: {silence_hint(keys)}"), file=sys.stderr)
    return 0
