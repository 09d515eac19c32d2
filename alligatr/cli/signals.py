"""``alligatr-fsm signals``: the signal catalogue, every name a guard may read."""

from __future__ import annotations

import argparse
import json
from typing import TextIO

from alligatr.cli.output import EXIT_OK


def list_signals(args: argparse.Namespace, out: TextIO) -> int:
    """The ``signals`` command: print the signal catalogue in the format asked; the exit code."""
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
