"""``alligatr-fsm autopilot``: the simulated ArduCopter on a socket, until Ctrl-C."""

from __future__ import annotations

import argparse
from typing import TextIO

from alligatr.cli.options import parse_speed, split_pair
from alligatr.cli.output import EXIT_OK, EXIT_USAGE, usage


def run_autopilot(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """The ``autopilot`` command: serve the simulated ArduCopter until Ctrl-C; the exit code."""
    import math
    import time

    speed = parse_speed(args.speed)
    if isinstance(speed, str):
        return usage("autopilot", speed, err)
    for option, value in (("--ekf-ready", args.ekf_ready), ("--imu-settle", args.imu_settle),
                          ("--start-up", args.start_up)):
        if not (value >= 0.0 and math.isfinite(value)):
            print(f"alligatr-fsm autopilot: {option} {value!r}: expected seconds, 0 or more",
                  file=err)
            return EXIT_USAGE
    import difflib

    from alligatr.sim.autopilot import ARDUCOPTER_DEFAULTS, SimAutopilot

    params: dict[str, float] = {}
    for item in args.param:
        pair = split_pair(item, "--param", "NAME=VALUE, such as FS_GCS_ENABLE=0")
        if isinstance(pair, str):
            return usage("autopilot", pair, err)
        name, text = pair
        try:
            number = float(text)
        except ValueError:
            number = math.nan
        if not math.isfinite(number):
            print(f"alligatr-fsm autopilot: --param {item!r}: {name}'s value must be a "
                  "finite number", file=err)
            return EXIT_USAGE
        name = name.upper()
        if name not in ARDUCOPTER_DEFAULTS:
            close = difflib.get_close_matches(name, ARDUCOPTER_DEFAULTS, n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            print(f"alligatr-fsm autopilot: --param {item!r}: the simulated autopilot has no "
                  f"parameter {name}: {hint}docs/arducopter.md lists its parameters", file=err)
            return EXIT_USAGE
        params[name] = number
    try:
        autopilot = SimAutopilot(args.listen, ekf_ready_s=args.ekf_ready,
                                 imu_settle_s=args.imu_settle, start_up_s=args.start_up,
                                 gcs=args.gcs, params=params)
    except (OSError, OverflowError, ValueError) as exc:  # what pymavlink lets through
        where = args.listen if args.gcs is None else f"{args.listen} and {args.gcs}"
        print(f"alligatr-fsm autopilot: cannot open {where}: {exc}", file=err)
        return EXIT_USAGE
    pace = "as fast as possible" if speed is None else f"at {speed:g}x real time"
    gcs = f", ground station on {args.gcs}" if args.gcs else ""
    try:
        port = f" (port {autopilot.port})"
    except (AttributeError, OSError):  # a serial port has none
        port = ""
    print(f"simulated ArduCopter on {args.listen}{port}{gcs}, {pace}; Ctrl-C stops it",
          file=out, flush=True)
    autopilot.start(speed=speed if isinstance(speed, float) else None)
    try:
        while autopilot.running:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        autopilot.stop()
        autopilot.close()
    return EXIT_OK
