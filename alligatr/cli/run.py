"""``alligatr-fsm run``: validate a mission, then fly it, printing its changes and a summary."""

from __future__ import annotations

import argparse
import contextlib
import shutil
import signal
import sys
import threading
from collections.abc import Iterator, Mapping
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, TextIO

from alligatr.cli.options import parse_speed, scalar, split_pair
from alligatr.cli.output import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    EXIT_USAGE,
    Output,
    print_diagnostics,
    usage,
)
from alligatr.errors import Interrupted, handling_interrupts

if TYPE_CHECKING:
    from alligatr.flightdata.recorder import Recorder
    from alligatr.registry import Registry

_MAX_TIMEOUT_S = 86400.0


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """The ``run`` command, its stdout guarded (see :class:`Output`); the exit code."""
    guarded = Output(out, err)
    try:
        return _run_guarded(args, guarded, err)  # type: ignore[arg-type]
    finally:
        guarded.close()


def _run_guarded(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Check the options, validate the mission, fly it and sum it up; the exit code."""
    from alligatr.flightdata.recorder import Recorder, default_path
    from alligatr.registry import Registry
    from alligatr.report import RunPrinter
    from alligatr.run import RunOptions
    from alligatr.run.loop import RunParts
    from alligatr.validation import validate_path

    registry = Registry()
    checked = _check_options(args, registry)
    if isinstance(checked, str):
        return usage("run", checked, err)
    speed, vehicle_params, sources = checked
    frames_hz = _check_recording(args)
    if isinstance(frames_hz, str):
        return usage("run", frames_hz, err)
    address = _check_dashboard(args)
    if isinstance(address, str):
        return usage("run", address, err)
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
    problem = _match_sources(sources, r.mission.sensors)
    if problem:
        return usage("run", problem, err)
    parts = None
    resumed = None
    if args.resume:
        taken = _resumption(args, printer, err)
        if isinstance(taken, int):
            return taken
        resumption, recorded = taken
        # the flight's own simulation: its seed, its cameras' errors, its camera mode (real
        # cameras need their --source again)
        camera = recorded.get("camera", options.camera)
        options = replace(options, seed=int(recorded.get("seed", options.seed)),
                          detection_failure=float(recorded.get("detection_failure", 0.0)),
                          false_positive=float(recorded.get("false_positive", 0.0)),
                          camera=camera if camera in ("detections", "render") and
                          options.camera != "capture" else options.camera)
        parts = RunParts(resume=resumption)
        resumed = {"path": str(args.resume), "time_s": resumption.last_us / 1e6,
                   "last_sequence": resumption.recording.file.records[-1].sequence}
    recorder = None if args.no_record else Recorder(
        args.record or default_path(r.mission.name), frames_hz=frames_hz, resumed=resumed,
        pick_free=not args.record)
    # the recorder first: a flight file it cannot create stops the run before a line is printed
    observers: list[Any] = [printer] if recorder is None else [recorder, printer]
    server = None
    if address is not None:
        from alligatr.dashboard import live as live_dashboard
        from alligatr.dashboard.server import DashboardError

        try:
            feed, server = live_dashboard(r.mission, *address)
        except DashboardError as exc:
            print(f"alligatr-fsm run: --dashboard {args.dashboard}: {exc}\n  hint: choose "
                  "another port, or stop what listens there; nothing flown", file=err)
            return EXIT_USAGE
        observers.insert(-1, feed)
    try:
        return _fly(args, r, options, registry, observers, parts, recorder, printer, speed,
                    frames_hz, server, out, err)
    finally:
        if server is not None:
            server.stop()


def _fly(args: argparse.Namespace, r: Any, options: Any, registry: Registry,
         observers: list[Any], parts: Any, recorder: Recorder | None, printer: Any,
         speed: float | None, frames_hz: float | None, server: Any, out: TextIO,
         err: TextIO) -> int:
    """Build the run, fly it, sum it up and save its data; the exit code."""
    from alligatr.api import SimulatedVehicle
    from alligatr.errors import CaptureError, OutputError, PluginError, VehicleError
    from alligatr.operator import read_terminal
    from alligatr.run import Run

    try:
        run = Run(r.mission, options, registry, observers=observers, parts=parts)
    except PluginError as exc:
        if exc.kind == "vehicles" and args.vehicle_param:  # the command line's, not the file's
            print(f"alligatr-fsm run: --vehicle-param: {exc}", file=err)
            return EXIT_USAGE
        print(f"{r.file}: {exc}", file=err)
        return EXIT_INVALID
    if server is not None:
        server.inbox = run.inbox  # the page's commands: the terminal's way in
        print(f"dashboard: {server.url}", file=out, flush=True)
        if server.token is not None:
            print(f"dashboard token (the controls ask for it): {server.token}", file=out,
                  flush=True)
    live = not isinstance(run.vehicle, SimulatedVehicle)
    if recorder is not None and live:
        problem = _free_space(recorder.path, r.mission.mission_time_s, frames_hz,
                              len(r.mission.sensors))
        if problem:
            print(f"alligatr-fsm run: {problem}", file=err)
            return EXIT_INTERNAL
    if (live or speed is not None or args.wait_start) and sys.stdin:
        # A run a person can follow takes their commands, a line each, from this terminal.
        read_terminal(sys.stdin, run.inbox, printer.say)
        if args.wait_start:
            printer.prompt = "waiting for the operator: type start (or abort)"
    try:
        with _signals_interrupt():
            result = run.run()
    except OutputError as exc:  # the flight file, before anything flies
        print(f"alligatr-fsm run: --record: {exc}", file=err)
        return EXIT_USAGE
    except VehicleError as exc:
        print(f"alligatr-fsm run: {args.vehicle}: {exc}", file=err)
        return EXIT_INTERNAL
    except CaptureError as exc:
        print(f"alligatr-fsm run: camera: {exc}", file=err)
        return EXIT_INTERNAL
    finally:
        if recorder is not None and recorder.opened:
            recorder.close()
    printer.summary(result, run)
    saved = True if recorder is None else _saved(recorder, out, err)
    if result.interrupted:
        return EXIT_INTERRUPTED
    return EXIT_OK if result.success and saved else EXIT_INVALID


def _resumption(args: argparse.Namespace, printer: Any, err: TextIO
                ) -> tuple[Any, Mapping[str, Any]] | int:
    """``--resume FLIGHT`` read and checked: the resumption and the flight's options.

    Or the exit code, once it has said why not.
    """
    from alligatr.errors import AlligatrError
    from alligatr.flightdata.reader import read_flight
    from alligatr.flightdata.replay import Recording
    from alligatr.flightdata.resume import Resumption, mission_changed

    try:
        flight = read_flight(args.resume)
        recording = Recording.of(flight)
        for line in flight.warnings:
            print(f"alligatr-fsm run: --resume: {line}", file=err)
        changed = mission_changed(recording, args.file)
        if changed and not args.force:
            print(f"alligatr-fsm run: --resume {args.resume}: {changed}: nothing flown\n"
                  "  hint: resume with the mission the flight flew (alligatr-fsm replay "
                  f"{args.resume} --mission {args.file} shows what the change would do), or "
                  "--force to resume under the changed one", file=err)
            return EXIT_USAGE
        resumption = Resumption(recording, quiet=[printer], tell=printer.say)
    except AlligatrError as exc:
        print(f"alligatr-fsm run: --resume: {exc}", file=err)
        return EXIT_USAGE
    return resumption, recording.start.get("options", {})


def _check_dashboard(args: argparse.Namespace) -> tuple[str, int] | str | None:
    """``--dashboard [HOST:]PORT`` checked: the address, None without one, or what is wrong."""
    if args.dashboard is None:
        return None
    from alligatr.dashboard.server import DashboardError, parse_address

    try:
        return parse_address(args.dashboard)
    except DashboardError as exc:
        return f"--dashboard {exc}"


def _check_recording(args: argparse.Namespace) -> float | str | None:
    """``--record``, ``--no-record`` and ``--record-frames`` checked: the frame rate, or why not."""
    if args.no_record and (args.record or args.record_frames):
        return "--no-record records nothing: leave out --record and --record-frames"
    if args.record_frames is None:
        return None
    from alligatr.errors import UnitError
    from alligatr.units import FREQUENCY, parse_quantity

    try:
        rate = parse_quantity(args.record_frames, FREQUENCY).value
    except UnitError as exc:
        return f"--record-frames {args.record_frames!r}: {exc} ({exc.hint})"
    if not 0.0 < rate <= 1000.0:
        return f"--record-frames {args.record_frames!r}: expected a rate above 0, such as 2Hz"
    if args.camera in ("detections", "sim"):
        return (f"--record-frames: --camera {args.camera} has no pixels to record; record "
                "frames with --camera render")
    if args.camera == "capture":
        return ("--record-frames: real cameras' frames are not recorded in the flight file; "
                "record their video beside it (a GStreamer tee) and run the detectors on it "
                "after the flight: alligatr-fsm replay FLIGHT --frames VIDEO --video-start S")
    return rate


def _free_space(path: Path, mission_time_s: float, frames_hz: float | None,
                cameras: int = 1) -> str:
    """Why a live flight cannot be recorded at ``path`` (too little disk), or ""."""
    from alligatr.flightdata.recorder import free_bytes_needed

    need = free_bytes_needed(mission_time_s, frames_hz, cameras)
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if free >= need:
        return ""
    return (f"--record {path}: {free / 1e6:.0f} MB free on its disk, and the flight may write "
            f"{need / 1e6:.0f} MB: nothing flown; free some space, record elsewhere (--record "
            "PATH), or fly unrecorded (--no-record)")


def _saved(recorder: Recorder, out: TextIO, err: TextIO) -> bool:
    """Tell where the flight and its data package are; whether everything was saved."""
    from alligatr.errors import AlligatrError
    from alligatr.flightdata.package import write_package

    stats = recorder.close()
    print(f"flight file: {recorder.path} ({stats.written} records"
          + (f", {stats.dropped} dropped" if stats.dropped else "") + ")", file=out)
    if recorder.error:
        print(f"alligatr-fsm run: the flight file is incomplete: {recorder.error}", file=err)
        return False
    try:
        folder = write_package(recorder.path)
    except AlligatrError as exc:
        print(f"alligatr-fsm run: data package: {exc}", file=err)
        return False
    print(f"data package: {folder}", file=out)
    return True


class _Checked(NamedTuple):
    """The options of a run that need no mission, checked."""

    speed: float | None  # simulated seconds per second; None: as fast as possible
    vehicle_params: dict[str, object]
    sources: dict[str, str]  # sensor -> camera spec, for --camera capture


def _check_options(args: argparse.Namespace, registry: Registry) -> _Checked | str:
    """The options that need no mission, checked one after another; or the first problem.

    The vehicle's options are checked against the ``--vehicle`` plugin's class. A plugin that
    is installed but will not load is not checked: the run reports its failure, as for any
    plugin the mission names.
    """
    speed = parse_speed(args.speed)
    if isinstance(speed, str):
        return speed
    problem = (_check_probability(args.detection_failure, "--detection-failure")
               or _check_probability(args.false_positive, "--false-positive"))
    if problem:
        return problem
    vehicle = _find_vehicle(args.vehicle, registry)
    if isinstance(vehicle, str):
        return vehicle
    params = _collect_vehicle_params(args, vehicle)
    if isinstance(params, str):
        return params
    simulated = None if vehicle is None else _is_simulated(vehicle)
    problem = _check_camera(args.camera, simulated)
    if problem:
        return problem
    sources = _parse_sources(args, simulated)
    if isinstance(sources, str):
        return sources
    return _Checked(speed, params, sources)


def _check_probability(value: float, flag: str) -> str | None:
    """None when ``value`` is a probability; else what is wrong with ``flag``."""
    import math

    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        return f"{flag} {value!r}: expected a probability from 0 to 1"
    return None


def _find_vehicle(name: str, registry: Registry) -> type[Any] | str | None:
    """The ``--vehicle`` plugin's class, found among the installed vehicle plugins.

    Returns:
        The class; None when the plugin is installed but will not load (or two distributions
        offer the name); a message (the installed names, the closest first) when no vehicle
        plugin has the name.
    """
    from alligatr.errors import PluginError
    from alligatr.mission.suggest import Suggestions

    installed = list(registry.available("vehicles"))
    if name not in installed:
        close = Suggestions().closest(name, installed)
        hint = f"did you mean {close!r}? " if close else ""
        return (f"--vehicle {name!r}: no vehicle plugin of that name is installed\n"
                f"  hint: {hint}installed: {', '.join(installed) or 'none'}")
    try:
        return registry.load(registry.find("vehicles", name))
    except PluginError:
        return None


def _is_simulated(vehicle: type[Any]) -> bool:
    """Whether the run steps the vehicle's physics (:class:`alligatr.api.SimulatedVehicle`)."""
    from alligatr.api import SimulatedVehicle

    return issubclass(vehicle, SimulatedVehicle)


def _collect_vehicle_params(args: argparse.Namespace,
                            vehicle: type[Any] | None) -> dict[str, object] | str:
    """The vehicle's parameters from the options: its link's, then ``--vehicle-param``'s.

    Returns the parameters (as a mission writes them), or the first problem (a message).
    """
    params: dict[str, object] = {}
    if vehicle is not None:  # (one that will not load fails the run, whatever its options)
        link = _collect_link_params(args, vehicle.params_schema)
        if isinstance(link, str):
            return link
        params.update(link)
    if getattr(args, "errors", None) is not None:
        if vehicle is not None and "errors" not in vehicle.params_schema.get("properties", {}):
            return (f"--errors: the {args.vehicle} vehicle has no error model: it is for a "
                    "simulated vehicle such as mock")
        params["errors"] = args.errors
    for item in args.vehicle_param:
        pair = split_pair(item, "--vehicle-param", "NAME=VALUE, such as setpoint_rate=20Hz")
        if isinstance(pair, str):
            return pair
        params[pair[0]] = scalar(pair[1])
    return params


def _collect_link_params(args: argparse.Namespace,
                         schema: Mapping[str, Any]) -> dict[str, object] | str:
    """``--connect``, ``--timeout`` and ``--preflight`` as the vehicle's parameters.

    Each is for a vehicle plugin whose ``params_schema`` has the parameter it sets
    (``connect``, ``heartbeat_timeout``, ``preflight``), as the mavlink vehicle's has.
    ``--preflight`` (with its default) goes to every plugin that has the parameter and is
    ignored by the others.

    Returns the parameters, or the first problem (a message).
    """
    connect = _take_connect(args.connect, args.vehicle, schema)
    if isinstance(connect, str):
        return connect
    timeout = _take_timeout(args.timeout, schema)
    if isinstance(timeout, str):
        return timeout
    params = {**connect, **timeout}
    if "preflight" in schema.get("properties", {}):
        params["preflight"] = args.preflight
    return params


def _take_connect(url: str | None, vehicle: str,
                  schema: Mapping[str, Any]) -> dict[str, object] | str:
    """``--connect`` as the ``connect`` parameter, if the vehicle has one; or the problem.

    A problem: ``--connect`` for a vehicle without the parameter, or none for one that
    requires it.
    """
    if "connect" not in schema.get("properties", {}):
        return "--connect is for --vehicle mavlink" if url else {}
    if url:
        return {"connect": url}
    if "connect" in schema.get("required", ()):
        return (f"--vehicle {vehicle} needs --connect URL (the autopilot's link, such as "
                "tcp:127.0.0.1:5760)")
    return {}


def _take_timeout(timeout_s: float | None, schema: Mapping[str, Any]) -> dict[str, object] | str:
    """``--timeout`` as the ``heartbeat_timeout`` parameter, if the vehicle has one.

    A problem: a timeout for a vehicle without the parameter, or one out of range.
    """
    if timeout_s is None:
        return {}
    if "heartbeat_timeout" not in schema.get("properties", {}):
        return "--timeout is for --vehicle mavlink (the wait for the autopilot's heartbeat)"
    if not 0.0 < timeout_s <= _MAX_TIMEOUT_S:
        return (f"--timeout {timeout_s!r}: expected a number of seconds above 0 and at most "
                f"{_MAX_TIMEOUT_S:g} (a day)")
    return {"heartbeat_timeout": f"{timeout_s} s"}


def _check_camera(camera: str, simulated: bool | None) -> str | None:
    """None when ``--camera`` suits the vehicle; else why not (render needs a simulated one)."""
    if camera == "render" and simulated is False:
        return ("--camera render flies on the mock vehicle only; with a live vehicle use "
                "--camera sim")
    return None


def _parse_sources(args: argparse.Namespace, simulated: bool | None) -> dict[str, str] | str:
    """``--source SENSOR=SPEC`` options as a mapping; or what is wrong with them (a message)."""
    if args.camera != "capture":
        if args.source:
            return "--source is for --camera capture"
        return {}
    if simulated:
        return ("--camera capture needs a live vehicle (--vehicle mavlink): real frames come at "
                "the wall clock's pace")
    sources: dict[str, str] = {}
    for item in args.source:
        pair = split_pair(item, "--source", "SENSOR=SPEC, such as primary=0 or primary=/dev/video0")
        if isinstance(pair, str):
            return pair
        sensor, spec = pair
        if sensor in sources:
            return f"--source {sensor}=... is given twice: one camera per sensor"
        sources[sensor] = spec
    if not sources:
        return "--camera capture needs --source SENSOR=SPEC for at least one sensor"
    return sources


def _match_sources(sources: Mapping[str, str], sensors: Mapping[str, object]) -> str | None:
    """None when every ``--source`` names one of the mission's ``sensors``; else the problem."""
    unknown = sorted(set(sources) - set(sensors))
    if unknown:
        return (f"--source {unknown[0]}=...: the mission has no sensor {unknown[0]!r}; its "
                f"sensors are {', '.join(sensors)}")
    return None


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
