"""A flight's data package: each target's coarse, fine and joint estimates, and the raw data.

The deliverable of a mission is not the flight but what it localized. :func:`write_package`
reads a flight file and writes a directory a person (or a spreadsheet) can use without
alligatr::

    summary.json      the flight, the mission, how it ended, each target's estimates
    estimates.csv     one row per target and kind: the estimates, flat
    observations.csv  every observation placed on the ground, and who collected it
    poses.csv         each camera sighting's pose, as the localizers placed it with
    track.csv         the drone's reported state at each planner tick, and the phase
    README.txt        what each file is, and the units

Design:

- **The run's own estimates, bit for bit.** A ``/tick`` record lists, by index into the same
  tick's ``/observations`` record, the observations the tick added to each target's data
  (``Track.collected``). Reading them back in file order rebuilds each target's data exactly,
  in the tracker's order (JSON keeps a float's shortest repr, which reads back to the same
  float), and ``/truth`` rebuilds the simulation's ground truth (``GroundTruth.paths``). The
  estimates are then made by :func:`alligatr.sim.scoring.estimate_kind`, the one function the
  run's summary uses too, so on the same flight the package says what the run said.
- **Pure, then written.** :func:`build_package` turns a read flight into a :class:`Package`
  with no I/O, so tests and other tools can use it; :func:`write_package` reads, builds and
  writes each file whole or not at all (:func:`alligatr.files.write_file`). An existing
  package directory is overwritten file by file; nothing else in it is touched.
- **A flight cut short is still data.** A crash, a kill or a full disk leaves a file without
  its ``/flight/end`` (or torn); the reader gives what it holds, the package estimates from
  that and says it was cut short, with the reader's warnings. A record that cannot be read is
  skipped with a warning, never raised.

Units everywhere: metres in the field frame (x east, y north, from the field's south-west
corner), seconds on the run's clock, radians, square metres for covariances.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from alligatr.api import Observation, VehicleAttitude, VehicleState
from alligatr.errors import OutputError
from alligatr.flightdata.format import (
    CHANNELS,
    FORMAT,
    FORMAT_VERSION,
    attitude_from,
    observation_from,
    state_from,
)
from alligatr.flightdata.reader import FlightFile, FlightFileError, Record
from alligatr.geometry import circular_mean
from alligatr.sim.scoring import KindEstimate, TargetReport, estimate_kind, report_of
from alligatr.tracking.track import KINDS

if TYPE_CHECKING:
    from alligatr.mission.model import Mission
    from alligatr.tracking.estimation import Estimate

__all__ = ["FILES", "PACKAGE_FORMAT", "PACKAGE_VERSION", "REQUIRED_TWO_DRMS_M", "FlightEnd",
           "Heading", "KindData", "Observed", "Package", "Posed", "TargetData", "TrackPoint",
           "build_package", "check_output", "default_output", "heading_of", "json_ready",
           "package_files", "read_package", "summary", "write_files", "write_package"]

#: The package's format name and version, the first fields of ``summary.json``. The version
#: changes only when a field changes meaning.
PACKAGE_FORMAT = "alligatr-data-package"
PACKAGE_VERSION = 1

#: The 2DRMS each kind's estimate must reach, metres, when the mission does not say (missions
#: have no such field yet): the fall final report's SNS 6.2 (coarse: 2 m), SNS 6.3 (fine:
#: 1 m) and SNS 6.4 (joint: 1 m, for both vehicles), which derive from FR 1.
REQUIRED_TWO_DRMS_M: Mapping[str, float] = {"coarse": 2.0, "fine": 1.0, "joint": 1.0}

#: The files of a package, in the order they are written.
FILES = ("summary.json", "estimates.csv", "observations.csv", "poses.csv", "track.csv",
         "README.txt")


# -- the package, as data


@dataclass(frozen=True)
class FlightEnd:
    """How the run ended, from its ``/flight/end`` record.

    Attributes:
        time_s: When, on the run's clock.
        success: The mission completed with all its data.
        stopped: Why the loop stopped: home, landed, limit, aborted, failure, or "".
        cause: The run's verdict, in words.
        interrupted: Stopped by Ctrl-C or a signal.
    """

    time_s: float
    success: bool
    stopped: str
    cause: str
    interrupted: bool


@dataclass(frozen=True)
class Heading:
    """A target's heading as its markers showed it: their headings' circular mean.

    Attributes:
        heading_rad: The direction of the vehicle's front in the field frame, from east,
            counter-clockwise (ENU), in ``[-pi, pi]``.
        spread_rad: The headings' circular standard deviation (:func:`~alligatr.geometry.
            circular_mean`): small for a vehicle that stood still, large for one that turned;
            infinite for headings that cancel out.
        observations: How many marker observations it is made of.
    """

    heading_rad: float
    spread_rad: float
    observations: int


def heading_of(observations: Iterable[Observation]) -> Heading | None:
    """The heading of the observations that have one (markers), or None if none has."""
    headings = [o.heading_rad for o in observations if o.heading_rad is not None]
    found = circular_mean(headings)
    return None if found is None else Heading(found[0], found[1], len(headings))


@dataclass(frozen=True)
class KindData:
    """One kind of one target's data, and its estimate.

    Attributes:
        kind: ``coarse``, ``fine`` or ``joint``.
        data_s: Seconds of this data gathered.
        required_s: Seconds the mission asks for, or None when its text could not be read.
        collected: The observations gathered, in the tracker's order.
        required_two_drms_m: The 2DRMS the estimate must reach, metres.
        found: The estimate, as the run's summary makes it, or None without one.
    """

    kind: str
    data_s: float
    required_s: float | None
    collected: tuple[Observation, ...]
    required_two_drms_m: float
    found: KindEstimate | None

    @property
    def estimate(self) -> Estimate | None:
        """The estimate (position, covariance, predicted 2DRMS), or None."""
        return None if self.found is None else self.found.estimate

    @property
    def meets(self) -> bool:
        """The predicted 2DRMS is within the requirement (False without an estimate)."""
        est = self.estimate
        return est is not None and est.two_drms_m <= self.required_two_drms_m

    @property
    def sensors(self) -> tuple[str, ...]:
        """The sensors of the observations the estimate used, sorted."""
        return () if self.found is None else tuple(sorted(
            {o.sensor for o in self.found.observations}))

    @property
    def heading(self) -> Heading | None:
        """The heading of the markers among the observations the estimate used, or None."""
        return None if self.found is None else heading_of(self.found.observations)


@dataclass(frozen=True)
class TargetData:
    """One target's data package.

    Attributes:
        name: The target.
        kinds: Each kind's data and estimate, by kind (every kind is present).
        truth: The target's true path, ``(time_s, x_m, y_m)`` at each tick; empty without a
            simulated world.
    """

    name: str
    kinds: Mapping[str, KindData]
    truth: tuple[tuple[float, float, float], ...] = ()

    @property
    def heading(self) -> Heading | None:
        """The heading of every marker observation collected for the target, or None.

        Each observation counts once, however many kinds of data it went into.
        """
        seen: dict[int, Observation] = {}
        for data in self.kinds.values():
            seen.update((id(o), o) for o in data.collected)
        return heading_of(seen.values())

    def report(self) -> TargetReport:
        """The target as the run's summary reports it (``RunResult.targets``)."""
        return report_of(self.name, {k: d.data_s for k, d in self.kinds.items()},
                         {k: d.collected for k, d in self.kinds.items()}, self.truth)


@dataclass(frozen=True)
class Observed:
    """One observation of the flight, with the tick that placed it and who collected it.

    Attributes:
        tick_s: The planner tick that placed it.
        observation: The observation.
        collected_by: ``(target, kind)`` for each target's data it went into (usually one,
            or none).
    """

    tick_s: float
    observation: Observation
    collected_by: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class Posed:
    """A sighting as the package keeps it: the pose it was placed with, its detections counted.

    Attributes:
        tick_s: The tick that placed it.
        sensor: The camera.
        time_s: The frame's time.
        pose: The pose.
        detections: How many detections it had.
    """

    tick_s: float
    sensor: str
    time_s: float
    pose: VehicleAttitude
    detections: int


@dataclass(frozen=True)
class TrackPoint:
    """The drone's reported state at one planner tick.

    Attributes:
        tick_s: The tick.
        state: What the vehicle reported.
        phase: The phase after the tick ("" when the tick's record is not in the file).
        focus: The phase's focus target, or "".
    """

    tick_s: float
    state: VehicleState
    phase: str
    focus: str


@dataclass(frozen=True)
class Package:
    """A flight's data package (:func:`build_package`).

    Attributes:
        flight: The flight file, as named.
        mission: The mission's name ("" when the file does not say).
        mission_path: The mission file's path when it flew.
        mission_sha256: The hash of the mission file's bytes, hex.
        alligatr: The version of alligatr that flew.
        started_utc: The wall clock at the start, ISO 8601.
        complete: The reader's word: the file is whole (closed, its footer written).
        end: How the run ended, or None when the file has no ``/flight/end``.
        warnings: The reader's warnings, then the package's own.
        has_truth: The flight was simulated: its estimates are scored against the truth.
        joint_s: Seconds of joint data, both targets in view together.
        required_joint_s: ... the mission's requirement (None when it could not be read).
        targets: Each target's data, in the mission's order.
        observations: Every observation of the flight, in file order.
        sightings: Each sighting's pose, with the tick that placed it (:class:`Posed`).
        track: The drone's state at each tick.
        records: The records read.
        last_s: The last record's time, on the run's clock (None without records).
        dropped: Records the recorder could not save (its dropout records' counts).
    """

    flight: str
    mission: str
    mission_path: str
    mission_sha256: str
    alligatr: str
    started_utc: str
    complete: bool
    end: FlightEnd | None
    warnings: tuple[str, ...]
    has_truth: bool
    joint_s: float
    required_joint_s: float | None
    targets: tuple[TargetData, ...]
    observations: tuple[Observed, ...] = ()
    sightings: tuple[Posed, ...] = ()
    track: tuple[TrackPoint, ...] = ()
    records: int = 0
    last_s: float | None = None
    dropped: int = 0

    @property
    def cut_short(self) -> bool:
        """The flight file stops before the run's end (no ``/flight/end``, or torn)."""
        return self.end is None or not self.complete

    def target(self, name: str) -> TargetData:
        """One target's data, by name.

        Raises:
            KeyError: No such target.
        """
        for t in self.targets:
            if t.name == name:
                return t
        raise KeyError(name)

    def reports(self) -> tuple[TargetReport, ...]:
        """Each target as the run's summary reports it: equal to ``RunResult.targets``."""
        return tuple(t.report() for t in self.targets)


# -- building it


def build_package(flight: FlightFile, name: str = "") -> Package:
    """The data package of a read flight; pure, and never raises for what the file holds.

    Args:
        flight: The flight, as :func:`~alligatr.flightdata.reader.read_flight` read it.
        name: The flight file's name, for the package and its warnings; "" for the path it
            was read from.

    Raises:
        FlightFileError: The file is MCAP but not a flight file, or one of a format version
            this alligatr does not read.
    """
    builder = _Builder(flight, name or str(flight.path))
    builder.read()
    return builder.package()


@dataclass
class _Builder:
    """Reads the records once, in file order, into what the package needs."""

    flight: FlightFile
    name: str
    warnings: list[str] = field(default_factory=list)
    start: dict[str, Any] = field(default_factory=dict)
    end: FlightEnd | None = None
    # target -> kind -> observations, in the tracker's order
    collected: dict[str, dict[str, list[Observation]]] = field(default_factory=dict)
    data_s: dict[str, dict[str, float]] = field(default_factory=dict)
    end_data_s: dict[str, dict[str, float]] | None = None
    joint_s: float = 0.0
    truth: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    has_truth: bool = False
    observed: list[Observed] = field(default_factory=list)
    sightings: list[Posed] = field(default_factory=list)
    states: list[tuple[float, VehicleState]] = field(default_factory=list)
    phases: dict[float, tuple[str, str]] = field(default_factory=dict)
    dropped: int = 0
    lost: int = 0  # collected observations that are not in their tick's list
    # the last /observations record: its time, its observations, where they are in observed
    _pending: tuple[float, list[Observation], int] | None = None

    def warn(self, line: str) -> None:
        """Keep a warning of the package's own, prefixed with the file's name as the reader's."""
        self.warnings.append(f"{self.name}: {line}" if self.name else line)

    def read(self) -> None:
        records = self.flight.records
        self.warnings.extend(self.flight.warnings)
        self._check_format(records)
        handlers = {"/flight/start": self._on_start, "/observations": self._on_observations,
                    "/tick": self._on_tick, "/telemetry": self._on_telemetry,
                    "/sightings": self._on_sighting, "/truth": self._on_truth,
                    "/flight/end": self._on_end, "/recorder/dropout": self._on_dropout}
        for record in records:
            handler = handlers.get(record.topic)
            if handler is None:
                continue
            try:
                handler(record)
            except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
                self.warn(f"record {record.sequence} on {record.topic} cannot be read "
                          f"({type(exc).__name__}: {exc}); left out")
        if self.lost:
            self.warn(f"{self.lost} collected observations are not in their tick's "
                      "/observations record: left out of the estimates")
        if self.dropped:
            self.warn(f"the recorder dropped {self.dropped} records: the estimates may lack "
                      "some of the data")

    def _check_format(self, records: Sequence[Record]) -> None:
        """Refuse an MCAP file that is not a flight file, or of a format version unknown.

        A flight file whose start is lost (its first chunk torn) is still read.
        """
        where = self.name or "the file"
        start = next((r for r in records if r.topic == "/flight/start"), None)
        if start is None:
            if not records:
                self.warn("the file holds no records")
            elif any(r.topic in CHANNELS for r in records):
                self.warn("the file has no /flight/start record (its start is lost): the "
                          "mission and its requirements are unknown")
            else:
                topics = sorted({r.topic for r in records})
                shown = ", ".join(topics[:5]) + (", ..." if len(topics) > 5 else "")
                raise FlightFileError(f"{where} is an MCAP file but not an alligatr flight "
                                      f"file (its channels: {shown}); give the .mcap file a "
                                      "run records")
            return
        data = start.data
        if data.get("format") != FORMAT:
            raise FlightFileError(f"{where} is an MCAP file but not an alligatr flight file "
                                  f"(its /flight/start says format {data.get('format')!r}, "
                                  f"not {FORMAT!r})")
        version = data.get("version")
        if version != FORMAT_VERSION:
            raise FlightFileError(f"{where} is a flight file of format version {version!r}, "
                                  f"and this alligatr reads version {FORMAT_VERSION}: package "
                                  "it with the alligatr that recorded it")

    # -- each channel

    def _on_start(self, record: Record) -> None:
        if not self.start:
            self.start = dict(record.data)

    def _on_observations(self, record: Record) -> None:
        tick_s = float(record.data["time_s"])
        observations = [observation_from(d) for d in record.data["observations"]]
        self._pending = (tick_s, observations, len(self.observed))
        self.observed.extend(Observed(tick_s, o) for o in observations)

    def _on_tick(self, record: Record) -> None:
        d = record.data
        tick_s = float(d["time_s"])
        self.phases[tick_s] = (str(d.get("phase") or ""), str(d.get("focus") or ""))
        self.data_s = _per_kind(d.get("data_s"))
        self.joint_s = _seconds(d.get("joint_s"))
        pending, self._pending = self._pending, None
        collected = d.get("collected") or {}
        if pending is None or pending[0] != tick_s:
            lost = sum(len(ix) for kinds in collected.values() for ix in kinds.values())
            if lost:
                self.warn(f"tick at {tick_s:g} s: its /observations record is not in the "
                          f"file; {lost} collected observations left out")
            return
        _, observations, first = pending
        for name, kinds in collected.items():
            for kind, indexes in kinds.items():
                into = self.collected.setdefault(str(name), {}).setdefault(str(kind), [])
                for i in indexes:
                    if not isinstance(i, int) or not 0 <= i < len(observations):
                        self.lost += 1
                        continue
                    into.append(observations[i])
                    o = self.observed[first + i]
                    self.observed[first + i] = Observed(
                        o.tick_s, o.observation, (*o.collected_by, (str(name), str(kind))))

    def _on_telemetry(self, record: Record) -> None:
        self.states.append((float(record.data["tick_s"]), state_from(record.data["state"])))

    def _on_sighting(self, record: Record) -> None:
        tick_s = float(record.data["tick_s"])
        # the pose of each, and how many detections: the localizers' input (poses.csv); the
        # detections themselves stay as they are in the file (most of it), not decoded
        self.sightings.extend(
            Posed(tick_s, d["sensor"], d["time_s"], attitude_from(d["pose"]),
                  len(d["detections"]))
            for d in record.data["sightings"])

    def _on_truth(self, record: Record) -> None:
        self.has_truth = True
        t = float(record.data["time_s"])
        for name, xy in record.data["vehicles"].items():
            self.truth.setdefault(str(name), []).append((t, float(xy[0]), float(xy[1])))

    def _on_end(self, record: Record) -> None:
        d = record.data
        self.end = FlightEnd(float(d["time_s"]), bool(d["success"]), str(d.get("stopped", "")),
                             str(d.get("cause", "")), bool(d.get("interrupted", False)))
        if d.get("data_s"):
            self.end_data_s = _per_kind(d["data_s"])

    def _on_dropout(self, record: Record) -> None:
        self.dropped += int(record.data.get("count") or 0)

    # -- the package

    def package(self) -> Package:
        start = self.start
        mission_record = start.get("mission") or {}
        mission = self._mission(mission_record)
        names = self._target_names(mission)
        data_s = self.end_data_s if self.end_data_s is not None else self.data_s
        targets = []
        for name in names:
            truth = tuple(self.truth.get(name, ()))
            kinds = {}
            for kind in KINDS:
                collected = tuple(self.collected.get(name, {}).get(kind, ()))
                kinds[kind] = KindData(
                    kind, data_s.get(name, {}).get(kind, 0.0),
                    None if mission is None else _required_s(mission, kind), collected,
                    REQUIRED_TWO_DRMS_M[kind], estimate_kind(collected, truth))
            targets.append(TargetData(name, kinds, truth))
        phases = self.phases
        track = tuple(TrackPoint(t, state, *phases.get(t, ("", "")))
                      for t, state in self.states)
        return Package(
            flight=self.name, mission=str(mission_record.get("name") or ""),
            mission_path=str(mission_record.get("path") or ""),
            mission_sha256=str(mission_record.get("sha256") or ""),
            alligatr=str(start.get("alligatr") or ""),
            started_utc=str(start.get("started_utc") or ""),
            complete=bool(self.flight.complete), end=self.end, warnings=tuple(self.warnings),
            has_truth=self.has_truth, joint_s=self.joint_s,
            required_joint_s=None if mission is None else mission.collection.joint_s,
            targets=tuple(targets), observations=tuple(self.observed),
            sightings=tuple(self.sightings), track=track, records=len(self.flight.records),
            last_s=max((r.time_s for r in self.flight.records), default=None),
            dropped=self.dropped)

    def _mission(self, record: Mapping[str, Any]) -> Mission | None:
        """The mission as flown, from its text in ``/flight/start``; None if it will not load.

        Read with the installed plugins, as the run read it; a mission whose plugins are not
        installed here is read without them (its collection and targets do not need them).
        """
        from alligatr.mission.loader import check_text
        from alligatr.registry import Registry

        text = record.get("text")
        if not self.start:
            return None
        if not isinstance(text, str) or not text.strip():
            self.warn("the flight file holds no mission text: the required data seconds "
                      "are unknown")
            return None
        file = str(record.get("path") or record.get("name") or "<mission>")
        result = check_text(text, file, Registry())
        if result.mission is None:
            result = check_text(text, file, None)
        if result.mission is None:
            first = next((d for d in result.diagnostics if d.severity == "error"), None)
            why = "" if first is None else f": {first.format().splitlines()[0]}"
            self.warn(f"the flight's mission does not load here{why}; the required data "
                      "seconds are unknown")
        return result.mission

    def _target_names(self, mission: Mission | None) -> list[str]:
        """The mission's targets in pursuit order, then any other the ticks name."""
        names: list[str] = []
        if mission is not None:
            names = [t.name for t in sorted(mission.targets.values(), key=lambda t: t.index)]
        for source in (self.data_s, self.end_data_s or {}, self.collected):
            names += [n for n in source if n not in names]
        return names


def _seconds(value: Any) -> float:
    """A record's seconds (null, a value that was not finite, as 0)."""
    return 0.0 if value is None else float(value)


def _per_kind(value: Any) -> dict[str, dict[str, float]]:
    """A record's ``data_s``: target -> kind -> seconds."""
    return {str(n): {str(k): _seconds(v) for k, v in kinds.items()}
            for n, kinds in (value or {}).items()}


def _required_s(mission: Mission, kind: str) -> float:
    c = mission.collection
    return {"coarse": c.coarse_s, "fine": c.fine_s, "joint": c.joint_s}[kind]


# -- the files


def summary(package: Package) -> dict[str, Any]:
    """``summary.json``'s content: the flight, its mission and end, each target's estimates."""
    end = package.end
    return {
        "format": PACKAGE_FORMAT, "version": PACKAGE_VERSION,
        "flight": {"file": package.flight, "alligatr": package.alligatr,
                   "started_utc": package.started_utc, "records": package.records,
                   "last_s": package.last_s,
                   "complete": package.complete, "cut_short": package.cut_short,
                   "dropped_records": package.dropped, "warnings": list(package.warnings)},
        "mission": {"name": package.mission, "path": package.mission_path,
                    "sha256": package.mission_sha256},
        "end": None if end is None else {
            "time_s": end.time_s, "success": end.success, "stopped": end.stopped,
            "cause": end.cause, "interrupted": end.interrupted},
        "truth": package.has_truth,
        "joint_s": {"gathered_s": package.joint_s, "required_s": package.required_joint_s},
        "targets": {t.name: _target_summary(t, package.has_truth) for t in package.targets},
    }


def _target_summary(target: TargetData, has_truth: bool) -> dict[str, Any]:
    return {
        "data_s": {k: {"gathered_s": d.data_s, "required_s": d.required_s,
                       "complete": d.required_s is not None and d.data_s >= d.required_s}
                   for k, d in target.kinds.items()},
        "collected": {k: len(d.collected) for k, d in target.kinds.items()},
        "heading": _heading_summary(target.heading),
        "estimates": {k: _estimate_summary(d, has_truth) for k, d in target.kinds.items()},
    }


def _heading_summary(heading: Heading | None) -> dict[str, Any] | None:
    return None if heading is None else {
        "heading_rad": heading.heading_rad, "spread_rad": heading.spread_rad,
        "observations": heading.observations}


def _estimate_summary(data: KindData, has_truth: bool) -> dict[str, Any] | None:
    found = data.found
    if found is None:
        return None
    est = found.estimate
    out: dict[str, Any] = {
        "x_m": est.x_m, "y_m": est.y_m, "epoch_s": est.epoch_s,
        "covariance_m2": [list(row) for row in est.covariance_m2],
        "two_drms_m": est.two_drms_m, "required_two_drms_m": data.required_two_drms_m,
        "meets": data.meets, "model": found.model, "observations": est.used,
        "rejected": est.rejected, "sensors": list(data.sensors),
        "first_s": found.observations[0].time_s, "last_s": found.observations[-1].time_s,
        "vx_mps": est.vx_mps, "vy_mps": est.vy_mps, "heading": _heading_summary(data.heading),
    }
    if has_truth:
        out["error_m"] = found.error_m
        out["truth_m"] = None if found.truth_m is None else list(found.truth_m)
    return out


_ESTIMATE_COLUMNS = ("target", "kind", "data_s", "required_s", "collected", "x_m", "y_m",
                     "cov_xx", "cov_xy", "cov_yy", "two_drms_m", "required_two_drms_m",
                     "meets", "observations", "sensors", "model", "epoch_s", "vx_mps",
                     "vy_mps", "error_m", "heading_rad", "heading_spread_rad")


def _estimate_rows(package: Package) -> Iterable[Sequence[Any]]:
    for t in package.targets:
        for kind, d in t.kinds.items():
            found = d.found
            head = (t.name, kind, d.data_s, d.required_s, len(d.collected))
            if found is None:
                yield (*head, *([None] * (len(_ESTIMATE_COLUMNS) - len(head))))
                continue
            est, heading = found.estimate, d.heading
            (xx, xy), (_, yy) = est.covariance_m2
            yield (*head, est.x_m, est.y_m, xx, xy, yy, est.two_drms_m,
                   d.required_two_drms_m, _flag(d.meets), est.used, ";".join(d.sensors),
                   found.model, est.epoch_s, est.vx_mps, est.vy_mps, found.error_m,
                   *((None, None) if heading is None
                     else (heading.heading_rad, _finite(heading.spread_rad))))


_OBSERVATION_COLUMNS = ("tick_s", "time_s", "sensor", "marker_id", "source", "x_m", "y_m",
                        "cov_xx", "cov_xy", "cov_yy", "altitude_error_x_m",
                        "altitude_error_y_m", "heading_rad", "target", "kind")


def _observation_rows(package: Package) -> Iterable[Sequence[Any]]:
    for row in package.observations:
        o = row.observation
        (xx, xy), (_, yy) = o.covariance_m2
        ex, ey = o.altitude_error_m
        yield (row.tick_s, o.time_s, o.sensor, o.marker_id, o.source, o.x_m, o.y_m, xx, xy,
               yy, ex, ey, o.heading_rad, ";".join(n for n, _ in row.collected_by),
               ";".join(k for _, k in row.collected_by))


_POSE_COLUMNS = ("tick_s", "time_s", "sensor", "x_m", "y_m", "altitude_m", "roll_rad",
                 "pitch_rad", "yaw_rad", "altitude_sigma_m", "attitude_sigma_rad",
                 "detections")


def _pose_rows(package: Package) -> Iterable[Sequence[Any]]:
    for s in package.sightings:
        p = s.pose
        yield (s.tick_s, s.time_s, s.sensor, p.x_m, p.y_m, p.altitude_m, p.roll_rad,
               p.pitch_rad, p.yaw_rad, p.altitude_sigma_m, p.attitude_sigma_rad,
               s.detections)


_STATE_COLUMNS = ("time_s", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps", "roll_rad",
                  "pitch_rad", "yaw_rad", "armed", "mode", "guided", "battery",
                  "altitude_sigma_m", "attitude_sigma_rad", "latitude_deg", "longitude_deg")
_ARMED, _GUIDED = _STATE_COLUMNS.index("armed"), _STATE_COLUMNS.index("guided")


def _track_table(package: Package) -> tuple[Sequence[str], Iterable[Sequence[Any]]]:
    """The track's columns (one per source age the vehicle reported) and its rows."""
    sources = sorted({k for p in package.track for k in p.state.ages_s})
    columns = ("tick_s", "phase", "focus", *_STATE_COLUMNS,
               *(f"age_{name}_s" for name in sources))

    def rows() -> Iterable[Sequence[Any]]:
        for p in package.track:
            state = p.state
            values = [getattr(state, c) for c in _STATE_COLUMNS]
            values[_ARMED], values[_GUIDED] = _flag(state.armed), _flag(state.guided)
            yield (p.tick_s, p.phase, p.focus, *values,
                   *(state.ages_s.get(name) for name in sources))

    return columns, rows()


def _finite(value: float) -> float | None:
    """A number a cell can hold: None (an empty cell) for one that is not finite."""
    return value if math.isfinite(value) else None


def _flag(value: bool | None) -> str | None:
    """A truth value as JSON writes it (the csv module would write ``True``)."""
    return None if value is None else "true" if value else "false"


def _csv(columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> bytes:
    """A CSV file's bytes, its header first.

    None is an empty cell and a float its ``str``, the shortest repr, which reads back to
    the same float (both the csv module's own conversions).
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows(rows)
    return buffer.getvalue().encode("utf-8")


def json_ready(value: Any) -> Any:
    """``value`` with its non-finite floats as None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value


_README = """\
The data package of the flight {flight}, written by alligatr-fsm package.
Mission {mission!r}: {state}.

Units: metres in the field frame (x east, y north, from the field's south-west corner);
seconds on the run's clock (simulated seconds, or the autopilot's boot clock on a live
flight); radians; covariances in square metres. Numbers are written exactly (a float's
shortest repr); an empty cell is a value the flight did not have.

summary.json
    The flight (file, alligatr version, start, complete or cut short, the reader's
    warnings), the mission (name, path, sha256 of its file), how the run ended, and per
    target: the seconds of coarse, fine and joint data against the mission's requirement,
    and per kind the estimate: x_m, y_m, covariance_m2 (2 x 2), two_drms_m (predicted)
    against required_two_drms_m (SNS 6.2 to 6.4: 2 m coarse, 1 m fine, 1 m joint), meets,
    the model (stationary: the target's longest stop; moving: its longest episode, at its
    end), the observations it used and their sensors, its heading, and, on a simulated
    flight, error_m against the ground truth. Each target's heading (and each estimate's,
    from the observations it used): the circular mean of its marker observations' headings
    (heading_rad: the vehicle's front, from east, counter-clockwise), their spread (the
    circular standard deviation, spread_rad) and how many there were; null without markers.
estimates.csv
    The same estimates, one row per target and kind (empty cells: no estimate), with the
    heading and its spread (heading_rad, heading_spread_rad).
observations.csv
    Every observation placed on the ground: the planner tick that placed it (tick_s), the
    frame's time (time_s), the sensor, the marker id, the localizer (source), the position,
    its covariance (cov_xx, cov_xy, cov_yy), how far a one-sigma altimeter error moves it,
    the target's heading its marker showed (heading_rad: from east, counter-clockwise; empty
    for a blob, or a flight recorded before alligatr placed headings), and the target and
    kind of data it was collected into (empty: none).
poses.csv
    Each camera sighting: its tick, frame time and sensor, the drone's pose the localizers
    placed its detections with (position, altitude above the ground, roll, pitch, yaw, and
    the altitude's and attitude's one-sigma errors), and how many detections it had.
track.csv
    The drone's track: at each planner tick, the phase after the tick, its focus target,
    and the vehicle's reported state (position, velocity, attitude, mode, battery from 0
    to 1, latitude and longitude when known, and how old each source of it was).
"""


def _readme(package: Package) -> bytes:
    end = package.end
    if end is None:
        state = "the flight file is cut short: it stops before the run's end"
    else:
        state = f"{'SUCCESS' if end.success else 'FAILED'}: {end.cause}"
        if not package.complete:
            state += " (but the file was not closed: some records may be lost)"
    return _README.format(flight=package.flight, mission=package.mission,
                          state=state).encode("utf-8")


def package_files(package: Package) -> dict[str, bytes]:
    """Each file of the package, by name, as the bytes :func:`write_package` writes."""
    text = json.dumps(json_ready(summary(package)), indent=2, allow_nan=False) + "\n"
    return {
        "summary.json": text.encode("utf-8"),
        "estimates.csv": _csv(_ESTIMATE_COLUMNS, _estimate_rows(package)),
        "observations.csv": _csv(_OBSERVATION_COLUMNS, _observation_rows(package)),
        "poses.csv": _csv(_POSE_COLUMNS, _pose_rows(package)),
        "track.csv": _csv(*_track_table(package)),
        "README.txt": _readme(package),
    }


# -- writing it


def default_output(flight: str | Path) -> Path:
    """Where a flight's package goes by default: its path without ``.mcap``.

    ``flights/x.mcap`` -> ``flights/x``; a file named otherwise gets ``-package`` added.
    """
    path = Path(flight)
    if path.suffix.lower() == ".mcap":
        return path.with_suffix("")
    return path.with_name(path.name + "-package")


def read_package(flight: str | Path) -> Package:
    """Read a flight file and build its package.

    Raises:
        FlightFileError: The file is missing, unreadable, not MCAP, not a flight file, or a
            flight file of a format version this alligatr does not read.
    """
    from alligatr.flightdata.reader import read_flight

    return build_package(read_flight(flight))


def write_package(flight: str | Path, output: str | Path | None = None) -> Path:
    """Write a flight's data package into a directory; returns the directory.

    Args:
        flight: The flight file (one cut short too).
        output: The directory to write; None for :func:`default_output`. An existing
            package there is overwritten file by file.

    Raises:
        OutputError: ``output`` is a file, or cannot be created or written (checked before
            the flight is read).
        FlightFileError: As for :func:`read_package`.
    """
    folder = default_output(flight) if output is None else Path(output)
    check_output(folder)
    return write_files(read_package(flight), folder)


def check_output(output: Path) -> None:
    """Refuse an output directory that is a file.

    Raises:
        OutputError: ``output`` exists and is not a directory.
    """
    if output.exists() and not output.is_dir():
        raise OutputError(f"{output} is a file, not a directory: not overwriting it")


def write_files(package: Package, output: Path) -> Path:
    """Write ``package``'s files into ``output`` (made if missing); returns it.

    Raises:
        OutputError: ``output`` is a file, or cannot be created or written.
    """
    from alligatr.files import write_file

    check_output(output)
    try:
        output.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {output}: {exc.strerror or exc}") from exc
    for name, data in package_files(package).items():
        write_file(output / name, data, inputs=[package.flight] if package.flight else ())
    return output
