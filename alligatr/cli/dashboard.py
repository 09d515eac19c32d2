"""``alligatr-fsm dashboard``: a recorded flight in the browser, with a time slider, until Ctrl-C.

Exit 1 when the flight cannot be read (missing, not a flight file, its mission no longer
loads), 2 when the address is not ``[HOST:]PORT`` or cannot be listened on, 0 after Ctrl-C.
"""

from __future__ import annotations

import argparse
import threading
from typing import TextIO

from alligatr.cli.output import EXIT_INVALID, EXIT_OK, EXIT_USAGE, shown

__all__ = ["dashboard"]


def dashboard(args: argparse.Namespace, out: TextIO, err: TextIO,
              stop: threading.Event | None = None) -> int:
    """The ``dashboard`` command; ``stop`` (tests) ends it as Ctrl-C does. The exit code."""
    from alligatr.dashboard import recorded
    from alligatr.dashboard.server import DashboardError, parse_address
    from alligatr.errors import AlligatrError

    try:
        host, port = parse_address(args.listen)
    except DashboardError as exc:
        print(f"alligatr-fsm dashboard: --listen {exc}", file=err)
        return EXIT_USAGE
    try:
        server, warnings = recorded(args.flight, host, port)
    except DashboardError as exc:
        print(f"alligatr-fsm dashboard: {exc}\n  hint: choose another port (--listen "
              f"{host}:8081), or stop what listens there", file=err)
        return EXIT_USAGE
    except AlligatrError as exc:
        print(f"alligatr-fsm dashboard: {shown(str(exc))}", file=err)
        return EXIT_INVALID
    for line in warnings:
        print(shown(line), file=err)
    print(f"dashboard of {shown(args.flight)}: {server.url} (Ctrl-C to stop)", file=out,
          flush=True)
    try:
        (stop or threading.Event()).wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return EXIT_OK
