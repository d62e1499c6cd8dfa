"""TEMPORARY `prehension view web` for the web viewer's tests (the lead drops this file
at merge in favour of the real view.py, which calls the same clients.web entry points)."""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="viewer", metavar="VIEWER", required=True)
    web = sub.add_parser("web", help="serve the 3-D web viewer")
    import clients.web

    clients.web.add_arguments(web)
    web.set_defaults(run=_run_web)


def _run_web(args: argparse.Namespace) -> int:
    import clients.web

    return clients.web.main(args)


def run(args: argparse.Namespace) -> int:
    return _run_web(args)
