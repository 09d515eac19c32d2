"""Build the model from a schema-valid, SI-converted mission, with the checks it needs.

:class:`MissionBuilder` makes the :class:`~alligatr.mission.model.Mission` and reports what
the schema cannot say: names that name nothing, a launch pad inside the field, a majority that
is none, tracker settings that contradict each other (a target lost while in view), guards
that do not compile, safety rules that lead nowhere. The loader runs it once
the schema has no errors; each plugin's parameters go through the :class:`PluginResolver`.
"""

from __future__ import annotations

import keyword
import math
import os
import traceback
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Protocol

from alligatr.errors import CalibrationError, Diagnostic, Related, Severity, Span
from alligatr.mission import schema
from alligatr.mission.guards import Guard, GuardError, compile_guard
from alligatr.mission.model import (
    Calibration,
    Collect,
    Collection,
    Field,
    Intrinsics,
    Mission,
    Navigation,
    Operator,
    Phase,
    Planner,
    PluginRef,
    SafetyRule,
    Sensor,
    Target,
    Tracking,
    Transition,
)
from alligatr.mission.signals import MIN_IN_VIEW_S, RESERVED_ROOTS, TARGET_ALIASES, SignalTable
from alligatr.mission.suggest import Suggestions
from alligatr.mission.yamlsrc import Path_, SourceMap
from alligatr.units import LENGTH, SPEED, TIME, format_quantity

TIME_LIMIT_RULE = "time_limit"
# The launch pad is beside the field: farther than the first, a pilot at the pad cannot see
# the copter to take over (a warning); farther than the second, no multicopter flies out and
# back on one battery, and the number is surely a slip of its unit (an error).
PAD_USUAL_DISTANCE_M = 1000.0
PAD_MAX_DISTANCE_M = 10_000.0
# Each safety rule becomes a transition of every phase it covers: a mission's rules may make
# this many at the most (the reference mission makes 13; a thousand rules over a thousand
# phases would be a million, too many to check or to fly).
MAX_SAFETY_TRANSITIONS = 100_000
# `all` names every target in collect.target, so no target may be called that.
RESERVED_TARGETS = RESERVED_ROOTS | {"all"}
#: How far a sensor's fov may be from its calibration's, on either axis, before W603: about
#: 2 % of the footprint the motion primitives plan with, at the IMX708's fields of view.
FOV_TOLERANCE_RAD = math.radians(1.0)

#: Reads a calibration file into the mission's pure data; raises CalibrationError for a file
#: that is not a usable calibration. ``validate``'s is the camera model's
#: (:func:`alligatr.perception.camera.read_intrinsics`): the mission layer itself reads no
#: file but the mission, and imports no OpenCV.
CalibrationReader = Callable[[str], Intrinsics]


class PluginResolver(Protocol):
    """Checks a plugin reference and converts its parameters (the registry implements it)."""

    def resolve(
        self, kind: str, name: str, distribution: str | None, raw: Mapping[str, Any],
        source: SourceMap, path: Path_, name_span: Span,
    ) -> tuple[dict[str, Any] | None, list[Diagnostic]]:
        """The parameters in SI units with defaults filled, or None with diagnostics."""
        ...


def calibration_path(mission_file: str, written: str) -> str:
    """Where a sensor's calibration file is: ``written`` in the mission file's directory.

    An absolute ``written`` is taken as it is.
    """
    return str(Path(mission_file).parent / written)


def guard_span(source: SourceMap, path: Path_, offset: int) -> Span:
    """The file position of character ``offset`` of the guard at ``path``.

    Exact in every YAML style: plain, quoted, block, over several lines, with escapes.
    """
    return source.char_span(path, offset)


# Names a hint lists at the most: a thousand phases are not a hint.
MAX_LISTED = 12


def _suggest(name: str, options: list[str], suggestions: Suggestions) -> str:
    close = suggestions.closest(name, options)
    listed = ", ".join(options[:MAX_LISTED])
    if len(options) > MAX_LISTED:
        listed += f", ... ({len(options)} in all)"
    return f"did you mean {close!r}? known: {listed}" if close else f"known: {listed}"


class MissionBuilder:
    """Builds the model from schema-valid, SI-converted data."""

    def __init__(self, file: str, data: dict[str, Any], raw: dict[str, Any], source: SourceMap,
                 resolver: PluginResolver | None,
                 read_calibration: CalibrationReader | None = None) -> None:
        self.file = file
        self.data = data
        self.raw = raw
        self.source = source
        self.resolver = resolver
        self.read_calibration = read_calibration
        self.diags: list[Diagnostic] = []
        self.suggestions = Suggestions()
        # Each guard text compiled once: a text written again is a copy (a guard of its own).
        self.compiled: dict[str, Guard | GuardError] = {}

    def suggest(self, name: str, options: list[str]) -> str:
        """A hint for a misspelt ``name``: the closest of ``options``, and some of them."""
        return _suggest(name, options, self.suggestions)

    @property
    def errors(self) -> list[Diagnostic]:
        """The diagnostics found so far of severity error."""
        return [d for d in self.diags if d.severity == "error"]

    def error(self, code: str, message: str, path: Path_, hint: str, *,
              key: bool = False, severity: Severity = "error") -> None:
        """Report a problem at the value at ``path`` (at its key, with ``key``)."""
        where = self.source.key(path) if key else self.source.value(path)
        self.diags.append(Diagnostic(code, severity, message, where, hint))

    def warn(self, code: str, message: str, path: Path_, hint: str) -> None:
        """Report a warning at the value at ``path``."""
        self.error(code, message, path, hint, severity="warning")

    # -- the whole mission -------------------------------------------------------------

    def build(self) -> Mission | None:
        """The mission from ``data``; every problem found on the way goes to ``diags``."""
        d = self.data
        navigation = Navigation((d.get("navigation") or {}).get("altitude_sigma", 0.0))
        fld = replace(self.field(d["field"]), altitude_margin_m=navigation.altitude_sigma_m)
        targets = self.targets(d["targets"])
        constants = {
            "field.width": fld.width_m, "field.length": fld.length_m,
            "field.altitude.min": fld.altitude_min_m, "field.altitude.max": fld.altitude_max_m,
            "field.standoff": fld.standoff_m,
        }
        root = schema.mission_schema()
        collection_data = d.get("collection") or schema.convert(
            root["properties"]["collection"], {}, root)
        collection = Collection(collection_data["coarse"], collection_data["fine"],
                                collection_data["joint"])
        limits = d.get("limits") or schema.convert(root["properties"]["limits"], {}, root)
        constants.update({"collection.coarse": collection.coarse_s,
                          "collection.fine": collection.fine_s,
                          "collection.joint": collection.joint_s,
                          "limits.mission_time": limits["mission_time"]})
        self.table = SignalTable(targets, constants)
        sensors = self.sensors(d["sensors"])
        localizers = self.plugins("localizers", d.get("localizer"), ("localizer",))
        planner = self.planner(d.get("planner") or {})
        self.time_limit(limits["mission_time"], planner, collection)
        phase_names = list(d["phases"])
        finals = self.phase_list(d["final"], ("final",), phase_names)
        initial = d["initial"]
        if initial not in phase_names:
            self.error("E201", f"initial phase {initial!r} is not a phase", ("initial",),
                       self.suggest(initial, phase_names))
        elif initial in finals:
            self.error("E202", f"initial phase {initial!r} is also final", ("initial",),
                       "start in a phase that does something, such as takeoff")
        phases = {name: self.phase(name, spec, phase_names, finals, targets, sensors)
                  for name, spec in d["phases"].items()}
        self.altitude_margins(phases, fld)
        # Without a `then:`, the time limit leads to the first final phase.
        limits = {**limits, "then": limits.get("then") or (finals[0] if finals else "")}
        safety, safety_transitions = self.safety(d.get("safety") or [], limits, phase_names,
                                                 finals)
        mission = Mission(
            name=d["mission"], format=d["format"], description=d.get("description", ""),
            path=self.file, field=fld, targets=MappingProxyType(targets),
            sensors=MappingProxyType(sensors), localizers=localizers, planner=planner,
            collection=collection, mission_time_s=limits["mission_time"],
            timeout_phase=limits["then"], safety=tuple(safety),
            safety_transitions=MappingProxyType(safety_transitions), initial=initial,
            finals=frozenset(finals), phases=MappingProxyType(phases),
            operator=self.operator(d.get("operator") or {}), navigation=navigation,
            tracking=self.tracking(d.get("tracking")),
        )
        self.tracking_fits(mission)
        return mission

    def field(self, f: dict[str, Any]) -> Field:
        """The field, its size, altitude band and launch pad checked (E103, E50x, W503)."""
        (width, length), (lo, hi), home = f["size"], f["altitude"], f["home"]
        fld = Field(width, length, lo, hi, (home[0], home[1]), f["standoff"],
                    f.get("heading", 0.0))
        for i, (v, what) in enumerate(((width, "east-west size"), (length, "north-south size"))):
            if v <= 0:
                self.error("E103", f"the field's {what} must be positive", ("field", "size", i),
                           "write a size such as 150 ft")
        if lo <= 0:
            self.error("E502", "the altitude band's bottom must be above the ground",
                       ("field", "altitude", 0), "write a bottom such as 30 ft")
        if hi <= lo:
            self.error("E502", "the altitude band's top must be above its bottom",
                       ("field", "altitude", 1), "write [bottom, top], such as [30 ft, 60 ft]")
        if width > 0 and length > 0:
            gap = fld.distance_to_field(*fld.home_m)
            if fld.contains(*fld.home_m):
                self.error("E500", "the launch pad is inside the field", ("field", "home"),
                           "put the pad outside the field, at least the standoff away "
                           "(FR 3), such as [-30 ft, -30 ft]")
            elif gap + 1e-9 < fld.standoff_m:
                self.error("E501", f"the launch pad is {gap:.2f} m from the field, closer than "
                           f"the standoff of {fld.standoff_m:.2f} m", ("field", "home"),
                           "move the pad further out or lower field.standoff")
            elif gap > PAD_MAX_DISTANCE_M:
                self.error("E503", f"the launch pad is {format_quantity(gap, LENGTH)} from the "
                           f"field, more than {format_quantity(PAD_MAX_DISTANCE_M, LENGTH)}",
                           ("field", "home"), "the pad is beside the field; check the numbers "
                           "and their units, such as [-30 ft, -30 ft]")
            elif gap > PAD_USUAL_DISTANCE_M:
                self.warn("W503", f"the launch pad is {format_quantity(gap, LENGTH)} from the "
                          f"field, more than {format_quantity(PAD_USUAL_DISTANCE_M, LENGTH)}",
                          ("field", "home"), "a pilot keeps the copter in sight to take over "
                          "(AUT 11); if the pad is that far, the warning can stay")
        return fld

    def targets(self, t: dict[str, Any]) -> dict[str, Target]:
        """The targets in file order; reserved names, keywords and shared markers are errors."""
        out: dict[str, Target] = {}
        markers: dict[int, str] = {}
        for index, (name, spec) in enumerate(t.items()):
            spec = spec or {}
            if name in RESERVED_TARGETS:
                self.error("E200", f"target name {name!r} is reserved", ("targets", name),
                           "reserved: " + ", ".join(sorted(RESERVED_TARGETS)), key=True)
            elif keyword.iskeyword(name):  # `lambda.in_view` would not parse in a guard
                self.error("E200", f"target name {name!r} is a keyword of the guard language: "
                           "no guard could name it", ("targets", name),
                           f"rename it, such as {name}_1", key=True)
            marker = spec.get("marker")
            if marker is not None:
                if marker in markers:
                    self.diags.append(Diagnostic(
                        "E210", "error", f"targets {markers[marker]!r} and {name!r} both carry "
                        f"marker {marker}", self.source.value(("targets", name, "marker")),
                        "give each target its own marker id"))
                markers[marker] = name
            out[name] = Target(name, index, marker, spec.get("description", ""),
                               self.source.key(("targets", name)))
        return out

    def sensors(self, s: dict[str, Any]) -> dict[str, Sensor]:
        """The sensors, each with its detector and localizer plugins and its calibration."""
        out: dict[str, Sensor] = {}
        for name, spec in s.items():
            mount = spec.get("mount") or {"roll": 0.0, "pitch": 0.0, "yaw": 0.0}
            detectors = self.plugins("detectors", spec.get("detector"),
                                     ("sensors", name, "detector"))
            localizers = self.plugins("localizers", spec.get("localizer"),
                                      ("sensors", name, "localizer"))
            spans = {key: self.source.value(("sensors", name, key))
                     for key in self._raw_at(("sensors", name))}
            sensor = Sensor(name, (spec["resolution"][0], spec["resolution"][1]),
                            (spec["fov"][0], spec["fov"][1]), spec["rate"],
                            (mount["roll"], mount["pitch"], mount["yaw"]), detectors,
                            self.source.key(("sensors", name)), localizers,
                            spans=MappingProxyType(spans))
            if "calibration" in spec:
                sensor = replace(sensor, calibration=self.calibration(sensor,
                                                                      spec["calibration"]))
            out[name] = sensor
        return out

    # -- calibration files -------------------------------------------------------------

    def calibration(self, sensor: Sensor, written: str) -> Calibration:
        """A sensor's calibration file, read and held to the sensor when there is a reader.

        E600 for a file that is not there, E601 for one that is not a calibration, E602 for a
        calibration of another image size than the sensor's ``resolution``, W603 for a field
        of view more than :data:`FOV_TOLERANCE_RAD` from the sensor's ``fov``.
        """
        at: Path_ = ("sensors", sensor.name, "calibration")
        found = Calibration(calibration_path(self.file, written), written, self.source.value(at))
        if self.read_calibration is None:
            return found  # the mission layer alone reads no file but the mission
        intrinsics = self._read_calibration(sensor.name, found, at)
        if intrinsics is None:
            return found
        self._check_calibration(sensor, found, intrinsics)
        return replace(found, intrinsics=intrinsics)

    def _read_calibration(self, sensor: str, found: Calibration,
                          at: Path_) -> Intrinsics | None:
        """The file's intrinsics, or None with the diagnostic that says why not."""
        assert self.read_calibration is not None
        path, what = found.path, f"sensor {sensor!r}: calibration {found.written!r}"
        folder, shown = str(Path(self.file).parent), os.path.normpath(path)
        missing = None
        if not found.written.strip():
            missing = f"sensor {sensor!r}: calibration names no file"
        elif not os.path.exists(path):
            missing = f"{what} not found: there is no {shown}"
        elif os.path.isdir(path):
            missing = f"{what} is a directory ({shown}), not a file"
        elif not os.access(path, os.R_OK):
            missing = f"{what} cannot be read: {shown} is not readable (permission denied)"
        if missing is not None:
            self.error("E600", missing, at,
                       f"the path is relative to the mission file's directory ({folder}); "
                       "copy missions/cameras/imx708-wide-binned.yaml, or write one with "
                       "CameraModel.save_calibration (docs/mission-file.md)")
            return None
        hint = ("a calibration is an OpenCV FileStorage file (YAML, XML or JSON) with "
                "camera_matrix (3 x 3), distortion_coefficients, image_width and image_height, "
                "as CameraModel.save_calibration writes it (see "
                "missions/cameras/imx708-wide-binned.yaml)")
        if os.path.getsize(path) == 0:  # OpenCV's word for it is an assertion on a buffer
            self.error("E601", f"{what} is not a calibration: the file is empty", at, hint)
            return None
        try:
            return self.read_calibration(path)
        except CalibrationError as exc:
            reason = str(exc).removeprefix(f"read calibration {path!r}: ")
            self.error("E601", f"{what} is not a calibration: {reason.rstrip('.')}", at, hint)
        except Exception as exc:  # the reader's (OpenCV's) failure is told, never raised
            self.diags.append(Diagnostic(
                "E601", "error", f"{what} is not a calibration: reading it failed "
                f"({type(exc).__name__}: {' '.join(str(exc).split())})",
                self.source.value(at), hint, details=traceback.format_exc()))
        return None

    def _check_calibration(self, sensor: Sensor, found: Calibration,
                           lens: Intrinsics) -> None:
        """The calibration's image size is the sensor's resolution (E602), its fov its (W603)."""
        width, height = sensor.resolution
        if (lens.width_px, lens.height_px) != (width, height):
            self.diags.append(Diagnostic(
                "E602", "error", f"sensor {sensor.name!r}: resolution [{width}, {height}] is not "
                f"the image size of its calibration, {lens.width_px} x {lens.height_px}",
                sensor.spans.get("resolution", sensor.span),
                f"fly the mode it was calibrated in (resolution: [{lens.width_px}, "
                f"{lens.height_px}]), or calibrate at {width} x {height}; a binned mode of the "
                f"same lens is its calibration scaled: CameraModel.from_calibration_file(FILE)"
                f".scaled({width}, {height}).save_calibration(NEW)",
                (Related(found.span, f"calibrated at {lens.width_px} x {lens.height_px}"),)))
            return
        if not all(math.isfinite(f) for f in lens.fov_rad):
            return  # a lens whose edges undistort to nothing: its fov cannot be compared
        if max(abs(a - b) for a, b in zip(sensor.fov_rad, lens.fov_rad, strict=True)
               ) <= FOV_TOLERANCE_RAD:
            return

        def degrees(fov: tuple[float, float]) -> str:
            return f"[{math.degrees(fov[0]):.1f} deg, {math.degrees(fov[1]):.1f} deg]"

        self.diags.append(Diagnostic(
            "W603", "warning", f"sensor {sensor.name!r}: fov {degrees(sensor.fov_rad)} is not "
            f"the field of view of its calibration, {degrees(lens.fov_rad)}",
            sensor.spans.get("fov", sensor.span),
            "the motion primitives plan the footprint with fov and the localizers place with "
            f"the calibration: write fov: {degrees(lens.fov_rad)}",
            (Related(found.span, "the lens's field of view through its principal point, its "
                                 "distortion undone"),)))

    def planner(self, p: dict[str, Any]) -> Planner:
        """The planner's settings; a vote's majority that is none is an error (E209)."""
        vote = p.get("vote") or {}
        window, majority = vote.get("window", 5), vote.get("majority", 3)
        if majority > window or majority * 2 <= window:
            self.error("E209", f"a majority of {majority} out of {window} is not a majority",
                       ("planner", "vote", "majority") if "vote" in p else ("planner",),
                       f"use a majority from {window // 2 + 1} to {window}")
        return Planner(p.get("rate", 2.0), window, majority, p.get("estimate_window", 15))

    def time_limit(self, mission_s: float, planner: Planner, collection: Collection) -> None:
        """A time limit that ends the mission before it can do anything, or its data."""
        limits = self.raw.get("limits")
        if not isinstance(limits, dict) or "mission_time" not in limits:
            return  # the default, 8 min
        path: Path_ = ("limits", "mission_time")
        vote_s = planner.vote_majority / planner.rate_hz
        if mission_s < vote_s:
            self.error("E103", f"limits.mission_time {format_quantity(mission_s, TIME)} ends the "
                       "mission before the planner can take one transition: the vote needs "
                       f"{planner.vote_majority} ticks at {planner.rate_hz:g} Hz "
                       f"({format_quantity(vote_s, TIME)})", path,
                       "a mission lasts minutes, such as 8 min")
            return
        for kind in ("coarse", "fine", "joint"):
            need_s = getattr(collection, f"{kind}_s")
            if need_s > mission_s:
                self.warn("W103", f"collection.{kind} ({format_quantity(need_s, TIME)}) is "
                          f"longer than limits.mission_time ({format_quantity(mission_s, TIME)}): "
                          "the time limit ends every run before it is gathered", path,
                          f"lengthen the time limit, or shorten collection.{kind}")

    def altitude_margins(self, phases: Mapping[str, Phase], fld: Field) -> None:
        """W504 for each motion whose ``altitude`` is within the altimeter's error of an edge.

        With a per-flight error of one sigma, the true altitude leaves the band on the flights
        whose error is larger than the margin the motion leaves.
        """
        sigma = fld.altitude_margin_m
        if not sigma > 0.0:
            return
        lo, hi = fld.altitude_min_m, fld.altitude_max_m
        fly_lo, fly_hi = fld.flying_band_m
        for name, phase in phases.items():
            ref = phase.motion
            altitude = ref.params.get("altitude")
            if not isinstance(altitude, int | float) or not lo <= altitude <= hi:
                continue  # absent, or outside the band: the motion's own check says so
            margin = min(altitude - lo, hi - altitude)
            if margin + 1e-9 >= sigma:
                continue
            edge, which = (lo, "bottom") if altitude - lo <= hi - altitude else (hi, "top")
            # The true altitude is the flown one minus a N(0, sigma) error, once per flight.
            out = 0.5 * math.erfc(margin / sigma / math.sqrt(2.0))
            self.warn("W504", f"phase {name!r} flies at {format_quantity(altitude, LENGTH)}, "
                         f"{format_quantity(margin, LENGTH)} from the band's {which} "
                         f"({format_quantity(edge, LENGTH)}), within the altimeter's "
                         f"{format_quantity(sigma, LENGTH)} (navigation.altitude_sigma): the "
                         f"true altitude is outside the band on about {100.0 * out:.0f}% of "
                         f"flights", ("phases", name, "motion", "altitude"),
                         f"fly from {format_quantity(fly_lo, LENGTH)} to "
                         f"{format_quantity(fly_hi, LENGTH)}, or declare the altimeter's "
                         f"real error if it is better")

    def operator(self, o: dict[str, Any]) -> Operator:
        """The operator's settings, with the defaults for what is absent."""
        default = Operator()
        return Operator(o.get("abort", default.abort_mode), o.get("manual", default.manual_mode),
                        o.get("on_crash", default.on_crash))

    def tracking(self, t: dict[str, Any] | None) -> Tracking:
        """The tracker's settings, the schema's defaults for what is absent (E103).

        Between ``stopped_below`` and ``moving_above`` a target keeps its state: a band that is
        empty or upside down is an error.
        """
        root = schema.mission_schema()
        spec = root["properties"]["tracking"]
        t = t or schema.convert(spec, {}, root)
        confirm = t.get("confirm") or schema.convert(spec["properties"]["confirm"], {}, root)
        tracking = Tracking(
            lost_after_s=t["lost_after"], stopped_below_mps=t["stopped_below"],
            moving_above_mps=t["moving_above"], hysteresis_s=t["hysteresis"],
            speed_window_s=t["speed_window"], confirm_hits=confirm["hits"],
            confirm_window_s=confirm["within"], gate_chi2=t["gate"],
            prediction_sigma_m=t["prediction_sigma"], max_target_speed_mps=t["max_target_speed"],
            ignore_radius_m=t["ignore_radius"], marker_memory_s=t["marker_memory"],
            identified_takes_blobs=t["identified_takes_blobs"])
        if tracking.moving_above_mps <= tracking.stopped_below_mps:
            # The defaults make a band: at least one of the two is written.
            key = "moving_above" if "moving_above" in self.raw["tracking"] else "stopped_below"
            self.error("E103", f"tracking.moving_above "
                       f"({format_quantity(tracking.moving_above_mps, SPEED)}) must be more than "
                       f"tracking.stopped_below "
                       f"({format_quantity(tracking.stopped_below_mps, SPEED)})",
                       ("tracking", key), "a target stops under stopped_below and moves over "
                       "moving_above, and keeps its state between the two: write moving_above "
                       "above stopped_below, such as 0.2 m/s and 0.5 m/s")
        return tracking

    def tracking_fits(self, mission: Mission) -> None:
        """A ``tracking.lost_after`` shorter than a target stays in view (E103).

        Such a target would be in view and lost at once, which the guard analysis holds
        impossible. Only a written ``lost_after`` is checked: the default is today's.
        """
        written = self.raw.get("tracking")
        if not isinstance(written, dict) or "lost_after" not in written:
            return
        lost_s, in_view_s = mission.tracking.lost_after_s, mission.in_view_s
        if lost_s < in_view_s:
            self.error("E103", f"tracking.lost_after ({format_quantity(lost_s, TIME)}) is shorter "
                       f"than a target stays in view ({format_quantity(in_view_s, TIME)}: "
                       f"planner.estimate_window, {mission.planner.estimate_window} frames at the "
                       "fastest camera's rate, and at least "
                       f"{format_quantity(MIN_IN_VIEW_S, TIME)}): a target would be lost while "
                       "in view", ("tracking", "lost_after"),
                       f"lengthen lost_after to {format_quantity(in_view_s, TIME)} or more, such "
                       "as 3 s, or shorten planner.estimate_window")

    def phase_list(self, names: list[str], path: Path_, phases: list[str]) -> list[str]:
        """Those of ``names`` that are phases; each other one is an error (E201)."""
        good = []
        for i, name in enumerate(names):
            if name in phases:
                good.append(name)
            else:
                self.error("E201", f"{name!r} is not a phase", (*path, i),
                           self.suggest(name, phases))
        return good

    # -- phases ----------------------------------------------------------------------

    def phase(self, name: str, spec: dict[str, Any], phase_names: list[str],
              finals: list[str], targets: Mapping[str, Target],
              sensors: Mapping[str, Sensor]) -> Phase:
        """The phase ``name``: its motion, what it collects and its transitions, checked."""
        base: Path_ = ("phases", name)
        if name in RESERVED_ROOTS:
            self.error("E200", f"phase name {name!r} is reserved", base,
                       "reserved: " + ", ".join(sorted(RESERVED_ROOTS)), key=True)
        motion = self.plugin("motions", spec["motion"], (*base, "motion"))
        collect = None
        if "collect" in spec:
            c = spec["collect"]
            cpath = (*base, "collect")
            target = c.get("target", "focus")
            if target not in ("focus", "all") and target not in targets:
                self.error("E205", f"collect.target {target!r} is not a target",
                           (*cpath, "target"), self.suggest(target, ["focus", "all", *targets]))
            if c["sensor"] not in sensors:
                self.error("E204", f"sensor {c['sensor']!r} is not declared", (*cpath, "sensor"),
                           self.suggest(c["sensor"], list(sensors)))
            collect = Collect(c["kind"], target, c["sensor"], self.source.key(cpath))
        transitions: list[Transition] = []
        for i, t in enumerate(spec.get("transitions") or []):
            tpath = (*base, "transitions", i)
            dest = t["to"]
            ok = True
            if dest not in phase_names:
                self.error("E203", f"transition target {dest!r} is not a phase", (*tpath, "to"),
                           self.suggest(dest, phase_names))
                ok = False
            focus = t.get("focus")
            if focus is not None and focus not in targets and focus not in TARGET_ALIASES[1:]:
                self.error("E205", f"focus {focus!r} is not a target", (*tpath, "focus"),
                           self.suggest(focus, [*targets, "next_target"]))
                ok = False
            guard = self.guard(t["when"], (*tpath, "when"))
            if guard is None or not ok:
                continue
            transitions.append(Transition(
                name, dest, guard, focus, i, False, "", self.source.value(tpath),
                guard_span(self.source, (*tpath, "when"), 0)))
        if name in finals and transitions:
            self.error("E206", f"final phase {name!r} has transitions",
                       (*base, "transitions"), "remove them, or take the phase out of final:",
                       key=True)
        return Phase(name, spec.get("description", ""), motion, collect, tuple(transitions),
                     name in finals, self.source.key(base))

    def guard(self, when: Any, path: Path_) -> Guard | None:
        """The guard ``when`` at ``path``, compiled once per text; None when it does not compile."""
        text = "true" if when is True else "false" if when is False else str(when)
        compiled = self.compiled.get(text)
        if compiled is None:
            try:
                compiled = self.compiled[text] = compile_guard(text, self.table)
                return compiled
            except GuardError as exc:
                compiled = self.compiled[text] = exc
        if isinstance(compiled, Guard):
            return compiled.copy()
        offset = compiled.offset if isinstance(when, str) else 0
        self.diags.append(Diagnostic(compiled.code, "error", compiled.message,
                                     guard_span(self.source, path, offset), compiled.hint))
        return None

    # -- safety rules and the time limit -------------------------------------------------

    def safety(self, rules: list[dict[str, Any]], limits: dict[str, Any],
               phase_names: list[str], finals: list[str]
               ) -> tuple[list[SafetyRule], dict[str, tuple[Transition, ...]]]:
        """The safety rules, the time limit first, and the transitions they add to each phase."""
        out: list[SafetyRule] = []
        guards: list[Guard] = []  # each rule's, compiled once for all the phases it covers
        names: set[str] = set()
        # The time limit comes first: when the mission's time is up, it ends, whatever else.
        then = limits["then"]
        lpath: Path_ = ("limits", "then") if "limits" in self.raw and "then" in (
            self.raw.get("limits") or {}) else ("limits",)
        if then not in phase_names:
            self.error("E201", f"the time limit leads to {then!r}, which is not a phase", lpath,
                       self.suggest(then, phase_names))
        elif then not in finals:
            self.error("E208", f"the time limit leads to {then!r}, which is not final", lpath,
                       f"add {then} to final:, or name a final phase")
        else:
            span = self.source.value(("limits",)) if "limits" in self.raw else Span(
                self.file, 1, 1)
            rule = SafetyRule(TIME_LIMIT_RULE, then, "mission.elapsed >= limits.mission_time",
                              frozenset(set(phase_names) - set(finals)), span, span)
            out.append(rule)
            guards.append(compile_guard(rule.when, self.table))
        for i, r in enumerate(rules):
            rpath: Path_ = ("safety", i)
            if r["name"] in names or r["name"] == TIME_LIMIT_RULE:
                self.error("E103", f"safety rule name {r['name']!r} is used twice"
                           if r["name"] in names else f"{TIME_LIMIT_RULE!r} is reserved for "
                           "the time limit", (*rpath, "name"), "give each rule its own name")
            names.add(r["name"])
            if r["to"] not in phase_names:
                self.error("E203", f"safety rule target {r['to']!r} is not a phase",
                           (*rpath, "to"), self.suggest(r["to"], phase_names))
                continue
            if "only" in r and "except" in r:
                self.error("E103", f"safety rule {r['name']!r} has both only: and except:",
                           (*rpath, "except"), "keep one: only: lists the phases the rule "
                           "leaves, except: the phases it does not", key=True)
            except_ = self.phase_list(r.get("except", []), (*rpath, "except"), phase_names)
            if "only" in r:
                applies = set(self.phase_list(r["only"], (*rpath, "only"), phase_names))
            else:
                applies = set(phase_names) - set(except_)
            applies -= set(finals)
            guard = self.guard(r["when"], (*rpath, "when"))
            if guard is None:
                continue
            rule = SafetyRule(r["name"], r["to"], guard.source, frozenset(applies),
                              self.source.value(rpath), guard_span(self.source, (*rpath, "when"),
                                                                   0))
            out.append(rule)
            guards.append(guard)
        count = sum(len(rule.applies_to) for rule in out)
        if count > MAX_SAFETY_TRANSITIONS:
            self.error("E211", f"the {len(rules)} safety rules and the time limit make "
                       f"{count:,} transitions over {len(phase_names)} phases; the limit is "
                       f"{MAX_SAFETY_TRANSITIONS:,}", ("safety",) if "safety" in self.raw
                       else (), "merge rules that lead to one phase into one with 'or', or "
                       "give rules only: lists", key="safety" in self.raw)
            return out, {}
        expanded: dict[str, list[Transition]] = {p: [] for p in phase_names}
        for rule, guard in zip(out, guards, strict=True):
            for p in phase_names:
                if p in rule.applies_to:
                    ts = expanded[p]
                    # Each phase gets a guard of its own, so no history is ever shared.
                    ts.append(Transition(p, rule.dest, guard.copy(), None, len(ts), True,
                                         rule.name, rule.span, rule.guard_span))
        return out, {p: tuple(ts) for p, ts in expanded.items() if ts}

    # -- plugins ---------------------------------------------------------------------

    def plugins(self, kind: str, spec: Any, path: Path_) -> tuple[PluginRef, ...]:
        """None (absent), one plugin or a list of them, as a tuple."""
        if spec is None:
            return ()
        if isinstance(spec, list):
            return tuple(self.plugin(kind, item, (*path, i)) for i, item in enumerate(spec))
        return (self.plugin(kind, spec, path),)

    def plugin(self, kind: str, spec: Any, path: Path_) -> PluginRef:
        """One plugin reference, its parameters resolved when there is a resolver."""
        if isinstance(spec, str):
            label, raw, name_path = spec, {}, path
        else:
            label = spec["use"]
            raw = {k: v for k, v in self._raw_at(path).items() if k != "use"}
            name_path = (*path, "use")
        distribution, _, name = label.rpartition(":")
        name_span = self.source.value(name_path)
        params: dict[str, Any] = dict(raw)
        if self.resolver is not None:
            resolved, diags = self.resolver.resolve(kind, name, distribution or None, raw,
                                                    self.source, path, name_span)
            self.diags.extend(diags)
            if resolved is not None:
                params = resolved
        spans = {k: self.source.value((*path, k)) for k in raw}
        return PluginRef(kind, name, distribution or None, MappingProxyType(params), name_span,
                         MappingProxyType(spans))

    def _raw_at(self, path: Path_) -> dict[str, Any]:
        node: Any = self.raw
        for part in path:
            node = node[part]
        assert isinstance(node, dict)
        return node
