"""`prehension keys`: make and list CurveZMQ key pairs (layout in docs/security.md).

    prehension keys generate DIR [--name NAME ...] [--json]
    prehension keys list DIR [--json]
"""

from __future__ import annotations

import argparse
import sys

from prehension.cli import CliError, print_json


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("CurveZMQ keys for --keys DIR. DIR/server.key_secret is the motion server's "
                          "key pair, DIR/<name>.key_secret a daemon's or client's, DIR/clients/*.key the "
                          "public keys allowed to connect. Copy only what a host needs (docs/security.md).")
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    gen = sub.add_parser("generate", help="create the server key pair and client key pairs",
                         description="Create DIR/server.key(_secret) if missing and one key pair per --name, "
                                     "allowed to connect (public key copied to DIR/clients/). A new DIR also gets "
                                     "the identities 'glove' (the daemons) and 'client' (allowed). "
                                     "Never overwrites a key.")
    gen.add_argument("directory", metavar="DIR")
    gen.add_argument("--name", action="append", default=[], metavar="NAME",
                     help="add a client (or daemon) identity NAME (repeatable)")
    gen.add_argument("--json", action="store_true", help="print the files written as JSON")
    gen.set_defaults(run=run_generate)
    lst = sub.add_parser("list", help="show the identities and allowed keys in DIR")
    lst.add_argument("directory", metavar="DIR")
    lst.add_argument("--json", action="store_true")
    lst.set_defaults(run=run_list)


def run(args: argparse.Namespace) -> int:  # argparse always sets a subcommand's run
    return args.run(args)


def run_generate(args: argparse.Namespace) -> int:
    from prehension.transport.security import KeysError, generate_keys

    try:
        written = generate_keys(args.directory, args.name)
    except KeysError as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        raise CliError(f"cannot write keys in {args.directory}: {exc.strerror}") from None
    if args.json:
        print_json({"directory": args.directory, "written": [str(p) for p in written]})
    else:
        for path in written:
            print(path)
        print(f"{len(written)} files in {args.directory}; keep *.key_secret on the host that uses it",
              file=sys.stderr)
    return 0


def run_list(args: argparse.Namespace) -> int:
    from pathlib import Path

    from prehension.transport.security import ALLOWED_DIR, KeysError, load_keys

    try:
        keys = load_keys(args.directory)
        directory = Path(args.directory)
        identities = {}
        for path in sorted(directory.glob("*.key_secret")) + sorted(directory.glob("*.key")):
            name = path.name.rsplit(".", 1)[0]
            if name not in identities:
                identities[name] = {"public": keys.public(name).decode(),
                                    "secret_here": (directory / f"{name}.key_secret").exists()}
        allowed = sorted(p.stem for p in (directory / ALLOWED_DIR).glob("*.key"))
    except KeysError as exc:
        raise CliError(str(exc)) from None
    if args.json:
        print_json({"directory": args.directory, "identities": identities, "allowed": allowed})
    else:
        for name, info in identities.items():
            print(f"{name:16s} {info['public']}  {'key pair' if info['secret_here'] else 'public only'}")
        print(f"allowed to connect: {', '.join(allowed) or 'nobody'}")
    return 0
