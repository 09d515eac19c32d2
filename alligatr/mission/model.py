"""The mission model: immutable, typed, in SI units and the ENU field frame.

The loader builds these objects from a mission file; the validator, the diagram and the engine
all read the same ones. Lengths are metres, times seconds, angles radians, rates hertz. The
frame is ENU with its origin at the field's south-west corner: x east, y north, z up from the
launch pad's ground.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from alligatr.errors import Span
from alligatr.geometry import Box
from alligatr.mission.guards import Guard
from alligatr.mission.signals import MIN_IN_VIEW_S

CollectKind = Literal["coarse", "fine", "joint"]

@dataclass(frozen=True)
class Field:
    """The mission area: a rectangle from the origin, an altitude band and the launch pad.

    Attributes:
        width_m: East-west size.
        length_m: North-south size.
        altitude_min_m: Lowest altitude the mission may fly at inside the field.
        altitude_max_m: Highest altitude.
        home_m: The launch pad's (x, y), outside the field.
        standoff_m: The least distance from the pad to the field's perimeter.
        heading_rad: The bearing of the field's y axis from true north, clockwise (its
            "north" on the compass; for a copter flown over MAVLink).
        altitude_margin_m: How far inside the band the motions plan to fly: the altimeter's
            one-sigma error (``navigation.altitude_sigma``), since the true altitude is the
            flown one minus that error. 0 when the mission declares none.
    """

    width_m: float
    length_m: float
    altitude_min_m: float
    altitude_max_m: float
    home_m: tuple[float, float]
    standoff_m: float
    heading_rad: float = 0.0
    altitude_margin_m: float = 0.0

    @property
    def flying_band_m(self) -> tuple[float, float]:
        """The altitudes a motion plans in: the band, ``altitude_margin_m`` inside each edge.

        A margin of half the band or more leaves its middle only.
        """
        lo, hi = self.altitude_min_m, self.altitude_max_m
        m = self.altitude_margin_m
        if 2.0 * m >= hi - lo:
            return ((lo + hi) / 2.0, (lo + hi) / 2.0)
        return (lo + m, hi - m)

    @property
    def center_m(self) -> tuple[float, float]:
        """The field's centre (x, y)."""
        return (self.width_m / 2.0, self.length_m / 2.0)

    @property
    def fence(self) -> Box:
        """The geofence every setpoint is clamped to: the field and its altitude band."""
        return Box(0.0, 0.0, self.altitude_min_m, self.width_m, self.length_m,
                   self.altitude_max_m)

    @property
    def transit(self) -> Box:
        """Where the legs between the pad and the field may fly.

        The smallest box that holds the field and the pad, from the ground to the band's top.
        """
        hx, hy = self.home_m
        return Box(min(0.0, hx), min(0.0, hy), 0.0, max(self.width_m, hx),
                   max(self.length_m, hy), self.altitude_max_m)

    def contains(self, x: float, y: float) -> bool:
        """True if (x, y) is inside the field rectangle."""
        return 0.0 <= x <= self.width_m and 0.0 <= y <= self.length_m

    def distance_to_field(self, x: float, y: float) -> float:
        """Distance from (x, y) to the field rectangle; 0 inside it."""
        dx = max(0.0 - x, 0.0, x - self.width_m)
        dy = max(0.0 - y, 0.0, y - self.length_m)
        return math.hypot(dx, dy)


@dataclass(frozen=True)
class PluginRef:
    """A plugin named by the mission, with its parameters converted to SI.

    Attributes:
        kind: ``motions``, ``detectors``, ``localizers`` or ``vehicles``.
        name: The entry point's name.
        distribution: The distribution pinned as ``distribution:name``, if any.
        params: The parameters, in SI units.
        span: Where the plugin is named.
        param_spans: Where each parameter stands, for precise diagnostics.
    """

    kind: str
    name: str
    distribution: str | None
    params: Mapping[str, Any]
    span: Span
    param_spans: Mapping[str, Span] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """The name as the mission wrote it, with the pinned distribution if any."""
        return f"{self.distribution}:{self.name}" if self.distribution else self.name


@dataclass(frozen=True)
class Target:
    """A ground vehicle to localize. ``index`` is its place in the pursuit order."""

    name: str
    index: int
    marker: int | None
    description: str
    span: Span


@dataclass(frozen=True)
class Intrinsics:
    """A lens as its calibration file gives it: pure data, read once when the mission loads.

    Attributes:
        width_px, height_px: The image size it was calibrated at.
        matrix: The 3 x 3 intrinsic matrix ``K``, pixels, row by row.
        distortion: OpenCV's distortion coefficients (``k1, k2, p1, p2, k3``, or 4, 8, 12 or
            14 of them).
        fov_rad: (horizontal, vertical) field of view through the principal point with the
            distortion undone: the one whose footprint (:meth:`Sensor.footprint_m`) is the
            lens's, which the sensor's ``fov`` should be.
    """

    width_px: int
    height_px: int
    matrix: tuple[tuple[float, float, float], tuple[float, float, float],
                  tuple[float, float, float]]
    distortion: tuple[float, ...]
    fov_rad: tuple[float, float]


@dataclass(frozen=True)
class Calibration:
    """The calibration file a sensor names (``calibration:``).

    Attributes:
        path: Where the file is read: the written path, relative to the mission file's
            directory unless absolute.
        written: The path as the mission file writes it.
        span: Where the mission file writes it.
        intrinsics: What the file holds, as ``validate`` read it; None when the mission was
            loaded without reading it (:func:`alligatr.mission.loader.check_text` without a
            calibration reader), and then the camera model reads the file itself.
    """

    path: str
    written: str
    span: Span
    intrinsics: Intrinsics | None = None


@dataclass(frozen=True)
class Sensor:
    """A camera.

    Attributes:
        resolution: (width, height) in pixels.
        fov_rad: (horizontal, vertical) field of view: the footprint the motion primitives
            plan with. With a calibration, ``validate`` checks it against the lens's.
        rate_hz: Frame rate.
        mount_rad: (roll, pitch, yaw) of the camera relative to pointing straight down along
            the body's z-axis with the image's x-axis along the body's x-axis.
        detectors: The detector plugins that run on each of its frames, in the mission's order
            (empty: the camera records but detects nothing).
        localizers: The localizers that place its detections, if it names its own (otherwise
            the mission's); each detection goes to the first that accepts it.
        calibration: The lens's calibration file, if it names one: then the camera model's
            intrinsics and distortion are the file's, and ``resolution`` is its image size.
            Without one, the camera is the ideal pinhole of ``resolution`` and ``fov_rad``.
        spans: Where the value of each of its keys stands in the mission file.
    """

    name: str
    resolution: tuple[int, int]
    fov_rad: tuple[float, float]
    rate_hz: float
    mount_rad: tuple[float, float, float]
    detectors: tuple[PluginRef, ...]
    span: Span
    localizers: tuple[PluginRef, ...] = ()
    calibration: Calibration | None = None
    spans: Mapping[str, Span] = field(default_factory=dict)

    def footprint_m(self, altitude_m: float) -> tuple[float, float]:
        """Ground footprint (along image x, along image y) from ``altitude_m``.

        Looking straight down over flat ground.
        """
        return (2.0 * altitude_m * math.tan(self.fov_rad[0] / 2.0),
                2.0 * altitude_m * math.tan(self.fov_rad[1] / 2.0))


@dataclass(frozen=True)
class Planner:
    """The planner's rates and smoothing.

    Attributes:
        rate_hz: Ticks per second.
        vote_window: How many recent proposals the phase vote looks at.
        vote_majority: How many of them must agree for a transition to be taken.
        estimate_window: Camera frames the target estimate smooths over.
    """

    rate_hz: float
    vote_window: int
    vote_majority: int
    estimate_window: int


@dataclass(frozen=True)
class Tracking:
    """How the tracker makes targets of observations and decides their states (``tracking:``).

    The defaults are the schema's, in SI units: a mission without the section flies with them.

    Attributes:
        lost_after_s: A seen target with no observation for longer than this is lost.
        stopped_below_mps: Under this speed a target is stopping...
        moving_above_mps: ... and over this it is moving (more than ``stopped_below_mps``),
        hysteresis_s: ... once the condition has held this long.
        speed_window_s: The span of the speed fit.
        confirm_hits: Frames a candidate must be seen in to become a target...
        confirm_window_s: ... within this long.
        gate_chi2: The association gate: squared Mahalanobis distance (2 degrees of
            freedom; 13.8 holds 99.9% of true associations).
        prediction_sigma_m: Uncertainty added to every prediction (a vehicle's size, a turn).
        max_target_speed_mps: How fast a target may drive, for the prediction's uncertainty.
        ignore_radius_m: Blobs this close to a localized target's estimate are ignored.
        marker_memory_s: A target whose marker any camera read within this long takes no
            blobs: its position comes from its marker.
        identified_takes_blobs: Whether a target once identified by its marker takes blobs
            at all (when its marker has not been read for ``marker_memory_s``). Off by
            default: a blob near a target whose marker cannot be read right now is as likely
            to be clutter, and following clutter loses the target; turn it on for markers
            that are unreadable for long stretches (too small, too high).
    """

    lost_after_s: float = 3.0
    stopped_below_mps: float = 0.2
    moving_above_mps: float = 0.5
    hysteresis_s: float = 1.0
    speed_window_s: float = 4.0
    confirm_hits: int = 6
    confirm_window_s: float = 1.0
    gate_chi2: float = 13.8
    prediction_sigma_m: float = 0.5
    max_target_speed_mps: float = 3.0
    ignore_radius_m: float = 2.0
    marker_memory_s: float = 1.0
    identified_takes_blobs: bool = False


@dataclass(frozen=True)
class Operator:
    """What the operator's commands do on a copter flown over MAVLink (``operator:``).

    Attributes:
        abort_mode: The autopilot mode ``abort`` hands the copter to: RTL or LAND.
        manual_mode: The mode ``manual`` hands it to the pilot in (LOITER by default).
        on_crash: The mode a run that ends on an error or a signal leaves it in.
    """

    abort_mode: str = "RTL"
    manual_mode: str = "LOITER"
    on_crash: str = "LOITER"


@dataclass(frozen=True)
class Navigation:
    """How the autopilot knows where the drone is, and how well (``navigation:``).

    Attributes:
        altitude_sigma_m: One-sigma error of the altitude it flies by; 0 if not declared.
    """

    altitude_sigma_m: float = 0.0


@dataclass(frozen=True)
class Collection:
    """How much data of each kind completes a target (seconds)."""

    coarse_s: float
    fine_s: float
    joint_s: float


@dataclass(frozen=True)
class Collect:
    """The data a phase gathers: its kind, for which target, with which sensor.

    The target is ``focus``, ``all`` or a target's name.
    """

    kind: CollectKind
    target: str
    sensor: str
    span: Span


@dataclass(frozen=True)
class Transition:
    """A guarded transition.

    Attributes:
        source: The phase it leaves (for a safety rule, the phase it was expanded for).
        dest: The phase it enters.
        guard: The compiled guard.
        focus: The target that becomes the focus (a target's name or ``next_target``), if any.
        index: Its place among the phase's transitions, from 0.
        safety: True for safety rules and the time limit: checked first, never voted on.
        name: The safety rule's name, or "" for an ordinary transition.
        span: Where it is written.
        guard_span: Where its guard's text starts.
    """

    source: str
    dest: str
    guard: Guard
    focus: str | None
    index: int
    safety: bool
    name: str
    span: Span
    guard_span: Span

    @property
    def when(self) -> str:
        """The guard as written."""
        return self.guard.source


@dataclass(frozen=True)
class SafetyRule:
    """A transition that leaves many phases at once, written once (boundary, time limit)."""

    name: str
    dest: str
    when: str
    applies_to: frozenset[str]
    span: Span
    guard_span: Span


@dataclass(frozen=True)
class Phase:
    """One phase of the mission.

    ``transitions`` are the phase's own, in declared order; :meth:`Mission.transitions_from`
    adds the safety rules in the order the engine checks them.
    """

    name: str
    description: str
    motion: PluginRef
    collect: Collect | None
    transitions: tuple[Transition, ...]
    final: bool
    span: Span


@dataclass(frozen=True)
class Mission:
    """A whole mission, loaded and checked."""

    name: str
    format: int
    description: str
    path: str
    field: Field
    targets: Mapping[str, Target]
    sensors: Mapping[str, Sensor]
    localizers: tuple[PluginRef, ...]
    planner: Planner
    collection: Collection
    mission_time_s: float
    timeout_phase: str
    safety: tuple[SafetyRule, ...]
    safety_transitions: Mapping[str, tuple[Transition, ...]]
    initial: str
    finals: frozenset[str]
    phases: Mapping[str, Phase]
    operator: Operator = Operator()
    navigation: Navigation = Navigation()
    tracking: Tracking = Tracking()

    def transitions_from(self, phase: str) -> tuple[Transition, ...]:
        """Every transition out of ``phase`` in evaluation order: safety first, then its own."""
        return self.safety_transitions.get(phase, ()) + self.phases[phase].transitions

    @property
    def plugins(self) -> tuple[PluginRef, ...]:
        """Every plugin the mission names, phases first."""
        refs = [p.motion for p in self.phases.values()]
        for s in self.sensors.values():
            refs += [*s.detectors, *s.localizers]
        refs += self.localizers
        return tuple(refs)

    def localizers_for(self, sensor: str) -> tuple[PluginRef, ...]:
        """The localizers for ``sensor``'s detections, in order: its own, or the mission's."""
        return self.sensors[sensor].localizers or self.localizers

    @property
    def estimate_window_s(self) -> float:
        """The span the tracker smooths a target's position over, in seconds.

        ``planner.estimate_window`` frames at the fastest camera's rate (30 Hz without one).
        """
        rate = max((s.rate_hz for s in self.sensors.values()), default=30.0)
        return self.planner.estimate_window / rate

    @property
    def in_view_s(self) -> float:
        """How recently a target must have been observed to be in view, in seconds.

        The estimate window, and at least :data:`~alligatr.mission.signals.MIN_IN_VIEW_S`.
        """
        return max(self.estimate_window_s, MIN_IN_VIEW_S)

    @property
    def transition_count(self) -> int:
        """Declared transitions plus the expanded safety transitions."""
        own = sum(len(p.transitions) for p in self.phases.values())
        return own + sum(len(t) for t in self.safety_transitions.values())
