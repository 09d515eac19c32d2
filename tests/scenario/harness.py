"""The scenario tests' harness: the reference mission's engine, driven by hand.

:class:`Drive` builds the :class:`~alligatr.engine.core.Engine` exactly as a
:class:`~alligatr.run.Run` does (one motion primitive per phase, built by the registry from the
mission's parameters, and a :class:`~alligatr.tracking.Tracker`), and then ticks it at the
mission's rate with hand-made vehicle states and synthetic observations: no world, no camera,
no vehicle.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from alligatr.api import Observation, Setpoint, VehicleState
from alligatr.engine.core import Decision, Engine
from alligatr.mission.model import Mission, Transition
from alligatr.registry import Registry
from alligatr.tracking import Tracker

MISSION_PATH = Path(__file__).resolve().parents[2] / "missions" / "alligatr.yaml"
#: The markers of the reference mission's targets.
MARKERS = {"rgv_a": 1, "rgv_b": 2}
#: Both cameras see every target they are fed (coarse and joint read primary, fine secondary).
BOTH_SENSORS = ("primary", "secondary")
#: Observation times inside each tick interval, seconds before the tick: 10 Hz, and the last
#: one 0.05 s before the tick, so a target fed on one tick is out of view (0.5 s) on the next.
FEED_OFFSETS_S = (0.45, 0.35, 0.25, 0.15, 0.05)
#: A small covariance (5 cm one-sigma).
SMALL_COV = ((0.0025, 0.0), (0.0, 0.0025))

Where = tuple[float, float] | Callable[[float], tuple[float, float]]


def build_motions(mission: Mission, registry: Registry) -> dict[str, Any]:
    """One motion primitive per phase, as a Run builds them."""
    return {name: registry.build(registry.find("motions", p.motion.name), p.motion.params)
            for name, p in mission.phases.items()}


def observation(name: str, x: float, y: float, t: float, sensor: str = "primary",
                cov: tuple[tuple[float, float], tuple[float, float]] = SMALL_COV
                ) -> Observation:
    """An observation of target ``name`` by its marker."""
    return Observation(x, y, cov, t, sensor, marker_id=MARKERS[name], source="test")


def path_to(mission: Mission, start: str, goal: str) -> list[Transition]:
    """The shortest chain of declared transitions (safety rules included) from start to goal."""
    seen = {start}
    queue: deque[tuple[str, list[Transition]]] = deque([(start, [])])
    while queue:
        phase, chain = queue.popleft()
        if phase == goal:
            return chain
        for t in mission.transitions_from(phase):
            if t.dest not in seen:
                seen.add(t.dest)
                queue.append((t.dest, [*chain, t]))
    raise AssertionError(f"no path from {start} to {goal}")


class Drive:
    """The reference mission's engine, ticked by hand at the planner's rate.

    Attributes:
        mission: The mission.
        tracker: The engine's tracker.
        engine: The engine.
        dt: The planner's period (0.5 s).
        now: The time of the last tick (or the first one's, before it).
        drone: The drone's (x, y, z) reported by :meth:`state` by default: in the field's
            centre, inside the altitude band.
        visible: The targets the cameras see on the next ticks: a fixed (x, y), or a function
            of time for a moving target.
        sensors: The sensors that see them.
        decisions: Every decision, in order.
    """

    def __init__(self, mission: Mission, registry: Registry, *, start: float = 0.0) -> None:
        self.mission = mission
        self.tracker = Tracker(mission)
        self.engine = Engine(mission, build_motions(mission, registry), self.tracker)
        self.dt = 1.0 / mission.planner.rate_hz
        self.now = start
        self._ticked = False
        cx, cy = mission.field.center_m
        self.drone = (cx, cy, 12.0)
        self.visible: dict[str, Where] = {}
        self.sensors: tuple[str, ...] = BOTH_SENSORS
        self.decisions: list[Decision] = []

    # -- setting the scene

    @property
    def phase(self) -> str:
        """The engine's phase."""
        return self.engine.phase

    def track(self, name: str) -> Any:
        """The tracker's track of ``name``."""
        return self.tracker.tracks[name]

    def force(self, phase: str, focus: str | None = None) -> None:
        """Put the engine in ``phase`` through declared transitions, with ``focus``.

        The transitions are carried out by the engine's machine (so every callback runs), and
        the changes they make are forgotten: tests read only the changes of their own ticks.
        """
        for t in path_to(self.mission, self.engine.phase, phase):
            self.engine.machine.fire(t)
        self.engine.focus = focus
        self.engine.changes.clear()
        assert self.engine.phase == phase

    def localize(self, name: str, *, coarse: bool = True, fine: bool = True) -> None:
        """Mark the coarse and/or fine data of ``name`` complete."""
        c = self.mission.collection
        if coarse:
            self.track(name).data_s["coarse"] = c.coarse_s
        if fine:
            self.track(name).data_s["fine"] = c.fine_s

    def state(self, **changes: Any) -> VehicleState:
        """A fresh, guided, armed state at the next tick's time, at ``drone`` unless told."""
        x, y, z = self.drone
        values: dict[str, Any] = {"time_s": self.next_time, "x_m": x, "y_m": y, "z_m": z,
                                  "armed": True, "mode": "GUIDED", "guided": True}
        values.update(changes)
        return VehicleState(**values)

    @property
    def next_time(self) -> float:
        """The time of the next tick."""
        return self.now + self.dt if self._ticked else self.now

    # -- ticking

    def feed(self, until: float) -> None:
        """The observations of every visible target in the tick interval ending at ``until``."""
        observations = []
        for offset in FEED_OFFSETS_S:
            t = until - offset
            for name, where in self.visible.items():
                x, y = where(t) if callable(where) else where
                observations += [observation(name, x, y, t, s) for s in self.sensors]
        self.tracker.add(observations)

    def tick(self, state: VehicleState | str | None = "default", *,
             at: float | None = None) -> Decision:
        """One planner tick: feed the visible targets, then tick with ``state``.

        Args:
            state: The vehicle's state; ``"default"`` for :meth:`state` at the tick's time.
            at: The tick's time; the next one at the planner's rate by default.
        """
        now = self.next_time if at is None else at
        if state == "default":
            state = self.state(time_s=now)
        self.feed(now)
        self.now, self._ticked = now, True
        assert state is None or isinstance(state, VehicleState)
        decision = self.engine.tick(now, state)
        self.decisions.append(decision)
        return decision

    def ticks(self, n: int) -> list[Decision]:
        """``n`` ticks with the default state (fresh, at ``drone``), one after the other."""
        return [self.tick() for _ in range(n)]

    def until(self, predicate: Callable[[Decision], bool], limit: int = 400) -> Decision:
        """Tick until a decision satisfies ``predicate``; fail after ``limit`` ticks."""
        for _ in range(limit):
            d = self.tick()
            if predicate(d):
                return d
        raise AssertionError(f"nothing satisfied the predicate in {limit} ticks "
                             f"(phase {self.phase})")


def only_change(decision: Decision) -> tuple[str, str, str]:
    """The one change a decision made, as (source, dest, reason)."""
    assert len(decision.changes) == 1, decision.changes
    c = decision.changes[0]
    assert decision.phase == c.dest
    return c.source, c.dest, c.reason


def inside_fence(mission: Mission, sp: Setpoint) -> bool:
    """The setpoint lies in the geofence, or in the transit box when it is marked transit."""
    box = mission.field.transit if sp.transit else mission.field.fence
    return all(math.isfinite(v) for v in (sp.x_m, sp.y_m, sp.z_m)) and box.contains(
        sp.x_m, sp.y_m, sp.z_m)


def moving(x0: float, y0: float, vx: float, vy: float, t0: float = 0.0
           ) -> Callable[[float], tuple[float, float]]:
    """A target driving in a straight line at (vx, vy) from (x0, y0) at t0."""
    return lambda t: (x0 + vx * (t - t0), y0 + vy * (t - t0))


def no_changes(decisions: Iterable[Decision]) -> bool:
    """None of the decisions changed the phase."""
    return not any(d.changes for d in decisions)
