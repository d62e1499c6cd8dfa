"""`prehension ctl CMD [--field value ...]`: send one command to the server, print the reply.

Exit status: 0 when the reply is ok, 1 when it is an error reply, 2 for bad input
(unknown command, a field the schema refuses) or no answer within --timeout.
"""

from __future__ import annotations

import argparse
import os
import sys

from prehension.cli import CliError, positive_float, print_json
from prehension.options import add_key_arguments

DEFAULT_SERVER = "tcp://127.0.0.1:7303"
DEFAULT_TIMEOUT = 10.0


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Send one command to the motion server (docs/commands.md) and print the reply as JSON. "
        "Fields are --FIELD VALUE pairs: JSON values are parsed (--position '[1, 0, 0]', "
        "--height 1.8, --wait true), other values are strings (--name ann), a bare flag is "
        "true (--wait), @PATH reads a file (--scenario @demo.toml). With --keys DIR it connects as a "
        "CURVE client (docs/security.md). Exit 0 ok, 1 error reply, 2 bad input or no answer.")
    parser.epilog = ("examples: prehension ctl ping; prehension ctl add_actor --name ann --position "
                     "'[0, 0, 0]'; prehension ctl grasp --actor ann --object cup --wait")
    parser.add_argument("--server", default=DEFAULT_SERVER, metavar="ENDPOINT",
                        help=f"the server's command endpoint (default {DEFAULT_SERVER})")
    parser.add_argument("--timeout", type=positive_float, default=DEFAULT_TIMEOUT, metavar="S",
                        help=f"seconds to wait for the reply (default {DEFAULT_TIMEOUT:g}; "
                             "grasp --wait can take longer)")
    add_key_arguments(parser)
    parser.add_argument("cmd", metavar="CMD", help="command name: ping, describe, add_actor, grasp, ...")
    parser.add_argument("fields", nargs=argparse.REMAINDER, metavar="--FIELD VALUE",
                        help="the command's fields")


OWN_OPTIONS = ("--server", "--timeout", "--keys", "--key-name")


def _own_options(args: argparse.Namespace) -> list[str]:
    """--server/--timeout/--keys/--key-name may also come after CMD: take them out of the fields."""
    rest, out, i = args.fields, [], 0
    while i < len(rest):
        tok = rest[i]
        name, eq, inline = tok.partition("=")
        if name in OWN_OPTIONS:
            if eq:
                value = inline
                i += 1
            elif i + 1 < len(rest):
                value = rest[i + 1]
                i += 2
            else:
                raise CliError(f"{name} needs a value")
            if name == "--server":
                args.server = value
            elif name == "--keys":
                args.keys = value
            elif name == "--key-name":
                args.key_name = value
            else:
                try:
                    args.timeout = positive_float(value)
                except argparse.ArgumentTypeError as exc:
                    raise CliError(f"--timeout: {exc}") from None
            continue
        out.append(tok)
        i += 1
    return out


def run(args: argparse.Namespace) -> int:
    from prehension import protocol
    from prehension.clients.control import ControlError, NoReply, jsonable, parse_field_args, send_request
    from prehension.protocol.commands import CommandError, parse_command
    from prehension.transport.client_keys import load_client_keys
    from prehension.transport.security import KeysError

    tokens = _own_options(args)
    try:
        keys = load_client_keys(args.keys, args.key_name)
    except KeysError as exc:
        raise CliError(str(exc)) from None
    try:
        fields = parse_field_args(tokens)
    except ControlError as exc:
        raise CliError(str(exc)) from None
    if args.cmd == "run_scenario" and "filename" not in fields:
        for tok, nxt in zip(tokens, tokens[1:] + [""]):
            source = nxt if tok == "--scenario" else tok[len("--scenario="):] if tok.startswith("--scenario=") else ""
            if source.startswith("@"):
                fields["filename"] = source[1:]
    try:
        command = parse_command(args.cmd, fields)
    except CommandError as exc:
        raise CliError(f"{exc.code}: {exc.message}") from None
    request_id = os.getpid()
    try:
        request = protocol.Request(request_id, command.cmd, command.to_args())
        payload = protocol.encode_request(request)
    except protocol.ProtocolError as exc:
        raise CliError(f"cannot encode the request: {exc}") from None
    try:
        reply = send_request(args.server, payload, request_id, args.timeout, keys=keys)
    except (NoReply, ControlError, KeysError) as exc:
        raise CliError(str(exc)) from None
    print_json(jsonable(reply.to_wire()))
    if not reply.ok:
        print(f"prehension ctl: {reply.error.code}: {reply.error.message}", file=sys.stderr)
        return 1
    return 0
