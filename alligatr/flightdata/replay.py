"""Replay: a recorded flight flown again through the tracker and the engine.

A replay is an ordinary :class:`~alligatr.run.Run` whose parts are read from a flight file
(``docs/architecture.md``: replay is a frame source and a clock read from a flight):

- :class:`ReplayClock` keeps the recorded time (the first tick's, on the flight's clock) and
  steps nothing but what it is given (a resume's simulated world);
- :class:`RecordedSightings` gives each tick the sightings the flight placed at that tick,
  detections and poses, in the order it placed them; the localizers run on them again, so
  an edited localizer shows its effect. :class:`RecordedFrames` gives the frames recorded
  with ``--record-frames`` instead, and :class:`VideoFrames` a video file's, with the pose
  recorded nearest each frame, for the mission's detectors (``replay --frames``);
- :class:`ReplayVehicle` reports, at each tick, the state the flight's tick read, carries out
  the operator's recorded commands as they were, and ends when the recording does.

With the flight's own mission every input of every tick is the flight's, and the tracker,
the engine and the motion primitives are deterministic: the replay's ticks are the flight's,
bit for bit. :class:`Comparison` watches a replay's ticks against the recorded ones and
keeps the first where they differ, with the guards that decided it and the signals they read.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, ClassVar, cast

from alligatr.api import (
    Frame,
    FrameSource,
    RunClock,
    RunObserver,
    Setpoint,
    Sighting,
    VehicleAttitude,
    VehicleState,
)
from alligatr.errors import OutputError
from alligatr.flightdata.format import (
    FORMAT,
    FORMAT_VERSION,
    attitude_from,
    camera_from,
    observation_from,
    sighting_from,
    state_from,
)
from alligatr.flightdata.reader import FlightFile

if TYPE_CHECKING:
    from alligatr.engine.core import Decision
    from alligatr.mission.model import Mission
    from alligatr.registry import Registry
    from alligatr.run.result import RunResult

__all__ = [
    "Comparison",
    "Divergence",
    "RecordedFrames",
    "RecordedSightings",
    "RecordedTruth",
    "Recording",
    "ReplayClock",
    "ReplayResult",
    "ReplayVehicle",
    "VideoFrames",
    "flight_mission",
    "replay",
]

_US = 1_000_000


class FlightFormatError(OutputError):
    """A file that is not a flight this version can read; the message says why."""


@dataclass
class Recording:
    """A flight file's records, sorted for a replay: what each tick had.

    Only what the flight recorded up to its last complete tick counts (a tick cut short by
    a crash, with some of its records and not its ``/tick``, is left out).

    Attributes:
        file: The flight file read.
        start: The first record (``/flight/start``).
        ticks: Each ``/tick`` record's data, in order.
        tick_times: Their times, seconds.
        last_tick_s: The last complete tick's time, or None for a flight without one.
        end: The ``/flight/end`` record's data, or None for a flight cut short.
    """

    file: FlightFile
    start: dict[str, Any]
    ticks: list[dict[str, Any]] = field(default_factory=list)
    tick_times: list[float] = field(default_factory=list)
    last_tick_s: float | None = None
    end: dict[str, Any] | None = None
    states: dict[float, tuple[VehicleState, VehicleState | None]] = field(default_factory=dict)
    sightings: dict[float, list[dict[str, Any]]] = field(default_factory=dict)
    operator: dict[float, list[dict[str, Any]]] = field(default_factory=dict)
    events: list[tuple[float, str]] = field(default_factory=list)
    cameras: list[tuple[float, str, dict[str, Any]]] = field(default_factory=list)
    truth: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    frames: list[tuple[float, dict[str, Any]]] = field(default_factory=list)
    observations: dict[float, list[dict[str, Any]]] = field(default_factory=dict)

    @classmethod
    def of(cls, file: FlightFile) -> Recording:
        """Sort ``file``'s records by tick.

        Raises:
            FlightFormatError: The file is not a flight of a format version this reads.
        """
        first = file.first("/flight/start")
        if first is None:
            raise FlightFormatError(f"{file.path}: no /flight/start record: not a flight "
                                    "file alligatr wrote (or its beginning is lost)")
        start = first.data
        if start.get("format") != FORMAT or start.get("version") != FORMAT_VERSION:
            raise FlightFormatError(
                f"{file.path}: a flight of format {start.get('format')!r} version "
                f"{start.get('version')!r}; this alligatr reads {FORMAT!r} version "
                f"{FORMAT_VERSION}: replay it with the alligatr that flew it")
        r = cls(file, start)
        ticks = file.topic("/tick")
        r.ticks = [t.data for t in ticks]
        r.tick_times = [t.data["time_s"] for t in ticks]
        r.last_tick_s = r.tick_times[-1] if r.tick_times else None
        last = math.inf if r.last_tick_s is None else r.last_tick_s
        for rec in file.records:
            d, topic = rec.data, rec.topic
            if topic == "/telemetry" and d["tick_s"] <= last:
                before = d.get("operator_state")
                r.states[d["tick_s"]] = (state_from(d["state"]),
                                         None if before is None else state_from(before))
            elif topic == "/sightings" and d["tick_s"] <= last:
                r.sightings.setdefault(d["tick_s"], []).extend(d["sightings"])
            elif topic == "/observations" and d["time_s"] <= last:
                r.observations[d["time_s"]] = d["observations"]
            elif topic == "/operator" and d["time_s"] <= last:
                r.operator.setdefault(d["time_s"], []).append(d)
            elif topic == "/vehicle/event" and d["time_s"] <= last:
                r.events.append((d["time_s"], d["line"]))
            elif topic == "/camera" and d["time_s"] <= last:
                r.cameras.append((d["time_s"], d["sensor"], d["model"]))
            elif topic == "/truth" and d["time_s"] <= last:
                for name, (x, y) in d["vehicles"].items():
                    r.truth.setdefault(name, []).append((d["time_s"], x, y))
            elif topic == "/frame":
                r.frames.append((d["time_s"], d))
            elif topic == "/flight/end":
                r.end = d
        return r

    @property
    def first_tick_us(self) -> int:
        """The first tick's time, microseconds (the flight's start on its clock)."""
        return round(self.tick_times[0] * _US) if self.tick_times else 0

    def tick_at(self, time_s: float) -> dict[str, Any] | None:
        """The recorded tick at ``time_s``, or the last before it (None before the first)."""
        i = bisect.bisect_right(self.tick_times, time_s + 1e-9) - 1
        return self.ticks[i] if i >= 0 else None

    @property
    def has_headings(self) -> bool:
        """Whether its observations carry the marker's heading (``heading_rad``).

        A flight recorded before alligatr placed headings has none, which is not a heading of
        None: its observations lack the field.
        """
        return any("heading_rad" in d for placed in self.observations.values() for d in placed)

    def collected(self) -> dict[str, dict[str, list[Any]]]:
        """Each target's observations of each kind, as the flight's tracker kept them."""
        out: dict[str, dict[str, list[Any]]] = {}
        for tick in self.ticks:
            placed = self.observations.get(tick["time_s"], [])
            for name, kinds in tick["collected"].items():
                for kind, indexes in kinds.items():
                    out.setdefault(name, {}).setdefault(kind, []).extend(
                        observation_from(placed[i]) for i in indexes if 0 <= i < len(placed))
        return out


def flight_mission(recording: Recording, registry: Registry | None = None) -> Mission:
    """The mission the flight flew, loaded from the text it recorded.

    Raises:
        FlightFormatError: The recorded mission no longer loads (a plugin it names is gone).
    """
    from alligatr.validation import validate_text

    m = recording.start["mission"]
    result = validate_text(m["text"], m["path"], registry)
    if result.mission is None:
        first = result.errors[0] if result.errors else None
        raise FlightFormatError(
            f"{recording.file.path}: the mission it recorded ({m['path']}) does not load here"
            + (f": {first.message}" if first is not None else "")
            + ": install the plugins it flew with, or replay it under --mission FILE")
    return result.mission


class ReplayClock(RunClock):
    """A recorded flight's time: its first tick, then each moment as the run asks.

    Args:
        start_us: The recorded first tick's time, microseconds.
        steppers: What moves with the replayed time (a resume's simulated world).
    """

    pace = "replayed from a flight file"

    def __init__(self, start_us: int, steppers: Sequence[Any] = ()) -> None:
        self._start_us = start_us
        self.now_us = start_us
        self._steppers = tuple(steppers)

    def start_us(self) -> int:
        """The recorded first tick."""
        self.now_us = self._start_us
        return self._start_us

    def advance_to(self, time_us: int) -> None:
        """At once: the recording has happened already."""
        if time_us <= self.now_us:
            return
        dt = (time_us - self.now_us) / _US
        self.now_us = time_us
        for step in self._steppers:
            step(dt)


class RecordedSightings(FrameSource):
    """Each tick's recorded sightings, detections and poses, for the localizers again.

    Args:
        recording: The flight.
        pipelines: The run's sensor pipelines, whose camera models follow the recorded ones.
        clock: The replay's clock, which says which tick it is.
    """

    def __init__(self, recording: Recording, pipelines: Mapping[str, Any],
                 clock: ReplayClock) -> None:
        self._times = sorted(recording.sightings)
        self._by_tick = recording.sightings
        self._cameras = list(recording.cameras)
        self._pipelines = pipelines
        self._clock = clock
        self._next = 0

    def drain(self) -> list[Sighting]:
        """The sightings the flight placed at the ticks up to this one, in its order."""
        until_s = self._clock.now_us / _US + 1e-9
        while self._cameras and self._cameras[0][0] <= until_s:
            _, sensor, model = self._cameras.pop(0)
            if sensor in self._pipelines:
                self._pipelines[sensor].camera = camera_from(model)
        out: list[Sighting] = []
        times = self._times
        while self._next < len(times) and times[self._next] <= until_s:
            for d in self._by_tick[times[self._next]]:
                if d["sensor"] in self._pipelines:
                    out.append(sighting_from(d))
            self._next += 1
        return out


class RecordedFrames(FrameSource):
    """The frames a flight recorded (``--record-frames``), for the mission's detectors.

    Each frame is given at the first frame time of the run at or after its own, with the
    pose it was recorded with.
    """

    def __init__(self, recording: Recording, sensors: Iterable[str]) -> None:
        wanted = set(sensors)
        self._frames = [(t, d) for t, d in sorted(recording.frames, key=lambda f: f[0])
                        if d["frame_id"] in wanted]
        self._next = 0
        if not self._frames:
            raise FlightFormatError(
                f"{recording.file.path}: no frames recorded (fly with --record-frames 2Hz "
                "and --camera render), or give a video: --frames VIDEO")

    def capture(self, time_s: float, state: VehicleState,
                sensors: Sequence[str]) -> list[Sighting]:
        """The recorded frames up to ``time_s``, decoded."""
        import base64

        import cv2
        import numpy as np

        out = []
        while self._next < len(self._frames) and self._frames[self._next][0] <= time_s + 1e-9:
            t, d = self._frames[self._next]
            self._next += 1
            raw = np.frombuffer(base64.b64decode(d["data"]), np.uint8)
            image: Any = cv2.imdecode(raw, cv2.IMREAD_COLOR)
            if image is None:
                continue
            sensor = d["frame_id"]
            out.append(Sighting(sensor, t, attitude_from(d["pose"]),
                                frame=Frame(image, t, sensor)))
        return out


class VideoFrames(FrameSource):
    """A video file's frames, each with the pose the flight recorded nearest its time.

    Frame ``i`` is at ``start_s + i / fps`` on the flight's clock; a frame with no recorded
    pose within 0.3 s is skipped.

    Args:
        path: The video file (anything OpenCV's VideoCapture opens).
        sensor: The sensor that filmed it.
        start_s: The flight time of its first frame.
        poses: The recorded poses, ``(time_s, pose)`` sorted by time.

    Raises:
        FlightFormatError: The video does not open.
    """

    def __init__(self, path: str, sensor: str, start_s: float,
                 poses: Sequence[tuple[float, VehicleAttitude]]) -> None:
        import cv2

        self._video = cv2.VideoCapture(path)
        if not self._video.isOpened():
            raise FlightFormatError(f"{path}: not a video OpenCV can open")
        self._fps = float(self._video.get(cv2.CAP_PROP_FPS)) or 30.0
        self._sensor, self._start_s = sensor, start_s
        self._poses = list(poses)
        self._times = [t for t, _ in self._poses]
        self._index = 0
        self._done = False

    def capture(self, time_s: float, state: VehicleState,
                sensors: Sequence[str]) -> list[Sighting]:
        """The video's frames up to ``time_s``."""
        out: list[Sighting] = []
        while not self._done and self._start_s + self._index / self._fps <= time_s + 1e-9:
            ok, image = self._video.read()
            image = cast("Any", image)
            t = self._start_s + self._index / self._fps
            self._index += 1
            if not ok:
                self._done = True
                break
            pose = self._pose_at(t)
            if pose is not None:
                out.append(Sighting(self._sensor, t, pose, frame=Frame(image, t, self._sensor)))
        return out

    def _pose_at(self, t: float) -> VehicleAttitude | None:
        i = bisect.bisect_left(self._times, t)
        near = [k for k in (i - 1, i) if 0 <= k < len(self._times)]
        if not near:
            return None
        k = min(near, key=lambda k: abs(self._times[k] - t))
        return self._poses[k][1] if abs(self._times[k] - t) <= 0.3 else None

    def close(self) -> None:
        """Release the video."""
        self._video.release()


class RecordedTruth(RunObserver):
    """The ground truth a flight recorded, for scoring a replay's estimates the same way."""

    def __init__(self, recording: Recording) -> None:
        self.paths = recording.truth


class ReplayVehicle:
    """The recorded vehicle: at each tick the state the flight's tick read.

    It carries out the operator's commands as they were carried out (an abort the flight
    refused, it refuses with the flight's reason), reports the flight's vehicle events at
    their ticks, and once the recording ends it fails the run, saying so.

    Args:
        recording: The flight.
        clock: The replay's clock, which says which tick it is.
    """

    description: ClassVar[str] = "The vehicle of a recorded flight."
    params_schema: ClassVar[Mapping[str, Any]] = {"type": "object"}

    def __init__(self, recording: Recording, clock: ReplayClock) -> None:
        self._r, self._clock = recording, clock
        self._times = sorted(recording.states)
        self._events = list(recording.events)
        self._operated_at: float | None = None
        self._outcomes: list[dict[str, Any]] = []
        self.commands: list[tuple[float, Setpoint]] = []

    # -- Vehicle

    def start(self, mission: Mission) -> None:
        """Nothing to start."""

    def connect(self, mission: Mission) -> None:
        """Nothing to connect."""

    def launch(self) -> None:
        """The recording flies already."""

    def _now(self) -> float:
        return self._clock.now_us / _US

    def state(self) -> VehicleState | None:
        """The state the flight's tick read at this time (or the last before it).

        Before the tick's operator commands are asked for, the state they were carried out
        on, when the flight recorded one.
        """
        now = self._now()
        i = bisect.bisect_right(self._times, now + 1e-9) - 1
        if i < 0:
            return None
        t = self._times[i]
        state, before = self._r.states[t]
        if before is not None and self._operated_at != t:
            return before
        return state

    def command(self, setpoint: Setpoint) -> None:
        """Kept (what the replayed engine would have sent)."""
        self.commands.append((self._now(), setpoint))

    def hold(self) -> None:
        """Nothing flies."""

    def events(self) -> list[str]:
        """The flight's vehicle events up to now."""
        now = self._now()
        out = []
        while self._events and self._events[0][0] <= now + 1e-9:
            out.append(self._events.pop(0)[1])
        return out

    def close(self) -> None:
        """Nothing to close."""

    @property
    def time_s(self) -> float:
        """The replay's time."""
        return self._now()

    # -- Launchable

    def finish(self) -> str:
        """Nothing to leave."""
        return ""

    def emergency(self, why: str) -> bool:
        """Nothing to save."""
        return False

    def failure(self) -> str:
        """Once past the last recorded tick: the recording's end."""
        last = self._r.last_tick_s
        if last is None or self._now() > last + 1e-9:
            return (f"the recording ends at {last or 0.0:.1f} s"
                    + ("" if self._r.end is not None else " (the flight was cut short)"))
        return ""

    def cause(self) -> str:
        """What took the flight's vehicle from the mission, when the recording says."""
        return "" if self._r.end is None else str(self._r.end.get("vehicle_cause", ""))

    # -- Operated and GroundLink: the operator's commands as they were

    def operator_requests(self) -> list[Any]:
        """The commands the flight carried out at this tick."""
        from alligatr.operator import Request

        now = self._now()
        i = bisect.bisect_right(self._times, now + 1e-9) - 1
        self._operated_at = self._times[i] if i >= 0 else None
        at = self._operated_at
        records = [] if at is None else [
            d for d in self._r.operator.get(at, [])
            if d["command"] != "start"]  # (a start was carried out before the first tick)
        self._outcomes = list(records)
        return [Request(d["command"], d["source"]) for d in records]

    def _outcome(self, command: str) -> dict[str, Any] | None:
        for d in self._outcomes:
            if d["command"] == command:
                self._outcomes.remove(d)
                return d
        return None

    def abort(self) -> str:
        """As the flight's abort went."""
        d = self._outcome("abort")
        return "" if d is None or d["accepted"] else str(d["outcome"])

    def release(self) -> str:
        """As the flight's manual went."""
        d = self._outcome("manual")
        return "" if d is None or d["accepted"] else str(d["outcome"])

    def resume(self) -> bool:
        """As the flight's resume went."""
        d = self._outcome("resume")
        return d is None or bool(d["accepted"])

    def status(self, text: str, severity: str = "info") -> None:
        """No ground station listens to a replay."""

    def telemetry(self, values: Mapping[str, float]) -> None:
        """No ground station listens to a replay."""


@dataclass(frozen=True)
class Divergence:
    """The first tick where a replay and its flight differ.

    Attributes:
        time_s: The tick.
        recorded: The flight's phase after it, and the transition it took ("" for none).
        replayed: The replay's.
        guards: The guards that decided it: each transition either run took or proposed at
            this tick, with the values of the signals it reads, in the flight and in the
            replay (None where a run had no value).
        why: One line saying what differs.
        votes: The phase vote's proposals at this tick (the proposed phases, oldest first),
            in the flight and in the replay: a proposal wins only with the majority.
    """

    time_s: float
    recorded: tuple[str, str]
    replayed: tuple[str, str]
    guards: tuple[tuple[str, tuple[tuple[str, Any, Any], ...]], ...]
    why: str
    votes: tuple[Any, Any] = (None, None)


class Comparison(RunObserver):
    """Watches a replay's ticks against its flight's; keeps the first divergence.

    Args:
        recording: The flight.
        mission: The mission the replay flies (its guards say which signals to show).
    """

    def __init__(self, recording: Recording, mission: Mission) -> None:
        self._r, self._mission = recording, mission
        self.divergence: Divergence | None = None
        self.ticks = 0
        self.matched = 0

    def on_tick(self, decision: Decision, run: Any) -> None:
        """Compare the tick with the flight's at the same time."""
        last = self._r.last_tick_s
        if last is None or decision.time_s > last + 1e-9:
            return  # past the recording (a flight cut short ends there): nothing to compare
        self.ticks += 1
        if self.divergence is not None:
            return
        recorded = self._r.tick_at(decision.time_s)
        if recorded is None:
            return  # before the recording's first tick
        took = _took(decision.changes)
        was = _took_recorded(recorded)
        if recorded["phase"] == decision.phase and took == was:
            self.matched += 1
            return
        snapshot = run.engine.last_snapshot
        values = {} if snapshot is None else dict(snapshot.values)
        rec_values = recorded.get("signals") or {}
        guards = []
        for text in dict.fromkeys(g for g in (
                took, was, _proposal(run.engine.last_proposal), _recorded_proposal(recorded))
                if g):
            guards.append((text, tuple((name, rec_values.get(name), values.get(name))
                                       for name in self._reads(text))))
        why = (f"the flight went {was or 'nowhere'}, the replay "
               f"{took or 'nowhere'}" if took != was else
               f"the flight was in {recorded['phase']}, the replay in {decision.phase}")
        votes = (recorded.get("vote"),
                 [None if t is None else t.dest for t in run.engine.vote.history])
        self.divergence = Divergence(decision.time_s, (recorded["phase"], was),
                                     (decision.phase, took), tuple(guards), why, votes)

    def _reads(self, text: str) -> list[str]:
        """The signals of the transition written ``text`` (``source -> dest: when``)."""
        for transitions in (self._mission.transitions_from(p) for p in self._mission.phases):
            for t in transitions:
                if _describe(t.source, t.dest, t.when) == text:
                    return sorted(t.guard.reads)
        return []


def _describe(source: str, dest: str, when: str) -> str:
    return f"{source} -> {dest}: {when}"


def _took(changes: Sequence[Any]) -> str:
    return "; ".join(_describe(c.source, c.dest, c.reason) for c in changes)


def _took_recorded(tick: Mapping[str, Any]) -> str:
    return "; ".join(_describe(c["source"], c["dest"], c["reason"]) for c in tick["changes"])


def _proposal(t: Any) -> str:
    return "" if t is None else _describe(t.source, t.dest, t.when)


def _recorded_proposal(tick: Mapping[str, Any]) -> str:
    p = tick.get("proposal")
    return "" if not p else _describe(p["source"], p["dest"], p["when"])


@dataclass(frozen=True)
class ReplayResult:
    """What a replay found.

    Attributes:
        result: The replayed run's result.
        divergence: The first tick where it differs from the flight, or None.
        ticks: Ticks replayed within the recording's span; matched: of them, equal to the
            flight's.
        recorded_ticks: Ticks the flight recorded.
        same_data: Every target's collected observations equal the flight's, in order.
        run: The replayed run (its tracker, engine, vehicle's commands).
    """

    result: RunResult
    divergence: Divergence | None
    ticks: int
    matched: int
    recorded_ticks: int
    same_data: bool
    run: Any

    @property
    def identical(self) -> bool:
        """The replay is the flight: every tick, every phase change and every datum."""
        return (self.divergence is None and self.ticks == self.recorded_ticks
                and self.same_data)


def replay(recording: Recording, mission: Mission | None = None, *,
           registry: Registry | None = None, frames: str | None = None,
           video_start_s: float | None = None,
           observers: Iterable[RunObserver] = ()) -> ReplayResult:
    """Fly ``recording`` again through the tracker and engine of ``mission`` (its own).

    Args:
        recording: The flight.
        mission: The mission to fly it under; None for the flight's own.
        registry: Where plugins come from.
        frames: None to place the recorded detections again; ``"recorded"`` to run the
            detectors on the recorded frames; a video file (``SENSOR=FILE`` for one of
            several sensors) to run them on its frames.
        video_start_s: The flight time of the video's first frame (default: the first tick).
        observers: Told of the replay as of any run (the terminal's printer).

    Raises:
        FlightFormatError: No frames to replay, a video that does not open, a sensor the
            mission does not have.
    """
    from alligatr.registry import Registry
    from alligatr.run import Run, RunOptions
    from alligatr.run.loop import RunParts

    registry = registry or Registry()
    mission = mission or flight_mission(recording, registry)
    o = recording.start["options"]
    camera = o.get("camera", "detections")
    options = RunOptions(seed=int(o.get("seed", 0)),
                         camera=camera if camera in ("detections", "render", "capture")
                         else "detections")
    clock = ReplayClock(recording.first_tick_us)
    vehicle = ReplayVehicle(recording, clock)
    source = _source(recording, mission, clock, frames, video_start_s)
    comparison = Comparison(recording, mission)
    run = Run(mission, options, registry, observers=[comparison, *observers],
              parts=RunParts(vehicle=vehicle, source=source, clock=clock,
                             truth=RecordedTruth(recording)))
    result = run.run()
    same = _same_data(recording, run)
    return ReplayResult(result, comparison.divergence, comparison.ticks, comparison.matched,
                        len(recording.ticks), same, run)


def _source(recording: Recording, mission: Mission, clock: ReplayClock, frames: str | None,
            video_start_s: float | None) -> Any:
    if frames is None:
        return lambda run: RecordedSightings(recording, run.pipelines, clock)
    if frames == "recorded":
        return lambda run: RecordedFrames(recording, mission.sensors)
    sensor, sep, path = frames.partition("=")
    if not sep:
        if len(mission.sensors) != 1:
            raise FlightFormatError(
                f"--frames {frames}: the mission has several sensors "
                f"({', '.join(mission.sensors)}): say which filmed it, as SENSOR=FILE")
        sensor, path = next(iter(mission.sensors)), frames
    if sensor not in mission.sensors:
        raise FlightFormatError(f"--frames {frames}: the mission has no sensor {sensor!r}; "
                                f"its sensors are {', '.join(mission.sensors)}")
    poses = sorted(((d["time_s"], attitude_from(d["pose"]))
                    for ds in recording.sightings.values() for d in ds
                    if d["sensor"] == sensor), key=lambda p: p[0])
    if not poses:
        poses = sorted((t, s.attitude()) for t, (s, _) in recording.states.items())
    start = video_start_s if video_start_s is not None else recording.first_tick_us / _US
    video = VideoFrames(path, sensor, start, poses)
    return lambda run: video


def _same_data(recording: Recording, run: Any) -> bool:
    """Whether the replay's tracker collected what the flight's did, one for one.

    A flight recorded before observations carried the marker's heading is held to the
    replay's observations without theirs.
    """
    recorded = recording.collected()
    headed = recording.has_headings
    for name, track in run.tracker.tracks.items():
        for kind, obs in track.collected.items():
            replayed = list(obs) if headed else [replace(o, heading_rad=None) for o in obs]
            if replayed != recorded.get(name, {}).get(kind, []):
                return False
    return True
