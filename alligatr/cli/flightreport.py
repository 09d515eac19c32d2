"""``alligatr-fsm report``: a flight's post-flight report, an HTML page and its figures.

Exit 1 when the flight cannot be read (missing, not a flight file, its mission no longer
loads), 2 when the output cannot be written.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TextIO

from alligatr.cli.output import EXIT_INVALID, EXIT_OK, EXIT_USAGE, shown

__all__ = ["report"]


def report(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """The ``report`` command: write the report of ``args.flight``; the exit code."""
    from alligatr.errors import AlligatrError, OutputError
    from alligatr.postflight import write_report

    output = Path(args.output) if args.output else Path(args.flight).with_suffix(".html")
    try:
        written = write_report(args.flight, output)
    except OutputError as exc:
        print(f"alligatr-fsm report: -o {shown(str(output))}: {shown(str(exc))}", file=err)
        return EXIT_USAGE
    except AlligatrError as exc:
        print(f"alligatr-fsm report: {shown(str(exc))}", file=err)
        return EXIT_INVALID
    print(f"report: {shown(str(written[0]))} ({len(written) - 1} figures in "
          f"{shown(str(written[1].parent)) if len(written) > 1 else '-'})", file=out)
    return EXIT_OK
