"""``alligatr-fsm graph``: a mission's state diagram as DOT, SVG, PNG, PDF or Mermaid."""

from __future__ import annotations

import argparse
import sys
from typing import Any, TextIO

from alligatr.cli.output import EXIT_INVALID, EXIT_OK, EXIT_USAGE, print_diagnostics

GRAPH_FORMATS = ("dot", "svg", "png", "pdf", "mermaid")
_SUFFIXES = {".dot": "dot", ".gv": "dot", ".svg": "svg", ".png": "png", ".pdf": "pdf",
             ".mmd": "mermaid", ".mermaid": "mermaid"}


def draw(args: argparse.Namespace, out: TextIO) -> int:
    """The ``graph`` command: draw the mission in the format asked for; the exit code."""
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
        print_diagnostics(result.file, result.diagnostics, sys.stderr, debug=args.debug)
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
    if args.flight is not None:
        if args.phase is not None or args.expand or args.highlight is not None:
            print("alligatr-fsm graph: --flight draws the whole mission as flown: leave out "
                  "--phase, --expand and --highlight", file=sys.stderr)
            return EXIT_USAGE
        flown = _flown(args.flight, mission)
        if isinstance(flown, str):
            print(f"alligatr-fsm graph: --flight {flown}", file=sys.stderr)
            return EXIT_INVALID
        diagram = flown
    elif args.phase is not None:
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
            out.flush()
            out.buffer.write(data)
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


def _flown(path: str, mission: Any) -> Any:
    """The mission's diagram as the flight at ``path`` flew it, or why it cannot be drawn."""
    from alligatr.errors import AlligatrError
    from alligatr.flightdata.reader import read_flight
    from alligatr.graph import flight_diagram
    from alligatr.postflight import phase_times

    try:
        times = phase_times(read_flight(path))
    except AlligatrError as exc:
        return str(exc)
    strangers = sorted({p for p in times.time_s if p not in mission.phases}
                       | {d for (_, d) in times.taken if d not in mission.phases})
    if strangers:
        return (f"{path}: the flight flew phases this mission does not have "
                f"({', '.join(strangers)}): draw it with the mission it flew")
    return flight_diagram(mission, times.time_s, times.taken)
