"""The operator's commands during a run: start, hover, resume, abort, manual (AUT 11).

Commands come from the terminal (the run's :class:`~alligatr.operator.Inbox`) and from ground
stations (the vehicle's :meth:`~alligatr.api.GroundLink.operator_requests`). Each is carried
out at the next planner tick, through the engine (hover, resume) or the vehicle (abort,
manual, resume after a hand-over), or before the launch when the run waits for ``start``;
each becomes a :class:`~alligatr.operator.Record`, acknowledged to whoever sent it and told
to the ground stations.
"""

from __future__ import annotations

from collections.abc import Callable

from alligatr.api import VehicleState
from alligatr.engine.core import Engine
from alligatr.mission.model import Mission
from alligatr.operator import Inbox, Record, Request
from alligatr.run.vehicle import FlownVehicle

__all__ = ["OperatorCommands"]


class OperatorCommands:
    """What the operator asked of one run, and what came of it.

    Args:
        mission: The mission (its ``operator`` modes, its name).
        engine: The engine a hover or resume acts on.
        vehicle: The vehicle an abort, manual or resume acts on.
        inbox: The terminal's commands.
        tell: Tells the observers of each record.

    Attributes:
        log: Every command and what came of it, in order.
        aborted_at: When the operator aborted the mission (run seconds), or None.
        start_s: The run's start on its clock, from which records count their time.
    """

    def __init__(self, mission: Mission, engine: Engine, vehicle: FlownVehicle, inbox: Inbox,
                 tell: Callable[[Record], None]) -> None:
        self._mission, self._engine, self._vehicle = mission, engine, vehicle
        self._inbox, self._tell = inbox, tell
        self.log: list[Record] = []
        self.aborted_at: float | None = None
        self.start_s = 0.0

    def wait_for_start(self, drain_events: Callable[[], None]) -> bool:
        """Before the launch: carry out commands until ``start`` (True) or ``abort`` (False).

        Requests that came with the start, after it, wait for the first tick.
        """
        self._vehicle.status(f"alligatr: {self._mission.name} ready: send start")
        while True:
            drain_events()
            requests = self._requests()
            for i, request in enumerate(requests):
                if request.command == "start":
                    self._record(request, 0.0, True, "starting the mission")
                    for later in requests[i + 1:]:
                        self._inbox.put(later)
                    return True
                if request.command == "abort":
                    self.aborted_at = 0.0
                    self._record(request, 0.0, True, "aborted before the start")
                    for later in requests[i + 1:]:
                        self._record(later, 0.0, False, "the mission has been aborted")
                    return False
                self._record(request, 0.0, False, "waiting for start: nothing is flying yet")
            self._inbox.wait(0.05)

    def operate(self, now: float, state: VehicleState | None) -> bool:
        """At a tick: carry out the commands that came since the last; whether any did."""
        requests = self._requests()
        for request in requests:
            accepted, outcome = self._carry_out(request.command, now, state)
            self._record(request, now, accepted, outcome)
            if accepted and request.command == "abort":
                self.aborted_at = now
        return bool(requests)

    def _requests(self) -> list[Request]:
        """The terminal's commands, then the vehicle's (ground stations')."""
        return self._inbox.take() + self._vehicle.requests()

    def _record(self, request: Request, now: float, accepted: bool, outcome: str) -> None:
        record = Record(now - self.start_s, request.command, request.source, accepted,
                        outcome, self._engine.phase)
        self.log.append(record)
        if request.reply is not None:
            request.reply(accepted, outcome)
        verdict = "done" if accepted else "refused"
        self._vehicle.status(f"alligatr: {request.command} {verdict}: {outcome}",
                             "info" if accepted else "warning")
        self._tell(record)

    def _carry_out(self, command: str, now: float,
                   state: VehicleState | None) -> tuple[bool, str]:
        """One operator command: (carried out, what it did or why not)."""
        engine, vehicle = self._engine, self._vehicle
        if self.aborted_at is not None:
            return False, "the mission has been aborted"
        if command == "start":
            return False, "the mission is flying already"
        if command == "hover":
            why = engine.suspended(now, state)
            if why:
                return False, f"nothing to hold: {why}"
            if engine.hovering is not None:
                return False, "hovering already: resume to go on"
            assert state is not None  # (the engine is suspended without one)
            hold = engine.hover(state)
            return True, (f"holding at ({hold.x_m:.1f}, {hold.y_m:.1f}, {hold.z_m:.1f}) m, "
                          "the mission paused: resume to go on")
        if command == "resume":
            if state is not None and not state.guided:
                if not vehicle.resume():
                    return False, (f"the copter is in {state.mode}: switch it to GUIDED, "
                                   "then resume")
                engine.resume()
                return True, f"back in GUIDED: the mission goes on in {engine.phase}"
            if engine.resume():
                return True, f"the mission goes on in {engine.phase}"
            return False, "nothing to resume: the mission is flying"
        if command in ("abort", "manual"):
            why = vehicle.abort() if command == "abort" else vehicle.release()
            if why:
                return False, why
            engine.resume()  # a hover ends with the hand-over
            operator = self._mission.operator
            if command == "abort":
                return True, (f"the autopilot has it in {operator.abort_mode}: "
                              + ("back to the pad and land" if operator.abort_mode == "RTL"
                                 else "landing where it is"))
            return True, (f"the pilot has it in {operator.manual_mode}: GUIDED and resume to "
                          "give it back")
        return False, f"unknown command {command!r}"
