"""`prehension server`: the motion server (scene, IK, planner, sensors) over ZeroMQ."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import tomllib
from pathlib import Path

from prehension import cpu_latency
from prehension.cli import CliError, positive_float


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Run the motion server: it owns the scene (actors, objects, who holds what), "
                          "ticks it at a fixed rate and right after each frame of an attached glove, "
                          "publishes model/, posture/, scene and event messages, and takes commands "
                          "(see docs/commands.md). Stop with Ctrl-C or SIGTERM.")
    parser.add_argument("--config", metavar="FILE", help="TOML file with any of the options below "
                        "(bind_pub, bind_cmd, rate, scenario, snapshot, insecure, keys, low_latency, "
                        "[gloves] name = endpoint)")
    parser.add_argument("--bind-pub", metavar="ENDPOINT", help="PUB socket (default tcp://127.0.0.1:7302)")
    parser.add_argument("--bind-cmd", metavar="ENDPOINT", help="ROUTER socket for commands (default tcp://127.0.0.1:7303)")
    parser.add_argument("--glove", action="append", default=[], metavar="NAME=ENDPOINT",
                        help="subscribe to a glove daemon, e.g. right=tcp://127.0.0.1:7301 (repeatable)")
    parser.add_argument("--scenario", metavar="FILE", help="scenario TOML to run at start")
    parser.add_argument("--snapshot", metavar="FILE", help="keep the scene (actors, postures, objects, who "
                        "holds what, attached gloves) in FILE, written atomically on every change (postures "
                        "at most 5 times a second), and restore it at start: after a crash or kill -9 the "
                        "server comes back with the same scene. With a restored scene --scenario is skipped")
    parser.add_argument("--rate", type=positive_float, help="tick rate in Hz (default 60)")
    parser.add_argument("--insecure", action="store_true", help="allow binding non-loopback addresses without keys")
    parser.add_argument("--keys", metavar="DIR", help="CurveZMQ keys (prehension keys generate DIR): only "
                        "DIR/clients/*.key may subscribe or send commands; gloves are reached with "
                        "DIR/server.key_secret and the daemon's DIR/<glove>.key or DIR/glove.key")
    parser.add_argument("--low-latency", action="store_true", help=cpu_latency.HELP)
    parser.add_argument("--compile-only", action="store_true",
                        help="load the server's compiled kernels (numba) and exit; on a machine's first "
                        "run this compiles them into numba's disk cache (~30 s on 2 cores), so that the "
                        "first real start does not: for install steps and image builds. The cache is "
                        "$NUMBA_CACHE_DIR (else ~/.cache/prehension/numba)/prehension-kernels-<hash of "
                        "the kernel sources>; the path is printed")
    parser.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))


def _settings(args: argparse.Namespace) -> dict:
    cfg: dict = {}
    if args.config:
        try:
            cfg = tomllib.loads(Path(args.config).read_text())
        except OSError as exc:
            raise CliError(f"cannot read {args.config}: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise CliError(f"{args.config}: {exc}") from None
    gloves = dict(cfg.get("gloves", {}))
    for item in args.glove:
        name, sep, endpoint = item.partition("=")
        if not sep or not name or not endpoint:
            raise CliError(f"--glove wants NAME=ENDPOINT, got {item!r}")
        gloves[name] = endpoint
    return {
        "bind_pub": args.bind_pub or cfg.get("bind_pub", "tcp://127.0.0.1:7302"),
        "bind_cmd": args.bind_cmd or cfg.get("bind_cmd", "tcp://127.0.0.1:7303"),
        "rate": float(args.rate or cfg.get("rate", 60.0)),
        "gloves": gloves,
        "insecure": bool(args.insecure or cfg.get("insecure", False)),
        "scenario": args.scenario or cfg.get("scenario"),
        "keys": args.keys or cfg.get("keys"),
        "snapshot": args.snapshot or cfg.get("snapshot"),
        "low_latency": args.low_latency or _config_bool(cfg, "low_latency", args.config),
    }


def _config_bool(cfg: dict, key: str, path: str | None) -> bool:
    value = cfg.get(key, False)
    if not isinstance(value, bool):
        raise CliError(f"{path}: {key} must be true or false, got {value!r}")
    return value


def run(args: argparse.Namespace) -> int:
    from prehension.options import setup_logging

    setup_logging(args.log_level, "server")
    if args.compile_only:
        import time

        from prehension.server.warm_up import warm_up

        t0 = time.monotonic()
        print("motion server: loading its compiled kernels (compiling them if this machine has none "
              "cached yet: ~30 s)", file=sys.stderr, flush=True)
        warm_up()
        from prehension.server.kernels import CACHE_DIR

        print(f"motion server: kernels ready ({time.monotonic() - t0:.1f} s), cached in {CACHE_DIR}",
              file=sys.stderr, flush=True)
        return 0
    settings = _settings(args)
    from prehension import protocol
    from prehension.server.errors import REQUEST_ERRORS
    from prehension.server.scenario.file import load_scenario
    from prehension.server.service import MotionServer
    from prehension.server.warm_up import warm_up

    scenario = None
    if settings["scenario"]:
        try:
            scenario = load_scenario(settings["scenario"])
        except OSError as exc:
            raise CliError(f"cannot read {settings['scenario']}: {exc.strerror}") from None
        except REQUEST_ERRORS as exc:
            raise CliError(str(exc)) from None
    keys = None
    if settings["keys"]:
        from prehension.transport.security import KeysError, load_keys
        try:
            keys = load_keys(settings["keys"])
        except KeysError as exc:
            raise CliError(str(exc)) from None
    try:
        service = MotionServer(bind_pub=settings["bind_pub"], bind_cmd=settings["bind_cmd"],
                               gloves=settings["gloves"], rate=settings["rate"], insecure=settings["insecure"],
                               keys=keys, snapshot=settings["snapshot"])
    except REQUEST_ERRORS as exc:
        raise CliError(str(exc)) from None
    restored = service.restored
    if scenario is not None and restored is not None and (restored.actors or restored.objects):
        # the scenario ran in the server's previous life; running it again would clash
        logging.getLogger(__name__).warning("scene restored from %s: scenario %s not run again",
                                            settings["snapshot"], settings["scenario"])
        scenario = None
    if scenario is not None:
        text = Path(settings["scenario"]).read_text()
        reply = service.handle(protocol.Request(0, "run_scenario",
                                                {"scenario": text, "filename": settings["scenario"]}))
        if reply is None or not reply.ok:
            raise CliError(f"scenario refused: {reply.error.message if reply else 'no reply'}")
    try:
        qos = cpu_latency.hold_for_cli(settings["low_latency"])
    except CliError:
        service.close()
        raise
    logging.getLogger("server").info("loading the compiled kernels (a machine's first start compiles them: "
                                     "~30 s; `prehension server --compile-only` does it ahead)")
    warm_up()
    signal.signal(signal.SIGTERM, lambda *_: service.stop())
    signal.signal(signal.SIGINT, lambda *_: service.stop())
    print(f"motion server: publishing on {service.pub_endpoint}, commands on {service.cmd_endpoint}, "
          f"{settings['rate']:g} Hz, {'CURVE keys ' + settings['keys'] if keys else 'no keys'}, "
          f"gloves: {', '.join(f'{k}={v}' for k, v in settings['gloves'].items()) or 'none'}"
          + (f", snapshot {settings['snapshot']} ({'restored ' + restored.summary() if restored else 'new'})"
             if settings["snapshot"] else "")
          + (", low latency (idle CPUs kept awake)" if qos else ""), file=sys.stderr, flush=True)
    try:
        service.run()
    finally:
        if qos is not None:
            qos.release()
    return 0
