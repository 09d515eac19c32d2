"""What tests share: the text of small missions, and a poll for what threads make so."""

import time
from collections.abc import Callable
from pathlib import Path

import pytest

REFERENCE = Path(__file__).resolve().parents[1] / "missions" / "alligatr.yaml"

# The top of a small valid mission: two targets, one camera, initial `start`, final `done`.
PREAMBLE = """\
mission: t
format: 1
field: {size: [150 ft, 150 ft], altitude: [30 ft, 60 ft], home: [-30 ft, -30 ft]}
targets: {rgv_a: {marker: 1}, rgv_b: {marker: 2}}
sensors: {primary: {resolution: [2304, 1296], fov: [102 deg, 67 deg]}}
initial: start
final: [done]
"""
# The final phase that PREAMBLE names.
DONE = "  done: {motion: {use: return_home, altitude: 30 ft}}\n"


def with_tracking(section: str) -> str:
    """The reference mission's text with its ``tracking:`` section (and the comment above it)
    replaced by ``section``; "" leaves the section out."""
    text = REFERENCE.read_text(encoding="utf-8")
    start = text.index("# How the tracker makes")
    end = text.index("\n\n", text.index("\ntracking:")) + 2
    return text[:start] + section + text[end:]


def wait_for(condition: Callable[[], bool], timeout_s: float = 5.0) -> None:
    """Poll ``condition`` until it holds; fail after ``timeout_s`` (generous: a loaded CI)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"still not so after {timeout_s} s")
        time.sleep(0.002)
