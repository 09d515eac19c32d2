"""What ``alligatr-fsm run`` prints: a line per phase change, a status line, the summary.

The engine and the run loop only emit events; this module turns them into text for people, so
the same run can be printed, recorded or shown on a dashboard.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, TextIO

from alligatr.api import RunObserver
from alligatr.budgets import format_s

if TYPE_CHECKING:
    from alligatr.engine.core import Change, Decision
    from alligatr.operator import Record
    from alligatr.run import Run, RunResult

__all__ = ["RunPrinter", "format_summary"]

KIND_LABELS = ("coarse", "fine", "joint")


def _target_line(run: Run, name: str) -> str:
    track = run.tracker.tracks[name]
    if track.x_m is None or track.y_m is None:
        return f"{name} not seen"
    acc = track.accuracy_m
    tail = f" +/- {acc:.2f} m" if acc is not None else ""
    return f"{name} ({track.x_m:.1f}, {track.y_m:.1f}){tail}"


class RunPrinter(RunObserver):
    """Prints a run as it goes: the run's observer for the terminal.

    Args:
        out: Where to print.
        live: Print each phase change and fault as it happens.
        status: Keep a one-line status at the bottom (a terminal only).

    Attributes:
        prompt: A line for the operator, printed after the first (what to type to start).
    """

    def __init__(self, out: TextIO, *, live: bool = True, status: bool = False) -> None:
        self.out = out
        self.live = live
        self.status = status
        self._status_shown = False
        self._ticks = 0
        self._faults_shown = 0
        self.prompt = ""

    def _clear(self) -> None:
        if self._status_shown:
            self.out.write("\r\x1b[2K")
            self._status_shown = False

    def on_start(self, run: Run) -> None:
        """The run's first line, then the prompt."""
        if self.live:
            o = run.options
            start = ("resuming a recorded flight" if run.resuming is not None
                     else f"starting in {run.mission.initial}")
            print(f"flying {run.mission.name!r} on the {o.vehicle} vehicle, seed {o.seed}, "
                  f"{o.camera} camera, {run.clock.pace}; {start}", file=self.out, flush=True)
        if self.prompt:
            self.say(self.prompt)

    def on_change(self, change: Change, run: Run) -> None:
        """One phase change."""
        if not self.live:
            return
        self._clear()
        focus = f" [focus {change.focus}]" if change.focus else ""
        why = f"{change.reason} (safety)" if change.safety else change.reason
        targets = "; ".join(_target_line(run, n) for n in run.tracker.order)
        at = change.time_s - run.start_s  # from the run's start, as the operator's lines
        print(f"[{at:7.1f} s] {change.source} -> {change.dest}{focus}: {why} | "
              f"{targets}", file=self.out, flush=True)

    def on_fault(self, line: str) -> None:
        """A plugin fault (the first 20 are printed; all are counted in the summary)."""
        self._faults_shown += 1
        if not self.live or self._faults_shown > 20:
            return
        self._clear()
        print(f"  fault: {line}", file=self.out, flush=True)

    def on_vehicle_event(self, line: str) -> None:
        """Something the vehicle reports (a mode change, a refusal, the link)."""
        if not self.live:
            return
        self._clear()
        print(f"  vehicle: {line}", file=self.out, flush=True)

    def on_operator(self, record: Record) -> None:
        """An operator command, carried out or refused (always shown: it answers a person)."""
        self._clear()
        verdict = "done" if record.accepted else "refused"
        print(f"{record.time_s:7.1f} s  operator {record.command} ({record.source}) {verdict}: "
              f"{record.outcome}", file=self.out, flush=True)

    def say(self, line: str) -> None:
        """A line for the operator at the terminal (an answer to unknown input)."""
        self._clear()
        print(f"  {line}", file=self.out, flush=True)

    def on_tick(self, decision: Decision, run: Run) -> None:
        """A planner tick: refreshes the status line on a terminal."""
        self._ticks += 1
        if not self.status or self._ticks % 2:
            return
        state = run.state  # the tick's own: a simulated vehicle's reports draw noise
        alt = f" alt {state.z_m:5.1f} m" if state is not None else ""
        data = " ".join(
            f"{n}:{t.data_s['coarse']:.0f}/{t.data_s['fine']:.0f}/{t.data_s['joint']:.0f}s"
            for n, t in run.tracker.tracks.items())
        pause = f" [{decision.suspended}]" if decision.suspended else ""
        self.out.write(f"\r\x1b[2K{decision.time_s:7.1f} s  {decision.phase:<9}{alt}  "
                       f"{data}{pause}")
        self.out.flush()
        self._status_shown = True

    def summary(self, result: RunResult, run: Run) -> None:
        """The end of the run."""
        self._clear()
        print(format_summary(result, run), file=self.out, flush=True)


def _suspended(kinds: Mapping[str, float]) -> str:
    """What of a phase's time the mission did not fly: " (of it 428.0 s with no telemetry)"."""
    parts = [f"{seconds:.1f} s {'with ' if kind == 'no telemetry' else ''}{kind}"
             for kind, seconds in sorted(kinds.items()) if seconds >= 0.05]
    return f" (of it {', '.join(parts)})" if parts else ""


def format_summary(result: RunResult, run: Run) -> str:
    """The run's summary: outcome, phases, data and errors per target, faults."""
    m = run.mission
    rate = result.duration_s / result.wall_s if result.wall_s > 0 else math.inf
    lines = [f"mission {m.name!r}: {'SUCCESS' if result.success else 'FAILED'}: "
             f"{result.reason} ({result.duration_s:.1f} s simulated in {result.wall_s:.2f} s, "
             f"{rate:,.0f}x real time)"]
    spent: dict[str, float] = {}
    for phase, t0, t1 in result.phases:
        spent[phase] = spent.get(phase, 0.0) + (t1 - t0)
    order = [p for p, _, _ in result.phases]
    lines.append("phases: " + " -> ".join(order))
    lines.append("time in phase: " + ", ".join(
        f"{p} {s:.1f} s{_suspended(result.suspended.get(p, {}))}" for p, s in spent.items()))
    need = {"coarse": m.collection.coarse_s, "fine": m.collection.fine_s,
            "joint": m.collection.joint_s}
    from alligatr.flightdata.package import REQUIRED_TWO_DRMS_M

    head = f"{'target':<8} " + " ".join(f"{k + ' s':>12}" for k in KIND_LABELS) + \
        "   predicted 2DRMS      error vs truth (coarse / fine / joint), m"
    lines.append(head)
    vague = []
    for t in result.targets:
        data = " ".join(f"{t.data_s[k]:6.1f}/{need[k]:<5.0f}" for k in KIND_LABELS)
        claims = [None if (e := t.estimates.get(k)) is None else e[2] for k in KIND_LABELS]
        predicted = " / ".join("-" if c is None else f"{c:.2f}" for c in claims)
        errs = " / ".join("-" if t.errors_m[k] is None else f"{t.errors_m[k]:.2f}"
                          for k in KIND_LABELS)
        lines.append(f"{t.name:<8} {data}   {predicted:<20} {errs}")
        vague += [f"{t.name} {k}: predicted 2DRMS {c:.2f} m, required {REQUIRED_TWO_DRMS_M[k]:g} m"
                  for k, c in zip(KIND_LABELS, claims, strict=True)
                  if c is not None and k in REQUIRED_TWO_DRMS_M
                  and not c <= REQUIRED_TWO_DRMS_M[k]]
    # What the estimates claim of themselves, with or without a truth to compare with.
    for line in vague:
        lines.append(f"UNCERTAIN: {line} (the data does not localize the target as required, "
                     "by its own account)")
    if result.success:
        from alligatr.campaign.outcome import misses

        for line in misses(result, REQUIRED_TWO_DRMS_M):
            lines.append(f"OFF THE TRUTH: {line} (in simulation, a miss: the mission's data "
                         "does not localize the target as required)")
    for r in result.operator:
        lines.append(f"operator: {r.time_s:.1f} s {r.command} ({r.source}) in {r.phase}: "
                     f"{'done' if r.accepted else 'refused'}: {r.outcome}")
    if result.faults:
        lines.append("faults: " + ", ".join(_fault_count(result, p, n) for p, n in sorted(
            result.faults.items())))
    else:
        lines.append("faults: none")
    return "\n".join(lines)


def _fault_count(result: RunResult, plugin: str, count: int) -> str:
    """``blob x3``; with an overrun ``orbit x1 (step ran 10.0 s, over the 0.5 s budget)``."""
    over = result.overruns.get(plugin)
    if over is None:
        return f"{plugin} x{count}"
    ran = f"{over.call} ran {format_s(over.longest_s)} s"
    budget = f"over the {over.budget_s:g} s budget"
    if over.count == count == 1:
        return f"{plugin} x1 ({ran}, {budget})"
    if over.count == 1:  # and other faults
        return f"{plugin} x{count} (1 {budget}: {ran})"
    return f"{plugin} x{count} ({over.count} {budget}; the longest: {ran})"
