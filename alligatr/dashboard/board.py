"""The dashboard's picture of a flight: the flight file's records in, the page's state out.

A :class:`Board` takes the records a flight writes (the channels of
:data:`~alligatr.flightdata.format.CHANNELS`, as plain JSON data), in order, and at any moment
gives the page everything it draws (:meth:`Board.frame`): the drone, its recent track by phase,
each camera's footprint on the ground, each target's estimates with their covariance (and the
truth on a simulated flight), the current phase's transitions with each guard's value and the
signals it reads, the data gathered against the mission's thresholds, the vehicle's mode and
link, and the event log. The live dashboard feeds it the run's records as the recorder makes
them (:class:`~alligatr.flightdata.recorder.Records`); a recorded flight's dashboard feeds it
the file's, keeping a frame at every tick for the time slider. One picture, either way.

:func:`layout` is what does not change during a flight: the field, the geofence, the pad, the
phases with their colours, the thresholds and the state diagram.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from alligatr.mission.guards.runtime import GuardState, Snapshot
from alligatr.mission.model import Mission, Transition

__all__ = ["EVENTS_KEPT", "TRACK_KEPT_S", "Board", "layout"]

#: Events a frame carries, the latest last (the page keeps what it has seen).
EVENTS_KEPT = 200
#: Seconds of the drone's track a frame carries.
TRACK_KEPT_S = 120.0
#: Flight seconds between two estimates of a kind of a target's data while it grows.
_ESTIMATE_EVERY_S = 1.0
KINDS = ("coarse", "fine", "joint")


def layout(mission: Mission, *, diagram_svg: str | None = None) -> dict[str, Any]:
    """What the page draws once: the field, the fence, the pad, the phases, the thresholds.

    Args:
        mission: The mission flown.
        diagram_svg: Its state diagram (``alligatr-fsm graph``'s SVG), or None without one.
    """
    from alligatr.flightdata.package import REQUIRED_TWO_DRMS_M
    from alligatr.graph.model import KIND_COLORS, phase_colors

    f, c = mission.field, mission.collection
    return {
        "mission": mission.name,
        "description": mission.description,
        "field": {"width_m": f.width_m, "length_m": f.length_m,
                  "altitude_m": [f.altitude_min_m, f.altitude_max_m],
                  "home_m": list(f.home_m)},
        "phases": [{"name": name, "description": phase.description, "final": phase.final,
                    "color": color} for (name, phase), color in zip(
                        mission.phases.items(), phase_colors(mission).values(), strict=True)],
        "kind_colors": dict(KIND_COLORS),
        "targets": list(mission.targets),
        "sensors": list(mission.sensors),
        "thresholds_s": {"coarse": c.coarse_s, "fine": c.fine_s, "joint": c.joint_s},
        "required_two_drms_m": dict(REQUIRED_TWO_DRMS_M),
        "mission_time_s": mission.mission_time_s,
        "diagram_svg": diagram_svg,
    }


class Board:
    """A flight's state as the dashboard shows it, kept up to date record by record.

    Not thread-safe: one thread applies the records and asks for frames.

    Args:
        mission: The mission flown (its transitions' guards are evaluated on each tick's
            signals, to show their values).
        cameras: Each sensor's camera model, as the flight's first record gives it; more
            come with the flight's ``/flight/start`` record.
    """

    def __init__(self, mission: Mission, cameras: Mapping[str, Any] | None = None) -> None:
        self.mission = mission
        self._cameras: dict[str, Any] = dict(cameras or {})
        self._phase_index = {name: i for i, name in enumerate(mission.phases)}
        self.time_s = 0.0
        self.phase = mission.initial
        self.focus: str | None = None
        self.suspended = ""
        self.hovering = False
        self.drone: dict[str, Any] | None = None
        self.link_age_s: float | None = None
        self._track: collections.deque[tuple[float, float, float, int]] = collections.deque()
        self._poses: dict[str, dict[str, Any]] = {}  # sensor -> its latest frame's pose
        self.data_s: dict[str, dict[str, float]] = {name: dict.fromkeys(KINDS, 0.0)
                                                   for name in mission.targets}
        self.joint_s = 0.0
        self._observations: list[dict[str, Any]] = []  # the last tick's
        self._collected: dict[tuple[str, str], list[Any]] = collections.defaultdict(list)
        self._estimates: dict[tuple[str, str], dict[str, Any]] = {}
        self._estimated: dict[tuple[str, str], tuple[int, float]] = {}  # (count, time) of each
        self.truth: dict[str, list[float]] = {}
        self._truth_paths: dict[str, list[tuple[float, float, float]]] = (
            collections.defaultdict(list))
        self.signals: Mapping[str, Any] = {}
        self.proposal: str | None = None
        self.vote: list[str | None] = []
        self._guard_phase: str | None = None
        self._guard_states: list[GuardState] = []
        self.guards: list[dict[str, Any]] = []
        self.events: collections.deque[dict[str, Any]] = collections.deque(maxlen=EVENTS_KEPT)
        self._event_seq = 0
        self.ended: dict[str, Any] | None = None
        self.dropped = 0

    # -- records in

    def apply(self, topic: str, record: Mapping[str, Any]) -> None:
        """Take one record of ``topic`` (plain JSON data, as the flight file holds it)."""
        handle = _HANDLERS.get(topic)
        if handle is not None:
            handle(self, record)

    def apply_all(self, records: Iterable[tuple[str, Mapping[str, Any]]]) -> None:
        """Take records in order."""
        for topic, record in records:
            self.apply(topic, record)

    def event(self, time_s: float, kind: str, text: str) -> None:
        """Add a line to the event log (``kind``: phase, operator, fault, vehicle, mission)."""
        self._event_seq += 1
        self.events.append({"seq": self._event_seq, "time_s": time_s, "kind": kind,
                            "text": text})

    def _start(self, r: Mapping[str, Any]) -> None:
        for name, model in (r.get("cameras") or {}).items():
            self._cameras.setdefault(name, model)

    def _camera(self, r: Mapping[str, Any]) -> None:
        self._cameras[r["sensor"]] = r["model"]

    def _telemetry(self, r: Mapping[str, Any]) -> None:
        s = r.get("state") or {}
        tick = float(r.get("tick_s", s.get("time_s", 0.0)))
        self.link_age_s = max(0.0, tick - float(s.get("time_s", tick)))
        self.drone = {"x_m": s.get("x_m"), "y_m": s.get("y_m"), "z_m": s.get("z_m"),
                      "yaw_rad": s.get("yaw_rad"), "mode": s.get("mode"),
                      "armed": s.get("armed"), "guided": s.get("guided"),
                      "battery": s.get("battery"),
                      "speed_mps": math.hypot(s.get("vx_mps") or 0.0, s.get("vy_mps") or 0.0)}

    def _sightings(self, r: Mapping[str, Any]) -> None:
        for s in r.get("sightings") or ():
            self._poses[s["sensor"]] = s["pose"]

    def _pose(self, r: Mapping[str, Any]) -> None:
        """A frame's pose between ticks: the drone moves on the map, its footprints too."""
        pose = r.get("pose") or {}
        if r.get("sensor"):
            self._poses[r["sensor"]] = pose
        if self.drone is not None and pose.get("x_m") is not None:
            self.drone = {**self.drone, "x_m": pose["x_m"], "y_m": pose["y_m"],
                          "z_m": pose.get("altitude_m"), "yaw_rad": pose.get("yaw_rad")}
        self.time_s = max(self.time_s, float(r.get("time_s", self.time_s)))

    def _observations_record(self, r: Mapping[str, Any]) -> None:
        self._observations = list(r.get("observations") or ())

    def _tick(self, r: Mapping[str, Any]) -> None:
        now = float(r["time_s"])
        self.time_s = now
        was_suspended = self.suspended
        self.phase = r.get("phase") or self.phase
        self.focus = r.get("focus")
        self.suspended = r.get("suspended") or ""
        self.hovering = bool(r.get("hovering"))
        if self.suspended != was_suspended:
            if self.suspended:
                self.event(now, "mission", f"suspended: {self.suspended}")
            else:
                self.event(now, "mission", "the mission flies again")
        for name, kinds in (r.get("data_s") or {}).items():
            self.data_s.setdefault(name, {}).update(kinds)
        self.joint_s = float(r.get("joint_s") or 0.0)
        placed = self._observations
        for name, kinds in (r.get("collected") or {}).items():
            for kind, indexes in kinds.items():
                self._collected[(name, kind)].extend(
                    placed[i] for i in indexes if 0 <= i < len(placed))
        p = r.get("proposal")
        self.proposal = None if not p else f"{p['source']} -> {p['dest']}: {p['when']}"
        self.vote = list(r.get("vote") or ())
        self.signals = r.get("signals") or {}
        if self.drone is not None and self.drone.get("x_m") is not None:
            self._track.append((now, self.drone["x_m"], self.drone["y_m"],
                                self._phase_index.get(self.phase, -1)))
            while self._track and self._track[0][0] < now - TRACK_KEPT_S:
                self._track.popleft()
        self._evaluate_guards(now, bool(self.suspended))

    def _transition(self, r: Mapping[str, Any]) -> None:
        why = r.get("reason") or r.get("when") or ""
        self.event(float(r.get("time_s", self.time_s)), "phase",
                   f"{r.get('source')} -> {r.get('dest')}: {why}"
                   + (" (safety)" if r.get("safety") else ""))

    def _operator(self, r: Mapping[str, Any]) -> None:
        verdict = "done" if r.get("accepted") else "refused"
        self.event(float(r.get("time_s", self.time_s)), "operator",
                   f"{r.get('command')} from {r.get('source')}: {verdict}: {r.get('outcome')}")

    def _fault(self, r: Mapping[str, Any]) -> None:
        self.event(float(r.get("time_s", self.time_s)), "fault", str(r.get("line")))

    def _vehicle_event(self, r: Mapping[str, Any]) -> None:
        self.event(float(r.get("time_s", self.time_s)), "vehicle", str(r.get("line")))

    def _truth(self, r: Mapping[str, Any]) -> None:
        now = float(r.get("time_s", self.time_s))
        for name, xy in (r.get("vehicles") or {}).items():
            self.truth[name] = list(xy)
            self._truth_paths[name].append((now, float(xy[0]), float(xy[1])))

    def _end(self, r: Mapping[str, Any]) -> None:
        self.ended = {"success": bool(r.get("success")), "cause": r.get("cause") or "",
                      "stopped": r.get("stopped") or "", "time_s": r.get("time_s")}
        verdict = "SUCCESS" if r.get("success") else "FAILED"
        self.event(float(r.get("time_s", self.time_s)), "mission",
                   f"the mission ended: {verdict}" + (f" ({r['cause']})" if r.get("cause")
                                                      else ""))
        self._refresh_estimates(final=True)

    # -- the guards

    def _evaluate_guards(self, now: float, suspended: bool) -> None:
        """Each transition of the phase on the tick's signals, as the engine evaluates them.

        The guards' histories (``held``, ``recently``) start again when the phase is entered
        and after a suspension, as the engine's do, so a value shown is the engine's.
        """
        transitions = self.mission.transitions_from(self.phase) if (
            self.phase in self.mission.phases) else ()
        if self._guard_phase != self.phase or suspended:
            self._guard_phase = None if suspended else self.phase
            self._guard_states = [t.guard.new_state() for t in transitions]
        snapshot = Snapshot.at(now, self.signals)
        out = []
        for t, state in zip(transitions, self._guard_states, strict=True):
            value = None if suspended or not self.signals else t.guard(snapshot, state)
            out.append(_guard_row(t, value, self.signals))
        self.guards = out

    # -- the estimates

    def _refresh_estimates(self, *, final: bool = False) -> None:
        """Estimate each kind of each target's data that grew (at most once a flight second).

        ``final``: every kind again, whatever it did, as the data package estimates them at
        the flight's end (the truth's path has grown since: it says where the target stood).
        """
        for key, observations in self._collected.items():
            count = len(observations)
            last = self._estimated.get(key)
            if not final and last is not None and (
                    last[0] == count or self.time_s - last[1] < _ESTIMATE_EVERY_S):
                continue
            self._estimated[key] = (count, self.time_s)
            found = _estimate(observations, self._truth_paths.get(key[0], ()))
            if found is None:
                self._estimates.pop(key, None)
            else:
                self._estimates[key] = found

    # -- the page's state out

    def frame(self) -> dict[str, Any]:
        """Everything the page shows now, as JSON-able data."""
        self._refresh_estimates()
        targets = {}
        for name in self.mission.targets:
            estimates = {kind: self._estimates[(name, kind)] for kind in KINDS
                         if (name, kind) in self._estimates}
            targets[name] = {"data_s": dict(self.data_s.get(name, {})), "estimates": estimates,
                             "truth": self.truth.get(name),
                             "observations": {k: len(self._collected.get((name, k), ()))
                                              for k in KINDS}}
        return {
            "time_s": self.time_s, "phase": self.phase, "focus": self.focus,
            "suspended": self.suspended, "hovering": self.hovering,
            "status": self.status(), "drone": self.drone, "link_age_s": self.link_age_s,
            "track": [[round(x, 2), round(y, 2), i] for _, x, y, i in self._track],
            "footprints": self._footprints(), "targets": targets, "joint_s": self.joint_s,
            "guards": self.guards, "proposal": self.proposal, "vote": self.vote,
            "events": list(self.events), "ended": self.ended, "dropped": self.dropped,
        }

    def status(self) -> dict[str, str]:
        """One line of what the mission is doing, and its kind (the page's banner colour).

        ``ended``, ``pilot`` (suspended: the pilot has the copter), ``link`` (telemetry lost
        or stale), ``hover`` (the operator's hover), ``waiting`` (no tick yet) or ``flying``.
        """
        from alligatr.engine.core import suspension

        if self.ended is not None:
            verdict = "SUCCESS" if self.ended["success"] else "FAILED"
            cause = self.ended.get("cause")
            return {"kind": "ended",
                    "text": f"mission ended: {verdict}" + (f": {cause}" if cause else "")}
        if self.suspended:
            kind = suspension(self.suspended)
            if kind == "with the pilot":
                return {"kind": "pilot", "text": "SUSPENDED: the pilot has the copter "
                        f"({self.suspended}); resume once it is back in GUIDED"}
            if kind == "hovering":
                return {"kind": "hover", "text": "HOVERING: the operator paused the mission; "
                        "resume to go on"}
            return {"kind": "link", "text": f"LINK LOST: {self.suspended}"}
        if self.drone is None:
            return {"kind": "waiting", "text": "waiting for the vehicle"}
        return {"kind": "flying", "text": f"flying {self.phase}"}

    def _footprints(self) -> dict[str, list[list[float]]]:
        out = {}
        for sensor, pose in self._poses.items():
            model = self._cameras.get(sensor)
            if model is not None:
                corners = footprint(model, pose)
                if corners:
                    out[sensor] = corners
        return out


def _guard_row(t: Transition, value: bool | None,
               signals: Mapping[str, Any]) -> dict[str, Any]:
    return {"to": t.dest, "when": t.when, "safety": t.safety, "name": t.name,
            "value": value,
            "signals": [[name, _shown(signals.get(name))] for name in sorted(t.guard.reads)]}


def _shown(value: Any) -> Any:
    if isinstance(value, float):
        return round(value, 3) if math.isfinite(value) else None
    return value


def _estimate(observations: Sequence[Mapping[str, Any]],
              truth: Sequence[tuple[float, float, float]]) -> dict[str, Any] | None:
    """A kind's estimate, as the run's summary and the data package make it."""
    from alligatr.flightdata.format import observation_from
    from alligatr.sim.scoring import estimate_kind

    found = estimate_kind([observation_from(o) for o in observations], truth)
    if found is None:
        return None
    est = found.estimate
    return {"x_m": est.x_m, "y_m": est.y_m,
            "covariance_m2": [list(row) for row in est.covariance_m2],
            "two_drms_m": est.two_drms_m, "model": found.model, "used": len(found.observations),
            "error_m": found.error_m}


def footprint(model: Mapping[str, Any], pose: Mapping[str, Any]) -> list[list[float]] | None:
    """Where the image's four corners meet flat ground, (x, y) each; None above the horizon.

    Args:
        model: The camera, as a record holds it.
        pose: The frame's pose, as a record holds it.
    """
    import numpy as np

    from alligatr.flightdata.format import camera_from

    camera = camera_from(model)
    altitude = pose.get("altitude_m")
    if altitude is None or not altitude > 0.0:
        return None
    w, h = float(camera.width_px), float(camera.height_px)
    corners = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    n = camera.undistort(corners)
    rays = np.column_stack([n, np.ones(4)])
    d = rays @ camera.camera_to_enu(pose["roll_rad"], pose["pitch_rad"], pose["yaw_rad"]).T
    if not (d[:, 2] < -1e-6).all():
        return None
    g = d[:, :2] / -d[:, 2:3] * altitude
    return [[round(float(pose["x_m"] + gx), 2), round(float(pose["y_m"] + gy), 2)]
            for gx, gy in g]


_HANDLERS = {
    "/flight/start": Board._start,
    "/camera": Board._camera,
    "/telemetry": Board._telemetry,
    "/sightings": Board._sightings,
    "/pose": Board._pose,
    "/observations": Board._observations_record,
    "/tick": Board._tick,
    "/transition": Board._transition,
    "/operator": Board._operator,
    "/fault": Board._fault,
    "/vehicle/event": Board._vehicle_event,
    "/truth": Board._truth,
    "/flight/end": Board._end,
}
