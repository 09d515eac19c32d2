"""``alligatr-fsm``: the command line. The only module that prints or exits.

Exit codes: 0 success, 1 the input is invalid (or a command failed, such as a mission that did
not complete), 2 usage error, 3 an internal error (a bug in alligatr: please report it with the
``--debug`` output), 130 interrupted (Ctrl-C; ``run`` still prints its summary).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import threading
import traceback
from collections import Counter
from collections.abc import Iterator, Sequence
from typing import TextIO

from alligatr import __version__
from alligatr.errors import (
    Diagnostic,
    Interrupted,
    handling_interrupts,
    interrupt_off,
    interrupt_on,
)

EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # Ctrl-C, as shells report SIGINT
# Diagnostics printed of one code, or for W302 of one code and phase (and then of one code).
SHOWN_PER_KIND, SHOWN_PER_CODE = 5, 20
GRAPH_FORMATS = ("dot", "svg", "png", "pdf", "mermaid")
_SUFFIXES = {".dot": "dot", ".gv": "dot", ".svg": "svg", ".png": "png", ".pdf": "pdf",
             ".mmd": "mermaid", ".mermaid": "mermaid"}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="alligatr-fsm",
        description="Declarative mission state machines for autonomous drones.",
    )
    parser.add_argument("--version", action="version", version=f"alligatr {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    v = sub.add_parser("validate", help="check mission files like a compiler",
                       description="Check mission files: YAML, schema, units, guards, the "
                       "phase graph and plugins. Exit 0 valid, 1 invalid, 2 usage.")
    v.add_argument("files", nargs="+", metavar="FILE", help="mission files (.yaml)")
    v.add_argument("--format", choices=("text", "json"), default="text",
                   help="text for people (default), json for tools")
    v.add_argument("--strict", action="store_true", help="treat warnings as errors")
    v.add_argument("-q", "--quiet", action="store_true",
                   help="print problems only, not the summary of valid files")
    v.add_argument("--debug", action="store_true",
                   help="show tracebacks behind plugin failures")

    sh = sub.add_parser("show", help="list a mission's phases and transitions",
                        description="Validate a mission, then list its phases in order: each "
                        "with its motion, the data it collects and its transitions in the order "
                        "they are checked (safety rules first).")
    sh.add_argument("file", metavar="FILE", help="a mission file (.yaml)")
    sh.add_argument("--debug", action="store_true", help="show tracebacks behind plugin failures")

    gr = sub.add_parser(
        "graph", help="draw a mission's state diagram",
        description="Draw the mission's phases and transitions from the validated mission. The "
        "format follows the output file's suffix (.svg, .png, .pdf, .dot, .mmd); without -o, DOT "
        "goes to standard output. SVG, PNG and PDF need Graphviz's dot.")
    gr.add_argument("file", metavar="MISSION", help="a mission file (.yaml)")
    gr.add_argument("-o", "--output", metavar="OUT", help="the file to write")
    gr.add_argument("--format", choices=GRAPH_FORMATS,
                    help="the output format, if not the output file's suffix")
    gr.add_argument("--phase", metavar="NAME",
                    help="draw one phase's conditionals, in the order they are checked")
    gr.add_argument("--highlight", metavar="NAME", help="mark one phase as current")
    gr.add_argument("--expand", action="store_true",
                    help="draw every safety transition instead of one box per rule")
    gr.add_argument("--debug", action="store_true", help="show tracebacks behind plugin failures")

    p = sub.add_parser("plugins", help="list installed plugins by kind",
                       description="List the plugins installed in this environment, by kind, "
                       "with the distribution each comes from.")
    p.add_argument("--format", choices=("text", "json"), default="text")
    p.add_argument("--debug", action="store_true", help="show tracebacks of broken plugins")

    r = sub.add_parser(
        "run", help="fly a mission (on the mock vehicle in a simulated world)",
        description="Validate a mission, then fly it. With the mock vehicle (the default, so "
        "nothing flies by accident) the drone, the ground vehicles and the cameras are "
        "simulated, reproducibly for a seed. Prints each phase change as it happens and a "
        "summary at the end. Exit 0 when the mission completes within its time limit with all "
        "its data, 1 when it does not (or the mission is invalid), 2 for a usage error, 3 when "
        "the vehicle fails (nothing answers, a refusal), 130 when interrupted with Ctrl-C or "
        "a signal (after the summary). While a live or paced run flies, each line typed is an "
        "operator command: start, hover, resume, abort, manual (or a unique prefix).")
    r.add_argument("file", metavar="MISSION", help="a mission file (.yaml)")
    r.add_argument("--vehicle", default="mock", metavar="NAME",
                   help="the vehicle plugin: mock (default) or mavlink (an ArduCopter autopilot, "
                   "real or simulated, with --connect)")
    r.add_argument("--connect", metavar="URL",
                   help="the autopilot's link for --vehicle mavlink, as pymavlink takes it: "
                   "/dev/ttyTHS1:57600, udpin:0.0.0.0:14550, tcp:127.0.0.1:5760")
    r.add_argument("--vehicle-param", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter of the vehicle plugin, as a mission writes it: "
                   "setpoint_rate=20Hz, link_timeout='2 s', on one option each (alligatr-fsm "
                   "plugins lists them; docs/flying.md explains the mavlink vehicle's)")
    r.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="with --vehicle mavlink: how long to wait for the autopilot's first "
                   "heartbeat (default 10 s)")
    r.add_argument("--wait-start", action="store_true",
                   help="connect and check the vehicle, then wait for the operator's start "
                   "(typed at this terminal, or MAV_CMD_MISSION_START from a ground station) "
                   "before arming")
    r.add_argument("--preflight", choices=("refuse", "warn"), default="refuse",
                   help="with --vehicle mavlink: refuse to arm (default) or only warn when the "
                   "autopilot's failsafe and fence parameters contradict the mission")
    r.add_argument("--seed", type=int, default=0, help="the simulation's seed (default 0)")
    r.add_argument("--camera", choices=("detections", "render", "sim", "capture"),
                   default="detections",
                   help="detections: project the vehicles into pixels (fast, default); render: "
                   "draw every frame and run the mission's detectors on it; sim: detections "
                   "seen from the pose a live vehicle reports (the same as detections); "
                   "capture: real cameras (--source) on a live vehicle")
    r.add_argument("--source", action="append", default=[], metavar="SENSOR=SPEC",
                   help="with --camera capture, a sensor's camera: a device index (0), "
                   "/dev/video0, a video file, or a GStreamer pipeline (with '!'); once per "
                   "sensor")
    r.add_argument("--speed", default="max", metavar="X",
                   help="simulated seconds per second: 1 (real time), 10, ... or max (default)")
    r.add_argument("--detection-failure", type=float, default=0.0, metavar="P",
                   help="probability a camera misses a vehicle in view, per frame (default 0)")
    r.add_argument("--false-positive", type=float, default=0.0, metavar="Q",
                   help="probability of a false detection, per frame (default 0)")
    r.add_argument("--quiet", action="store_true", help="print the summary only")
    r.add_argument("--debug", action="store_true", help="show tracebacks behind plugin failures")

    a = sub.add_parser(
        "autopilot", help="run the simulated ArduCopter, to fly missions against over MAVLink",
        description="Run the simulated ArduCopter autopilot (alligatr.sim.autopilot) on a "
        "socket until Ctrl-C: MAVLink 2, ArduCopter's mode numbers, arming, take-off, GUIDED "
        "position targets, RTL and LAND. Fly a mission against it with: alligatr-fsm run "
        "MISSION --vehicle mavlink --connect tcp:127.0.0.1:5760")
    a.add_argument("--listen", default="tcpin:127.0.0.1:5760", metavar="URL",
                   help="where to listen, as pymavlink takes it (default tcpin:127.0.0.1:5760)")
    a.add_argument("--speed", default="1", metavar="X",
                   help="simulated seconds per second: 1 (real time, default), 10, ... or max")
    a.add_argument("--ekf-ready", type=float, default=5.0, metavar="S",
                   help="seconds after boot before its position estimate is ready (default 5; "
                   "ArduPilot's SITL takes about 41)")
    a.add_argument("--imu-settle", type=float, default=4.0, metavar="S",
                   help="seconds after boot before its two IMUs agree and arming may pass "
                   "(default 4; SITL about 20)")
    a.add_argument("--start-up", type=float, default=0.0, metavar="S",
                   help="seconds after boot before its start-up ends (default 0: already "
                   "running; SITL about 2): until then its heartbeat says BOOT, it refuses to "
                   "arm, and forgets the streams asked for")
    a.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set one of its parameters before it boots (repeatable), e.g. "
                   "FS_GCS_ENABLE=0 or DISARM_DELAY=5; docs/arducopter.md lists them")
    a.add_argument("--gcs", metavar="URL",
                   help="a second link for a ground station, routed to and from the companion "
                   "as ArduPilot does: udpout:127.0.0.1:14550 reaches QGroundControl or "
                   "MAVProxy on their default port")

    s = sub.add_parser("signals", help="list the signals and functions guards may use",
                       description="Print the signal catalogue: every name a guard may read.")
    s.add_argument("--format", choices=("text", "json", "markdown"), default="text")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (the console script exits with it)."""
    args = _parser().parse_args(argv)
    debug = bool(getattr(args, "debug", False))
    saved = interrupt_on() if args.command != "run" else None  # run has its own (all signals)
    try:
        if args.command == "validate":
            return _validate(args, sys.stdout)
        if args.command == "show":
            return _show(args, sys.stdout)
        if args.command == "graph":
            return _graph(args, sys.stdout)
        if args.command == "plugins":
            return _plugins(args, sys.stdout)
        if args.command == "signals":
            return _signals(args, sys.stdout)
        if args.command == "autopilot":
            return _autopilot(args, sys.stdout, sys.stderr)
        if args.command == "run":
            return _run(args, sys.stdout, sys.stderr)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_OK
    except Exception as exc:  # a bug in alligatr, never the user's mistake
        if debug:
            traceback.print_exc()
        else:
            print(f"alligatr-fsm: internal error: {type(exc).__name__}: {exc}\n"
                  "  this is a bug in alligatr; run again with --debug and report the output",
                  file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        if saved is not None:
            interrupt_off(saved)
    return EXIT_USAGE


def _probability(value: float, flag: str, err: TextIO) -> bool:
    import math

    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        print(f"alligatr-fsm run: {flag} {value!r}: expected a probability from 0 to 1",
              file=err)
        return False
    return True


_MIN_SPEED, _MAX_SPEED = 0.001, 1e6  # simulated seconds per real second
_MAX_TIMEOUT_S = 86400.0


def _speed(text: str, err: TextIO, command: str) -> float | bool | None:
    """``--speed``: a positive number, None for ``max``, False (reported) when invalid."""
    if text == "max":
        return None
    try:
        speed = float(text)
    except ValueError:
        speed = -1.0
    if not _MIN_SPEED <= speed <= _MAX_SPEED:
        print(f"alligatr-fsm {command}: --speed {text!r}: expected a number from {_MIN_SPEED:g} "
              f"to {_MAX_SPEED:.0f}, or max", file=err)
        return False
    return speed


def _autopilot(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    import math
    import time

    speed = _speed(args.speed, err, "autopilot")
    if speed is False:
        return EXIT_USAGE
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
        pair = _pair(item, "--param", "NAME=VALUE, such as FS_GCS_ENABLE=0", err, "autopilot")
        if pair is None:
            return EXIT_USAGE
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


def _pair(item: str, option: str, expected: str, err: TextIO,
          command: str = "run") -> tuple[str, str] | None:
    """``NAME=VALUE`` of a repeated option, stripped; None (said why) when it is not one."""
    name, sep, value = item.partition("=")
    if not sep or not name.strip() or not value.strip():
        print(f"alligatr-fsm {command}: {option} {item!r}: expected {expected}", file=err)
        return None
    return name.strip(), value.strip()


def _scalar(text: str) -> object:
    """A command-line value as a mission's YAML would read it (true, 5, 2 s, [1 m, 2 m])."""
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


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
        pair = _pair(item, "--source", "SENSOR=SPEC, such as primary=0 or primary=/dev/video0",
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


class _Output:
    """A run's stdout: a closed pipe or a full disk drops the output, never the flight.

    The first failure is said once on stderr; the rest of the output is counted and dropped
    (the file descriptor is pointed at the null device, so nothing fails at exit either), and
    the run's exit status stays its own.
    """

    def __init__(self, stream: TextIO, err: TextIO) -> None:
        self._stream, self._err = stream, err
        self.failed = ""
        self.dropped = 0  # lines

    def isatty(self) -> bool:
        try:
            return self._stream.isatty()
        except (OSError, ValueError):
            return False

    def write(self, text: str) -> int:
        if not self.failed:
            try:
                return self._stream.write(text)
            except (OSError, ValueError) as exc:
                self._fail(exc)
        self.dropped += text.count("\n")
        return len(text)

    def flush(self) -> None:
        if not self.failed:
            try:
                self._stream.flush()
            except (OSError, ValueError) as exc:
                self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        import os

        self.failed = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        with contextlib.suppress(OSError, ValueError):
            print(f"alligatr-fsm run: stdout failed ({self.failed}): the run goes on, its "
                  "output dropped", file=self._err, flush=True)
        try:  # what is still buffered goes nowhere, instead of failing again at exit
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, self._stream.fileno())
            os.close(null)
        except (OSError, ValueError, AttributeError):
            pass

    def close(self) -> None:
        """Flush; say how much was dropped, if anything was."""
        self.flush()
        if self.failed:
            with contextlib.suppress(OSError, ValueError):
                print(f"alligatr-fsm run: {self.dropped} lines of output dropped after stdout "
                      "failed", file=self._err, flush=True)


def _run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    guarded = _Output(out, err)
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

    parsed = _speed(args.speed, err, "run")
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
        pair = _pair(item, "--vehicle-param", "NAME=VALUE, such as setpoint_rate=20Hz", err)
        if pair is None:
            return EXIT_USAGE
        vehicle_params[pair[0]] = _scalar(pair[1])
    if args.vehicle != "mock" and args.camera == "render":
        print("alligatr-fsm run: --camera render flies on the mock vehicle only; with a live "
              "vehicle use --camera sim", file=err)
        return EXIT_USAGE
    sources = _sources(args, err)
    if sources is None:
        return EXIT_USAGE
    registry = Registry()
    r = validate_path(args.file, registry)
    _print_diagnostics(r.file, r.diagnostics, err, debug=args.debug)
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


def _validate(args: argparse.Namespace, out: TextIO) -> int:
    from alligatr.registry import Registry
    from alligatr.validation import validate_path

    registry = Registry()
    results = [validate_path(f, registry) for f in args.files]
    invalid = False
    reports = []
    for r in results:
        errors = len(r.errors) + (len(r.warnings) if args.strict else 0)
        invalid = invalid or errors > 0
        reports.append((r, errors == 0))
    if args.format == "json":
        payload = {
            "valid": not invalid,
            "strict": args.strict,
            "files": [_summary_json(r, ok) for r, ok in reports],
            "diagnostics": [
                _strictify(d.as_json(), args.strict)
                for r, _ in reports for d in r.diagnostics
            ],
        }
        json.dump(payload, out, indent=2)
        out.write("\n")
        return EXIT_INVALID if invalid else EXIT_OK
    for r, ok in reports:
        _print_diagnostics(r.file, r.diagnostics, out, debug=args.debug, strict=args.strict)
        if ok and not args.quiet:
            print(_summary_line(r), file=out)
        elif not ok:
            e, w = len(r.errors), len(r.warnings)
            if args.strict:  # the warnings were printed as errors; count them so
                e, w = e + w, 0
            parts = [f"{e} error{'s' * (e != 1)}"] + ([f"{w} warning{'s' * (w != 1)}"] if w
                                                     else [])
            print(f"{r.file}: invalid: {', '.join(parts)}", file=out)
    return EXIT_INVALID if invalid else EXIT_OK


def _print_diagnostics(file: str, diagnostics: Sequence[Diagnostic], out: TextIO, *,
                       debug: bool, strict: bool = False) -> None:
    """Print one file's diagnostics as a compiler does: a few of each code, the rest counted.

    A generated mission can hold thousands of one mistake. So :data:`SHOWN_PER_KIND` of each
    code are printed, or of each code and phase for the diagnostics counted per phase (W302,
    and then :data:`SHOWN_PER_CODE` in all); one line at the end counts the rest of each code.
    The file's summary, the exit code and ``--format json`` still count every one. With
    ``strict``, warnings are printed as the errors they count as.
    """
    per_kind: Counter[tuple[str, str | None]] = Counter()
    per_code: Counter[str] = Counter()
    hidden: dict[str, Counter[str | None]] = {}
    severity: dict[str, str] = {}
    for d in diagnostics:
        per_kind[d.code, d.phase] += 1
        if per_kind[d.code, d.phase] > SHOWN_PER_KIND or per_code[d.code] == SHOWN_PER_CODE:
            hidden.setdefault(d.code, Counter())[d.phase] += 1
            severity.setdefault(d.code, "error" if strict else d.severity)
            continue
        per_code[d.code] += 1
        text = d.format(debug=debug)
        if strict and d.severity == "warning":
            text = text.replace(f"warning[{d.code}]", f"error[{d.code}]", 1)
        print(text, file=out)
    for code, phases in hidden.items():
        named = [p for p in phases if p is not None]
        where = (f", in phase {named[0]!r}" if len(phases) == 1 and named
                 else f", in {len(named)} phases" if named else "")
        print(f"{file}: {sum(phases.values())} more {severity[code]}[{code}] not shown{where} "
              "(validate --format json lists every one)", file=out)


def _shown(text: str) -> str:
    """``text`` with its control and format characters (but newlines) written as escapes.

    A mission's description or names reach a terminal as they are: an ESC sequence there would
    clear the screen or retitle the window, a U+202E reorder what follows.
    """
    import unicodedata

    return "".join(c if c == "\n" or unicodedata.category(c) not in ("Cc", "Cf")
                   else c.encode("unicode_escape").decode("ascii") for c in text)


class _Shown:
    """A text stream that writes through :func:`_shown`."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        self._stream.write(_shown(text))
        return len(text)

    def flush(self) -> None:
        self._stream.flush()


def _show(args: argparse.Namespace, out: TextIO) -> int:
    from alligatr.registry import Registry
    from alligatr.units import LENGTH, TIME, format_quantity
    from alligatr.validation import validate_path

    out = _Shown(out)  # type: ignore[assignment]

    registry = Registry()
    r = validate_path(args.file, registry)
    _print_diagnostics(r.file, r.diagnostics, out, debug=args.debug)
    m = r.mission
    if m is None:
        e = len(r.errors)
        print(f"{r.file}: invalid: {e} error{'s' * (e != 1)}", file=out)
        return EXIT_INVALID
    f = m.field
    print(f"mission {m.name}: {m.description}".rstrip(": "), file=out)
    print(f"  field {format_quantity(f.width_m, LENGTH)} x {format_quantity(f.length_m, LENGTH)},"
          f" band {format_quantity(f.altitude_min_m, LENGTH)} to "
          f"{format_quantity(f.altitude_max_m, LENGTH)}, pad at "
          f"({format_quantity(f.home_m[0], LENGTH)}, {format_quantity(f.home_m[1], LENGTH)})",
          file=out)
    print(f"  targets in order: {', '.join(m.targets)}; time limit "
          f"{format_quantity(m.mission_time_s, TIME)} -> {m.timeout_phase}", file=out)
    for name, phase in m.phases.items():
        marks = [w for w, on in (("initial", name == m.initial), ("final", phase.final)) if on]
        motion = phase.motion.label
        params = _show_params(phase.motion, registry)
        collect = (f"; collects {phase.collect.kind} data on {phase.collect.target} with "
                   f"{phase.collect.sensor}" if phase.collect else "")
        print(f"\n{name}{' (' + ', '.join(marks) + ')' if marks else ''}: {motion}"
              f"{' with ' + params if params else ''}{collect}", file=out)
        for i, t in enumerate(m.transitions_from(name), 1):
            kind = f"[{t.name}] " if t.safety else ""
            focus = f"  (focus: {t.focus})" if t.focus else ""
            print(f"  {i}. {kind}-> {t.dest} when {t.when}{focus}", file=out)
    return EXIT_OK


def _graph(args: argparse.Namespace, out: TextIO) -> int:
    from pathlib import Path

    fmt = args.format
    if fmt is None:
        if args.output is None:
            fmt = "dot"
        else:
            fmt = _SUFFIXES.get(Path(args.output).suffix.lower())
            if fmt is None:
                print(f"alligatr-fsm graph: cannot tell the format of {args.output!r} from its "
                      "suffix\n  hint: name it .svg, .png, .pdf, .dot or .mmd, or pass --format",
                      file=sys.stderr)
                return EXIT_USAGE

    from alligatr import graph
    from alligatr.registry import Registry
    from alligatr.validation import validate_path

    result = validate_path(args.file, Registry())
    if result.mission is None:
        _print_diagnostics(result.file, result.diagnostics, sys.stderr, debug=args.debug)
        e = len(result.errors)
        print(f"{result.file}: invalid: {e} error{'s' * (e != 1)}", file=sys.stderr)
        return EXIT_INVALID
    mission = result.mission
    for option in ("phase", "highlight"):
        name = getattr(args, option)
        if name is not None and name not in mission.phases:
            import difflib

            close = difflib.get_close_matches(name, list(mission.phases), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            print(f"alligatr-fsm graph: --{option} {name!r} is not a phase of {result.file}\n"
                  f"  hint: {hint}phases: {', '.join(mission.phases)}", file=sys.stderr)
            return EXIT_USAGE
    if args.phase is not None:
        diagram = graph.phase_diagram(mission, args.phase, highlight=args.highlight)
    else:
        diagram = graph.mission_diagram(mission, expand=args.expand, highlight=args.highlight)
    if fmt == "mermaid":
        data = graph.to_mermaid(diagram).encode()
    else:
        dot = graph.to_dot(diagram)
        if fmt == "dot":
            data = dot.encode()
        else:
            try:
                data = graph.render(dot, fmt)
            except graph.GraphvizMissing as exc:
                print(f"alligatr-fsm graph: {exc}; {exc.HINT}", file=sys.stderr)
                return EXIT_INVALID
    if args.output is None:
        if fmt in ("png", "pdf"):
            sys.stdout.flush()
            sys.stdout.buffer.write(data)
        else:
            out.write(data.decode())
        return EXIT_OK
    from alligatr.files import OutputError, write_file

    try:
        write_file(args.output, data, inputs=[args.file])
    except OutputError as exc:
        print(f"alligatr-fsm graph: {exc}", file=sys.stderr)
        return EXIT_INVALID
    return EXIT_OK


def _show_params(ref: object, registry: object) -> str:
    """A plugin's parameters, quantities in SI units with their unit."""
    from alligatr.mission.model import PluginRef
    from alligatr.registry import Registry
    from alligatr.units import DIMENSIONS_BY_NAME, format_quantity

    assert isinstance(ref, PluginRef)
    assert isinstance(registry, Registry)
    props = registry.load(registry.find(ref.kind, ref.name, ref.distribution)).params_schema.get(
        "properties", {})
    parts = []
    for key, value in ref.params.items():
        if value is None:
            continue
        dim = props.get(key, {}).get("x-quantity")
        if dim and isinstance(value, float):
            parts.append(f"{key} {format_quantity(value, DIMENSIONS_BY_NAME[dim])}")
        else:
            parts.append(f"{key} {value}")
    return ", ".join(parts)


def _strictify(d: dict[str, object], strict: bool) -> dict[str, object]:
    if strict and d.get("severity") == "warning":
        return {**d, "severity": "error"}
    return d


def _summary_line(r: object) -> str:
    from alligatr.mission.loader import LoadResult

    assert isinstance(r, LoadResult)
    assert r.mission is not None
    m = r.mission
    own = sum(len(p.transitions) for p in m.phases.values())
    safety = m.transition_count - own
    kinds = sorted({p.name for p in m.plugins})
    warn = len(r.warnings)
    tail = f", {warn} warning{'s' * (warn != 1)}" if warn else ""
    return (f"{r.file}: ok: mission {m.name!r}: {len(m.phases)} phases, {own} transitions "
            f"(+{safety} from {len(m.safety)} safety rule{'s' * (len(m.safety) != 1)}), "
            f"{len(kinds)} plugin{'s' * (len(kinds) != 1)} "
            f"({', '.join(kinds)}){tail}")


def _summary_json(r: object, ok: bool) -> dict[str, object]:
    from alligatr.mission.loader import LoadResult

    assert isinstance(r, LoadResult)
    out: dict[str, object] = {"file": r.file, "valid": ok, "errors": len(r.errors),
                              "warnings": len(r.warnings)}
    if r.mission is not None:
        m = r.mission
        out.update({
            "mission": m.name,
            "phases": list(m.phases),
            "transitions": sum(len(p.transitions) for p in m.phases.values()),
            "safety_transitions": m.transition_count - sum(len(p.transitions)
                                                           for p in m.phases.values()),
            "plugins": [{"kind": p.kind, "name": p.name} for p in m.plugins],
        })
    return out


def _plugins(args: argparse.Namespace, out: TextIO) -> int:
    from alligatr.errors import PluginError
    from alligatr.registry import KINDS, Registry

    registry = Registry()
    listing: dict[str, list[dict[str, object]]] = {}
    broken = False
    for kind in KINDS:
        rows = []
        for name, infos in registry.available(kind).items():
            for info in infos:
                row: dict[str, object] = {"name": name, "distribution": info.distribution,
                                          "version": info.version, "value": info.value,
                                          "ambiguous": len(infos) > 1}
                try:
                    row["description"] = registry.load(info).description
                except PluginError as exc:
                    broken = True
                    row["error"] = str(exc)
                    if args.debug and exc.details:
                        row["details"] = exc.details
                rows.append(row)
        listing[kind] = rows
    if args.format == "json":
        json.dump(listing, out, indent=2)
        out.write("\n")
        return EXIT_OK
    for kind, rows in listing.items():
        print(f"{kind}:", file=out)
        if not rows:
            print("  (none installed)", file=out)
            continue
        width = max(len(str(r["name"])) for r in rows)
        for r in rows:
            source = f"{r['distribution']} {r['version']}"
            text = r.get("description") or f"BROKEN: {r.get('error')}"
            flag = "  [ambiguous: pin distribution:name]" if r["ambiguous"] else ""
            print(f"  {str(r['name']).ljust(width)}  {text}  ({source}){flag}", file=out)
            if r.get("details"):
                for line in str(r["details"]).rstrip().splitlines():
                    print(f"    | {line}", file=out)
    if broken and not args.debug:
        print("some plugins are broken; --debug shows why", file=out)
    return EXIT_OK


def _signals(args: argparse.Namespace, out: TextIO) -> int:
    from alligatr.mission import reference

    if args.format == "markdown":
        out.write(reference.guards_markdown())
        return EXIT_OK
    if args.format == "json":
        json.dump(reference.catalogue_json(), out, indent=2)
        out.write("\n")
        return EXIT_OK
    out.write(reference.catalogue_text())
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
