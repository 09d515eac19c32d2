"""``alligatr-fsm run``: validate a mission, then fly it, printing its changes and a summary."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from typing import TextIO

from alligatr.cli.options import parse_speed, scalar, split_pair
from alligatr.cli.output import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    EXIT_USAGE,
    Output,
    print_diagnostics,
)
from alligatr.errors import Interrupted, handling_interrupts

_MAX_TIMEOUT_S = 86400.0


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """The ``run`` command, its stdout guarded (see :class:`Output`); the exit code."""
    guarded = Output(out, err)
    try:
        return _run_guarded(args, guarded, err)  # type: ignore[arg-type]
    finally:
        guarded.close()


def _run_guarded(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from alligatr.engine.runner import RunOptions, SimulatedRun
    from alligatr.errors import CaptureError, PluginError, VehicleError
    from alligatr.operator import read_terminal
    from alligatr.registry import Registry
    from alligatr.report import RunPrinter
    from alligatr.validation import validate_path

    parsed = parse_speed(args.speed, err, "run")
    if parsed is False:
        return EXIT_USAGE
    speed = parsed if isinstance(parsed, float) else None
    if not (_probability(args.detection_failure, "--detection-failure", err)
            and _probability(args.false_positive, "--false-positive", err)):
        return EXIT_USAGE
    vehicle_params: dict[str, object] = {}
    if args.vehicle == "mavlink":
        if not args.connect:
            print("alligatr-fsm run: --vehicle mavlink needs --connect URL (the autopilot's "
                  "link, such as tcp:127.0.0.1:5760)", file=err)
            return EXIT_USAGE
        timeout = 10.0 if args.timeout is None else args.timeout
        if not 0.0 < timeout <= _MAX_TIMEOUT_S:
            print(f"alligatr-fsm run: --timeout {args.timeout!r}: expected a number of seconds "
                  f"above 0 and at most {_MAX_TIMEOUT_S:g} (a day)", file=err)
            return EXIT_USAGE
        vehicle_params = {"connect": args.connect, "heartbeat_timeout": f"{timeout} s",
                          "preflight": args.preflight}
    elif args.vehicle != "mock":
        print(f"alligatr-fsm run: --vehicle {args.vehicle!r}: expected mock or mavlink",
              file=err)
        return EXIT_USAGE
    elif args.connect:
        print("alligatr-fsm run: --connect is for --vehicle mavlink", file=err)
        return EXIT_USAGE
    elif args.timeout is not None:
        print("alligatr-fsm run: --timeout is for --vehicle mavlink (the wait for the "
              "autopilot's heartbeat)", file=err)
        return EXIT_USAGE
    for item in args.vehicle_param:
        pair = split_pair(item, "--vehicle-param", "NAME=VALUE, such as setpoint_rate=20Hz", err)
        if pair is None:
            return EXIT_USAGE
        vehicle_params[pair[0]] = scalar(pair[1])
    if args.vehicle != "mock" and args.camera == "render":
        print("alligatr-fsm run: --camera render flies on the mock vehicle only; with a live "
              "vehicle use --camera sim", file=err)
        return EXIT_USAGE
    sources = _sources(args, err)
    if sources is None:
        return EXIT_USAGE
    registry = Registry()
    r = validate_path(args.file, registry)
    print_diagnostics(r.file, r.diagnostics, err, debug=args.debug)
    if r.mission is None:
        e = len(r.errors)
        print(f"{r.file}: invalid: {e} error{'s' * (e != 1)}; nothing flown", file=err)
        return EXIT_INVALID
    printer = RunPrinter(out, live=not args.quiet, status=out.isatty() and not args.quiet)
    options = RunOptions(seed=args.seed,
                         camera="detections" if args.camera == "sim" else args.camera,
                         speed=speed, detection_failure=args.detection_failure,
                         false_positive=args.false_positive, vehicle=args.vehicle,
                         vehicle_params=vehicle_params, wait_start=args.wait_start,
                         sources=sources)
    unknown = sorted(set(sources) - set(r.mission.sensors))
    if unknown:
        print(f"alligatr-fsm run: --source {unknown[0]}=...: the mission has no sensor "
              f"{unknown[0]!r}; its sensors are {', '.join(r.mission.sensors)}", file=err)
        return EXIT_USAGE
    try:
        run = SimulatedRun(r.mission, options, registry, on_change=printer.change,
                           on_fault=printer.fault, on_tick=printer.tick,
                           on_event=printer.event, on_operator=printer.operator)
    except PluginError as exc:
        if exc.kind == "vehicles" and args.vehicle_param:  # the command line's, not the file's
            print(f"alligatr-fsm run: --vehicle-param: {exc}", file=err)
            return EXIT_USAGE
        print(f"{r.file}: {exc}", file=err)
        return EXIT_INVALID
    printer.start(run)
    if (args.vehicle != "mock" or speed is not None or args.wait_start) and sys.stdin:
        # A run a person can follow takes their commands, a line each, from this terminal.
        read_terminal(sys.stdin, run.inbox, printer.say)
        if args.wait_start:
            printer.say("waiting for the operator: type start (or abort)")
    try:
        with _signals_interrupt():
            result = run.run()
    except VehicleError as exc:
        print(f"alligatr-fsm run: {args.vehicle}: {exc}", file=err)
        return EXIT_INTERNAL
    except CaptureError as exc:
        print(f"alligatr-fsm run: camera: {exc}", file=err)
        return EXIT_INTERNAL
    printer.summary(result, run)
    if result.interrupted:
        return EXIT_INTERRUPTED
    return EXIT_OK if result.success else EXIT_INVALID


def _probability(value: float, flag: str, err: TextIO) -> bool:
    import math

    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        print(f"alligatr-fsm run: {flag} {value!r}: expected a probability from 0 to 1",
              file=err)
        return False
    return True


def _sources(args: argparse.Namespace, err: TextIO) -> dict[str, str] | None:
    """``--source SENSOR=SPEC`` options as a mapping; None (said why) when they are wrong."""
    if args.camera != "capture":
        if args.source:
            print("alligatr-fsm run: --source is for --camera capture", file=err)
            return None
        return {}
    if args.vehicle == "mock":
        print("alligatr-fsm run: --camera capture needs a live vehicle (--vehicle mavlink): "
              "real frames come at the wall clock's pace", file=err)
        return None
    sources: dict[str, str] = {}
    for item in args.source:
        pair = split_pair(item, "--source", "SENSOR=SPEC, such as primary=0 or primary=/dev/video0",
                     err)
        if pair is None:
            return None
        sensor, spec = pair
        if sensor in sources:
            print(f"alligatr-fsm run: --source {sensor}=... is given twice: one camera per "
                  "sensor", file=err)
            return None
        sources[sensor] = spec
    if not sources:
        print("alligatr-fsm run: --camera capture needs --source SENSOR=SPEC for at least one "
              "sensor", file=err)
        return None
    return sources


@contextlib.contextmanager
def _signals_interrupt() -> Iterator[None]:
    """While a run flies: SIGTERM and SIGHUP end it as Ctrl-C does, once.

    A companion computer is stopped by its service manager (SIGTERM) or loses the terminal
    it was started from (SIGHUP); either must leave the copter safe, then print the summary,
    as Ctrl-C does. The first of them (Ctrl-C too) interrupts; later ones are ignored, so a
    second signal (``timeout`` sends two, systemd may follow SIGTERM with SIGHUP) never cuts
    the hand-over to the on-crash mode short. A signal already ignored (``nohup``) stays
    ignored. SIGTTIN is ignored too: a run sent to the background must not stop on the
    terminal read (the read fails instead, and the run flies on).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    names = [n for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n)]
    ours = [getattr(signal, n) for n in names
            if signal.getsignal(getattr(signal, n)) is not signal.SIG_IGN]

    def interrupt(signum: int, frame: object) -> None:
        for number in ours:
            signal.signal(number, signal.SIG_IGN)  # the first one only
        raise Interrupted(signal.Signals(signum).name)

    saved = {number: signal.signal(number, interrupt) for number in ours}
    if hasattr(signal, "SIGTTIN"):
        saved[signal.SIGTTIN] = signal.signal(signal.SIGTTIN, signal.SIG_IGN)
    # Every real interrupt now comes as Interrupted: a plugin's own KeyboardInterrupt is its
    # fault (with SIGINT ignored, nothing can interrupt the run but SIGTERM and SIGHUP).
    handling_interrupts(True)
    try:
        yield
    finally:
        handling_interrupts(False)
        for number, handler in saved.items():
            signal.signal(number, handler)
