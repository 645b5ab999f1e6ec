"""``python -m staxbt.fetch``: the Fetch's tools — the peer, the preflight and the calibration.

    python -m staxbt.fetch peer [--port 9090] [--fault NAME ...]   # a simulated Fetch to talk to
    python -m staxbt.fetch check --bridge ws://fetch1:9090 [--can socketcan:can0]
    python -m staxbt.fetch calibrate --bridge ws://fetch1:9090 --out fetch_calibration.toml

``peer`` serves, on 127.0.0.1, the rosbridge v2 protocol with a simulated Fetch behind it (the
SAPIEN sim) and a simulated suction valve on CAN (the socketcand protocol on loopback); once
it listens it prints the ``python -m staxbt.run --robot fetch ...`` command that connects to
it. ``check`` exits 0 when every topic, action server, tf frame, the valve and the calibration
are there, 1 otherwise, naming what is missing and how to fix it. ``calibrate`` asks you to
touch marked points of the shelf floor with the suction cup and writes the shelf's pose.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from staxbt.cli import (
    CliError,
    add_config_argument,
    check_objects,
    load_config,
    register_bad_input,
    run_cli,
)
from staxbt.config import Config
from staxbt.render.renderer import visibility_for
from staxbt.robots.fetch.calibration import CalibrationError
from staxbt.world.generate import generate_scene, scene_seed
from staxbt.world.scene import load_scene

register_bad_input(CalibrationError)
EXIT_MISSING = 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m staxbt.fetch", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    peer = sub.add_parser("peer", help="serve a simulated Fetch and valve on 127.0.0.1")
    add_config_argument(peer)
    peer.add_argument("--port", type=int, default=9090, help="rosbridge port (0: any free one)")
    peer.add_argument("--can-port", type=int, default=0,
                      help="the valve's socketcand port (default: any free one)")
    peer.add_argument("--fault", action="append", default=[],
                      help="inject a fault (repeatable); --fault help lists them")
    peer.add_argument("--missing", action="append", default=[], metavar="TOPIC",
                      help="leave a topic out (repeatable): a robot whose driver is down")
    peer.add_argument("--rate", type=float, default=1.0,
                      help="simulated seconds per wall-clock second (default 1: real time)")
    peer.add_argument("--objects", type=int, default=10, help="objects of a generated shelf")
    peer.add_argument("--seed", type=int, default=0, help="seed of the generated shelf")
    peer.add_argument("--scene", type=Path, help="read the shelf from a scene file instead")
    peer.add_argument("--index", type=int, default=0, help="scene index in --scene")
    peer.add_argument("--calibration-out", type=Path, default=None,
                      help="where to write the peer's own shelf pose as a calibration file "
                      "(default: peer_calibration.toml in the current directory)")
    for name, helptext in (("check", "preflight: is everything a trial needs there?"),
                           ("calibrate", "measure the shelf's pose by touching points")):
        p = sub.add_parser(name, help=helptext)
        add_config_argument(p)
        p.add_argument("--bridge", help="rosbridge's websocket (default [fetch] bridge)")
        if name == "check":
            p.add_argument("--can", help="the valve's bus INTERFACE:CHANNEL (default "
                           "[fetch] can)")
            p.add_argument("--no-can", action="store_true", help="skip the valve")
            p.add_argument("--calibration", type=Path,
                           help="the calibration file (default [fetch] calibration)")
        else:
            p.add_argument("--out", type=Path, default=Path("fetch_calibration.toml"),
                           help="the calibration file to write")
    return parser


def _config(args: argparse.Namespace) -> Config:
    config = load_config(args.config)
    overrides = {key: str(getattr(args, key)) for key in ("bridge", "can", "calibration")
                 if getattr(args, key, None) is not None}
    return config.with_overrides(fetch=overrides) if overrides else config


def _peer(args: argparse.Namespace) -> int:
    from staxbt.robots.fetch.peer.fetch_sim import FAULTS
    from staxbt.robots.fetch.peer.peer import Peer

    if "help" in args.fault:
        for name, what in FAULTS.items():
            print(f"{name:16s} {what}")
        return 0
    unknown = [f for f in args.fault if f not in FAULTS]
    if unknown:
        raise CliError(f"--fault {unknown[0]}: unknown; choose from {', '.join(FAULTS)}")
    if not 0 < args.rate <= 50:
        raise CliError(f"--rate must lie in (0, 50], got {args.rate}")
    config = _config(args)
    if args.scene is not None:
        scene = load_scene(args.scene, args.index, config.shelf)
    else:
        n = check_objects(args.objects)
        scene = generate_scene(n, scene_seed(n, args.seed, 0), config, visibility_for(config))
    calibration = args.calibration_out or Path("peer_calibration.toml")
    peer = Peer(config, scene, port=args.port, can_port=args.can_port, rate=args.rate,
                faults=frozenset(args.fault), missing=frozenset(args.missing))
    # SIGTERM stops the peer as Ctrl-C does. The handler only raises: a handler that took a
    # lock (an Event's) could interrupt the main thread holding it and wait for ever.
    # Both installed explicitly: a shell starts background jobs with SIGINT ignored.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _interrupt)
    peer.start()
    try:
        peer.write_calibration(calibration)
        print(peer.command(calibration), flush=True)
        while True:
            time.sleep(0.2)
    except KeyboardInterrupt:
        return 0
    finally:
        print(peer.stop(), flush=True)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _check(args: argparse.Namespace) -> int:
    from staxbt.robots.fetch.preflight import check

    ok = check(_config(args), can=not args.no_can)
    print("all there" if ok else "something is missing (see above)")
    return 0 if ok else EXIT_MISSING


def _calibrate(args: argparse.Namespace) -> int:
    from staxbt.robots.fetch.touch import calibrate

    config = _config(args)

    def prompt(k: int, point: Sequence[float]) -> None:
        x, y, z = point
        input(f"point {k + 1}: touch the cup's face to the mark at x={x:+.3f} y={y:+.3f} "
              f"z={z:+.3f} m (shelf frame), then press Enter ")

    calibration = calibrate(config, prompt)
    calibration.save(args.out)
    print(f"wrote {args.out}: the shelf in {calibration.frame}, residual "
          f"{calibration.residual_mm:.1f} mm")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    command = {"peer": _peer, "check": _check, "calibrate": _calibrate}[args.command]
    return run_cli(lambda: command(args))


if __name__ == "__main__":
    sys.exit(main())
