"""``alligatr-fsm``: the command line. The only package that prints or exits.

Exit codes: 0 success, 1 the input is invalid (or a command failed, such as a mission that did
not complete), 2 usage error, 3 an internal error (a bug in alligatr: please report it with the
``--debug`` output), 130 interrupted (Ctrl-C; ``run`` still prints its summary).

Modules:
    parser: the argument parser, and :func:`main`, which hands each command to its module.
    output: exit codes, the guarded stdout, diagnostics printed as a compiler prints them.
    options: option values more than one command reads (``--speed``, ``NAME=VALUE``).
    validate, show, graph, plugins, signals, run, autopilot: one command each.
"""

from alligatr.cli.graph import GRAPH_FORMATS
from alligatr.cli.output import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    EXIT_USAGE,
    SHOWN_PER_CODE,
    SHOWN_PER_KIND,
)
from alligatr.cli.parser import build_parser, main

__all__ = [
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_INVALID",
    "EXIT_OK",
    "EXIT_USAGE",
    "GRAPH_FORMATS",
    "SHOWN_PER_CODE",
    "SHOWN_PER_KIND",
    "build_parser",
    "main",
]
