"""Option values more than one command reads: ``--speed``, ``NAME=VALUE`` pairs, YAML scalars."""

from __future__ import annotations

from typing import TextIO

MIN_SPEED, MAX_SPEED = 0.001, 1e6  # simulated seconds per real second


def parse_speed(text: str, err: TextIO, command: str) -> float | bool | None:
    """``--speed``: a positive number, None for ``max``, False (reported) when invalid."""
    if text == "max":
        return None
    try:
        speed = float(text)
    except ValueError:
        speed = -1.0
    if not MIN_SPEED <= speed <= MAX_SPEED:
        print(f"alligatr-fsm {command}: --speed {text!r}: expected a number from {MIN_SPEED:g} "
              f"to {MAX_SPEED:.0f}, or max", file=err)
        return False
    return speed


def split_pair(item: str, option: str, expected: str, err: TextIO,
               command: str = "run") -> tuple[str, str] | None:
    """``NAME=VALUE`` of a repeated option, stripped; None (said why) when it is not one."""
    name, sep, value = item.partition("=")
    if not sep or not name.strip() or not value.strip():
        print(f"alligatr-fsm {command}: {option} {item!r}: expected {expected}", file=err)
        return None
    return name.strip(), value.strip()


def scalar(text: str) -> object:
    """A command-line value as a mission's YAML would read it (true, 5, 2 s, [1 m, 2 m])."""
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text
