"""The signal catalogue: every name a guard may read, with its type, unit and meaning.

This module is the contract between the world and the mission. The tracker and the vehicle
fill a :class:`Snapshot` with these names; guards read nothing else. The guard-language
reference in ``docs/guards.md`` is generated from this table, and so are the validator's
"did you mean" suggestions, so neither can drift from what the engine provides.

Target signals exist once per target of the mission (``rgv_a.in_view``), once for the target
the current phase works on (``focus.in_view``) and once for the first target, in the declared
order, that is in view and not yet localized (``next_target.in_view``). When there is no focus
or no next target, their signals are unknown, and so is any comparison that reads them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from alligatr.mission.suggest import Suggestions
from alligatr.units import LENGTH, NUMBER, SPEED, TIME, Dimension

ANGLE_DIM = Dimension(angle=1)


@dataclass(frozen=True)
class BoolType:
    """The type of a condition."""

    def __str__(self) -> str:
        return "boolean"


@dataclass(frozen=True)
class NumType:
    """The type of a number with a physical dimension (``NUMBER`` for a plain count)."""

    dim: Dimension

    def __str__(self) -> str:
        return self.dim.name


GType = BoolType | NumType
BOOL = BoolType()


@dataclass(frozen=True)
class Signal:
    """One entry of the catalogue.

    Attributes:
        name: The full name a guard writes; target signals use ``<target>`` as a placeholder.
        type: Boolean, or a number of some dimension.
        doc: One sentence: what it means, and when it is unknown. A key of the mission file
            in backticks (`tracking.lost_after`) is followed, in the docs, by its default.
        stale_after_s: The age beyond which a value counts as unknown; None if it cannot age.
        while_tracked: The value is unknown while its target is lost.
        implies: For boolean signals, the sibling boolean signals (same target) that must then
            hold the given value. Used by the validator's overlap analysis.
        range: For numbers, the least and greatest values the signal can take, in SI units
            (None: unbounded). The validator warns of a comparison the range decides.
        up_to: What of the mission bounds the value from above, when the mission does:
            :data:`MISSION_TIME` for the times that cannot outlast the time limit
            (``mission.elapsed``, the data gathered), :data:`TARGET_COUNT` for a count of
            targets. The validator takes the bound from the mission it checks.
    """

    name: str
    type: GType
    doc: str
    stale_after_s: float | None = None
    while_tracked: bool = False
    implies: Mapping[str, bool] = field(default_factory=dict)
    range: tuple[float | None, float | None] = (None, None)
    up_to: str = ""

    @property
    def range_text(self) -> str:
        """The range in words, as the docs and the validator's messages give it; "" if none."""
        low, high = self.range
        if low is None and high is None:
            return ""
        angle = isinstance(self.type, NumType) and self.type.dim == ANGLE_DIM
        unit = " deg" if angle else f" {self.unit}" if self.unit != "-" else ""

        def show(v: float) -> str:
            return f"{math.degrees(v):.4g}" if angle else f"{v:g}"
        if angle and high == HEADING_MAX_RAD:
            return "from 0 up to 360 deg"
        top = self.up_to or (None if high is None else show(high) + unit)
        if low is not None and top is not None:
            return f"from {show(low)}{'' if self.up_to else unit} to {top}"
        if low is not None:
            return f"at least {show(low)}{unit}"
        return f"at most {top}"

    @property
    def unit(self) -> str:
        """The SI unit of the value, or ``-`` for booleans and counts."""
        if isinstance(self.type, NumType):
            return self.type.dim.si_unit or "-"
        return "-"


TARGET = "<target>"
# The mission's quantities that bound a signal (Signal.up_to).
MISSION_TIME = "limits.mission_time"
TARGET_COUNT = "the number of targets"
# drone.heading is wrapped to [0, 360 deg): it never reaches a full turn.
HEADING_MAX_RAD = math.nextafter(2.0 * math.pi, 0.0)
# Telemetry older than this is unknown: the autopilot streams it at 4 Hz or more.
TELEMETRY_STALE_S = 1.0
# A target observed this recently is in view even when the estimate window is shorter: a
# camera that misses a few frames does not make it blink out of view.
MIN_IN_VIEW_S = 0.5
# What the tracker computes is refreshed every planner tick; older than this, the tracker has
# stopped, and its last word must not keep a transition firing.
TRACKER_STALE_S = 2.0

DRONE_SIGNALS: tuple[Signal, ...] = (
    Signal("drone.x", NumType(LENGTH), "East position in the field frame (origin at the field's "
           "south-west corner).", TELEMETRY_STALE_S),
    Signal("drone.y", NumType(LENGTH), "North position in the field frame.", TELEMETRY_STALE_S),
    Signal("drone.altitude", NumType(LENGTH), "Height above the launch pad's ground.",
           TELEMETRY_STALE_S),
    Signal("drone.speed", NumType(SPEED), "Horizontal ground speed.", TELEMETRY_STALE_S,
           range=(0.0, None)),
    Signal("drone.climb_rate", NumType(SPEED), "Vertical speed, positive up.", TELEMETRY_STALE_S),
    Signal("drone.heading", NumType(ANGLE_DIM), "Compass heading of the body's x-axis, clockwise "
           "from north, from 0 up to (not including) 360 deg.", TELEMETRY_STALE_S,
           range=(0.0, HEADING_MAX_RAD)),
    Signal("drone.in_field", BOOL, "The horizontal position is inside the field rectangle.",
           TELEMETRY_STALE_S),
    Signal("drone.in_band", BOOL, "The altitude is inside the field's altitude band.",
           TELEMETRY_STALE_S),
    Signal("drone.in_bounds", BOOL, "Both in_field and in_band: the drone is inside the geofence.",
           TELEMETRY_STALE_S, implies={"in_field": True, "in_band": True}),
    Signal("drone.home_distance", NumType(LENGTH), "Horizontal distance to the launch pad.",
           TELEMETRY_STALE_S, range=(0.0, None)),
    Signal("drone.armed", BOOL, "The autopilot reports its motors armed.", TELEMETRY_STALE_S),
    Signal("drone.guided", BOOL, "The autopilot is in the mode that takes the engine's setpoints "
           "(GUIDED on ArduPilot).", TELEMETRY_STALE_S),
    Signal("drone.battery", NumType(NUMBER), "Remaining battery charge as a fraction from 0 to 1 "
           "(0.2 is 20 %); unknown when the autopilot does not report it.", 5.0,
           range=(0.0, 1.0)),
)

def _from_tracker(*signals: Signal) -> tuple[Signal, ...]:
    return tuple(dataclasses.replace(s, stale_after_s=TRACKER_STALE_S) for s in signals)


TARGET_SIGNALS: tuple[Signal, ...] = _from_tracker(
    Signal(f"{TARGET}.in_view", BOOL, "Observed by a camera within the estimate window: "
           "`planner.estimate_window` frames at the fastest camera's rate, or "
           f"{MIN_IN_VIEW_S:g} s when that is shorter.", implies={"lost": False, "seen": True}),
    Signal(f"{TARGET}.seen", BOOL, "Observed at least once: its marker read, or a blob seen in "
           "`tracking.confirm.hits` frames within `tracking.confirm.within`; the target has an "
           "estimate."),
    Signal(f"{TARGET}.lost", BOOL, "Seen before, but not observed for longer than "
           "`tracking.lost_after`.", implies={"seen": True, "in_view": False}),
    Signal(f"{TARGET}.x", NumType(LENGTH), "East position of the latest estimate; unknown before "
           "the target is seen."),
    Signal(f"{TARGET}.y", NumType(LENGTH), "North position of the latest estimate; unknown before "
           "the target is seen."),
    Signal(f"{TARGET}.distance", NumType(LENGTH), "Horizontal distance from the drone to the "
           "latest estimate.", range=(0.0, None)),
    Signal(f"{TARGET}.speed", NumType(SPEED), "Estimated ground speed: the slope of a straight "
           "line fitted to the last `tracking.speed_window` of observations; unknown while "
           "lost, or with fewer than six observations spanning half that window.",
           while_tracked=True, range=(0.0, None)),
    Signal(f"{TARGET}.stopped", BOOL, "Tracked, and its speed under `tracking.stopped_below` for "
           "`tracking.hysteresis`; it stays stopped until its speed is over "
           "`tracking.moving_above` for as long; false while lost.",
           implies={"lost": False, "moving": False, "seen": True}),
    Signal(f"{TARGET}.moving", BOOL, "Tracked, and its speed over `tracking.moving_above` for "
           "`tracking.hysteresis`; it stays moving until its speed is under "
           "`tracking.stopped_below` for as long; false while lost.",
           implies={"lost": False, "stopped": False, "seen": True}),
    Signal(f"{TARGET}.accuracy", NumType(LENGTH), "Predicted 2DRMS error of the current estimate; "
           "unknown before enough observations.", while_tracked=False, range=(0.0, None)),
    Signal(f"{TARGET}.coarse_time", NumType(TIME), "Coarse localization data gathered so far "
           "(time in a phase collecting coarse data with the target in view of its sensor).",
           range=(0.0, None), up_to=MISSION_TIME),
    Signal(f"{TARGET}.fine_time", NumType(TIME), "Fine localization data gathered so far.",
           range=(0.0, None), up_to=MISSION_TIME),
    Signal(f"{TARGET}.joint_time", NumType(TIME), "Joint localization data gathered so far.",
           range=(0.0, None), up_to=MISSION_TIME),
    Signal(f"{TARGET}.coarse_done", BOOL, "coarse_time has reached the mission's "
           "collection.coarse."),
    Signal(f"{TARGET}.fine_done", BOOL, "fine_time has reached the mission's collection.fine."),
    Signal(f"{TARGET}.localized", BOOL, "Both coarse_done and fine_done.",
           implies={"coarse_done": True, "fine_done": True}),
)

GLOBAL_SIGNALS: tuple[Signal, ...] = (
    # The engine's own timers: present on every tick, never stale.
    Signal("phase.elapsed", NumType(TIME), "Time since the current phase was entered.",
           range=(0.0, None), up_to=MISSION_TIME),
    Signal("mission.elapsed", NumType(TIME), "Time since the mission started (the take-off).",
           range=(0.0, None), up_to=MISSION_TIME),
    *_from_tracker(
        Signal("all_localized", BOOL, "Every target of the mission is localized."),
        Signal("targets_in_view", NumType(NUMBER), "How many targets are in view now.",
               range=(0.0, None), up_to=TARGET_COUNT),
        Signal("joint_time", NumType(TIME), "Joint data gathered: time in a phase collecting "
               "joint data with every target in view of its sensor at once.",
               range=(0.0, None), up_to=MISSION_TIME),
        Signal("joint_done", BOOL, "joint_time has reached the mission's collection.joint."),
    ),
)

# Names that read a mission setting rather than the world: constant for a given mission, so a
# guard such as `drone.altitude >= field.altitude.min` is folded to a number at load time.
CONSTANT_DOCS: dict[str, tuple[GType, str]] = {
    "field.width": (NumType(LENGTH), "East-west size of the field."),
    "field.length": (NumType(LENGTH), "North-south size of the field."),
    "field.altitude.min": (NumType(LENGTH), "Lowest altitude of the band."),
    "field.altitude.max": (NumType(LENGTH), "Highest altitude of the band."),
    "field.standoff": (NumType(LENGTH), "Least distance from the launch pad to the field."),
    "collection.coarse": (NumType(TIME), "Coarse data that localizes a target."),
    "collection.fine": (NumType(TIME), "Fine data that localizes a target."),
    "collection.joint": (NumType(TIME), "Joint data that completes the mission."),
    "limits.mission_time": (NumType(TIME), "The mission's time limit."),
}

TARGET_ALIASES = ("focus", "next_target")
RESERVED_ROOTS = frozenset(
    {"drone", "phase", "mission", "field", "collection", "limits", "true", "false"}
    | {s.name for s in GLOBAL_SIGNALS}
    | set(TARGET_ALIASES)
)


def catalogue() -> tuple[Signal, ...]:
    """Every signal template, in documentation order."""
    return DRONE_SIGNALS + TARGET_SIGNALS + GLOBAL_SIGNALS


@dataclass(frozen=True)
class Entry:
    """A resolved name: a signal of the world, or a mission constant with its value."""

    name: str
    type: GType
    signal: Signal | None = None
    constant: float | None = None
    target: str | None = None  # the target (or alias) a target signal belongs to

    @property
    def is_constant(self) -> bool:
        """True for mission settings, which never change during a run."""
        return self.signal is None


class SignalTable:
    """The names a given mission's guards may read: the catalogue expanded for its targets."""

    def __init__(self, targets: Iterable[str], constants: Mapping[str, float]) -> None:
        self.targets = tuple(targets)
        entries: dict[str, Entry] = {}
        for sig in DRONE_SIGNALS + GLOBAL_SIGNALS:
            entries[sig.name] = Entry(sig.name, sig.type, sig)
        for owner in (*self.targets, *TARGET_ALIASES):
            for sig in TARGET_SIGNALS:
                name = sig.name.replace(TARGET, owner)
                entries[name] = Entry(name, sig.type, sig, target=owner)
        for name, (gtype, _) in CONSTANT_DOCS.items():
            if name in constants:
                entries[name] = Entry(name, gtype, None, float(constants[name]))
        self.entries = entries
        self._names = tuple(entries)
        self.suggestions = Suggestions()
        # Looked up by the validator's messages, built the first time one needs them: each
        # prefix (drone, field.altitude) with the names under it, and each last part
        # (in_view) with the first name that ends in it.
        self._under: dict[str, list[str]] = {}
        self._ending: dict[str, str] = {}
        self._suggested: dict[str, str | None] = {}

    def get(self, name: str) -> Entry | None:
        """The entry for ``name``, or None."""
        return self.entries.get(name)

    def range(self, name: str) -> tuple[float | None, float | None]:
        """The least and greatest values signal ``name`` takes in this mission (None: no bound).

        A bound the mission sets (:attr:`Signal.up_to`) comes from the table's constants
        (``limits.mission_time``) or its targets.
        """
        entry = self.entries.get(name)
        if entry is None or entry.signal is None:
            return None, None
        low, high = entry.signal.range
        up_to: float | None = None
        if entry.signal.up_to == MISSION_TIME:
            limit = self.entries.get(MISSION_TIME)
            up_to = limit.constant if limit is not None else None
        elif entry.signal.up_to == TARGET_COUNT:
            up_to = float(len(self.targets))
        if up_to is not None:
            high = up_to if high is None else min(high, up_to)
        return low, high

    def suggest(self, name: str) -> str | None:
        """The closest known name to a misspelt ``name``.

        The closest by spelling (within the budget of :class:`Suggestions`), else the same
        field of a real owner.
        """
        if name not in self._suggested:
            found = self.suggestions.closest(name, self._names, cutoff=0.7)
            if not found:
                # A right field on a wrong owner ("rgv_c.in_view"): the field on a real owner.
                head, _, tail = name.rpartition(".")
                found = self._index()[1].get(tail) if head and tail else None
            self._suggested[name] = found
        return self._suggested[name]

    def fields_of(self, owner: str) -> list[str]:
        """The names under a prefix such as ``drone`` or ``rgv_a``."""
        return list(self._index()[0].get(owner, ()))

    def is_prefix(self, name: str) -> bool:
        """True if ``name`` is an owner such as ``drone`` or ``field.altitude``, not a signal."""
        return name in self._index()[0]

    def _index(self) -> tuple[dict[str, list[str]], dict[str, str]]:
        if not self._under:
            for n in self.entries:
                parts = n.split(".")
                for k in range(1, len(parts)):
                    self._under.setdefault(".".join(parts[:k]), []).append(n)
                if len(parts) > 1:
                    self._ending.setdefault(parts[-1], n)
        return self._under, self._ending
