"""The run loop: one mission flown over declared parts, the same loop for every kind of flight.

:meth:`Run.run` reads, in order, for each moment of the run's schedule (integer microseconds,
so frame and tick times never drift):

1. the **clock** (:class:`~alligatr.api.RunClock`) brings the run to the moment: a simulated
   vehicle and the world are stepped to it, or the autopilot's clock is waited for;
2. at a frame time, the **frame source** (:class:`~alligatr.api.FrameSource`) gives what the
   cameras due see, with the pose the vehicle reports; a frame still to be searched goes
   through the detectors of its sensor's **pipeline**
   (:class:`~alligatr.perception.pipeline.SensorPipeline`);
3. at a planner tick, the frames since the last are localized (one batched call per sensor
   and localizer) and fed to the **tracker** in time order, the operator's commands are
   carried out, the **engine** ticks, and its setpoint goes to the **vehicle**;
4. the **observers** (:class:`~alligatr.api.RunObserver`) are told of each frame,
   observation, tick, phase change, setpoint, vehicle event, operator command and fault.

Which clock, frame source and vehicle capabilities a run has is decided once, when it is
assembled (:mod:`alligatr.run.assembly`); the loop has no branch on live-or-simulated, on
the camera mode or on a plugin's name.

Every call into a plugin (detectors, localizers, motion primitives) is timed against its
budget, one planner tick (:mod:`alligatr.budgets`; :mod:`alligatr.run.faults` tells the
overruns). Nothing here reads the wall clock except through the run's clock (the pacing of
``speed``) and the timing of plugin calls, neither of which changes what happens: a seed
decides a simulated run bit for bit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol

from alligatr.api import (
    FrameSource,
    Observation,
    RunClock,
    RunObserver,
    Sighting,
    Vehicle,
    VehicleState,
)
from alligatr.budgets import Budgets, overruns_cut_short
from alligatr.engine.core import Decision, Engine, suspension
from alligatr.errors import VehicleError, describe_exception, plugins_fault
from alligatr.mission.model import Mission
from alligatr.operator import Inbox
from alligatr.registry import Registry
from alligatr.run import assembly
from alligatr.run.clocks import US as _US
from alligatr.run.faults import FaultLog
from alligatr.run.observers import Observers
from alligatr.run.operating import OperatorCommands
from alligatr.run.options import RunOptions
from alligatr.run.result import RunResult, verdict
from alligatr.run.timing import TimedMotion
from alligatr.run.vehicle import FlownVehicle
from alligatr.tracking import Tracker

__all__ = ["HOME_GRACE_S", "HOME_RADIUS_M", "LANDED_FOR_S", "TELEMETRY_PERIOD_S", "CatchUp",
           "Run", "RunParts"]

#: How long a run may go on after the time limit, to fly home: then it stops whatever happens.
HOME_GRACE_S = 90.0
#: The drone is home when it is this close to the pad, horizontally.
HOME_RADIUS_M = 1.0
#: A vehicle that had armed has landed once it reports itself disarmed for this long (a
#: disarmed copter is on the ground: autopilots disarm only there; the reported height is
#: not asked, since a barometer drifts by metres over a flight).
LANDED_FOR_S = 1.0
#: How often the mission's state goes to the ground stations (NAMED_VALUE_FLOAT), seconds.
TELEMETRY_PERIOD_S = 1.0


class CatchUp(Protocol):
    """How a resumed run catches up with its flight (:mod:`alligatr.flightdata.resume`)."""

    def catch_up(self, run: Run) -> tuple[int, int]:
        """Fly the recording again on ``run``, then hand it its own parts back.

        Returns the recorded flight's start and the moment the run goes on from
        (microseconds): the vehicle rejoined, the clock resumed.
        """
        ...


@dataclass(frozen=True)
class RunParts:
    """Parts a run is given instead of building them from its options.

    Attributes:
        vehicle: The vehicle plugin (a run given one has no simulated ground truth unless
            given ``truth`` too).
        source: Builds the frame source, given the run (its pipelines, its faults).
        clock: The run's clock.
        truth: Who keeps the ground truth the estimates are scored against.
        resume: A flight the run resumes: flown again first, then on (:class:`CatchUp`).
    """

    vehicle: Vehicle | None = None
    source: Callable[[Run], FrameSource] | None = None
    clock: RunClock | None = None
    truth: Any = None
    resume: CatchUp | None = None


def schedule(start_us: int, tick_us: int, frame_us: Mapping[str, int]
             ) -> Iterator[tuple[int, list[str], bool]]:
    """The run's moments from ``start_us``: (time, the sensors whose frame is due, a tick?).

    Each sensor takes a frame every ``frame_us[sensor]`` and the planner ticks every
    ``tick_us``, all from the start; a moment with both has the frames first.
    """
    next_frame = dict.fromkeys(frame_us, start_us)
    next_tick = start_us
    while True:
        now_us = min(next_tick, *next_frame.values())
        due = [name for name, at in next_frame.items() if at == now_us]
        for name in due:
            next_frame[name] += frame_us[name]
        tick = next_tick == now_us
        if tick:
            next_tick += tick_us
        yield now_us, due, tick


class Run:
    """A mission flown: on a simulated vehicle in a simulated world, or on a live one.

    With a simulated vehicle (the ``mock``, the default) everything is stepped by the run, as
    fast as the CPU allows. With a live one (``mavlink``: an autopilot, real or simulated)
    the run follows the autopilot's clock, and the simulated cameras see the simulated ground
    vehicles from the pose the autopilot reports, so a whole mission flies on ArduPilot
    SITL, :class:`~alligatr.sim.autopilot.SimAutopilot` or a real copter over an empty field.

    Args:
        mission: The loaded mission.
        options: How to run.
        registry: Where plugins come from.
        observers: Told of everything the run does, in this order.
        plugin_clock: What plugin calls are timed on, seconds (:func:`time.perf_counter`; a
            test hands in a clock its plugins move, so an overrun is certain and instant).
        parts: Parts given instead of built from the options (a replay's vehicle, frame
            source and clock read from a flight file; a resume's catching up).

    Attributes:
        vehicle: The vehicle plugin.
        engine: The mission's engine.
        tracker: The targets' tracks.
        world: The simulated ground vehicles.
        clock: The run's clock (its ``pace`` says how it keeps time).
        source: Where the frames come from.
        pipelines: Each sensor's detectors and localizers.
        budgets: How long each plugin call may take (``RunOptions.budgets``, or a tick).
        inbox: Where operator commands go (:class:`~alligatr.operator.Inbox`, thread-safe):
            the terminal's; a vehicle's own (a ground station's) come from the vehicle.
        time_us: The run's time, microseconds on its clock.
        state: The vehicle's state as the last tick read it (observers read this one: a
            simulated vehicle draws fresh noise for every report, so a report read for
            display would change the run).
        operator_state: The state the last tick's operator commands were carried out on
            (read before them), or None when none came.
        resuming: What a resumed run flies again first (:class:`RunParts`), or None.

    Raises:
        PluginError: A plugin the mission names cannot be built.
        ValueError: Options that do not go together (real cameras on a simulated vehicle).
    """

    def __init__(self, mission: Mission, options: RunOptions | None = None,
                 registry: Registry | None = None, *, observers: Iterable[RunObserver] = (),
                 plugin_clock: Callable[[], float] = time.perf_counter,
                 parts: RunParts | None = None) -> None:
        self.mission = mission
        self.options = o = options or RunOptions()
        self.registry = registry = registry or Registry()
        given = parts or RunParts()
        self.inbox = Inbox()
        self.time_us = self._start_us = 0
        self.state: VehicleState | None = None
        self.operator_state: VehicleState | None = None
        self.vehicle = given.vehicle or assembly.build_vehicle(registry, o)
        self._vehicle = FlownVehicle(self.vehicle)
        self.world = assembly.build_world(mission, o)
        self.budgets = o.budgets or Budgets.per_tick(mission.planner.rate_hz)
        self.truth = given.truth if given.truth is not None else (
            None if given.vehicle is not None else assembly.build_truth(o, self.world))
        self.resuming = given.resume
        self.observers = Observers([*([self.truth] if self.truth else []), *observers])
        self.faults = FaultLog(lambda: self.time_us / _US, self.observers.on_fault,
                               self._vehicle.status)
        motions = {name: TimedMotion(p.motion.name, assembly.build(registry, p.motion),
                                     self.budgets.motion_s, plugin_clock,
                                     lambda: self.time_us / _US, lambda f: self.faults.add([f]))
                   for name, p in mission.phases.items()}
        self.tracker = Tracker(mission)
        self.engine = Engine(mission, motions, self.tracker)
        self.cameras, self.pipelines = assembly.build_pipelines(mission, o, registry,
                                                                self.budgets, plugin_clock)
        self.source = given.source(self) if given.source is not None else \
            assembly.build_source(mission, o, self.vehicle, self.world, self.cameras,
                                  self.pipelines, self.faults)
        self.clock = given.clock or assembly.build_clock(o, self.vehicle, self.world)
        self.operator = OperatorCommands(mission, self.engine, self._vehicle, self.inbox,
                                         self.observers.on_operator)
        self._sightings: list[Sighting] = []  # since the last tick
        self._failure = ""  # the vehicle's word that the flight cannot go on
        self._stopped = ""  # why the loop stopped: home, landed, limit, aborted, failure
        self._finished_at: float | None = None  # when the mission reached a final phase
        self._armed_seen = False
        self._disarmed_at: float | None = None
        self._next_telemetry = -math.inf
        # Per phase, suspended seconds by kind (RunResult.suspended), and the last tick's time.
        self._suspended: dict[str, dict[str, float]] = {}
        self._last_tick_s: float | None = None
        self._was_guided = False  # the vehicle took the engine's setpoints at the last tick

    @property
    def stopped(self) -> str:
        """Why the loop stopped (home, landed, limit, aborted, failure), or "" before then."""
        return self._stopped

    @property
    def vehicle_cause(self) -> str:
        """What took the vehicle from the mission (a lost link, the pilot), or ""."""
        return self._vehicle.cause()

    @property
    def start_s(self) -> float:
        """When the run's first tick was, on its clock (0, or the autopilot's clock then)."""
        return self._start_us / _US

    # -- the loop

    def run(self) -> RunResult:
        """Fly until the mission ends and the drone is home (or the time runs out)."""
        wall0 = time.monotonic()
        interrupted = False
        self.observers.on_start(self)
        try:
            # The vehicle is connected and checked, the cameras open, the operator says
            # start (with wait_start), and only then does it arm and take off: nothing that
            # can fail before the flight fails with the propellers turning.
            self._vehicle.prepare(self.mission)  # VehicleError: nothing answers, a refusal
            self.source.open()  # CaptureError: a camera that will not open
            if not self.options.wait_start or self.operator.wait_for_start(self._events):
                self._fly()  # (else the operator aborted before the launch)
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt) and not plugins_fault(exc):
                interrupted = True  # the operator's Ctrl-C, or a termination signal
                self._emergency("interrupted")
                # A plugin call it cut short had run past its budget: the stall it ended.
                self.faults.add(overruns_cut_short(exc))
                self.faults.tell_overruns()
            else:
                self._emergency(f"the run failed ({type(exc).__name__})")
                if isinstance(exc, (SystemExit, KeyboardInterrupt)):
                    # Out of the vehicle plugin (the others' are contained as faults): it
                    # cannot end the run as a success, nor pass for the operator's Ctrl-C.
                    raise VehicleError(f"the vehicle plugin ended the run: "
                                       f"{describe_exception(exc)}") from exc
                raise
        finally:
            self._vehicle.close()  # first: its stream and watchdog stop with it
            self.source.close()
        result = self._result(time.monotonic() - wall0, self._finished_at, interrupted)
        self.observers.on_end(result, self)
        return result

    def _fly(self) -> None:
        """Launch (or resume), then the loop, moment by moment, until a reason to stop."""
        mission, vehicle = self.mission, self._vehicle
        if self.resuming is None:
            vehicle.launch()
            start_us = first_us = self.clock.start_us()
        else:  # the recorded flight flown again to its last tick, then on from there
            start_us, first_us = self.resuming.catch_up(self)
        vehicle.status(f"alligatr: {mission.name} flying, phase {self.engine.phase}")
        self.time_us, self._start_us = first_us, start_us
        self.operator.start_s = start_us / _US
        self.fly_moments(first_us, skip_first=self.resuming is not None)
        self.faults.flush()
        if vehicle.finish():
            self._events()

    def rejoin(self, state: VehicleState) -> None:
        """Take the vehicle back where a resumed flight left it (see ``FlownVehicle.rejoin``)."""
        self._vehicle.rejoin(state)

    def catch_up_with(self, parts: RunParts, start_us: int, until_us: int,
                      quiet: Iterable[RunObserver] = ()) -> None:
        """Fly a recording again on this run, with ``parts``, then take its own parts back.

        A resumed run's first act (:mod:`alligatr.flightdata.resume`): the engine, the
        tracker and the operator's commands go through every recorded tick from
        ``start_us`` to ``until_us``, and end as the flight left them. ``quiet`` observers
        are not told (the terminal's printer: the flight was told already).
        """
        own = (self.clock, self.source, self.vehicle)
        assert parts.clock is not None
        assert parts.source is not None
        assert parts.vehicle is not None
        self.clock, self.source = parts.clock, parts.source(self)
        self._vehicle.use(parts.vehicle)
        self._start_us = start_us
        self.operator.start_s = start_us / _US
        try:
            with self.observers.without(quiet):
                self.fly_moments(start_us, until_us=until_us)
        finally:
            self.clock, self.source = own[0], own[1]
            self._vehicle.use(own[2])
        self._stopped = self._failure = ""

    def fly_moments(self, first_us: int, *, until_us: int | None = None,
                    skip_first: bool = False) -> None:
        """The loop: each moment of the schedule from ``first_us`` until a reason to stop.

        Args:
            first_us: The schedule's first moment (the start; a resumed flight's last tick).
            until_us: Stop after the tick at this time, whatever happens (a resume's
                catching up with its recording).
            skip_first: Leave out the moment at ``first_us`` (flown already).
        """
        mission = self.mission
        tick_us = round(_US / mission.planner.rate_hz)
        frame_us = {n: round(_US / s.rate_hz) for n, s in mission.sensors.items()}
        limit_us = self._start_us + round((mission.mission_time_s + HOME_GRACE_S) * _US)
        for now_us, sensors, tick in schedule(first_us, tick_us, frame_us):
            if skip_first and now_us == first_us:
                continue
            self.clock.advance_to(now_us)
            self.time_us = now_us
            if sensors:
                self._frames(sensors, now_us / _US)
            if not tick:
                continue
            over = self._tick(now_us / _US)
            if self.engine.finished and self._finished_at is None:
                self._finished_at = now_us / _US
            self._stopped = self._stop(now_us, limit_us, over, self._finished_at is not None)
            if self._stopped or (until_us is not None and now_us >= until_us):
                break

    def _stop(self, now_us: int, limit_us: int, over: bool, finished: bool) -> str:
        """Why the run stops after this tick, or "" to go on."""
        if finished and self._home():
            return "home"
        if over:
            return "failure" if self._failure else "landed"
        if now_us >= limit_us:
            return "limit"
        aborted_at = self.operator.aborted_at
        if aborted_at is not None and now_us / _US - aborted_at > HOME_GRACE_S:
            return "aborted"
        return ""

    def _frames(self, sensors: Sequence[str], now: float) -> None:
        """The frames the ``sensors`` take at ``now``: one pose for all of them.

        The cameras are triggered together, so they share the drone's true pose and the
        vehicle's one report of it (its attitude noise drawn once for that instant).
        """
        state = self._vehicle.state()
        if state is None:
            return
        for sighting in self.source.capture(now, state, sensors):
            self.observers.on_frame(sighting)
            if sighting.frame is not None:
                detections, faults = self.pipelines[sighting.sensor].detect(sighting.frame)
                self.faults.add(faults)
                sighting = replace(sighting, detections=detections, frame=None)
            self._sightings.append(sighting)

    def _tick(self, now: float) -> bool:
        """One planner tick; whether the run is over (landed and disarmed, or failed)."""
        sightings, self._sightings = self.source.drain() + self._sightings, []
        self.observers.on_sightings(sightings, self)
        placed = self._localize(sightings)
        self.tracker.add(placed)
        self.observers.on_observations(placed, self)
        vehicle = self._vehicle
        state = vehicle.state()
        self.operator_state = None
        if self.operator.operate(now, state):
            self.operator_state = state  # what the commands were carried out on
            state = vehicle.state()  # a hand-over changes the mode
        self.state = state
        decision = self.engine.tick(now, state)
        self._count_suspended(decision, now)
        # before the vehicle's events: what a stall made it do comes after
        self.faults.ticked(state, self._was_guided)
        self._was_guided = state is not None and state.guided
        if decision.setpoint is not None and self.operator.aborted_at is None:
            vehicle.command(decision.setpoint)
            self.observers.on_setpoint(decision.setpoint)
        self._events()
        if not self._failure:
            self._failure = vehicle.failure()
            if self._failure:
                self._events()
        for line in decision.faults:
            self.faults.line(line)
        for change in decision.changes:
            focus = f" ({change.focus})" if change.focus else ""
            vehicle.status(f"alligatr: {change.source} -> {change.dest}{focus}")
            self.observers.on_change(change, self)
        self._telemetry(now)
        self.observers.on_tick(decision, self)
        return bool(self._failure) or self._landed(now, state)

    def _localize(self, sightings: Sequence[Sighting]) -> list[Observation]:
        """The sightings' observations, in time order: one batched call per sensor."""
        by_sensor: dict[str, list[tuple[Sequence[Any], Any, float]]] = {}
        for s in sightings:
            if s.detections:
                by_sensor.setdefault(s.sensor, []).append((s.detections, s.pose, s.time_s))
        placed: list[Observation] = []
        for sensor, batch in by_sensor.items():
            observations, faults = self.pipelines[sensor].locate_frames(batch)
            self.faults.add(faults)
            placed.extend(observations)
        placed.sort(key=lambda o: o.time_s)  # stable: a frame's observations keep their order
        return placed

    def _count_suspended(self, decision: Decision, now: float) -> None:
        since, self._last_tick_s = self._last_tick_s, now
        if decision.suspended and since is not None:
            kinds = self._suspended.setdefault(decision.phase, {})
            kind = suspension(decision.suspended)
            kinds[kind] = kinds.get(kind, 0.0) + (now - since)

    def _landed(self, now: float, state: VehicleState | None) -> bool:
        """Whether a vehicle that had armed has been disarmed for :data:`LANDED_FOR_S`."""
        if state is None:
            return False
        if state.armed:
            self._armed_seen, self._disarmed_at = True, None
            return False
        if not self._armed_seen:
            return False
        if self._disarmed_at is None:
            self._disarmed_at = now
        # Disarmed on the ground for a second: it has landed (one report is not enough).
        return now - self._disarmed_at >= LANDED_FOR_S

    def _home(self) -> bool:
        state = self._vehicle.state()
        if state is None:
            return False
        hx, hy = self.mission.field.home_m
        return math.hypot(state.x_m - hx, state.y_m - hy) <= HOME_RADIUS_M and math.hypot(
            state.vx_mps, state.vy_mps) < 0.2

    def _telemetry(self, now: float) -> None:
        """The mission's state as NAMED_VALUE_FLOATs, once a second (docs/flying.md)."""
        if not self._vehicle.has_ground_link or now < self._next_telemetry:
            return
        self._next_telemetry = now + TELEMETRY_PERIOD_S
        engine, mission = self.engine, self.mission
        focus = mission.targets.get(engine.focus) if engine.focus is not None else None
        values = {"phase": float(list(mission.phases).index(engine.phase)),
                  "focus": float(focus.index + 1 if focus is not None else 0),
                  "hover": float(engine.hovering is not None),
                  "elapsed": engine.mission_elapsed_s,
                  "joint": self.tracker.joint_s}
        for name, track in self.tracker.tracks.items():
            key = f"t{mission.targets[name].index + 1}"
            values[f"{key}_coarse"] = track.data_s["coarse"]
            values[f"{key}_fine"] = track.data_s["fine"]
            if track.x_m is not None and track.y_m is not None:
                values[f"{key}_x"], values[f"{key}_y"] = track.x_m, track.y_m
        self._vehicle.telemetry(values)

    def _events(self) -> None:
        for line in self._vehicle.events():
            self.observers.on_vehicle_event(line)

    def _emergency(self, why: str) -> None:
        """A live vehicle's last act when the run ends badly (see MavlinkVehicle.emergency)."""
        if self._vehicle.emergency(why):
            self._events()

    def _result(self, wall_s: float, finished_at: float | None,
                interrupted: bool) -> RunResult:
        from alligatr.sim.scoring import target_report

        paths = self.truth.paths if self.truth is not None else {}
        reports = tuple(target_report(name, self.tracker.tracks[name], paths.get(name, []))
                        for name in self.tracker.order)
        return verdict(
            self.mission, self.engine, self.tracker, start_s=self.start_s,
            end_s=self.time_us / _US, finished_at=finished_at, interrupted=interrupted,
            failure=self._failure, stopped=self._stopped, cause=self._vehicle.cause(),
            faults=self.faults, operator=self.operator, reports=reports, wall_s=wall_s,
            suspended=self._suspended, home_grace_s=HOME_GRACE_S)

