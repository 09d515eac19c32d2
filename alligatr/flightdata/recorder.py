"""The flight recorder: a run observer that keeps everything a flight does in its flight file.

:class:`Recorder` turns each of the run's events into a record of :data:`~.format.CHANNELS`
and hands it to a :class:`~.writer.FlightWriter`, which encodes it (orjson, the frozen
dataclasses of sightings, observations and setpoints as they are) and writes it on its own
thread, syncing to disk at least every 250 ms and at once after a safety event (a safety
transition, a fault, an operator command, a vehicle's event). A full queue drops (counted,
and told in the file as a dropout record), it never waits: the recorder never holds the
planner up.

A recording that fails (a full disk, a write error) is a fault told in flight, to the
terminal and the ground stations, and the flight flies on; the run's result then says its
data were not all saved (:attr:`Recorder.error`).
"""

from __future__ import annotations

import base64
import contextlib
import datetime as _dt
import hashlib
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from alligatr.api import Observation, Parametrized, RunObserver, Setpoint, Sighting
from alligatr.errors import OutputError
from alligatr.flightdata.format import (
    CHANNELS,
    FORMAT,
    FORMAT_VERSION,
    plain,
    to_camera,
    to_state,
)
from alligatr.flightdata.writer import FlightWriter, WriterStats

if TYPE_CHECKING:
    from alligatr.engine.core import Change, Decision
    from alligatr.operator import Record
    from alligatr.run.result import RunResult

__all__ = ["FLIGHTS_ENV", "Recorder", "Records", "default_path", "free_bytes_needed"]

#: The environment variable naming where flights go by default (``flights`` in the current
#: directory otherwise).
FLIGHTS_ENV = "ALLIGATR_FLIGHTS"
_US = 1_000_000
#: Bytes a flight file takes per second of flight, at most, without frames: a generous bound
#: on what the reference mission writes (measured: about 23 kB/s with two 30 fps cameras).
_BYTES_PER_S = 100_000
#: ... and per recorded frame (a 1280 x 720 JPEG at quality 90, in base64).
_BYTES_PER_FRAME = 400_000
#: The JPEG quality of recorded frames.
JPEG_QUALITY = 90


def default_path(mission_name: str, now: _dt.datetime | None = None) -> Path:
    """Where a run's flight goes when ``--record`` is not given: a new file under flights/.

    ``flights/<mission>-<UTC date and time>.mcap`` (the directory from ``$ALLIGATR_FLIGHTS``
    when set), with ``-2``, ``-3`` ... when that name is taken.
    """
    now = now or _dt.datetime.now(_dt.timezone.utc)
    base = Path(os.environ.get(FLIGHTS_ENV) or "flights")
    stem = f"{mission_name}-{now.strftime('%Y%m%d-%H%M%S')}"
    path, n = base / f"{stem}.mcap", 1
    while path.exists():
        n += 1
        path = base / f"{stem}-{n}.mcap"
    return path


def free_bytes_needed(mission_time_s: float, frames_hz: float | None, cameras: int = 1) -> int:
    """The free space a flight of ``mission_time_s`` needs, with its grace, at most."""
    seconds = mission_time_s + 120.0
    per_s = _BYTES_PER_S + (frames_hz or 0.0) * _BYTES_PER_FRAME * max(cameras, 1)
    return int(seconds * per_s)


class Records(RunObserver):
    """Every event of a run as the flight file's record, handed to :meth:`put`.

    The flight recorder and the dashboard's feed make their records here, alike; a subclass
    says where a record goes. A record's dict may hold the run's frozen dataclasses
    (sightings, observations, setpoints), encoded later by whoever takes it: nothing in it
    changes after :meth:`put`.

    Args:
        frames_hz: The rate of camera frames recorded, told in the flight's first record.
        resumed: For a resumed flight, what it resumes (``path``, ``last_sequence``,
            ``time_s``), told in its first record.
    """

    def __init__(self, *, frames_hz: float | None = None,
                 resumed: dict[str, Any] | None = None) -> None:
        self.frames_hz = frames_hz
        self._resumed = resumed
        self._run: Any = None
        self._tick_index: dict[int, int] = {}  # id(observation) -> index in the tick's list
        self._lengths: dict[tuple[str, str], int] = {}
        self._params_told = False
        self._cameras: dict[str, Any] = {}

    def put(self, topic: str, time_s: float, data: dict[str, Any], *,
            urgent: bool = False) -> object:
        """Take one record of ``topic`` at ``time_s``; ``urgent`` for a safety event."""
        raise NotImplementedError

    # -- the run's events

    def on_start(self, run: Any) -> None:
        """The flight's first record: the mission, the options, plugins, cameras."""
        self._run = run
        self.put("/flight/start", 0.0, self._start_record(run), urgent=True)

    def on_sightings(self, sightings: Sequence[Sighting], run: Any) -> None:
        """The tick's sightings as the localizers get them; a sensor's new camera first."""
        now = run.time_us / _US
        put = self.put
        for sensor, pipeline in run.pipelines.items():
            if pipeline.camera is not self._cameras.get(sensor, pipeline.camera):
                put("/camera", now, {"time_s": now, "sensor": sensor,
                                     "model": to_camera(pipeline.camera)})
            self._cameras[sensor] = pipeline.camera
        if sightings:  # (frozen dataclasses: the taker encodes them)
            put("/sightings", now, {"tick_s": now, "sightings": list(sightings)})

    def on_observations(self, observations: Sequence[Observation], run: Any) -> None:
        """The tick's observations; what the data package holds is noted to tell it later."""
        now = run.time_us / _US
        self.put("/observations", now, {"time_s": now, "observations": list(observations)})
        self._tick_index = {id(o): i for i, o in enumerate(observations)}
        self._lengths = {(name, kind): len(obs) for name, track in run.tracker.tracks.items()
                         for kind, obs in track.collected.items()}

    def on_tick(self, decision: Decision, run: Any) -> None:
        """The tick: the state it read, the signals, the proposal, the vote, the phase."""
        now = decision.time_s
        put = self.put
        if run.state is not None:
            record = {"tick_s": now, "state": to_state(run.state)}
            if run.operator_state is not None:
                record["operator_state"] = to_state(run.operator_state)
            put("/telemetry", now, record)
        engine, tracker = run.engine, run.tracker
        snapshot, proposal = engine.last_snapshot, engine.last_proposal
        tick: dict[str, Any] = {
            "time_s": now, "phase": decision.phase, "focus": engine.focus,
            "suspended": decision.suspended,
            "proposal": None if proposal is None else {
                "source": proposal.source, "dest": proposal.dest, "when": proposal.when,
                "name": proposal.name, "safety": proposal.safety},
            "vote": [None if t is None else t.dest for t in engine.vote.history],
            "changes": [{"source": c.source, "dest": c.dest, "reason": c.reason}
                        for c in decision.changes],
            "setpoint": decision.setpoint,
            "faults": list(decision.faults),
            "data_s": {name: dict(t.data_s) for name, t in tracker.tracks.items()},
            "joint_s": tracker.joint_s,
            "collected": self._collected(tracker),
            "hovering": engine.hovering is not None,
        }
        if snapshot is not None:
            tick["signals"] = snapshot.values
        put("/tick", now, tick)
        if run.truth is not None:
            put("/truth", now, {"time_s": now, "vehicles": {
                v.name: [v.x_m, v.y_m] for v in run.world.vehicles}})
        if not self._params_told:
            self._params_told = True
            if isinstance(run.vehicle, Parametrized):
                put("/autopilot/params", now, {"time_s": now,
                                               "params": dict(run.vehicle.parameters())})

    def on_change(self, change: Change, run: Any) -> None:
        """A phase change with the guard that fired (urgent when a safety one)."""
        self.put("/transition", change.time_s, plain(change), urgent=change.safety)

    def on_setpoint(self, setpoint: Setpoint) -> None:
        """A setpoint sent."""
        now = self._now()
        self.put("/setpoint", now, {"time_s": now, "setpoint": setpoint})

    def on_vehicle_event(self, line: str) -> None:
        """A vehicle's event (urgent)."""
        now = self._now()
        self.put("/vehicle/event", now, {"time_s": now, "line": line}, urgent=True)

    def on_operator(self, record: Record) -> None:
        """An operator command (urgent; its time is the tick's, on the run's clock)."""
        now = self._now()
        self.put("/operator", now, {**plain(record), "time_s": now}, urgent=True)

    def on_fault(self, line: str) -> None:
        """A fault (urgent)."""
        now = self._now()
        self.put("/fault", now, {"time_s": now, "line": line}, urgent=True)

    def on_end(self, result: RunResult, run: Any) -> None:
        """The run's end: how it ended and the data gathered."""
        now = self._now()
        tracker = run.tracker
        self.put("/flight/end", now, {
            "time_s": now, "success": result.success,
            "stopped": run.stopped, "cause": result.reason,
            "vehicle_cause": run.vehicle_cause,
            "interrupted": result.interrupted, "phases": [p for p, _, _ in result.phases],
            "data_s": {name: dict(t.data_s) for name, t in tracker.tracks.items()}},
            urgent=True)

    def _now(self) -> float:
        return 0.0 if self._run is None else self._run.time_us / _US

    def _collected(self, tracker: Any) -> dict[str, dict[str, list[int]]]:
        out: dict[str, dict[str, list[int]]] = {}
        index, lengths = self._tick_index, self._lengths
        for name, track in tracker.tracks.items():
            for kind, obs in track.collected.items():
                start = lengths.get((name, kind), len(obs))
                if len(obs) > start:
                    out.setdefault(name, {})[kind] = [index.get(id(o), -1) for o in obs[start:]]
        self._lengths = {}
        return out

    def _start_record(self, run: Any) -> dict[str, Any]:
        mission, o = run.mission, run.options
        raw = Path(mission.path).read_bytes() if mission.path and Path(
            mission.path).is_file() else b""
        return {
            "format": FORMAT, "version": FORMAT_VERSION, "alligatr": _version(),
            "started_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "mission": {"name": mission.name, "path": str(mission.path),
                        "text": raw.decode("utf-8", "replace"),
                        "sha256": hashlib.sha256(raw).hexdigest()},
            "options": {"seed": o.seed, "camera": o.camera, "speed": o.speed,
                        "detection_failure": o.detection_failure,
                        "false_positive": o.false_positive, "vehicle": o.vehicle,
                        "vehicle_params": {k: _jsonable(v) for k, v in o.vehicle_params.items()},
                        "world": ({k: _jsonable(v) for k, v in o.world.items()}
                                  if isinstance(o.world, dict) else repr(o.world)),
                        "wait_start": o.wait_start, "sources": dict(o.sources),
                        "record_frames_hz": self.frames_hz},
            "plugins": _plugin_versions(run),
            "cameras": {name: to_camera(c) for name, c in run.cameras.items()},
            "resumed": self._resumed,
        }




class Recorder(Records):
    """Records a run into one flight file.

    Args:
        path: The flight file to write (it must not exist yet).
        frames_hz: Also record each camera's frames at this rate; None records none. Only
            frames the run is told of (:meth:`on_frame`: rendered ones) are recorded:
            simulated detections have no pixels, and real cameras' frames stay in their
            detection workers.
        queue_size: Records waiting for the writer at most; more are dropped and counted.
        sync_s: The longest a record waits for the disk (a kill loses at most this).
        resumed: For a resumed flight, what it resumes (``path``, ``last_sequence``,
            ``time_s``), told in its first record.
        pick_free: ``path`` is a default name (:func:`default_path`): if another run takes it
            first, take the next free one (``-2``, ``-3`` ...) rather than fail.

    Attributes:
        path: The flight file.
        opened: The file was created (at the run's start).
        error: Why the recording failed, or "" (a full disk, a write error).
        stats: The writer's counts once closed (:class:`~.writer.WriterStats`), else None.
    """

    def __init__(self, path: str | os.PathLike[str], *, frames_hz: float | None = None,
                 queue_size: int = 8192, sync_s: float = 0.25,
                 resumed: dict[str, Any] | None = None, pick_free: bool = False) -> None:
        super().__init__(frames_hz=frames_hz, resumed=resumed)
        self.path = Path(path)
        self._pick_free = pick_free
        self._writer_options = (queue_size, sync_s)
        self.error = ""
        self.opened = False
        self.stats: WriterStats | None = None
        self._writer = FlightWriter(self.path, CHANNELS, queue_size=queue_size, sync_s=sync_s,
                                    library=f"alligatr {_version()}")
        self._told = False
        self._next_frame: dict[str, float] = {}

    def put(self, topic: str, time_s: float, data: dict[str, Any], *,
            urgent: bool = False) -> bool:
        """Hand the record to the file's writer (see :meth:`.FlightWriter.put`)."""
        return self._writer.put(topic, time_s, data, urgent=urgent)

    # -- the run's events

    def on_start(self, run: Any) -> None:
        """Open the file and write what flies: the mission, the options, plugins, cameras.

        Raises:
            OutputError: The file exists already or cannot be created.
        """
        base = self.path
        for n in range(2, 1000):
            try:
                self._writer.open()
                break
            except OutputError:
                if not (self._pick_free and self.path.exists()):
                    raise
                # another run took the name since it was chosen: the next free one
                self.path = base.with_name(f"{base.stem}-{n}{base.suffix}")
                queue_size, sync_s = self._writer_options
                self._writer = FlightWriter(self.path, CHANNELS, queue_size=queue_size,
                                            sync_s=sync_s, library=f"alligatr {_version()}")
        self.opened = True
        super().on_start(run)

    def on_frame(self, sighting: Sighting) -> None:
        """Keep the frame, when frames are recorded and one of its sensor's is due."""
        frame = sighting.frame
        if frame is None or not self.frames_hz:
            return
        due = self._next_frame.get(sighting.sensor, -1.0)
        if sighting.time_s + 1e-9 < due:
            return
        self._next_frame[sighting.sensor] = sighting.time_s + 1.0 / self.frames_hz
        import cv2

        ok, jpeg = cv2.imencode(".jpg", frame.image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            return
        ns = round(sighting.time_s * 1e9)
        self.put("/frame", sighting.time_s, {
            "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
            "frame_id": sighting.sensor, "format": "jpeg",
            "data": base64.b64encode(jpeg.tobytes()).decode("ascii"),
            "pose": plain(sighting.pose), "time_s": sighting.time_s})

    def on_tick(self, decision: Decision, run: Any) -> None:
        """The tick's records; then the writer's failure, if any, told as a fault."""
        super().on_tick(decision, run)
        self._check(run)

    def on_end(self, result: RunResult, run: Any) -> None:
        """The run's end; then the file is closed."""
        super().on_end(result, run)
        self.close()

    # -- the file

    def close(self) -> WriterStats:
        """Write what is left and close the file (again: the same counts)."""
        if self.stats is None:
            self.stats = self._writer.close()
            if self.stats.error and not self.error:
                self.error = self.stats.error
        return self.stats

    def _check(self, run: Any) -> None:
        """Tell the writer's failure once, as a fault (to the ground stations too)."""
        error = self._writer.error
        if error and not self._told:
            from alligatr.budgets import Fault

            self._told = True
            self.error = error
            # counted with the plugins' faults, so the summary names it too
            run.faults.add([Fault("recorder", "write", f"{error}; the flight flies on, no "
                                  "longer recorded", run.time_us / _US)])


def _jsonable(value: Any) -> Any:
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    return repr(value)


def _version() -> str:
    """Alligatr's version, as installed (the package's own metadata)."""
    from importlib import metadata

    try:
        return metadata.version("alligatr")
    except metadata.PackageNotFoundError:  # (run from a checkout that is not installed)
        return "unknown"


def _plugin_versions(run: Any) -> dict[str, str]:
    """Each distribution that offers the plugins the run uses, with its version."""
    from importlib import metadata

    from alligatr.errors import PluginError

    names = {"alligatr"}
    mission = run.mission
    refs = [p.motion for p in mission.phases.values()] + list(mission.localizers)
    for sensor in mission.sensors.values():
        refs.extend(sensor.detectors)
    registry = run.registry
    for ref in refs:
        try:
            info = registry.find(ref.kind, ref.name, ref.distribution)
        except PluginError:
            continue
        if info.distribution:
            names.add(info.distribution)
    with contextlib.suppress(PluginError):
        names.add(registry.find("vehicles", run.options.vehicle).distribution or "alligatr")
    out = {}
    for name in sorted(names):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out
