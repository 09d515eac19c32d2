"""One planner tick: the vehicle's state and the tracker in, a decision out.

:meth:`Engine.tick` does, in order:

1. Build the :class:`~alligatr.mission.guards.Snapshot` of every signal the catalogue names
   (:mod:`alligatr.mission.signals`) from the vehicle's state and the tracker.
2. Evaluate every guard of the current phase, safety rules first, in their declared order,
   each with its own temporal state (so ``held`` and ``recently`` see every tick). The first
   true guard is the proposal.
3. A true safety guard fires at once. Any other proposal goes to the phase vote
   (:class:`~alligatr.engine.vote.PhaseVote`) and fires only when it has the majority.
4. The machine (:class:`~alligatr.engine.machine.PhaseMachine`) carries out the transition
   that fires; its callbacks stop the old phase's motion primitive, reset the new phase's
   guard states and vote, set the focus, and start the new primitive.
5. Ask the phase's motion primitive for a setpoint and clamp it to the geofence
   (:func:`alligatr.safety.clamp`), a metre inside its sides and 0.3 m inside its band. A
   primitive that raises or returns something that is not
   a finite setpoint is a fault: the engine holds the last safe setpoint (or, before there is
   one, the drone's position), records the fault with the plugin's name and goes on.

The engine never reads a clock or draws a random number: ``now`` comes from the caller. It
suspends itself (no transitions, no setpoints) while the vehicle is not in the mode that takes
its setpoints, and while telemetry is missing or stale: it never fights the pilot.
"""

from __future__ import annotations

import math
import numbers
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from alligatr.api import DroneState, MotionContext, Setpoint, TargetView, VehicleState
from alligatr.engine.machine import PhaseMachine
from alligatr.engine.vote import PhaseVote
from alligatr.errors import FAULT_TEXT_LIMIT, describe_exception, plugins_fault
from alligatr.mission.guards import GuardState, PhaseDecider, Snapshot, compile_decision
from alligatr.mission.model import Mission, Transition
from alligatr.mission.signals import TELEMETRY_STALE_S
from alligatr.safety import FENCE_MARGIN_M, FENCE_VERTICAL_MARGIN_M, clamp
from alligatr.tracking import Tracker

__all__ = ["Change", "Decision", "Engine"]

_TAU = 2.0 * math.pi


@dataclass(frozen=True)
class Change:
    """A phase change.

    Attributes:
        time_s: The tick it happened on.
        source: The phase left.
        dest: The phase entered.
        reason: The guard that fired, as written (``time limit`` and safety rules by name).
        safety: A safety rule or the time limit (taken without a vote).
        focus: The focus after the change.
    """

    time_s: float
    source: str
    dest: str
    reason: str
    safety: bool
    focus: str | None


@dataclass(frozen=True)
class Decision:
    """What one tick decided.

    Attributes:
        time_s: The tick's time.
        phase: The phase after the tick.
        setpoint: The clamped setpoint to send; None to send nothing (suspended).
        changes: Phase changes made on this tick.
        faults: Plugin faults on this tick, one line each.
        suspended: Why the engine did nothing, or "" when it ran.
    """

    time_s: float
    phase: str
    setpoint: Setpoint | None
    changes: tuple[Change, ...] = ()
    faults: tuple[str, ...] = ()
    suspended: str = ""


def _number(value: Any) -> bool:
    """A finite real number: not a bool (True is 1 to Python, never a coordinate), not text."""
    if isinstance(value, bool):
        return False
    return isinstance(value, numbers.Real) and math.isfinite(value)


def _finite_setpoint(sp: Any) -> bool:
    if not isinstance(sp, Setpoint):
        return False
    try:
        return (_number(sp.x_m) and _number(sp.y_m) and _number(sp.z_m)
                and (sp.yaw_rad is None or _number(sp.yaw_rad))
                and (sp.speed_mps is None or _number(sp.speed_mps)))
    except (TypeError, ValueError, OverflowError):  # an int too big for a float
        return False


_NO_HISTORY = GuardState(0)


class Engine:
    """Flies a mission: guards, vote, machine, motion primitives, clamp.

    Args:
        mission: The loaded mission.
        motions: The motion primitive of each phase, built by the registry.
        tracker: The targets.

    Attributes:
        phase: The current phase: the machine's state, copied on each entry (read on every
            tick, so a plain attribute rather than a property chain into ``transitions``).
    """

    def __init__(self, mission: Mission, motions: Mapping[str, Any], tracker: Tracker) -> None:
        self.mission = mission
        self.phase = mission.initial
        self.motions = dict(motions)
        self.tracker = tracker
        self.vote = PhaseVote(mission.planner.vote_window, mission.planner.vote_majority)
        self.focus: str | None = None
        self.faults: Counter[str] = Counter()
        self.changes: list[Change] = []
        self._guard_states: list[GuardState] = []
        self._decision: PhaseDecider
        self._fresh_decision: PhaseDecider
        self._transitions: tuple[Transition, ...] = ()
        # Each phase's transitions and its two generated decisions, built once, up front (as
        # the machine is): entering a phase on a tick only looks them up.
        self._armed: dict[str, tuple[tuple[Transition, ...], PhaseDecider, PhaseDecider]] = {}
        for name in mission.phases:
            transitions = mission.transitions_from(name)
            guards = [t.guard for t in transitions]
            self._armed[name] = (transitions, compile_decision(guards),
                                 compile_decision(guards, fresh_within_s=TELEMETRY_STALE_S))
        self._phase_since = 0.0
        self._start: float | None = None
        self._now = 0.0
        self._last_tick: float | None = None
        self._last_safe: Setpoint | None = None
        self._tick_faults: list[str] = []
        self._tick_changes: list[Change] = []
        self._started_motion = False
        self.hovering: Setpoint | None = None
        self._paused = False  # a suspended or hovering tick since the last one that ran
        #: The last tick's snapshot and proposal (None when it was suspended, or proposed
        #: nothing): what the flight recorder keeps of each tick.
        self.last_snapshot: Snapshot | None = None
        self.last_proposal: Transition | None = None
        self.machine = PhaseMachine(mission, self._exit, self._enter)
        self._arm_phase(mission.initial)

    # -- state

    @property
    def finished(self) -> bool:
        """The mission is in a final phase."""
        return self.phase in self.mission.finals

    @property
    def mission_elapsed_s(self) -> float:
        """Time since the first tick."""
        return 0.0 if self._start is None else self._now - self._start

    # -- the tick

    def tick(self, now: float, state: VehicleState | None) -> Decision:
        """One planner tick at ``now`` with the vehicle's latest ``state``."""
        self._now = now
        if self._start is None:
            self._start = now
            self._phase_since = now
        self._tick_faults = []
        self._tick_changes = []
        self.last_snapshot = self.last_proposal = None
        since = self._last_tick if self._last_tick is not None else now
        self._last_tick = now
        why = self.suspended(now, state)
        if not why and self.hovering is not None:
            why = "hovering: the operator paused the mission"
        phase = self.mission.phases[self.phase]
        if phase.collect is not None and not why and not self._paused:
            # data counts while the phase flies its manoeuvre, not while it is suspended
            self.tracker.collect(phase.collect, self.focus, since, now)
        self.tracker.update(now)
        if why:
            self._paused = True
            return Decision(now, self.phase, self.hovering if state is not None and
                            state.guided and why.startswith("hovering") else None,
                            suspended=why)
        assert state is not None
        if self._paused:
            # Back after a suspension: what the guards remember (held, recently) and the
            # vote were not watched meanwhile, so they start again, as on a phase's entry.
            self._paused = False
            self._guard_states = [t.guard.new_state() if t.guard.temporal else _NO_HISTORY
                                  for t in self._transitions]
            self.vote.clear()
        self.decide(self.snapshot(now, state), fresh=True)
        setpoint = self._setpoint(now, state)
        return Decision(now, self.phase, setpoint, tuple(self._tick_changes),
                        tuple(self._tick_faults))

    def interrupted(self) -> None:
        """The run was interrupted (the companion computer restarted).

        The next tick starts again as after a suspension, its guards' histories and the vote
        cleared, and the interruption counts as no data.
        """
        self._paused = True

    def hover(self, state: VehicleState) -> Setpoint:
        """Pause the mission and hold where ``state`` says the drone is (the operator's hover).

        Until :meth:`resume` every tick sends the same hold setpoint (clamped to the fence
        like any other) and nothing else happens: no guard is evaluated, no motion stepped.
        Returns the hold setpoint.
        """
        hold = Setpoint(state.x_m, state.y_m, state.z_m, yaw_rad=state.yaw_rad,
                        transit=not self.mission.field.contains(state.x_m, state.y_m))
        self.hovering = clamp(hold, self.mission.field, margin_m=FENCE_MARGIN_M,
                              vertical_margin_m=FENCE_VERTICAL_MARGIN_M)
        return self.hovering

    def resume(self) -> bool:
        """End a hover; whether there was one. The phase's motion carries on from here."""
        was, self.hovering = self.hovering is not None, None
        return was

    def decide(self, snapshot: Snapshot, *, fresh: bool = False) -> Transition | None:
        """The phase decision on ``snapshot``: guards, vote, and the transition if one fires.

        Every guard of the current phase is evaluated, in order, so that temporal guards see
        every tick; the first true one is the proposal. The guards run as one generated
        function per phase (:func:`~alligatr.mission.guards.compile_decision`), equal to
        their closures and several times faster. Returns the transition taken, if any.

        ``fresh=True`` is the promise :meth:`tick` makes for the snapshots it builds: every
        value stamped and none older than the telemetry bound (it suspends itself otherwise),
        so no signal's staleness check can fail and they are left out.
        """
        self._now = snapshot.time_s
        self.last_snapshot = snapshot
        first = (self._fresh_decision if fresh else self._decision)(snapshot, self._guard_states)
        if first is None:  # most ticks: the vote records an abstention, nothing more
            self.last_proposal = None
            self.vote.abstain()
            return None
        self.last_proposal = proposal = self._transitions[first]
        if proposal.safety:
            self._take(proposal)
            return proposal
        winner = self.vote.propose(proposal)
        if winner is not None:
            self._take(winner)
        return winner

    def suspended(self, now: float, state: VehicleState | None) -> str:
        """Why the engine would not run on ``state`` at ``now``, or "" when it would.

        No telemetry yet, the pilot has the vehicle, or the telemetry is stale.
        """
        if state is None:
            return "no telemetry yet"
        if not state.guided:
            return f"the vehicle is in {state.mode}, not the guided mode: the pilot has it"
        age = now - state.time_s
        if not age <= TELEMETRY_STALE_S:  # NaN too: a time that is not one is not fresh
            return f"telemetry is {age:.1f} s old"
        return ""

    def _take(self, t: Transition) -> None:
        self.machine.fire(t)

    # -- the machine's callbacks

    def _exit(self, phase: str, t: Transition) -> None:
        motion = self.motions.get(phase)
        if motion is not None and self._started_motion:
            try:
                motion.stop()
            except BaseException as exc:  # sys.exit too: a plugin cannot end the run
                if not plugins_fault(exc):
                    raise
                self._fault(self.mission.phases[phase].motion.name, "stop", exc)
        self._started_motion = False

    def _enter(self, phase: str, t: Transition) -> None:
        self.phase = phase
        if t.focus is not None:
            self.focus = (self.tracker.next_target(self._now) if t.focus == "next_target"
                          else t.focus)
        change = Change(self._now, t.source, phase, t.name if t.safety and t.name else t.when,
                        t.safety, self.focus)
        self.changes.append(change)
        self._tick_changes.append(change)
        self._arm_phase(phase)
        self._phase_since = self._now

    def _arm_phase(self, phase: str) -> None:
        self._transitions, self._decision, self._fresh_decision = self._armed[phase]
        # A fresh history for each guard that remembers (held, recently); the others have
        # nothing to remember and share one empty state.
        self._guard_states = [t.guard.new_state() if t.guard.temporal else _NO_HISTORY
                              for t in self._transitions]
        self.vote.clear()
        self._started_motion = False

    # -- the motion primitive

    def _context(self, now: float, drone: DroneState) -> MotionContext:
        views = {}
        for name, track in self.tracker.tracks.items():
            views[name] = TargetView(name, track.x_m, track.y_m, track.vx_mps, track.vy_mps,
                                     track.in_view(now, self.tracker.settings),
                                     track.localized(self.mission))
        return MotionContext(now, drone, self.mission.field, views, self.focus,
                             self.mission.sensors)

    def _setpoint(self, now: float, state: VehicleState) -> Setpoint:
        drone = state.drone()
        phase = self.mission.phases[self.phase]
        motion = self.motions.get(self.phase)
        name = phase.motion.name
        ctx = self._context(now, drone)
        raw: Any = None
        if motion is not None:
            try:
                if not self._started_motion:
                    self._started_motion = True
                    motion.start(ctx)
                raw = motion.step(ctx)
            except BaseException as exc:  # sys.exit too: a plugin cannot end the run
                if not plugins_fault(exc):
                    raise
                self._fault(name, "step", exc)
                raw = None
            else:
                if not _finite_setpoint(raw):
                    self._tick_faults.append(f"{name}: returned {raw!r}, not a finite Setpoint")
                    self.faults[name] += 1
                    raw = None
        if raw is None:
            raw = self._last_safe or Setpoint(drone.x_m, drone.y_m, drone.z_m,
                                              transit=not self.mission.field.contains(
                                                  drone.x_m, drone.y_m))
        safe = clamp(raw, self.mission.field, margin_m=FENCE_MARGIN_M,
                     vertical_margin_m=FENCE_VERTICAL_MARGIN_M)
        self._last_safe = safe
        return safe

    def _fault(self, plugin: str, stage: str, exc: BaseException) -> None:
        self.faults[plugin] += 1
        self._tick_faults.append(f"{plugin}.{stage}: {describe_exception(exc, FAULT_TEXT_LIMIT)}")

    # -- the snapshot

    def snapshot(self, now: float, state: VehicleState) -> Snapshot:
        """Every signal's value at ``now``, stamped with when it was measured."""
        values: dict[str, float | bool] = {}
        stamps: dict[str, float] = {}
        f = self.mission.field
        x, y, z = state.x_m, state.y_m, state.z_m
        in_field = f.contains(x, y)
        in_band = f.altitude_min_m - 1e-6 <= z <= f.altitude_max_m + 1e-6
        hx, hy = f.home_m
        drone: dict[str, float | bool] = {
            "drone.x": x, "drone.y": y, "drone.altitude": z,
            "drone.speed": math.hypot(state.vx_mps, state.vy_mps),
            "drone.climb_rate": state.vz_mps,
            "drone.heading": _heading(state.yaw_rad),
            "drone.in_field": in_field, "drone.in_band": in_band,
            "drone.in_bounds": in_field and in_band,
            "drone.home_distance": math.hypot(x - hx, y - hy),
            "drone.armed": state.armed, "drone.guided": state.guided,
        }
        if state.battery is not None:
            drone["drone.battery"] = state.battery
        values.update(drone)
        stamps.update(dict.fromkeys(drone, state.time_s))
        tracker = self.tracker
        tracked: dict[str, float | bool] = {}
        xy = (x, y)
        per_target = {name: tracker.signals(name, now, xy) for name in tracker.order}
        for name, signals in per_target.items():
            for key, value in signals.items():
                tracked[f"{name}.{key}"] = value
        for alias, target in (("focus", self.focus), ("next_target", tracker.next_target(now))):
            if target is not None:
                for key, value in per_target[target].items():
                    tracked[f"{alias}.{key}"] = value
        tracked["all_localized"] = tracker.all_localized()
        tracked["targets_in_view"] = float(tracker.in_view_count(now))
        tracked["joint_time"] = tracker.joint_s
        tracked["joint_done"] = tracker.joint_s >= self.mission.collection.joint_s
        values.update(tracked)
        stamps.update(dict.fromkeys(tracked, now))
        values["phase.elapsed"] = now - self._phase_since
        values["mission.elapsed"] = self.mission_elapsed_s
        return Snapshot(now, values, stamps)


def _heading(yaw_rad: float) -> float:
    """The compass heading of an ENU yaw, in [0, 2 pi) as the catalogue promises.

    ``%`` alone can return 2 pi itself, for a yaw a hair above pi / 2.
    """
    heading = (math.pi / 2.0 - yaw_rad) % _TAU
    return 0.0 if heading >= _TAU else heading


def suspension(why: str) -> str:
    """The kind of :meth:`Engine.suspended`'s ``why``, as a run's summary counts it.

    Kept beside the words it reads. ``"no telemetry"`` (none yet, or stale: the link is
    lost), ``"with the pilot"`` (out of the guided mode) or ``"hovering"`` (the operator's
    hover).
    """
    if why.startswith("hovering"):
        return "hovering"
    if "the pilot has it" in why:
        return "with the pilot"
    return "no telemetry"
