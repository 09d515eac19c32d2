"""Option values more than one command reads: ``--speed``, ``NAME=VALUE`` pairs, YAML scalars.

Each parser returns the value, or, when the option is wrong, the message that says why
(without the ``alligatr-fsm COMMAND:`` its caller puts first: :func:`output.usage`).
"""

from __future__ import annotations

MIN_SPEED, MAX_SPEED = 0.001, 1e6  # simulated seconds per real second


def parse_speed(text: str) -> float | str | None:
    """``--speed``: a positive number, None for ``max``, or what is wrong with it (a message)."""
    if text == "max":
        return None
    try:
        speed = float(text)
    except ValueError:
        speed = -1.0
    if not MIN_SPEED <= speed <= MAX_SPEED:
        return (f"--speed {text!r}: expected a number from {MIN_SPEED:g} to {MAX_SPEED:.0f}, "
                "or max")
    return speed


def split_pair(item: str, option: str, expected: str) -> tuple[str, str] | str:
    """``NAME=VALUE`` of a repeated option, stripped; or what is wrong with it (a message)."""
    name, sep, value = item.partition("=")
    if not sep or not name.strip() or not value.strip():
        return f"{option} {item!r}: expected {expected}"
    return name.strip(), value.strip()


def scalar(text: str) -> object:
    """A command-line value as a mission's YAML would read it (true, 5, 2 s, [1 m, 2 m])."""
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text
