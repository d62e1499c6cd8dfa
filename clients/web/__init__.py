"""`prehension view web`: the web viewer (an HTTP + WebSocket gateway and its page).

Entry points for ``cli/commands/view.py`` (this module imports nothing heavy,
so it can be imported while the CLI builds its parser):

- :func:`add_arguments` adds ``--server``, ``--http``, ``--insecure``,
  ``--allow-any-origin``, ``--max-size``, ``--log-level``, ``--keys`` and
  ``--key-name`` to a parser;
- :func:`run` (also exported as :func:`main`) serves until SIGINT or SIGTERM and
  returns the exit status (0 after a clean stop). Problems a user can fix (a bad or
  non-loopback ``--http`` without ``--insecure``, a port in use, a bad endpoint,
  unusable ``--keys``) raise ``prehension.cli.CliError``.

``--keys DIR`` makes the gateway's SUB socket a CURVE client of the server; it does
not secure the HTTP side (plain HTTP, so a non-loopback ``--http`` still needs
``--insecure``).

The gateway is in :mod:`prehension.clients.web.gateway`, its pure core in
:mod:`prehension.clients.web.state`, the page in ``index.html``, ``viewer.js``, ``viewer.css``.
See docs/web_viewer.md.
"""

from __future__ import annotations

import argparse

DEFAULT_SERVER = "tcp://127.0.0.1:7302"
DEFAULT_HTTP = "127.0.0.1:7380"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the web viewer's options to ``parser`` (the ``view web`` subparser)."""
    parser.add_argument("--server", default=DEFAULT_SERVER, metavar="ENDPOINT",
                        help="the motion server's PUB endpoint (default %(default)s)")
    parser.add_argument("--http", default=DEFAULT_HTTP, metavar="HOST:PORT",
                        help="address of the page and its WebSocket (default %(default)s)")
    parser.add_argument("--insecure", action="store_true",
                        help="allow --http on a non-loopback address (no authentication, no TLS)")
    parser.add_argument("--allow-any-origin", action="store_true",
                        help="accept WebSocket connections from pages served elsewhere")
    parser.add_argument("--max-size", type=int, default=None, metavar="BYTES",
                        help="largest server message accepted (default: the protocol's 1 MiB)")
    parser.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))
    from prehension.transport.client_keys import add_arguments as add_key_arguments

    add_key_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Serve the viewer with the options of :func:`add_arguments`; 0 after SIGINT/SIGTERM."""
    import asyncio
    import logging
    import signal
    import sys

    from prehension import protocol
    from prehension.clients.web.gateway import Gateway, is_loopback, parse_http_address
    from prehension.clients.web.state import WebError
    from prehension.cli import CliError

    logging.basicConfig(level=getattr(logging, args.log_level.upper()), stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        host, port = parse_http_address(args.http)
    except WebError as exc:
        raise CliError(str(exc)) from None
    if not is_loopback(host) and not args.insecure:
        # --keys does not change this: CURVE protects the ZeroMQ hop, the page and its
        # WebSocket are still plain HTTP without authentication.
        raise CliError(f"--http {args.http} is reachable from other hosts and the viewer has no "
                       "authentication (--keys secures only the ZeroMQ side); bind a loopback address "
                       "(127.0.0.1) or add --insecure")
    max_size = args.max_size if args.max_size is not None else protocol.DEFAULT_MAX_SIZE
    if max_size <= 0:
        raise CliError("--max-size must be > 0")
    from prehension.transport.client_keys import load_client_keys
    from prehension.transport.security import KeysError

    try:
        keys = load_client_keys(args.keys, args.key_name)
    except KeysError as exc:
        raise CliError(str(exc)) from None
    gateway = Gateway(args.server, host, port, max_size=max_size,
                      allow_remote_origins=args.allow_any_origin, keys=keys)

    def ready(bound: int) -> None:
        shown = f"[{host}]" if ":" in host else host
        curve = f", CURVE key {args.key_name}" if keys is not None else ""
        print(f"web viewer: http://{shown}:{bound}/ (server {args.server}{curve})", flush=True)

    async def serve() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        await gateway.run(stop, ready)

    try:
        asyncio.run(serve())
    except WebError as exc:
        raise CliError(str(exc)) from None
    return 0


main = run
