"""``alligatr-fsm package``: write a flight's localization data package, and sum it up.

The package itself is :mod:`alligatr.flightdata.package`'s; this command reads the flight,
writes the package and prints a short table per target and kind: the estimate, its predicted
2DRMS against the requirement, the observations and sensor it used, and its error against
the ground truth on a simulated flight. A flight cut short is packaged too (exit 0), said so
in the first line. What cannot be packaged is one line on stderr, never a traceback:

- exit 1: the flight is missing, unreadable, not a flight file, or of a format version this
  alligatr does not read (or, without ``-o``, its default directory cannot be written);
- exit 2: ``-o DIR`` names a file, or a directory that cannot be made or written.

The reader's warnings (what of a damaged file could not be read) go to stderr, each
prefixed with the flight file's name.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from alligatr.cli.output import EXIT_INVALID, EXIT_OK, EXIT_USAGE, shown

if TYPE_CHECKING:
    from alligatr.flightdata.package import KindData, Package

__all__ = ["package", "package_table"]


def package(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """The ``package`` command: read ``args.flight``, write its package; the exit code."""
    from alligatr.errors import OutputError
    from alligatr.flightdata.package import (
        check_output,
        default_output,
        read_package,
        write_files,
    )
    from alligatr.flightdata.reader import FlightFileError

    output = Path(args.output) if args.output else default_output(args.flight)
    try:
        check_output(output)  # before the flight is read: a long one takes seconds
        pkg = read_package(args.flight)
    except FlightFileError as exc:
        print(f"alligatr-fsm package: {shown(str(exc))}", file=err)
        return EXIT_INVALID
    except OutputError as exc:
        return _unwritable(exc, args, err)
    for line in pkg.warnings:  # each starts with the flight file's name
        print(shown(line), file=err)
    try:
        folder = write_files(pkg, output)
    except OutputError as exc:
        return _unwritable(exc, args, err)
    print(package_table(pkg), file=out)
    print(f"data package: {shown(str(folder))}", file=out)
    return EXIT_OK


def _unwritable(exc: Exception, args: argparse.Namespace, err: TextIO) -> int:
    """Say why the package cannot be written there; the exit code (2 for ``-o``'s)."""
    if args.output:
        print(f"alligatr-fsm package: -o: {shown(str(exc))} (name another directory)",
              file=err)
        return EXIT_USAGE
    print(f"alligatr-fsm package: {shown(str(exc))}\n  hint: name the directory to write with "
          "-o DIR", file=err)
    return EXIT_INVALID


def package_table(pkg: Package) -> str:
    """The package in a few lines: how the flight ended, then one line per target and kind.

    Positions and 2DRMS in metres; ``ok`` when the predicted 2DRMS meets the requirement.
    """
    lines = [_headline(pkg)]
    truth = pkg.has_truth
    lines.append(f"{'target':<8} {'kind':<6} {'data s':>11}  {'x m':>8} {'y m':>8}  "
                 f"{'2DRMS m':>8} {'required':>10}  {'obs':>5}  {'sensor':<10}"
                 + ("  error m" if truth else ""))
    for t in pkg.targets:
        for kind, d in t.kinds.items():
            lines.append(f"{shown(t.name):<8} {kind:<6} {_data(d):>11}  {_estimate(d)}"
                         + (f"  {_error(d):>7}" if truth else ""))
    return "\n".join(lines)


def _headline(pkg: Package) -> str:
    mission = f"mission {shown(pkg.mission)!r}" if pkg.mission else "mission unknown"
    head = f"flight {shown(pkg.flight)}: {mission}"
    end = pkg.end
    if end is None:
        at = "" if pkg.last_s is None else f" at {pkg.last_s:.1f} s"
        return f"{head}: cut short{at}: the file stops before the run's end"
    verdict = "SUCCESS" if end.success else "FAILED"
    tail = "" if pkg.complete else " (the file was not closed: some records may be lost)"
    return f"{head}: {verdict}: {shown(end.cause)}{tail}"


def _data(d: KindData) -> str:
    need = "?" if d.required_s is None else f"{d.required_s:g}"
    return f"{d.data_s:.1f}/{need}"


def _estimate(d: KindData) -> str:
    est, required = d.estimate, f"<= {d.required_two_drms_m:g}"
    if est is None:
        return f"{'-':>8} {'-':>8}  {'-':>8} {required:>7} --  {0:>5}  {'-':<10}"
    verdict = "ok" if d.meets else "NO"
    return (f"{est.x_m:8.2f} {est.y_m:8.2f}  {est.two_drms_m:8.3f} {required:>7} {verdict:<2}  "
            f"{est.used:>5}  {shown(','.join(d.sensors)):<10}")


def _error(d: KindData) -> str:
    found = d.found
    return "-" if found is None or found.error_m is None else f"{found.error_m:.2f}"
