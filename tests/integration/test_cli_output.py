"""The commands other than ``run`` with a stdout that closes early or fills up (issue 13).

``validate bad.yaml | head -1`` must still exit 1: a reader that stops reading does not turn
the verdict into a success, and is not told as a failure either. A full disk loses the output,
which is said, and a command that would have succeeded exits 1. Real subprocesses, real pipes.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MISSION = "missions/alligatr.yaml"
INVALID = "tests/missions/invalid/multi_schema_errors.yaml"
ONE_ERROR = "tests/missions/invalid/e203_transition_target_typo.yaml"
TIMEOUT_S = 60


def _reader_gone(*args: str) -> tuple[int, str]:
    """Run ``alligatr-fsm ARGS`` with its stdout a pipe whose reader has already closed it.

    As ``... | head -1`` once head has its line, and certain however little is written: the
    first write fails with EPIPE.
    """
    read, write = os.pipe()
    os.close(read)
    try:
        done = subprocess.run([sys.executable, "-m", "alligatr.cli", *args], cwd=ROOT,
                              stdout=write, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                              text=True, timeout=TIMEOUT_S)
    finally:
        os.close(write)
    return done.returncode, done.stderr


@pytest.mark.parametrize("mission", [INVALID, ONE_ERROR], ids=["several errors", "one error"])
def test_validate_of_an_invalid_mission_piped_to_head_still_exits_1(mission: str) -> None:
    code, err = _reader_gone("validate", mission)
    assert code == 1, err
    assert err == ""  # the reader left on purpose: nothing to tell, no traceback


@pytest.mark.parametrize("args", [["validate", MISSION], ["signals"], ["show", MISSION],
                                  ["plugins"], ["graph", MISSION, "--format", "dot"]],
                         ids=["validate", "signals", "show", "plugins", "graph"])
def test_a_success_piped_to_head_exits_0_and_says_nothing(args: list[str]) -> None:
    code, err = _reader_gone(*args)
    assert code == 0, err
    assert err == ""


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full here")
@pytest.mark.parametrize(("args", "code"), [
    (["validate", MISSION], 1), (["validate", INVALID], 1), (["signals"], 1),
    (["graph", MISSION, "--format", "dot"], 1)],
    ids=["a valid mission", "an invalid mission", "signals", "graph"])
def test_a_full_stdout_is_told_and_is_no_success(args: list[str], code: int) -> None:
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "alligatr.cli", *args], cwd=ROOT,
                              stdout=full, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                              text=True, timeout=TIMEOUT_S)
    assert done.returncode == code, done.stderr
    assert done.stderr == (f"alligatr-fsm {args[0]}: stdout failed (OSError: [Errno 28] No "
                           "space left on device): the output is lost\n")
