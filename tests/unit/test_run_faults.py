"""A run's fault log: overruns told at the tick, and a hand-over during a stall named."""

from __future__ import annotations

import pytest

from alligatr.api import VehicleState
from alligatr.budgets import Fault
from alligatr.run.faults import FaultLog


def _log() -> tuple[FaultLog, list[str], list[tuple[str, str]]]:
    told: list[str] = []
    status: list[tuple[str, str]] = []
    now = [0.0]
    log = FaultLog(lambda: now[0], told.append, lambda text, sev: status.append((text, sev)))
    return log, told, status


def _state(mode: str, guided: bool) -> VehicleState:
    return VehicleState(time_s=1.0, x_m=0.0, y_m=0.0, z_m=9.0, mode=mode, guided=guided)


@pytest.mark.parametrize(("mode", "words"), [
    ("LOITER", "the copter left GUIDED for LOITER meanwhile"),
    # the vehicle knows it lost the copter before a heartbeat in the new mode comes
    ("GUIDED", "the copter was taken from the mission meanwhile"),
])
def test_a_hand_over_within_a_tick_of_an_overrun_is_named_with_the_mode_it_knows(
        mode: str, words: str) -> None:
    log, told, status = _log()
    log.add([Fault.overrun("lawnmower", "step", 1.0, 10.0, 0.5)])
    log.ticked(_state("GUIDED", True), guided_before=True)  # told; watched from here
    assert told == ["lawnmower.step: took 10.0 s, over its 0.5 s budget"]
    log.ticked(_state(mode, False), guided_before=True)
    assert told[1] == (f"lawnmower.step: the planner waited 10.0 s for it, and {words}: "
                       "switch it back to GUIDED and resume to give it back to the mission")
    assert log.stall == ("the motion 'lawnmower' overran its 0.5 s budget by 9.5 s "
                         "(step took 10.0 s)")
    assert status[-1] == (f"fault {told[1]}", "warning")
    assert log.counts == {"lawnmower": 1}


def test_an_overrun_while_the_pilot_had_the_copter_is_no_stall() -> None:
    log, told, _ = _log()
    log.add([Fault.overrun("orbit", "step", 1.0, 2.0, 0.5)])
    log.ticked(_state("LOITER", False), guided_before=False)
    log.ticked(_state("LOITER", False), guided_before=False)
    assert len(told) == 1
    assert log.stall == ""
