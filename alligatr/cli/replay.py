"""``alligatr-fsm replay``: a recorded flight through the tracker and engine again.

With the flight's own mission the replay must be the flight: the same phases at the same
ticks, the same data. It prints that verdict, or the first tick where they differ and why:
the transitions each run took or proposed there, with the values of the signals their guards
read in the flight and in the replay. With ``--mission`` an edited mission is flown on the
recorded observations and telemetry, and the same report says where and why it would have
decided otherwise (from there on the recorded telemetry is the flight's, not what the edited
mission would have flown).
"""

from __future__ import annotations

import argparse
import math
from typing import Any, TextIO

from alligatr.cli.output import EXIT_INVALID, EXIT_OK, EXIT_USAGE, print_diagnostics

__all__ = ["replay"]


def replay(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """The ``replay`` command; the exit code."""
    from alligatr.errors import AlligatrError
    from alligatr.flightdata.reader import read_flight
    from alligatr.flightdata.replay import Recording
    from alligatr.flightdata.replay import replay as fly_again
    from alligatr.registry import Registry
    from alligatr.validation import validate_path

    registry = Registry()
    if args.video_start is not None and (args.frames in (None, "recorded")
                                         or not math.isfinite(args.video_start)):
        return _usage("--video-start is for --frames VIDEO, a finite number of seconds", err)
    try:
        flight = read_flight(args.flight)
        recording = Recording.of(flight)
    except AlligatrError as exc:
        print(f"alligatr-fsm replay: {exc}", file=err)
        return EXIT_USAGE
    for line in flight.warnings:
        print(f"alligatr-fsm replay: {line}", file=err)
    mission = None
    if args.mission:
        r = validate_path(args.mission, registry)
        print_diagnostics(r.file, r.diagnostics, err, debug=False)
        if r.mission is None:
            e = len(r.errors)
            print(f"{r.file}: invalid: {e} error{'s' * (e != 1)}; nothing replayed", file=err)
            return EXIT_INVALID
        mission = r.mission
    observers = []
    if not args.quiet:
        from alligatr.report import RunPrinter

        observers.append(RunPrinter(out, live=True, status=False))
    try:
        found = fly_again(recording, mission, registry=registry, frames=args.frames,
                          video_start_s=args.video_start, observers=observers)
    except AlligatrError as exc:
        print(f"alligatr-fsm replay: {exc}", file=err)
        return EXIT_USAGE
    _report(found, recording, args, out)
    if args.mission or args.frames:
        return EXIT_OK  # an edited mission, or new detections, may differ: that is the answer
    return EXIT_OK if found.identical else EXIT_INVALID


def _usage(message: str, err: TextIO) -> int:
    print(f"alligatr-fsm replay: {message}", file=err)
    return EXIT_USAGE


def _report(found: Any, recording: Any, args: argparse.Namespace, out: TextIO) -> None:
    """The verdict: identical, or where the replay and the flight part, and why."""
    what = f"mission {args.mission}" if args.mission else "the flight's own mission"
    if args.frames:
        what += ", detectors run again on " + (
            "the recorded frames" if args.frames == "recorded" else args.frames)
    d = found.divergence
    print(f"replay of {args.flight} under {what}: {found.ticks} ticks replayed, "
          f"{found.recorded_ticks} recorded", file=out)
    if found.identical:
        print("  identical: every tick's phase and transitions, and every target's data, are "
              "the flight's", file=out)
        return
    if d is None:
        if found.ticks != found.recorded_ticks:
            print(f"  the same decisions on every tick both flew; the replay ended "
                  f"({found.result.reason}) after {found.ticks} ticks, the flight after "
                  f"{found.recorded_ticks}", file=out)
        if not found.same_data:
            print("  the targets' data differ (the observations placed again are not the "
                  "flight's)", file=out)
        return
    print(f"  diverges at {d.time_s:.1f} s: {d.why}", file=out)
    print(f"    flight: in {d.recorded[0]}" + (f", took {d.recorded[1]}" if d.recorded[1]
                                               else ""), file=out)
    print(f"    replay: in {d.replayed[0]}" + (f", took {d.replayed[1]}" if d.replayed[1]
                                               else ""), file=out)
    for guard, values in d.guards:
        print(f"    guard {guard}", file=out)
        for name, flown, replayed in values:
            print(f"      {name}: flight {_value(flown)}, replay {_value(replayed)}", file=out)
    same = all(f == r for _, values in d.guards for _, f, r in values)
    if d.votes != (None, None) and same:  # the guards agree: the vote decided it
        print(f"    vote (proposals, oldest first): flight {d.votes[0]}, replay {d.votes[1]}",
              file=out)
    changed = "the edited mission" if args.mission else "the new detections"
    print(f"  from there on the replay flies the flight's recorded telemetry, not where "
          f"{changed} would have flown", file=out)


def _value(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)
