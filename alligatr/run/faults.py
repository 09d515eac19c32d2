"""A run's faults: counted by plugin, told to the observers and the ground stations, bounded.

Every plugin fault is counted. The observers hear each one as it is told; the ground stations
(STATUSTEXT over a radio that carries a few lines a second) hear a plugin's first, then a
count at most every :data:`FAULT_TEXT_PERIOD_S`. A call that overran its budget is a fault
too: told at the next tick (each call's first, then a count), and kept per plugin with the
longest for the summary. An overrun while the mission had the copter is watched until the
next tick: a live vehicle that left GUIDED meanwhile (its watchdog hands the copter to
``operator.on_crash`` when the planner's setpoints stop) left during the stall, and the
summary of a run that ended without the copter names that overrun as the cause.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

from alligatr.api import VehicleState
from alligatr.budgets import Fault, format_s
from alligatr.run.result import Overruns

__all__ = ["FAULT_TEXT_PERIOD_S", "FaultLog"]

#: A plugin's repeated faults reach the ground stations at most this often, seconds.
FAULT_TEXT_PERIOD_S = 10.0

#: The kind of plugin each call belongs to, for a person.
_KINDS = {"detect": "detector", "locate": "localizer", "locate_frames": "localizer",
          "accepts": "localizer", "start": "motion", "step": "motion", "stop": "motion"}


class FaultLog:
    """The faults of one run.

    Args:
        now_s: The run's time, seconds (what the ground stations' rate limit counts in).
        tell: Tells the observers one fault line.
        status: Tells the ground stations a line, with a severity.

    Attributes:
        counts: Faults by plugin, overruns included.
        overruns: The plugins whose calls overran their budget, with the longest.
        stall: The overrun the copter left GUIDED during, for the summary; "" if none.
    """

    def __init__(self, now_s: Callable[[], float], tell: Callable[[str], None],
                 status: Callable[[str, str], None]) -> None:
        self._now_s, self._tell, self._status = now_s, tell, status
        self.counts: dict[str, int] = {}
        self.overruns: dict[str, Overruns] = {}
        self.stall = ""
        self._texts: dict[str, tuple[float, int]] = {}  # plugin: (last told, how many since)
        self._untold: list[Fault] = []  # overruns since the last tick, told at the tick
        # each call's overruns not yet told: (when the last was told, how many since, longest)
        self._overrun_texts: dict[str, tuple[float, int, float]] = {}
        self._suspect: tuple[Fault, int] | None = None  # an overrun while the mission flew
        self._flown_mode = ""  # the mode of the last state in which the mission flew

    def add(self, faults: Sequence[Fault]) -> None:
        """Count ``faults`` and tell them; overruns are told at the next tick."""
        for f in faults:
            self.counts[f.plugin] = self.counts.get(f.plugin, 0) + 1
            if f.took_s is None or f.budget_s is None:
                self.line(f"{f.plugin}.{f.stage}: {f.message}")
                continue
            seen = self.overruns.get(f.plugin)
            if seen is None or f.took_s > seen.longest_s:
                self.overruns[f.plugin] = Overruns((seen.count if seen else 0) + 1, f.took_s,
                                                   f.stage, f.budget_s)
            else:
                self.overruns[f.plugin] = replace(seen, count=seen.count + 1)
            self._untold.append(f)

    def line(self, line: str) -> None:
        """Tell one fault line: to the observers always, to the ground stations bounded."""
        self._tell(line)
        plugin = line.split(":", 1)[0]
        now = self._now_s()
        last, count = self._texts.get(plugin, (-math.inf, 0))
        if now - last >= FAULT_TEXT_PERIOD_S:
            more = f" (+{count} since)" if count else ""
            self._status(f"fault {line}{more}", "warning")
            self._texts[plugin] = (now, 0)
        else:
            self._texts[plugin] = (last, count + 1)

    def ticked(self, state: VehicleState | None, guided_before: bool) -> None:
        """At each tick, after the engine's: tell the overruns since the last tick.

        ``state`` is the one the tick read and ``guided_before`` whether the previous tick's
        had the mission flying: an overrun then is watched until the next tick, whose state
        shows a hand-over made while the tick's motion stalled. (Never a state read for this
        alone: a simulated vehicle's reports draw from its generator, and the run would no
        longer be the seed's.)
        """
        if self._untold:
            self.tell_overruns(guided_before)
        if self._suspect is not None:
            self._left_during_stall(state)
        if state is not None and state.guided:
            self._flown_mode = state.mode

    def tell_overruns(self, guided: bool = False) -> None:
        """The overruns since the last tick: each call's first, then a count every 10 s."""
        untold, self._untold = self._untold, []
        now = self._now_s()
        for f in untold:
            key = f"{f.plugin}.{f.stage}"
            last, count, longest = self._overrun_texts.get(key, (-math.inf, 0, 0.0))
            if now - last >= FAULT_TEXT_PERIOD_S:
                more = (f" ({count} more since the last, the longest {format_s(longest)} s)"
                        if count else "")
                self.line(f"{key}: {f.message}{more}")
                self._overrun_texts[key] = (now, 0, 0.0)
            else:
                self._overrun_texts[key] = (last, count + 1, max(longest, f.took_s or 0.0))
        if untold and guided and not self.stall:
            worst = max(untold, key=lambda f: f.took_s or 0.0)
            if self._suspect is None or (worst.took_s or 0.0) > (self._suspect[0].took_s or 0.0):
                self._suspect = (worst, 0)

    def _left_during_stall(self, state: VehicleState | None) -> None:
        """The copter left GUIDED within a tick of an overrun: say so, keep it for the summary.

        The overrun is the cause when the vehicle's watchdog took the copter (its own event
        and ``cause`` say so); if the pilot did, it is what they saw.
        """
        assert self._suspect is not None
        f, ticks = self._suspect
        if state is None or state.guided:
            self._suspect = None if ticks >= 1 else (f, ticks + 1)
            return
        self._suspect = None
        took_s, budget_s = f.took_s or 0.0, f.budget_s or 0.0  # (an overrun has both)
        kind = _KINDS.get(f.stage, "plugin")
        self.stall = (f"the {kind} {f.plugin!r} overran its {budget_s:g} s budget by "
                      f"{format_s(took_s - budget_s)} s ({f.stage} took {format_s(took_s)} s)")
        # The vehicle may know it no longer has the copter before a heartbeat in the new
        # mode arrives: then the mode it reports is still the one the mission flew in.
        left = ("was taken from the mission" if state.mode == self._flown_mode
                else f"left GUIDED for {state.mode}")
        line = (f"{f.plugin}.{f.stage}: the planner waited {format_s(took_s)} s for it, and "
                f"the copter {left} meanwhile: switch it back to GUIDED and resume to give it "
                "back to the mission")
        self._tell(line)
        self._status(f"fault {line}", "warning")  # never held back by the count of faults

    def flush(self) -> None:
        """At the end: tell what is untold, and the ground stations the faults they missed."""
        if self._untold:
            self.tell_overruns()
        for plugin, (_, count) in self._texts.items():
            if count:
                self._status(f"fault {plugin}: {count} more since the last", "warning")
        self._texts.clear()
        for call, (_, count, longest) in self._overrun_texts.items():
            if count:
                self._status(f"fault {call}: {count} more overruns since the last, the "
                             f"longest {format_s(longest)} s", "warning")
        self._overrun_texts.clear()
