"""One camera's sensing chain: its frames through its detectors and localizers.

A mission's sensor names one detector or several (``detector: [aruco, blob]``) and one
localizer or several; :class:`SensorPipeline` runs them the same way for the mock camera, a
rendered frame and a real ``VideoCapture``:

1. Every detector runs on the frame (or on its search windows), in the mission's order.
2. A detection that falls on a marker an earlier detector already found is the same vehicle
   seen twice and is dropped (:func:`merge_detections`), so a vehicle is observed once per
   frame and its observations stay independent.
3. Each remaining detection goes to the first localizer that accepts it: a localizer with an
   ``accepts(detection)`` method takes what it says it takes (``aruco_scale``: detections with
   four marker corners), one without it takes everything. The localizers run batched, one call
   per localizer per frame.

Plugin failures are sensor failures, not crashes: a detector or localizer that raises (even
``SystemExit`` or ``KeyboardInterrupt``; only the run's own interrupt gets through, so Ctrl-C still
stops a run: :func:`alligatr.errors.plugins_fault`), or that returns something that is not a list of
detections or observations, or values that are not finite, costs that output (the plugin's good
detections or observations are kept) and is reported as a :class:`~alligatr.budgets.Fault` with the
plugin's name; the other plugins still run. Every call is timed on the pipeline's clock: one that
took longer than its budget (:class:`~alligatr.budgets.Budgets`: a planner tick) is a fault too, an
overrun, and what it returned is kept. The pipeline holds no mutable state, so one may serve worker
threads.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from alligatr.api import Detection, Frame, Observation, VehicleAttitude
from alligatr.budgets import Budgets, Fault, call_timed
from alligatr.errors import FAULT_TEXT_LIMIT, describe_exception

__all__ = ["SensorPipeline", "SensorResult", "merge_detections"]

_FAILED: Any = object()  # what a contained call gave when it raised


@dataclass(frozen=True)
class SensorResult:
    """What one frame gave.

    Attributes:
        detections: The merged detections, in pixels.
        observations: Those the localizers placed on the ground.
        faults: The plugins that failed on this frame.
    """

    detections: tuple[Detection, ...]
    observations: tuple[Observation, ...]
    faults: tuple[Fault, ...]


def _finite(*values: float) -> bool:
    try:
        return all(math.isfinite(v) for v in values)
    except TypeError:
        return False


def _good_detection(d: object) -> bool:
    if not isinstance(d, Detection):
        return False
    try:
        return (_finite(d.u_px, d.v_px, d.confidence)
                and all(v is None or _finite(v) for v in (d.area_px, d.heading_rad))
                and (d.area_px is None or d.area_px >= 0.0)
                and (d.corners_px is None
                     or (len(d.corners_px) == 4
                         and all(len(c) == 2 and _finite(*c) for c in d.corners_px))))
    except TypeError:
        return False


def _good_observation(o: object) -> bool:
    if not isinstance(o, Observation):
        return False
    try:
        (cxx, cxy), (cyx, cyy) = o.covariance_m2
        # One test for six numbers: a sum of finite floats is finite unless it overflows
        # (then the values are no position anyway), and any NaN or infinity makes it NaN or
        # infinite. None, or text mixed with numbers, raises TypeError; text alone adds up
        # to text, which math.isfinite refuses with TypeError too.
        return math.isfinite(o.x_m + o.y_m + cxx + cxy + cyx + cyy)
    except (TypeError, ValueError, OverflowError):
        return False


def _reach_px(d: Detection) -> float:
    """How far a detection reaches from its centroid, pixels.

    Half a marker's diagonal, the radius of a blob's area, else nothing.
    """
    if d.corners_px is not None and len(d.corners_px) == 4:
        (x0, y0), _, (x2, y2), _ = d.corners_px
        return 0.5 * math.hypot(x2 - x0, y2 - y0)
    if d.area_px is not None and d.area_px > 0.0:
        return math.sqrt(d.area_px / math.pi)
    return 0.0


def merge_detections(groups: Sequence[Sequence[Detection]]) -> list[Detection]:
    """The detections of several detectors on one frame, a vehicle seen twice kept once.

    ``groups`` are in the mission's order. A later detection without a marker id is dropped
    when it and an earlier detection with one cover each other: their centroids are closer
    than the larger of their reaches (half the marker's diagonal, the radius of the blob's
    area). So a blob on a vehicle whose marker was read is not a second vehicle, while a blob
    elsewhere, and every marker, is kept.
    """
    out: list[Detection] = []
    markers: list[Detection] = []
    for group in groups:
        for d in group:
            if d.marker_id is None and any(
                    math.hypot(d.u_px - m.u_px, d.v_px - m.v_px) < max(_reach_px(d),
                                                                        _reach_px(m))
                    for m in markers):
                continue
            out.append(d)
        markers.extend(d for d in group if d.marker_id is not None)
    return out


class SensorPipeline:
    """A camera's detectors and localizers, run on its frames.

    Args:
        sensor: The sensor's name (the frames' and detections' ``sensor``).
        camera: Its :class:`~alligatr.perception.camera.CameraModel` (or anything the
            localizers take as a camera).
        detectors: ``(name, plugin)`` pairs in the mission's order.
        localizers: ``(name, plugin)`` pairs in the mission's order.
        budgets: How long each call may take (the run gives its planner's tick).
        clock: What the calls are timed on, seconds (a test hands in a clock its plugins
            move).
    """

    def __init__(self, sensor: str, camera: Any, detectors: Sequence[tuple[str, Any]],
                 localizers: Sequence[tuple[str, Any]], *, budgets: Budgets | None = None,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.sensor = sensor
        self.camera = camera
        self.detectors = tuple(detectors)
        self.localizers = tuple(localizers)
        self.budgets = budgets or Budgets()
        self.clock = clock
        self._accepts: tuple[Callable[[Detection], bool] | None, ...] = tuple(
            getattr(plugin, "accepts", None) for _, plugin in self.localizers)

    def _timed(self, name: str, stage: str, budget_s: float, time_s: float,
               faults: list[Fault], plugin: Any, method: str, *args: Any) -> Any:
        """``plugin.method(*args)``, timed; :data:`_FAILED` if it raised (in ``faults``).

        An exception's fault is named for the ``stage`` (``locate`` for both of a localizer's
        calls); an overrun, which goes to ``faults`` whether the call returned or raised, for
        the ``method``.
        """
        result, error, overrun = call_timed(self.clock, budget_s, name, method, time_s,
                                            lambda: getattr(plugin, method)(*args))
        if error is not None:
            faults.append(Fault(name, stage, describe_exception(error, FAULT_TEXT_LIMIT),
                                time_s))
        if overrun is not None:
            faults.append(overrun)
        return _FAILED if error is not None else result

    def detect(self, frame: Frame, windows: Sequence[Sequence[float]] | None = None
               ) -> tuple[list[Detection], list[Fault]]:
        """Every detector on ``frame`` (or its ``windows``), merged; and the failures."""
        groups: list[list[Detection]] = []
        faults: list[Fault] = []
        budget_s = self.budgets.detect_s
        args = (frame,) if windows is None else (frame, windows)
        for name, plugin in self.detectors:
            found = self._timed(name, "detect", budget_s, frame.time_s, faults, plugin,
                                "detect", *args)
            if found is _FAILED:
                continue
            if not isinstance(found, list):
                faults.append(Fault(name, "detect", f"returned {type(found).__name__}, not a "
                                    "list of detections", frame.time_s))
                continue
            good = [d for d in found if _good_detection(d)]
            if len(good) != len(found):
                faults.append(Fault(name, "detect", f"{len(found) - len(good)} of "
                                    f"{len(found)} detections were not finite Detection "
                                    "objects; dropped", frame.time_s))
            groups.append(good)
        return merge_detections(groups), faults

    def route(self, detections: Sequence[Detection]) -> list[list[Detection]]:
        """The detections each localizer gets: each to the first that accepts it."""
        return self._route(detections, 0.0, [])

    def _route(self, detections: Sequence[Detection], time_s: float, faults: list[Fault]
               ) -> list[list[Detection]]:
        """:meth:`route`, with the overruns of ``accepts`` in ``faults``.

        An ``accepts`` that raises declines (no fault: it is a question, not a result).
        """
        out: list[list[Detection]] = [[] for _ in self.localizers]
        budget_s = self.budgets.locate_s
        clock = self.clock
        for d in detections:
            for i, accepts in enumerate(self._accepts):
                if accepts is None:
                    out[i].append(d)
                    break
                # what it raises (sys.exit too) is a no: a plugin cannot end the run
                ok, error, overrun = call_timed(clock, budget_s, self.localizers[i][0],
                                                "accepts", time_s,
                                                lambda d=d, accepts=accepts: bool(accepts(d)))
                if overrun is not None:
                    faults.append(overrun)
                if ok and error is None:
                    out[i].append(d)
                    break
        return out

    def locate(self, detections: Sequence[Detection], pose: VehicleAttitude,
               time_s: float) -> tuple[list[Observation], list[Fault]]:
        """The detections on the ground from ``pose``; and the failures."""
        observations: list[Observation] = []
        faults: list[Fault] = []
        routed = self._route(detections, time_s, faults)
        for (name, plugin), batch in zip(self.localizers, routed, strict=True):
            if batch:
                placed, more = self._call(name, plugin, batch, pose, time_s)
                observations.extend(placed)
                faults.extend(more)
        return _with_lasting_errors(observations, pose), faults

    def locate_frames(self, frames: Sequence[tuple[Sequence[Detection], VehicleAttitude, float]]
                      ) -> tuple[list[Observation], list[Fault]]:
        """Several frames' detections on the ground, each from its own pose, in frame order.

        ``frames`` are ``(detections, pose, time_s)``. A localizer with ``locate_frames``
        places all the frames' detections it gets in one call (one vectorized pass instead of
        one call per frame: the run loop's hot path); one without it is called frame by frame.
        The result is the same either way.
        """
        per_frame: list[list[Observation]] = [[] for _ in frames]
        faults: list[Fault] = []
        routed = [self._route(detections, time_s, faults) for detections, _, time_s in frames]
        for i, (name, plugin) in enumerate(self.localizers):
            batch = [(j, routed[j][i]) for j in range(len(frames)) if routed[j][i]]
            if not batch:
                continue
            if getattr(plugin, "locate_frames", None) is None:
                for j, dets in batch:
                    placed, more = self._call(name, plugin, dets, frames[j][1], frames[j][2])
                    per_frame[j].extend(placed)
                    faults.extend(more)
                continue
            time_s = frames[batch[-1][0]][2]
            results = self._timed(name, "locate", self.budgets.locate_s, time_s, faults,
                                  plugin, "locate_frames",
                                  [(dets, frames[j][1]) for j, dets in batch], self.camera)
            if results is _FAILED:
                continue
            if not isinstance(results, list) or len(results) != len(batch):
                faults.append(Fault(name, "locate", "locate_frames returned "
                                    f"{type(results).__name__}, not a list per frame", time_s))
                continue
            for (j, _), placed in zip(batch, results, strict=True):
                good, more = self._checked(name, placed, frames[j][2])
                per_frame[j].extend(good)
                faults.extend(more)
        return [o for (_, pose, _), placed in zip(frames, per_frame, strict=True)
                for o in _with_lasting_errors(placed, pose)], faults

    def _call(self, name: str, plugin: Any, detections: Sequence[Detection],
              pose: VehicleAttitude, time_s: float) -> tuple[list[Observation], list[Fault]]:
        faults: list[Fault] = []
        placed = self._timed(name, "locate", self.budgets.locate_s, time_s, faults, plugin,
                             "locate", detections, pose, self.camera)
        if placed is _FAILED:
            return [], faults
        good, more = self._checked(name, placed, time_s)
        return good, faults + more

    @staticmethod
    def _checked(name: str, placed: Any, time_s: float) -> tuple[list[Observation], list[Fault]]:
        if not isinstance(placed, list):
            return [], [Fault(name, "locate", f"returned {type(placed).__name__}, not a list of "
                              "observations", time_s)]
        good = [o for o in placed if _good_observation(o)]
        if len(good) != len(placed):
            return good, [Fault(name, "locate", f"{len(placed) - len(good)} of {len(placed)} "
                                "observations were not finite; dropped", time_s)]
        return good, []

    def process(self, frame: Frame, pose: VehicleAttitude,
                windows: Sequence[Sequence[float]] | None = None) -> SensorResult:
        """One frame from detection to observations, with the pose at its capture time."""
        detections, faults = self.detect(frame, windows)
        observations, more = self.locate(detections, pose, frame.time_s)
        return SensorResult(tuple(detections), tuple(observations), tuple(faults + more))


def _with_lasting_errors(placed: list[Observation], pose: Any) -> list[Observation]:
    """``placed`` stamped with the drone's own lasting errors at ``pose``, whatever the localizer.

    The position's (:attr:`~alligatr.api.Observation.position_error_m`) and the attitude's
    (:attr:`~alligatr.api.Observation.attitude_bias_m`, by :func:`attitude_bias_m`).
    """
    sigma = getattr(pose, "position_sigma_m", 0.0)
    tilt = getattr(pose, "tilt_bias_sigma_rad", 0.0)
    heading = getattr(pose, "heading_bias_sigma_rad", 0.0)
    if not (sigma > 0.0 or tilt > 0.0 or heading > 0.0):
        return placed
    out = []
    for o in placed:
        if sigma > 0.0:
            o = replace(o, position_error_m=sigma)
        if tilt > 0.0 or heading > 0.0:
            columns = attitude_bias_m(o.x_m, o.y_m, pose, tilt, heading)
            (cxx, cxy), (cyx, cyy) = o.covariance_m2
            for e, n in columns:  # the whole error's covariance, as the altimeter's is
                cxx, cxy, cyx, cyy = cxx + e * e, cxy + e * n, cyx + e * n, cyy + n * n
            o = replace(o, covariance_m2=((cxx, cxy), (cyx, cyy)), attitude_bias_m=columns)
        out.append(o)
    return out


def attitude_bias_m(x_m: float, y_m: float, pose: Any, tilt_rad: float, heading_rad: float
                    ) -> tuple[tuple[float, float], ...]:
    """How far one sigma of each lasting attitude error moves a point placed at ``(x_m, y_m)``.

    The camera's ray to a point ``a`` ahead and ``b`` to the right of the drone, at height
    ``h``, is ``(a, b, h)`` in the body's level axes. Tilted forward by a small ``d`` it meets
    the ground ``d (h + a^2 / h)`` further ahead and ``d a b / h`` further right; tilted right,
    ``d a b / h`` ahead and ``d (h + b^2 / h)`` right; turned by ``d``, the offset from the
    drone turns with it. So the three columns, east and north, for one sigma each: tilt
    forward, tilt right (``tilt_rad``), heading (``heading_rad``). Small angles, exact to
    first order; the direction of each is what matters, as each error is as likely either
    way. ``()`` when the pose gives no height to work from.
    """
    h = float(pose.altitude_m)
    dx, dy = x_m - float(pose.x_m), y_m - float(pose.y_m)
    if not (h > 0.0 and math.isfinite(h) and math.isfinite(dx) and math.isfinite(dy)):
        return ()
    fx, fy = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)  # forward, ENU
    rx, ry = fy, -fx  # right
    a, b = dx * fx + dy * fy, dx * rx + dy * ry
    ahead = (h + a * a / h) * tilt_rad, a * b / h * tilt_rad
    right = a * b / h * tilt_rad, (h + b * b / h) * tilt_rad
    return ((ahead[0] * fx + ahead[1] * rx, ahead[0] * fy + ahead[1] * ry),
            (right[0] * fx + right[1] * rx, right[0] * fy + right[1] * ry),
            (-dy * heading_rad, dx * heading_rad))
