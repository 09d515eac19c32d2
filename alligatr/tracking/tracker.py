"""Tracking: observations on the ground become one track per target, and the guards' signals.

The tracker sits between the localizers and the engine (``docs/architecture.md``):

- **Association.** An observation with a marker id belongs to the target that carries that
  marker. One without (a blob) belongs to the track whose predicted position it falls near (a
  chi-square gate on the Mahalanobis distance, with the target's possible motion since it was
  last seen added to the track's uncertainty), but only while no camera has identified the
  target by its marker (``identified_takes_blobs`` lets identified targets take blobs when
  their marker has not been read for ``marker_memory_s``). A blob near a target that is
  already localized is ignored, so a localized vehicle is never acquired again (AUT 5.2). A
  blob near no track is a *candidate*; a candidate seen in ``confirm_hits`` frames within
  ``confirm_window_s`` becomes the track of the first target, in the mission's order, that
  has not been seen yet, and a false positive, which does not persist, never does. A marker
  read later on a track born of blobs gives it its true identity.
- **The smoother.** A track's position is the closed-form weighted mean of its observations
  of the last ``window_s`` (the seed's computer-vision smoother: 15 frames at 30 fps), each
  weighted by the inverse of its covariance, with one pass that drops the observations outside
  the gate of the first mean: the linear-loss solution of :mod:`alligatr.tracking.estimation`'s
  stationary model, in plain Python, because it runs for every target on every planner tick.
- **Motion.** Speed is the slope of a weighted straight-line fit to the last ``speed_window_s``
  of observations (of markers only, when there are enough of them), made only on at least six
  spanning half that window (the speed is unknown otherwise, and the states hold); ``stopped``
  (speed under ``stopped_below_mps`` for ``hysteresis_s``) and ``moving`` (over
  ``moving_above_mps`` for ``hysteresis_s``) switch with hysteresis, and neither holds while
  the target is lost
  (``lost_after_s`` without an observation).
- **Data.** While the current phase collects data of a kind for some targets with a sensor,
  each planner tick in which a target was observed by that sensor adds the tick's length to
  its seconds of that kind (joint: the tick counts only when every target was), and the
  observations themselves are kept: they are the mission's data package.

Everything is pure and deterministic: the tracker reads no clock (times come from the
observations and from the ``now`` it is given) and draws no random numbers.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from alligatr.api import Observation
from alligatr.mission.model import Collect, Mission
from alligatr.tracking.track import Track, TrackerSettings, _Obs, _reduce

__all__ = ["Tracker"]

#: With at least this many marker observations in the speed window, the fit uses only them.
_MIN_FIT_OBSERVATIONS = 6


def _mahalanobis2(dx: float, dy: float, a: float, b: float, c: float) -> float:
    """``d^T S^-1 d`` for ``S = [[a, b], [b, c]]``; infinite when S is not positive."""
    det = a * c - b * b
    if not det > 0.0:
        return math.inf
    return (c * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det


@dataclass
class _Candidate:
    hits: deque[_Obs]


class Tracker:
    """One track per target of a mission, fed with observations, read by the engine.

    Args:
        mission: The mission whose targets are tracked.
        settings: How; None for :meth:`TrackerSettings.for_mission`.
    """

    def __init__(self, mission: Mission, settings: TrackerSettings | None = None) -> None:
        self.mission = mission
        self.settings = settings or TrackerSettings.for_mission(mission)
        self.tracks: dict[str, Track] = {
            t.name: Track(t.name, t.marker) for t in mission.targets.values()}
        self.order = tuple(t.name for t in sorted(mission.targets.values(),
                                                  key=lambda t: t.index))
        self._by_marker = {t.marker: t.name for t in mission.targets.values()
                           if t.marker is not None}
        self._candidates: list[_Candidate] = []
        self.ignored = 0  # observations dropped: unknown markers, near a localized target
        self.joint_s = 0.0
        self._now = -math.inf

    # -- feeding

    def add(self, observations: Iterable[Observation]) -> None:
        """Associate one frame's observations (any number, any order)."""
        for raw in observations:
            o = _reduce(raw)
            if o is None:
                self.ignored += 1
                continue
            marker = raw.marker_id
            if marker is not None:
                self._add_marked(o, marker)
            else:
                self._add_blob(o)

    def _add_marked(self, o: _Obs, marker: int) -> None:
        name = self._by_marker.get(marker)
        if name is None:
            self.ignored += 1
            return
        track = self.tracks[name]
        if not track.seen:
            # A track born of blobs that this marker falls on is this target: take it over.
            for other in self.tracks.values():
                if other is not track and other.seen and not other.identified \
                        and self._gate(other, o):
                    self._swap(track, other)
                    break
        track.identified = True
        track._add(o)
        if o.t > track.last_marker_by_sensor.get(o.sensor, -math.inf):
            track.last_marker_by_sensor[o.sensor] = o.t

    def _swap(self, into: Track, other: Track) -> None:
        for attr in ("seen", "last_seen_s", "x_m", "y_m", "covariance_m2", "vx_mps", "vy_mps",
                     "speed_known",
                     "stopped", "moving", "_obs", "_slow_since", "_fast_since",
                     "_estimate_time", "last_by_sensor", "last_marker_by_sensor"):
            mine, theirs = getattr(into, attr), getattr(other, attr)
            setattr(into, attr, theirs)
            setattr(other, attr, mine)

    def _gate(self, track: Track, o: _Obs) -> bool:
        return self._distance2(track, o) <= self.settings.gate_chi2

    def _distance2(self, track: Track, o: _Obs) -> float:
        p = track.predicted(o.t)
        if p is None:
            return math.inf
        s = self.settings
        age = max(0.0, o.t - track.last_seen_s)
        reach = s.max_target_speed_mps * age
        q = s.prediction_sigma_m * s.prediction_sigma_m + reach * reach
        xx, xy, yy = track.covariance_m2
        if not math.isfinite(xx + yy):
            xx, xy, yy = 0.0, 0.0, 0.0
        # the observation's covariance from its inverse
        det = o.w11 * o.w22 - o.w12 * o.w12
        ca, cb, cc = o.w22 / det, -o.w12 / det, o.w11 / det
        return _mahalanobis2(o.x - p[0], o.y - p[1], ca + xx + q, cb + xy, cc + yy + q)

    def _add_blob(self, o: _Obs) -> None:
        best: Track | None = None
        best_d2 = self.settings.gate_chi2
        for track in self.tracks.values():
            if not track.seen or track.lost(o.t, self.settings):
                continue
            d2 = self._distance2(track, o)
            if d2 <= best_d2:
                best, best_d2 = track, d2
        if best is not None:
            # Near a track: that target's, or clutter beside it; never a new target.
            if self._takes_blob(best, o):
                best._add(o)
            else:
                self.ignored += 1
            return
        radius = self.settings.ignore_radius_m
        for track in self.tracks.values():
            if track.x_m is not None and track.y_m is not None and track.localized(
                    self.mission) and math.hypot(o.x - track.x_m, o.y - track.y_m) <= radius:
                self.ignored += 1
                return
        self._add_candidate(o)

    def _takes_blob(self, track: Track, o: _Obs) -> bool:
        """Whether a blob in ``track``'s gate goes into it."""
        s = self.settings
        if track.localized(self.mission):
            return False  # AUT 5.2: a localized target is not acquired again
        if track.identified and not s.identified_takes_blobs:
            return False
        # Its marker is being read: a blob of it was dropped as the marker's duplicate in the
        # frame that saw both, and a camera that cannot read it (a narrower one, looking
        # elsewhere) sees something else near it, not the target.
        return o.t - max(track.last_marker_by_sensor.values(), default=-math.inf) > \
            s.marker_memory_s

    def _add_candidate(self, o: _Obs) -> None:
        s = self.settings
        horizon = o.t - s.confirm_window_s
        self._candidates = [c for c in self._candidates if c.hits[-1].t >= horizon]
        gate = s.prediction_sigma_m * 2.0
        for c in self._candidates:
            last = c.hits[-1]
            if math.hypot(o.x - last.x, o.y - last.y) <= math.hypot(
                    gate, s.max_target_speed_mps * (o.t - last.t)):
                c.hits.append(o)
                while c.hits[0].t < horizon:
                    c.hits.popleft()
                if len({h.t for h in c.hits}) >= s.confirm_hits:
                    self._promote(c)
                return
        self._candidates.append(_Candidate(deque([o])))

    def _promote(self, candidate: _Candidate) -> None:
        self._candidates.remove(candidate)
        for name in self.order:
            track = self.tracks[name]
            if not track.seen:
                for o in candidate.hits:
                    track._add(o)
                self._estimate(track, track.last_seen_s)
                return
        self.ignored += len(candidate.hits)  # every target has its track: clutter

    # -- the planner's tick

    def update(self, now: float) -> None:
        """Bring every track's estimate, speed and state up to ``now`` (a planner tick)."""
        self._now = now
        for track in self.tracks.values():
            if track.seen:
                self._estimate(track, now)
                self._motion(track, now)

    def _estimate(self, track: Track, now: float) -> None:
        s = self.settings
        keep_from = now - max(s.window_s, s.speed_window_s)
        obs = track._obs
        while obs and obs[0].t < keep_from:
            obs.popleft()
        recent = [o for o in obs if o.t > now - s.window_s]
        if not recent:
            return
        mean = _weighted_mean(recent)
        if mean is None:
            return
        x, y, cov = mean
        a, b, c = cov
        inside = []
        for o in recent:
            det = o.w11 * o.w22 - o.w12 * o.w12  # the inverse's determinant: > 0 (_reduce)
            if _mahalanobis2(o.x - x, o.y - y, o.w22 / det + a, -o.w12 / det + b,
                             o.w11 / det + c) <= s.gate_chi2:
                inside.append(o)
        if inside and len(inside) < len(recent):
            again = _weighted_mean(inside)
            if again is not None:
                x, y, cov = again
        track.x_m, track.y_m, track.covariance_m2 = x, y, cov
        track._estimate_time = now

    def _motion(self, track: Track, now: float) -> None:
        s = self.settings
        if track.lost(now, s):
            track.stopped = track.moving = False
            track._slow_since = track._fast_since = None
            return
        recent = [o for o in track._obs if o.t > now - s.speed_window_s]
        marked = [o for o in recent if o.source.marker_id is not None]
        # One kind of observation for the fit: a marker's point is scaled by the marker, a
        # blob's by the altimeter, whose bias moves it as the drone moves round the target,
        # which a mix of the two would read as the target's own motion.
        fit = _velocity(marked if len(marked) >= _MIN_FIT_OBSERVATIONS else recent,
                        0.5 * s.speed_window_s)
        if fit is None:
            # Too few observations, or too short a span, to tell a speed from the noise (three
            # points a frame apart differ by metres per second): the speed is unknown, and
            # stopped and moving keep their values until a fit can change them.
            track.speed_known = False
            track._slow_since = track._fast_since = None
            return
        track.vx_mps, track.vy_mps = fit
        track.speed_known = True
        speed = track.speed_mps
        if speed < s.stopped_below_mps:
            track._fast_since = None
            if track._slow_since is None:
                track._slow_since = now
            if now - track._slow_since >= s.hysteresis_s:
                track.stopped, track.moving = True, False
        elif speed > s.moving_above_mps:
            track._slow_since = None
            if track._fast_since is None:
                track._fast_since = now
            if now - track._fast_since >= s.hysteresis_s:
                track.stopped, track.moving = False, True
        else:
            track._slow_since = track._fast_since = None

    def collect(self, collect: Collect, focus: str | None, since: float, now: float) -> None:
        """Count the data a phase gathered between two ticks (``since`` excluded, ``now`` in).

        Args:
            collect: The phase's ``collect:``.
            focus: The phase's focus target (for ``target: focus``).
            since: The previous tick's time.
            now: This tick's time.
        """
        if collect.target == "all":
            names: Sequence[str] = self.order
        elif collect.target == "focus":
            if focus is None:
                return
            names = (focus,)
        else:
            names = (collect.target,)
        dt = now - since
        if not dt > 0.0:
            return
        seen = [n for n in names
                if self.tracks[n].last_by_sensor.get(collect.sensor, -math.inf) > since]
        kind = collect.kind
        for name in seen:
            track = self.tracks[name]
            track.collected[kind].extend(
                o.source for o in track._obs if since < o.t <= now and o.sensor
                == collect.sensor)
        if kind == "joint":
            if len(seen) == len(names):
                self.joint_s += dt
                for name in names:
                    self.tracks[name].data_s["joint"] += dt
            return
        for name in seen:
            self.tracks[name].data_s[kind] += dt

    # -- what the engine reads

    def next_target(self, now: float) -> str | None:
        """The first target, in the mission's order, in view and not yet localized."""
        for name in self.order:
            track = self.tracks[name]
            if track.in_view(now, self.settings) and not track.localized(self.mission):
                return name
        return None

    def all_localized(self) -> bool:
        """Every target is localized."""
        return all(t.localized(self.mission) for t in self.tracks.values())

    def in_view_count(self, now: float) -> int:
        """How many targets are in view."""
        return sum(t.in_view(now, self.settings) for t in self.tracks.values())

    def signals(self, name: str, now: float, drone_xy: tuple[float, float] | None
                ) -> Mapping[str, float | bool]:
        """One target's signals (``in_view``, ``x``, ... without the owner), unknowns left out."""
        track = self.tracks[name]
        s, m = self.settings, self.mission
        lost = track.lost(now, s)
        out: dict[str, float | bool] = {
            "in_view": track.in_view(now, s), "seen": track.seen, "lost": lost,
            "stopped": track.stopped and not lost, "moving": track.moving and not lost,
            "coarse_time": track.data_s["coarse"], "fine_time": track.data_s["fine"],
            "joint_time": track.data_s["joint"],
            "coarse_done": track.data_s["coarse"] >= m.collection.coarse_s,
            "fine_done": track.data_s["fine"] >= m.collection.fine_s,
            "localized": track.localized(m),
        }
        if track.x_m is not None and track.y_m is not None:
            out["x"], out["y"] = track.x_m, track.y_m
            if drone_xy is not None:
                out["distance"] = math.hypot(track.x_m - drone_xy[0], track.y_m - drone_xy[1])
            accuracy = track.accuracy_m
            if accuracy is not None:
                out["accuracy"] = accuracy
        if track.seen and not lost and track.speed_known:
            out["speed"] = track.speed_mps
        return out


def _weighted_mean(obs: Sequence[_Obs]) -> tuple[float, float, tuple[float, float, float]] | None:
    """The inverse-covariance weighted mean of observations and its covariance."""
    a = b = c = bx = by = 0.0
    for o in obs:
        a += o.w11
        b += o.w12
        c += o.w22
        bx += o.w11 * o.x + o.w12 * o.y
        by += o.w12 * o.x + o.w22 * o.y
    det = a * c - b * b
    if not det > 0.0:
        return None
    x = (c * bx - b * by) / det
    y = (a * by - b * bx) / det
    return x, y, (c / det, -b / det, a / det)


def _velocity(obs: Sequence[_Obs], min_span_s: float) -> tuple[float, float] | None:
    """The slope of a weighted straight-line fit of position on time.

    None with fewer than :data:`_MIN_FIT_OBSERVATIONS` observations or a span under
    ``min_span_s``: too little to fit a speed on.
    """
    if len(obs) < _MIN_FIT_OBSERVATIONS or obs[-1].t - obs[0].t < min_span_s:
        return None
    sw = st = stt = sx = sy = stx = sty = 0.0
    t0 = obs[0].t
    for o in obs:
        w = o.weight
        t = o.t - t0
        sw += w
        st += w * t
        stt += w * t * t
        sx += w * o.x
        sy += w * o.y
        stx += w * t * o.x
        sty += w * t * o.y
    den = sw * stt - st * st
    if not den > 1e-12 * sw * sw:
        return None
    return (sw * stx - st * sx) / den, (sw * sty - st * sy) / den
