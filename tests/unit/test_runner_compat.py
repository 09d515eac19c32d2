"""The run loop's former home keeps its word: ``SimulatedRun`` flies as ``alligatr.run.Run`` does.

Code written against :mod:`alligatr.engine.runner` (the expanding-square plugin's tests among
it) hands ``SimulatedRun`` its functions as keywords; it must fly the same run as a
:class:`~alligatr.run.Run` with those functions as a :class:`~alligatr.run.Callbacks`
observer, and call every one of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from alligatr.engine.core import Change, Decision
from alligatr.engine.runner import RunOptions as OldOptions
from alligatr.engine.runner import RunResult as OldResult
from alligatr.engine.runner import SimulatedRun
from alligatr.operator import Record, Request
from alligatr.run import Callbacks, Run, RunOptions, RunResult
from alligatr.validation import load

MISSION = load(Path(__file__).resolve().parents[2] / "missions" / "alligatr.yaml")
#: Tick times (s) at which the operator hands the copter over, and takes it back: events.
SCRIPT = {80.0: "manual", 90.0: "resume"}


class OneStall:
    """A plugin clock on which the run's first timed plugin call takes 10 s, the rest none.

    One overrun, so one fault told, the same in every run, however loaded the machine.
    """

    def __init__(self) -> None:
        self.reads = 0

    def __call__(self) -> float:
        self.reads += 1
        return 0.0 if self.reads == 1 else 10.0


@dataclass
class Heard:
    """Everything the five functions were called with, and the runs they were handed."""

    changes: list[Change] = field(default_factory=list)
    faults: list[str] = field(default_factory=list)
    decisions: list[Decision] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    records: list[Record] = field(default_factory=list)
    runs: set[int] = field(default_factory=set)

    def functions(self) -> dict[str, Any]:
        """``on_change`` ... ``on_operator``; the tick's also plays :data:`SCRIPT`."""
        pending = dict(SCRIPT)

        def on_change(change: Change, run: Any) -> None:
            self.changes.append(change)
            self.runs.add(id(run))

        def on_tick(decision: Decision, run: Any) -> None:
            self.decisions.append(decision)
            self.runs.add(id(run))
            command = pending.pop(decision.time_s, None)
            if command is not None:
                run.inbox.put(Request(command, "terminal"))

        return {"on_change": on_change, "on_fault": self.faults.append, "on_tick": on_tick,
                "on_event": self.events.append, "on_operator": self.records.append}


def _fly_old() -> tuple[SimulatedRun, OldResult, Heard]:
    heard = Heard()
    run = SimulatedRun(MISSION, OldOptions(seed=0), plugin_clock=OneStall(),
                       **heard.functions())
    return run, run.run(), heard


def _fly_new() -> tuple[Run, RunResult, Heard]:
    heard = Heard()
    run = Run(MISSION, RunOptions(seed=0), observers=[Callbacks(**heard.functions())],
              plugin_clock=OneStall())
    return run, run.run(), heard


def test_simulated_run_flies_the_reference_mission_as_run_does_and_calls_each_function(
        ) -> None:
    old_run, old, old_heard = _fly_old()
    new_run, new, new_heard = _fly_new()
    assert isinstance(old_run, Run)  # the same class underneath, and the same names
    assert (OldOptions, OldResult) == (RunOptions, RunResult)
    # The same flight...
    assert old.changes == new.changes
    assert old.targets == new.targets
    assert (old.success, old.reason, old.duration_s) == (new.success, new.reason,
                                                         new.duration_s)
    assert old.faults == new.faults
    assert old.operator == new.operator
    # ... told alike: every function called, with what Callbacks hands on.
    assert old_heard.changes == list(old.changes)
    assert old_heard.faults
    assert old_heard.decisions
    assert "mode GUIDED -> LOITER" in old_heard.events
    assert [(r.command, r.accepted) for r in old_heard.records] == [
        ("manual", True), ("resume", True)]
    assert old_heard.runs == {id(old_run)}  # on_change and on_tick are handed the run itself
    assert new_heard.runs == {id(new_run)}
    for name in ("changes", "faults", "decisions", "events", "records"):
        assert getattr(old_heard, name) == getattr(new_heard, name), name


def test_functions_assigned_after_construction_are_called_and_the_old_readings_hold() -> None:
    # Code written against the old runner set its hooks afterwards (run.on_tick = f); the
    # new class would ignore such an assignment, and a stop function would never stop.
    run = SimulatedRun(MISSION, OldOptions(seed=0))
    ticks: list[float] = []

    def stop(decision: Decision, _: Any) -> None:
        ticks.append(decision.time_s)
        if len(ticks) == 20:
            raise KeyboardInterrupt

    run.on_tick = stop
    assert run.on_tick is stop
    result = run.run()
    assert len(ticks) == 20
    assert result.interrupted
    assert run.live is False
    assert run.operator_log == []
    assert run.overruns == {}
