"""Scoring a simulated run: the ground vehicles' true paths and each target's report.

:class:`GroundTruth` watches a run's ticks and keeps where each simulated ground vehicle
really was; :func:`target_report` estimates each kind of a target's data at the end and
measures each estimate's error against that truth. Only a simulated world has a truth: a
run with real cameras reports its estimates without errors.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from alligatr.api import Observation, RunObserver
from alligatr.tracking import KINDS, Track

if TYPE_CHECKING:
    from alligatr.engine.core import Decision
    from alligatr.mission.model import Mission
    from alligatr.sim.world import World
    from alligatr.tracking.estimation import Estimate

__all__ = ["EPISODE_GAP_S", "STILL_M", "BandWatch", "GroundTruth", "KindEstimate", "TargetReport",
           "estimate_kind", "longest_episode", "longest_stop", "report_of", "target_report",
           "truth_at"]


@dataclass(frozen=True)
class TargetReport:
    """One target at the end of a run.

    Attributes:
        name: The target.
        data_s: Seconds of data gathered, by kind.
        estimates: The batch estimate of each kind's data, (x, y, predicted 2DRMS), or None.
        errors_m: Each estimate's horizontal distance from the ground truth: where the
            vehicle stood during the stop the data was taken in, or, for a target that never
            stood still, where it was at the end of its longest episode.
        observations: How many observations each kind holds.
    """

    name: str
    data_s: Mapping[str, float]
    estimates: Mapping[str, tuple[float, float, float] | None]
    errors_m: Mapping[str, float | None]
    observations: Mapping[str, int]



class GroundTruth(RunObserver):
    """Where each of the world's ground vehicles really was, at every planner tick.

    Kept when the tick's observations are placed, before anything else of the tick can
    stop the run: every tick with observations has its truth.

    Args:
        world: The simulated world the run's cameras look at.

    Attributes:
        paths: Each vehicle's ``(time_s, x_m, y_m)`` by name, one per tick.
    """

    def __init__(self, world: World) -> None:
        self._world = world
        self.paths: dict[str, list[tuple[float, float, float]]] = {}

    def on_observations(self, observations: Sequence[Observation], run: Any) -> None:
        """Keep each vehicle's position at the tick's time (``run.time_us``)."""
        now = run.time_us / 1_000_000
        for v in self._world.vehicles:
            self.paths.setdefault(v.name, []).append((now, v.x_m, v.y_m))


class BandWatch(RunObserver):
    """How long the drone truly flew inside the altitude band, of its autonomous flight.

    Counted tick by tick over the field, in GUIDED with the engine running, after the
    initial phase (the take-off climbs into the band) and before a final one: ``flown_s``
    such seconds, ``in_band_s`` of them with the vehicle's true altitude (its ``truth()``,
    a simulated vehicle's; none without one) inside the field's band.

    Args:
        mission: The mission flown.
    """

    def __init__(self, mission: Mission) -> None:
        self._field = mission.field
        self._skip = {mission.initial, *mission.finals}
        self._last_s: float | None = None
        self.flown_s = 0.0
        self.in_band_s = 0.0

    @property
    def share(self) -> float | None:
        """``in_band_s / flown_s``; None before any such flight."""
        return self.in_band_s / self.flown_s if self.flown_s > 0.0 else None

    def on_tick(self, decision: Decision, run: Any) -> None:
        """Add the time since the last tick, if the drone flew autonomously over the field."""
        last, self._last_s = self._last_s, decision.time_s
        truth = getattr(run.vehicle, "truth", None)
        state = run.state
        if (last is None or truth is None or state is None or not state.guided
                or decision.suspended or decision.phase in self._skip):
            return
        x, y, z, *_ = truth()
        f = self._field
        if not f.contains(x, y):
            return
        dt = decision.time_s - last
        self.flown_s += dt
        if f.altitude_min_m <= z <= f.altitude_max_m:
            self.in_band_s += dt


def target_report(name: str, track: Track, truth: Sequence[tuple[float, float, float]]
                  ) -> TargetReport:
    """``track``'s report at the end of a run, scored against ``truth`` when there is one.

    Each kind's data is estimated from the longest stop of the target during it (the seed's
    stationary model), or, if it never stood still, from the latest stretch of its longest
    episode that a straight line fits (the moving model, at the episode's end; see
    :func:`estimate_kind`). ``truth`` is the target's true path, ``(time_s, x_m, y_m)``
    at every planner tick; empty for vehicles seen by real cameras, whose errors are None.
    """
    return report_of(name, track.data_s, track.collected, truth)


def report_of(name: str, data_s: Mapping[str, float],
              collected: Mapping[str, Sequence[Observation]],
              truth: Sequence[tuple[float, float, float]]) -> TargetReport:
    """As :func:`target_report`, from a target's data rather than its track.

    Args:
        name: The target.
        data_s: Seconds of data gathered, by kind.
        collected: The observations gathered, by kind, in the order the tracker collected
            them (``Track.collected``; a flight file's ``/tick`` records rebuild it).
        truth: The target's true path, or empty.
    """
    estimates: dict[str, tuple[float, float, float] | None] = {}
    errors: dict[str, float | None] = {}
    for kind in KINDS:
        found = estimate_kind(collected.get(kind, ()), truth)
        if found is None:
            estimates[kind], errors[kind] = None, None
            continue
        est = found.estimate
        estimates[kind] = (est.x_m, est.y_m, est.two_drms_m)
        errors[kind] = found.error_m
    return TargetReport(name, dict(data_s), estimates, errors,
                        {k: len(collected.get(k, ())) for k in KINDS})


@dataclass(frozen=True)
class KindEstimate:
    """One kind of a target's data, estimated as a run's report estimates it.

    Attributes:
        estimate: The batch estimate (position, covariance, predicted 2DRMS).
        model: ``"stationary"`` (made from the target's longest stop) or ``"moving"`` (from
            the latest straight stretch of its longest episode, at the episode's end).
        observations: The observations it was made from, in time order: the stop's or the
            stretch's, a part of the kind's data.
        truth_m: Where the target truly was (during the stop; at the episode's end), or None
            without a truth.
        error_m: The estimate's horizontal distance from ``truth_m``, or None.
    """

    estimate: Estimate
    model: Literal["stationary", "moving"]
    observations: tuple[Observation, ...]
    truth_m: tuple[float, float] | None
    error_m: float | None


def estimate_kind(observations: Sequence[Observation],
                  truth: Sequence[tuple[float, float, float]]) -> KindEstimate | None:
    """The estimate of one kind's data, as :func:`target_report` makes it; None without one.

    From the longest stop of the target during the data (the seed's stationary model), or,
    if it never stood still (or there is no truth to say so), from the latest stretch of the
    longest episode that a straight line fits (the moving model, at the episode's end:
    :func:`_latest_straight`). Either fit is widened by its misfit
    (:attr:`~alligatr.tracking.Estimate.misfit`), allowing for the drone's own position error.

    Args:
        observations: The kind's data, as the tracker collected it.
        truth: The target's true path, ``(time_s, x_m, y_m)`` at every planner tick, or empty.
    """
    from alligatr.tracking import estimate_stationary

    model: Literal["stationary", "moving"]
    where, episode = longest_stop(observations, truth)
    if episode:  # data taken while the target stood still: the seed's model
        est = estimate_stationary(episode, solver="irls", misfit=True)
        model, at = "stationary", where
    else:  # it never stood still: where it was at the end of the longest run
        episode = longest_episode(observations)
        if not episode:
            return None
        episode, est = _latest_straight(episode)
        model, at = "moving", truth_at(truth, episode[-1].time_s)
    if est is None:
        return None
    # no truth for vehicles seen by real cameras
    error = None if at is None else math.hypot(est.x_m - at[0], est.y_m - at[1])
    return KindEstimate(est, model, tuple(episode), at, error)


#: A moving estimate is cut back to no fewer observations than this, over no less time.
STRETCH_MIN = 30
STRETCH_MIN_S = 2.0


def _latest_straight(episode: list[Observation]) -> tuple[list[Observation], Estimate | None]:
    """The latest stretch of ``episode`` that the constant-velocity model fits, and its estimate.

    The estimate is of where the vehicle is at the episode's end. One that turned during it
    (at the field's edge, say) fits no straight line. If it turned early the fit's residuals
    show it (its ``misfit``), and its covariance is widened by them. If it turned late, the
    few observations after the turn are outvoted: the robust fit takes them for outliers and
    carries the old line on past the turn, and only the residuals of the stretch's last
    :data:`STRETCH_MIN_S` show it (:func:`_ends_misfit`). Either way the stretch is cut to
    its later half, which is nearer the end and straighter, for as long as the fit still
    disagrees and the half keeps :data:`STRETCH_MIN` observations over :data:`STRETCH_MIN_S`.
    """
    from alligatr.tracking import estimate_moving

    est = estimate_moving(episode, solver="irls", misfit=True)
    while est is not None and (est.misfit > 1.0 or _ends_misfit(episode, est)):
        later = episode[len(episode) // 2:]
        if len(later) < STRETCH_MIN or later[-1].time_s - later[0].time_s < STRETCH_MIN_S:
            break
        shorter = estimate_moving(later, solver="irls", misfit=True)
        if shorter is None:
            break
        episode, est = later, shorter
    return episode, est


#: A stretch's end is off the line when its mean residual's squared Mahalanobis distance
#: exceeds this: the chi-square's 99.9% point for 2 degrees of freedom, ``-2 ln 0.001``.
ENDS_GATE = 13.8


def _ends_misfit(stretch: Sequence[Observation], est: Estimate) -> bool:
    """Whether the first or the last :data:`STRETCH_MIN_S` of ``stretch`` lie off the line.

    After a turn the latest observations all fall on the side the vehicle turned to: their
    mean residual from the fitted line is far from zero for its covariance, which a few noisy
    observations on a good line seldom are (:func:`_off_the_line`). A line drawn through a
    turn in the middle of the stretch is off the other way at both ends, so the first
    seconds are tested alike.
    """
    start, end = stretch[0].time_s, stretch[-1].time_s
    return (_off_the_line([o for o in stretch if o.time_s >= end - STRETCH_MIN_S], est)
            or _off_the_line([o for o in stretch if o.time_s <= start + STRETCH_MIN_S], est))


#: Residuals beyond this many sigmas of their observation weigh less in an end's mean (Huber's
#: weight ``min(1, k / d)``): a false detection tens of sigmas off is not a turn, while a turn
#: moves every observation after it by a few.
_HUBER_SIGMAS = 3.0


def _off_the_line(part: Sequence[Observation], est: Estimate) -> bool:
    """Whether the residuals of ``part`` from the fitted line sit off to one side of it.

    The test is on their mean, each weighed by Huber's weight at :data:`_HUBER_SIGMAS`: a turn
    moves all of them by a few sigmas, a false detection or two far out barely moves it. Its
    covariance is ``sum w_i^2 C_i / (sum w_i)^2``, with the drone's own position error, which
    moves them together and does not average down (a GPS's wander over the stretch is not a
    turn), added whole. Beyond :data:`ENDS_GATE` (squared Mahalanobis distance), the part is
    off the line.
    """
    sigma = max((o.position_error_m for o in part), default=0.0)
    var = sigma * sigma if math.isfinite(sigma) else 0.0
    sx = sy = total = cxx = cxy = cyy = 0.0
    for o in part:
        x, y = est.position_at(o.time_s)
        (a, b), (_, c) = o.covariance_m2
        dx, dy = o.x_m - x, o.y_m - y
        pa, pc = a + var, c + var
        det = pa * pc - b * b
        if not det > 0.0:  # not a covariance (NaN compares false)
            continue
        d2 = (pc * dx * dx - 2.0 * b * dx * dy + pa * dy * dy) / det
        if not math.isfinite(d2):
            continue
        w = min(1.0, _HUBER_SIGMAS / math.sqrt(d2)) if d2 > 0.0 else 1.0
        sx, sy, total = sx + w * dx, sy + w * dy, total + w
        cxx, cxy, cyy = cxx + w * w * a, cxy + w * w * b, cyy + w * w * c
    if not total > 0.0:
        return False
    # the weighted mean (sx, sy) / total, its covariance (cxx, cxy, cyy) / total^2 + var I:
    # both sides times total^2
    cxx, cyy = cxx + total * total * var, cyy + total * total * var
    det = cxx * cyy - cxy * cxy
    if not det > 0.0:
        return False
    return bool((cyy * sx * sx - 2.0 * cxy * sx * sy + cxx * sy * sy) / det > ENDS_GATE)


#: Collected observations more than this far apart in time are separate episodes.
EPISODE_GAP_S = 2.0
#: Between two planner ticks a target that moved less than this was standing still.
STILL_M = 1e-6


def truth_at(truth: Sequence[tuple[float, float, float]], t: float
              ) -> tuple[float, float] | None:
    """The true position at the tick nearest ``t``."""
    if not truth:
        return None
    i = bisect.bisect_left(truth, (t, -math.inf, -math.inf))
    near = min((truth[k] for k in (i - 1, i) if 0 <= k < len(truth)),
               key=lambda p: abs(p[0] - t))
    return near[1], near[2]


def longest_stop(observations: Sequence[Observation],
                  truth: Sequence[tuple[float, float, float]]
                  ) -> tuple[tuple[float, float] | None, list[Observation]]:
    """The observations made during the target's longest stop, and where it stood.

    A stop is a run of planner ticks over which the true position did not change; an
    observation belongs to the stop whose ticks bracket its time.
    """
    stop_of: list[int] = []  # for each tick interval (i-1, i], its stop's number or -1
    number, previous_still = -1, False
    for k in range(1, len(truth)):
        still = math.hypot(truth[k][1] - truth[k - 1][1],
                           truth[k][2] - truth[k - 1][2]) < STILL_M
        if still and not previous_still:
            number += 1
        stop_of.append(number if still else -1)
        previous_still = still
    groups: dict[int, list[Observation]] = {}
    times = [p[0] for p in truth]
    for o in observations:
        k = bisect.bisect_left(times, o.time_s)
        if 1 <= k < len(truth) and stop_of[k - 1] >= 0:
            groups.setdefault(stop_of[k - 1], []).append(o)
    if not groups:
        return None, []
    best = max(groups, key=lambda g: (len(groups[g]), -g))
    obs = sorted(groups[best], key=lambda o: o.time_s)
    return truth_at(truth, obs[0].time_s), obs


def longest_episode(observations: Sequence[Observation]) -> list[Observation]:
    """The longest run of observations without a gap of ``EPISODE_GAP_S``."""
    best: list[Observation] = []
    run: list[Observation] = []
    for o in sorted(observations, key=lambda o: o.time_s):
        if run and o.time_s - run[-1].time_s > EPISODE_GAP_S:
            run = []
        run.append(o)
        if len(run) > len(best):
            best = run
    return best
