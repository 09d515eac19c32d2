"""One target's track, and the settings the tracker reads.

:class:`Track` is what :class:`~alligatr.tracking.tracker.Tracker` knows of one target (its
smoothed position, speed, states and data); :class:`TrackerSettings` how the tracker
associates, smooths and decides. An observation enters a track reduced to plain floats
(:func:`_reduce`): the tracker's arithmetic runs for every target on every planner tick.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields

from alligatr.api import Observation
from alligatr.mission.model import Mission, Tracking

__all__ = ["KINDS", "Track", "TrackerSettings"]

#: The kinds of data a phase collects (a ``collect:``'s ``kind``), each counted per target.
KINDS = ("coarse", "fine", "joint")


@dataclass(frozen=True)
class TrackerSettings(Tracking):
    """How the tracker associates, smooths and decides.

    The mission's ``tracking:`` section (every attribute of
    :class:`~alligatr.mission.model.Tracking`, with its defaults), and the spans its planner
    and cameras imply.

    Attributes:
        window_s: The smoother's span: the mission's ``planner.estimate_window`` frames at
            the fastest camera's rate.
        in_view_s: A target observed within this long is in view.
    """

    window_s: float = 0.5
    in_view_s: float = 0.5

    @classmethod
    def for_mission(cls, mission: Mission) -> TrackerSettings:
        """The settings a mission declares, with its estimate window at its fastest camera."""
        declared = mission.tracking
        return cls(**{f.name: getattr(declared, f.name) for f in fields(Tracking)},
                   window_s=mission.estimate_window_s, in_view_s=mission.in_view_s)


class _Obs:
    """An observation reduced to what the hot path needs (plain floats, slots)."""

    __slots__ = ("sensor", "source", "t", "w11", "w12", "w22", "weight", "x", "y")

    def __init__(self, t: float, x: float, y: float, w11: float, w12: float, w22: float,
                 sensor: str, source: Observation) -> None:
        self.t, self.x, self.y = t, x, y
        self.w11, self.w12, self.w22 = w11, w12, w22  # the inverse covariance
        self.weight = 0.5 * (w11 + w22)  # the speed fit's: the inverse of the mean variance
        self.sensor = sensor
        self.source = source


#: Positions and variances no real observation has (as the estimator bounds them): beyond
#: these the tracker's arithmetic could overflow, so such observations are dropped.
_MAX_ABS_M = 1e6
_MAX_VARIANCE_M2 = 1e10


def _reduce(o: Observation) -> _Obs | None:
    try:
        (a, b), (_, c) = o.covariance_m2
        x, y, t = float(o.x_m), float(o.y_m), float(o.time_s)
        a, b, c = float(a), float(b), float(c)
    except (TypeError, ValueError, OverflowError):
        return None
    if not (abs(x) <= _MAX_ABS_M and abs(y) <= _MAX_ABS_M and math.isfinite(t)
            and 0.0 < a <= _MAX_VARIANCE_M2 and 0.0 < c <= _MAX_VARIANCE_M2
            and abs(b) <= _MAX_VARIANCE_M2):
        return None
    det = a * c - b * b
    if not det > 1e-18:
        return None
    return _Obs(t, x, y, c / det, -b / det, a / det, o.sensor, o)


@dataclass
class Track:
    """One target as the tracker knows it.

    Attributes:
        name: The target's name.
        marker: The marker it carries, if any.
        seen: Observed at least once.
        identified: Its identity comes from a marker (not only from blobs).
        last_seen_s: When it was last observed.
        x_m, y_m: The smoothed position (None before the first observation).
        covariance_m2: Its covariance (xx, xy, yy).
        vx_mps, vy_mps: The fitted velocity (the last reliable fit's).
        speed_known: The last fit was reliable: enough observations over enough time.
        stopped, moving: With hysteresis; both false while lost.
        data_s: Seconds of data gathered, by kind.
        collected: The observations gathered, by kind: the data package.
        last_by_sensor: When each sensor last observed it.
    """

    name: str
    marker: int | None
    seen: bool = False
    identified: bool = False
    last_seen_s: float = -math.inf
    x_m: float | None = None
    y_m: float | None = None
    covariance_m2: tuple[float, float, float] = (math.inf, 0.0, math.inf)
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    speed_known: bool = False
    stopped: bool = False
    moving: bool = False
    data_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(KINDS, 0.0))
    collected: dict[str, list[Observation]] = field(
        default_factory=lambda: {k: [] for k in KINDS})
    last_by_sensor: dict[str, float] = field(default_factory=dict)
    last_marker_by_sensor: dict[str, float] = field(default_factory=dict)
    _obs: deque[_Obs] = field(default_factory=deque)
    _slow_since: float | None = None
    _fast_since: float | None = None
    _estimate_time: float = -math.inf

    @property
    def speed_mps(self) -> float:
        """The fitted ground speed."""
        return math.hypot(self.vx_mps, self.vy_mps)

    @property
    def accuracy_m(self) -> float | None:
        """The predicted 2DRMS of the smoothed position, or None without one."""
        xx, _, yy = self.covariance_m2
        total = xx + yy
        return 2.0 * math.sqrt(total) if math.isfinite(total) else None

    def lost(self, now: float, settings: TrackerSettings) -> bool:
        """Seen before, but not for longer than the lost timeout."""
        return self.seen and now - self.last_seen_s > settings.lost_after_s

    def in_view(self, now: float, settings: TrackerSettings) -> bool:
        """Observed within the in-view span."""
        return self.seen and now - self.last_seen_s <= settings.in_view_s

    def localized(self, mission: Mission) -> bool:
        """Coarse and fine data are complete."""
        return (self.data_s["coarse"] >= mission.collection.coarse_s
                and self.data_s["fine"] >= mission.collection.fine_s)

    def predicted(self, t: float) -> tuple[float, float] | None:
        """Where the track expects the target at ``t``."""
        if self.x_m is None or self.y_m is None:
            return None
        dt = max(0.0, t - self._estimate_time)
        return self.x_m + self.vx_mps * dt, self.y_m + self.vy_mps * dt

    def _add(self, o: _Obs) -> None:
        self._obs.append(o)
        self.seen = True
        if o.t > self.last_seen_s:
            self.last_seen_s = o.t
        if o.t > self.last_by_sensor.get(o.sensor, -math.inf):
            self.last_by_sensor[o.sensor] = o.t
