"""The argument parser, and :func:`main`, which hands each command to its module."""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Sequence

from alligatr import __version__
from alligatr.cli.autopilot import run_autopilot
from alligatr.cli.graph import GRAPH_FORMATS, draw
from alligatr.cli.output import EXIT_INTERNAL, EXIT_INTERRUPTED, guarded
from alligatr.cli.plugins import list_plugins
from alligatr.cli.run import run
from alligatr.cli.show import show
from alligatr.cli.signals import list_signals
from alligatr.cli.validate import validate
from alligatr.errors import interrupt_off, interrupt_on


def build_parser() -> argparse.ArgumentParser:
    """The ``alligatr-fsm`` parser: its options and each command's, with their help."""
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
    gr.add_argument("--flight", metavar="FLIGHT",
                    help="draw the mission as this flight flew it: each phase filled by the "
                    "time spent in it, each arrow labelled with how often it was taken")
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
        "its data, 1 when it does not (or the mission is invalid, or its flight file is "
        "incomplete), 2 for a usage error, 3 when the vehicle fails (nothing answers, a "
        "refusal) or a live flight's file would not fit on the disk, 130 when interrupted "
        "with Ctrl-C or "
        "a signal (after the summary). While a live or paced run flies, each line typed is an "
        "operator command: start, hover, resume, abort, manual (or a unique prefix).")
    r.add_argument("file", metavar="MISSION", help="a mission file (.yaml)")
    r.add_argument("--vehicle", default="mock", metavar="NAME",
                   help="the vehicle plugin: mock (default), mavlink (an ArduCopter autopilot, "
                   "real or simulated, with --connect), or any other installed one "
                   "(alligatr-fsm plugins lists them)")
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
    r.add_argument("--errors", choices=("seed", "field"), default=None,
                   help="the mock vehicle's error model: seed (the seed design's altimeter "
                   "bias and attitude noise, the default) or field (with a wandering GPS "
                   "error, attitude and camera-mount biases, frame delay and wind; "
                   "docs/errors.md); each of its figures can be set with --vehicle-param")
    r.add_argument("--record", metavar="PATH",
                   help="the flight file to write (default: a new one under flights/, or "
                   "$ALLIGATR_FLIGHTS): every frame's detections, tick, transition, setpoint, "
                   "telemetry, operator command and fault, in MCAP (docs/flight-format.md)")
    r.add_argument("--no-record", action="store_true", help="write no flight file")
    r.add_argument("--record-frames", metavar="RATE",
                   help="also record each camera's frames at this rate (2Hz), for replay "
                   "--frames: with --camera render")
    r.add_argument("--resume", metavar="FLIGHT",
                   help="resume the mission of an interrupted flight (the companion computer "
                   "rebooted): from its last recorded phase, with its data and timers")
    r.add_argument("--force", action="store_true",
                   help="with --resume: resume even though the mission file has changed")
    r.add_argument("--dashboard", metavar="[HOST:]PORT",
                   help="serve a live dashboard while the mission flies: the map, the phase "
                   "and its guards, the data, the event log and the operator's controls "
                   "(8080 is http://127.0.0.1:8080/; on another address than loopback the "
                   "controls need the token printed at start)")
    r.add_argument("--quiet", action="store_true", help="print the summary only")
    r.add_argument("--debug", action="store_true", help="show tracebacks behind plugin failures")

    pk = sub.add_parser(
        "package", help="write a flight's localization data package",
        description="Read a flight file (one cut short by a crash too) and write its data "
        "package: per target the coarse, fine and joint estimates with their covariance and "
        "predicted 2DRMS against the requirements, the sensor and observations each used, "
        "the drone's track, and CSV of the raw observations and poses, with a JSON summary.")
    pk.add_argument("flight", metavar="FLIGHT", help="a flight file (.mcap)")
    pk.add_argument("-o", "--output", metavar="DIR",
                    help="the directory to write (default: the flight's name without .mcap)")

    rp = sub.add_parser(
        "replay", help="re-run a recorded flight's tracker and engine, or an edited mission's",
        description="Re-run the tracker and the engine on a flight's recorded observations "
        "and telemetry. With the flight's own mission it reproduces the recorded phases and "
        "estimates; with --mission it prints where the edited mission's run diverges, at "
        "which tick and why. With --frames the detectors and localizers run again on the "
        "recorded frames, or on a video file with the flight's telemetry. Exit 0 when the "
        "replay matches the flight (or, with --mission, whatever it finds), 1 when it does "
        "not, 2 for a usage error.")
    rp.add_argument("flight", metavar="FLIGHT", help="a flight file (.mcap)")
    rp.add_argument("--mission", metavar="MISSION",
                    help="an edited mission to replay the flight under (default: the "
                    "flight's own, as recorded in it)")
    rp.add_argument("--frames", nargs="?", const="recorded", metavar="VIDEO",
                    help="run the detectors again: on the frames recorded in the flight "
                    "(--record-frames), or on a video file (SENSOR=FILE for a mission with "
                    "several cameras)")
    rp.add_argument("--video-start", type=float, default=None, metavar="S",
                    help="with --frames VIDEO: the flight time of the video's first frame "
                    "(default: the flight's first tick)")
    rp.add_argument("--quiet", action="store_true", help="print the verdict only")

    d = sub.add_parser(
        "dashboard", help="show a recorded flight in the browser, with a time slider",
        description="Serve a flight file's dashboard until Ctrl-C: the field with the drone's "
        "track, its cameras' footprints and the estimates with their error ellipses; the "
        "phase, its guards and the signals they read; the data gathered; the event log; at "
        "any tick of the flight.")
    d.add_argument("flight", metavar="FLIGHT", help="a flight file (.mcap)")
    d.add_argument("--listen", default="127.0.0.1:8080", metavar="[HOST:]PORT",
                   help="where to serve (default 127.0.0.1:8080)")

    sm = sub.add_parser(
        "simulate", help="fly a Monte Carlo campaign of a mission on the mock vehicle",
        description="Fly --runs independent mock missions in parallel processes (run i is "
        "alligatr-fsm run --seed S+i) and sum them up: the success rate with its 95%% "
        "interval, the mission time, the time per phase, each kind's 2DRMS against the truth "
        "and its requirement, and the failures with their seeds. In simulation a run "
        "succeeds only when it completed with its data and every estimate lies within its "
        "requirement of the truth. Exit 0 when every run was flown, 130 on Ctrl-C (with the "
        "partial summary).")
    sm.add_argument("file", metavar="MISSION", help="a mission file (.yaml)")
    sm.add_argument("--runs", type=int, required=True, metavar="N", help="how many runs")
    sm.add_argument("--seed", type=int, default=0, metavar="S",
                    help="the first run's seed (default 0): run i flies seed S+i")
    sm.add_argument("--workers", type=int, default=None, metavar="K",
                    help="worker processes (default: one per core)")
    sm.add_argument("--executor", default="processes", metavar="processes|dask://HOST:PORT",
                    help="where the runs fly: worker processes here (default), or the workers "
                    "of a Dask distributed scheduler (pip install 'alligatr[dask]')")
    sm.add_argument("--detection-failure", type=float, default=0.0, metavar="P",
                    help="probability a camera misses a vehicle in view, per frame")
    sm.add_argument("--false-positive", type=float, default=0.0, metavar="Q",
                    help="probability of a false detection, per frame")
    sm.add_argument("--fps", type=float, default=None, metavar="F",
                    help="every camera's frame rate (default: the mission's)")
    sm.add_argument("--errors", choices=("seed", "field"), default="seed",
                    help="the mock vehicle's error model (docs/errors.md): seed (default) or "
                    "field; as a sweep's parameter, field-errors=0,1")
    sm.add_argument("--position-sigma", type=float, default=None, metavar="METRES",
                    help="the mock's reported horizontal position error, metres, one sigma per "
                    "axis, over the error model's (1 under field; 0.02 for an RTK GPS); as a "
                    "sweep's parameter, position-sigma=0,0.02,1")
    sm.add_argument("--no-vote", action="store_true",
                    help="switch the phase vote off (every proposal taken at once)")
    sm.add_argument("--no-smoother", action="store_true",
                    help="switch the computer-vision smoother off (an estimate window of 1)")
    sm.add_argument("--sweep", action="append", default=[], metavar="NAME=START:STOP:STEP",
                    help="fly the campaign at each value (or NAME=V1,V2,...), one or two "
                    "parameters: detection-failure, false-positive, fps, vote (0 or 1), "
                    "smoother (0 or 1), smoothers (0 or 1), field-errors (0 or 1), "
                    "position-sigma (metres); a table, and with --out a plot")
    sm.add_argument("--out", metavar="DIR",
                    help="write runs.csv (a row per run) and summary.json there; with "
                    "--sweep also sweep.csv, sweep.json and sweep.png")
    sm.add_argument("--quiet", action="store_true", help="no progress bar")

    rr = sub.add_parser(
        "report", help="write a flight's post-flight report: an HTML page with its figures",
        description="Read a flight file (one cut short too) and write its report: the path "
        "over the field coloured by phase, the estimates with their error ellipses against "
        "the requirements (and the truth on a simulated flight), a phase timeline, the data "
        "gathered against the thresholds, and the state diagram coloured by the time spent "
        "in each phase and how often each transition was taken.")
    rr.add_argument("flight", metavar="FLIGHT", help="a flight file (.mcap)")
    rr.add_argument("-o", "--output", metavar="HTML",
                    help="the page to write (default: the flight's name with .html); its "
                    "figures go beside it, in NAME_files/")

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


def _guarded(args: argparse.Namespace) -> int:
    """A command other than run, with its stdout guarded (see :func:`output.guarded`)."""
    command = args.command
    if command == "autopilot":
        return guarded(command, lambda out: run_autopilot(args, out, sys.stderr))
    if command == "package":
        from alligatr.cli.package import package

        return guarded(command, lambda out: package(args, out, sys.stderr))
    if command == "simulate":
        from alligatr.cli.simulate import simulate

        return guarded(command, lambda out: simulate(args, out, sys.stderr))
    if command == "report":
        from alligatr.cli.flightreport import report

        return guarded(command, lambda out: report(args, out, sys.stderr))
    if command == "dashboard":
        from alligatr.cli.dashboard import dashboard

        return guarded(command, lambda out: dashboard(args, out, sys.stderr))
    if command == "replay":
        from alligatr.cli.replay import replay

        return guarded(command, lambda out: replay(args, out, sys.stderr))
    body = {"validate": validate, "show": show, "graph": draw, "plugins": list_plugins,
            "signals": list_signals}[command]
    return guarded(command, lambda out: body(args, out))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (the console script exits with it)."""
    args = build_parser().parse_args(argv)
    debug = bool(getattr(args, "debug", False))
    saved = interrupt_on() if args.command != "run" else None  # run has its own (all signals)
    try:
        if args.command == "run":
            return run(args, sys.stdout, sys.stderr)  # guards its own stdout
        return _guarded(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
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
