"""The sensing chain: merging detectors, routing to localizers, fault containment, real pixels."""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest

from alligatr.api import Detection, Frame, Observation, VehicleAttitude
from alligatr.budgets import MIN_BUDGET_S, Budgets, Fault, overruns_cut_short
from alligatr.clock import ManualClock
from alligatr.errors import Interrupted
from alligatr.perception.camera import PRESETS
from alligatr.perception.detectors.aruco import ArucoDetector
from alligatr.perception.detectors.blob import BlobDetector, area_limits_px
from alligatr.perception.localizers import ArucoScaleLocalizer, PinholeLocalizer
from alligatr.perception.pipeline import SensorPipeline, merge_detections
from alligatr.sim.render import Renderer, camera_rotation
from alligatr.sim.scene import Scene, VehicleLook, scatter_clutter

FT = 0.3048
SIZE = (1280, 720)
CAMERA = PRESETS["imx708-wide"].scaled(*SIZE)  # as test_detectors' 102 x 67 deg camera
MARKER_M = 0.3
BAND_M = (30 * FT, 45 * FT)
TILT = math.radians(10)
FRAME = Frame(np.zeros((72, 128, 3), np.uint8), 4.25, "cam")
POSE = VehicleAttitude(0.0, 0.0, 10.0)


def _det(u: float, v: float, **extra) -> Detection:
    return Detection(float(u), float(v), 0.9, FRAME.time_s, "cam", **extra)


def _square(u: float, v: float, side: float) -> tuple[tuple[float, float], ...]:
    h = side / 2
    return ((u - h, v - h), (u + h, v - h), (u + h, v + h), (u - h, v + h))


def _marker(u: float, v: float, marker_id: int = 1, side: float = 10.0) -> Detection:
    return _det(u, v, marker_id=marker_id, corners_px=_square(u, v, side))


def _obs(x: float, y: float, cov=((0.01, 0.0), (0.0, 0.01))) -> Observation:
    return Observation(x, y, cov, FRAME.time_s, "cam", source="fake")


class _Fake:
    """A detector and localizer that returns ``result``, raises it, or calls it."""

    def __init__(self, result: object, accepts=None) -> None:
        self.result = result
        if accepts is not None:
            self.accepts = accepts

    def _give(self):
        if isinstance(self.result, BaseException):
            raise self.result
        return self.result() if callable(self.result) else self.result

    def detect(self, frame, windows=None):
        return self._give()

    def locate(self, detections, pose, camera):
        return self._give()


def _exit_3():
    sys.exit(3)


# --- merge_detections ---------------------------------------------------------------------------


def test_a_blob_within_its_own_radius_of_an_earlier_marker_is_dropped_and_one_beyond_kept():
    marker = _marker(100, 100, side=10.0)  # reaches half its diagonal, 7.1 px
    area = math.pi * 30.0**2  # a blob of radius 30 px: its reach is the larger
    near = _det(100 + 0.9 * 30.0, 100, area_px=area)
    far = _det(100, 100 + 1.1 * 30.0, area_px=area)
    assert merge_detections([[marker], [near, far]]) == [marker, far]


def test_every_marker_is_kept_however_close():
    a, b, c = _marker(100, 100, 1), _marker(102, 101, 2), _marker(101, 100, 1)
    assert merge_detections([[a, b], [c]]) == [a, b, c]


def test_only_a_marker_from_an_earlier_group_drops_a_blob():
    marker = _marker(100, 100, side=20.0)
    blob = _det(100.5, 100.5, area_px=400.0)
    # The blob's detector ran first: the later marker does not reach back and drop it.
    assert merge_detections([[blob], [marker]]) == [blob, marker]
    # Nor does a marker of the blob's own group (one detector reporting both).
    assert merge_detections([[marker, blob]]) == [marker, blob]
    assert merge_detections([[marker], [blob]]) == [marker]


def test_a_detection_with_neither_corners_nor_area_is_dropped_within_half_the_markers_diagonal():
    marker = _marker(200, 100, side=20.0)
    half = 0.5 * math.hypot(20.0, 20.0)
    inside, outside = _det(200 + 0.9 * half, 100), _det(200, 100 - 1.1 * half)
    assert merge_detections([[marker], [inside, outside]]) == [marker, outside]


# --- routing ------------------------------------------------------------------------------------

ARUCO_SCALE = ("aruco_scale", ArucoScaleLocalizer({"marker_size": MARKER_M}))
PINHOLE = ("pinhole", PinholeLocalizer({}))
MARKER = _marker(300, 200, 7)
BLOB = _det(500, 400, area_px=900.0)
THREE = _det(600, 100, marker_id=3, corners_px=_square(600, 100, 10.0)[:3])


def test_markers_go_to_aruco_scale_and_the_rest_fall_through_to_pinhole():
    pipe = SensorPipeline("cam", CAMERA, [], [ARUCO_SCALE, PINHOLE])
    assert pipe.route([BLOB, MARKER, THREE]) == [[MARKER], [BLOB, THREE]]


def test_a_localizer_without_accepts_takes_everything_before_a_later_one():
    pipe = SensorPipeline("cam", CAMERA, [], [PINHOLE, ARUCO_SCALE])
    assert pipe.route([BLOB, MARKER, THREE]) == [[BLOB, MARKER, THREE], []]


@pytest.mark.parametrize("error", [ValueError("no"), SystemExit(2)])
def test_an_accepts_that_raises_is_a_no(error):
    def accepts(d: Detection) -> bool:
        if d.corners_px is None:
            raise error
        return True

    pipe = SensorPipeline("cam", CAMERA, [], [("picky", _Fake([], accepts)), PINHOLE])
    assert pipe.route([BLOB, MARKER, THREE]) == [[MARKER, THREE], [BLOB]]


# --- fault containment --------------------------------------------------------------------------

GOOD = [_det(10, 10), _det(60, 40, area_px=50.0)]
LATE = _det(120, 70)


@pytest.mark.parametrize(("bad", "kept", "words"), [
    (ValueError("boom"), [], "ValueError: boom"),
    (_exit_3, [], "SystemExit: 3"),
    (tuple(GOOD), [], "tuple"),
    ([GOOD[0], _det(math.nan, 5.0)], [GOOD[0]], "1 of 2"),
    ([GOOD[0], "not a detection", None], [GOOD[0]], "2 of 3"),
], ids=["raises", "sys.exit", "tuple", "nan", "not-detection"])
def test_a_failing_detector_is_a_fault_and_the_others_still_count(bad, kept, words):
    pipe = SensorPipeline("cam", CAMERA, [("first", _Fake(GOOD)), ("bad", _Fake(bad)),
                                          ("last", _Fake([LATE]))], [])
    result = pipe.process(FRAME, POSE)
    assert list(result.detections) == [*GOOD, *kept, LATE]
    [fault] = result.faults
    assert (fault.plugin, fault.stage, fault.time_s) == ("bad", "detect", FRAME.time_s)
    assert words in fault.message
    assert "\n" not in fault.message


@pytest.mark.parametrize(("bad", "kept", "words"), [
    (RuntimeError("lost"), [], "RuntimeError: lost"),
    (_exit_3, [], "SystemExit: 3"),
    ((_obs(1, 2),), [], "tuple"),
    ([_obs(1, 2), _obs(3, 4, ((math.nan, 0.0), (0.0, 1.0)))], [_obs(1, 2)], "1 of 2"),
    ([_obs(1, 2), _obs(3, 4, ((1.0, 0.0),))], [_obs(1, 2)], "1 of 2"),
    ([_det(1, 2), _obs(1, 2)], [_obs(1, 2)], "1 of 2"),
], ids=["raises", "sys.exit", "tuple", "nan-covariance", "bad-covariance", "not-observation"])
def test_a_failing_localizer_is_a_fault_and_the_others_still_count(bad, kept, words):
    good = [_obs(9, 9)]
    markers_only = _Fake(bad, accepts=lambda d: d.corners_px is not None)
    pipe = SensorPipeline("cam", CAMERA, [("d", _Fake([MARKER, BLOB]))],
                          [("bad", markers_only), ("rest", _Fake(good))])
    observations, faults = pipe.locate([MARKER, BLOB], POSE, 7.5)
    assert observations == kept + good
    [fault] = faults
    assert (fault.plugin, fault.stage, fault.time_s) == ("bad", "locate", 7.5)
    assert words in fault.message


def test_a_localizer_with_nothing_routed_to_it_is_not_called():
    picky = _Fake(ValueError("called"), accepts=lambda d: d.corners_px is not None)
    pipe = SensorPipeline("cam", CAMERA, [("d", _Fake([BLOB]))], [("picky", picky), PINHOLE])
    result = pipe.process(FRAME, POSE)
    assert result.faults == ()
    assert [o.source for o in result.observations] == ["pinhole"]


@pytest.mark.parametrize("where", ["detect", "accepts", "locate"])
def test_ctrl_c_in_a_plugin_gets_through(where):
    def interrupt(*_):
        raise KeyboardInterrupt

    detector = _Fake(KeyboardInterrupt() if where == "detect" else [MARKER])
    localizer = _Fake(KeyboardInterrupt() if where == "locate" else [],
                      accepts=interrupt if where == "accepts" else None)
    pipe = SensorPipeline("cam", CAMERA, [("d", detector)], [("l", localizer)])
    with pytest.raises(KeyboardInterrupt):
        pipe.process(FRAME, POSE)


# --- overruns (issue 13) ------------------------------------------------------------------------


class _Slow:
    """A detector and localizer whose calls each move the pipeline's clock on ``took_s``."""

    def __init__(self, clock: ManualClock, took_s: float, result: object,
                 accepts_s: float | None = None) -> None:
        self.clock, self.took_s, self.result = clock, took_s, result
        if accepts_s is not None:
            def accepts(d: Detection) -> bool:
                clock.advance(accepts_s)
                return True
            self.accepts = accepts

    def _give(self):
        self.clock.advance(self.took_s)
        if isinstance(self.result, BaseException):
            raise self.result
        return self.result

    def detect(self, frame, windows=None):
        return self._give()

    def locate(self, detections, pose, camera):
        return self._give()


class _SlowBatch(_Slow):
    def locate_frames(self, frames, camera):
        self.clock.advance(self.took_s)
        return [list(self.result) for _ in frames]


def _clocked(detectors, localizers, clock: ManualClock,
             budgets: Budgets | None = None) -> SensorPipeline:
    return SensorPipeline("cam", CAMERA, detectors, localizers, clock=clock.now,
                          budgets=budgets or Budgets(0.5, 0.5, 0.5))


def test_a_detector_that_takes_longer_than_its_budget_is_a_fault_and_its_detections_are_kept():
    clock = ManualClock()
    pipe = _clocked([("first", _Fake(GOOD)), ("slow", _Slow(clock, 10.0, [LATE]))], [], clock)
    detections, faults = pipe.detect(FRAME)
    assert detections == [*GOOD, LATE]  # late, not wrong
    assert faults == [Fault("slow", "detect", "took 10.0 s, over its 0.5 s budget", FRAME.time_s,
                            10.0, 0.5)]
    assert faults[0].overran


def test_a_call_within_its_budget_and_one_at_it_are_no_fault():
    clock = ManualClock()
    pipe = _clocked([("quick", _Slow(clock, 0.1, [LATE])), ("just", _Slow(clock, 0.5, GOOD))],
                    [], clock)
    assert pipe.detect(FRAME) == ([LATE, *GOOD], [])


def test_a_detector_that_raises_after_its_budget_is_two_faults():
    clock = ManualClock()
    pipe = _clocked([("slow", _Slow(clock, 2.0, ValueError("late and wrong")))], [], clock)
    _, faults = pipe.detect(FRAME)
    assert [(f.stage, f.message, f.overran) for f in faults] == [
        ("detect", "ValueError: late and wrong", False),
        ("detect", "took 2.0 s, over its 0.5 s budget", True)]


def test_each_kind_of_localizer_call_is_timed_against_the_localizers_budget():
    clock = ManualClock()
    budgets = Budgets(detect_s=10.0, locate_s=0.25, motion_s=10.0)
    picky = _Slow(clock, 0.0, [_obs(1, 2)], accepts_s=0.3)  # accepts: once per detection
    batch = _SlowBatch(clock, 1.5, [_obs(3, 4)])
    pipe = _clocked([], [("picky", picky), ("rest", batch)], clock, budgets)
    frames = [([MARKER], POSE, 1.0), ([BLOB], POSE, 2.0)]
    observations, faults = pipe.locate_frames(frames)
    assert len(observations) == 2  # picky placed one a frame; rest got nothing
    assert [(f.plugin, f.stage, f.time_s, f.took_s, f.budget_s) for f in faults] == [
        ("picky", "accepts", 1.0, pytest.approx(0.3), 0.25),
        ("picky", "accepts", 2.0, pytest.approx(0.3), 0.25)]
    one = _clocked([], [("rest", _SlowBatch(clock, 1.5, [_obs(3, 4)]))], clock, budgets)
    observations, faults = one.locate_frames(frames)
    assert len(observations) == 2
    assert [(f.plugin, f.stage, f.time_s, f.took_s) for f in faults] == [
        ("rest", "locate_frames", 2.0, 1.5)]  # one call for the tick, stamped with its last
    by_frame = _clocked([], [("slow", _Slow(clock, 0.75, [_obs(3, 4)]))], clock, budgets)
    _, faults = by_frame.locate([BLOB], POSE, 7.5)
    assert [(f.plugin, f.stage, f.message) for f in faults] == [
        ("slow", "locate", "took 0.75 s, over its 0.25 s budget")]


@pytest.mark.parametrize(("ran_s", "cut"), [(10.0, True), (0.25, False)])
def test_the_run_s_interrupt_goes_through_with_the_overrun_of_the_call_it_cut_short(ran_s, cut):
    clock = ManualClock()
    pipe = _clocked([("stuck", _Slow(clock, ran_s, Interrupted("SIGINT")))], [], clock)
    with pytest.raises(Interrupted) as raised:
        pipe.detect(FRAME)
    assert overruns_cut_short(raised.value) == ([Fault(
        "stuck", "detect", "ran 10.0 s until the run was interrupted, over its 0.5 s budget",
        FRAME.time_s, 10.0, 0.5)] if cut else [])


def test_the_budgets_are_a_planner_tick_and_never_under_a_tenth_of_a_second():
    assert Budgets.per_tick(2.0) == Budgets(0.5, 0.5, 0.5) == Budgets()
    assert Budgets.per_tick(100.0) == Budgets(MIN_BUDGET_S, MIN_BUDGET_S, MIN_BUDGET_S)
    assert MIN_BUDGET_S == 0.1
    with pytest.raises(ValueError, match="above 0"):
        Budgets(detect_s=math.nan)
    with pytest.raises(ValueError, match="above 0"):
        Budgets(motion_s=0.0)


# --- bugs ---------------------------------------------------------------------------------------


def test_a_blob_area_that_is_not_a_number_is_a_fault_not_a_crash():
    blob = _det(500, 500, area_px="big")
    pipe = SensorPipeline("cam", CAMERA, [("aruco", _Fake([MARKER])), ("blob", _Fake([blob]))],
                          [])
    result = pipe.process(FRAME, POSE)
    assert list(result.detections) == [MARKER]
    assert [f.plugin for f in result.faults] == ["blob"]


def test_an_infinite_area_is_a_fault_and_does_not_swallow_other_detectors_blobs():
    tag = _det(100, 100, marker_id=4, area_px=math.inf)
    far = _det(1000, 600, area_px=800.0)
    pipe = SensorPipeline("cam", CAMERA, [("tags", _Fake([tag])), ("blob", _Fake([far]))], [])
    detections, faults = pipe.detect(FRAME)
    assert far in detections
    assert [f.plugin for f in faults] == ["tags"]


# --- real pixels --------------------------------------------------------------------------------

ALTITUDE_M = 30 * FT
BIAS_M = 2.5


@pytest.fixture(scope="module")
def rendered():
    """Two vehicles 3.6 and 2.5 m off the nadir of a slightly tilted drone, with decoys."""
    vehicles = [VehicleLook(18.5, 16.0, 0.3, marker_id=1, name="rgv_a"),
                VehicleLook(13.0, 13.5, 2.0, color_bgr=(170, 90, 30), marker_id=2, name="rgv_b")]
    rng = np.random.default_rng(0)
    clutter = scatter_clutter(rng, (30.0, 30.0), vehicles, count=24, clear_m=2.0)
    scene = Scene((30.0, 30.0), texture_seed=0, vehicles=vehicles, clutter=clutter,
                  margin_m=10.0)
    pose = VehicleAttitude(15.0, 15.0, ALTITUDE_M, math.radians(4), math.radians(-3), 0.6)
    out = Renderer(scene).render(
        CAMERA.camera_matrix, np.zeros(5), SIZE, (pose.x_m, pose.y_m, pose.altitude_m),
        camera_rotation(pose.roll_rad, pose.pitch_rad, pose.yaw_rad), rng)
    assert all(t.marker_in_view and t.body_in_view for t in out.truth)
    return Frame(out.image, 3.0, "wide"), pose, vehicles


def _detectors():
    lo, hi = area_limits_px(CAMERA, BAND_M, (0.6, 0.45), max_tilt_rad=TILT)
    return [("aruco", ArucoDetector({"dictionary": "DICT_4X4_50"})),
            ("blob", BlobDetector({"min_area_px": lo, "max_area_px": hi}))]


def _by_id(result) -> dict[int | None, Observation]:
    assert result.faults == ()
    out = {o.marker_id: o for o in result.observations}
    assert len(out) == len(result.observations)
    return out


def test_each_vehicle_is_observed_once_where_its_marker_says(rendered):
    frame, pose, vehicles = rendered
    (_, aruco), (_, blob) = _detectors()
    # Both detectors see both vehicles: there are blob duplicates for the merge to drop.
    assert len(aruco.detect(frame)) == len(blob.detect(frame)) == len(vehicles)
    result = SensorPipeline("wide", CAMERA, _detectors(), [ARUCO_SCALE, PINHOLE]).process(
        frame, pose)
    assert len(result.detections) == len(vehicles)
    seen = _by_id(result)
    assert sorted(seen) == sorted(v.marker_id for v in vehicles)
    side_px = MARKER_M * CAMERA.fx / ALTITUDE_M  # about 17 px
    gsd_m = ALTITUDE_M / CAMERA.fx  # 1.8 cm per pixel
    for v in vehicles:
        o = seen[v.marker_id]
        assert (o.source, o.sensor, o.time_s) == ("aruco_scale", "wide", frame.time_s)
        # The range comes from the marker's apparent side: the detector's corners are within
        # 1.5 px of the truth (test_detectors), so the side is off by up to 1.5 / 17 of it,
        # which moves the point along its ray by that fraction of its distance from the
        # drone (0.3 m at 3.6 m); plus a pixel of centroid error at the ground's scale.
        offset_m = math.hypot(v.x_m - pose.x_m, v.y_m - pose.y_m)
        tolerance_m = offset_m * 1.5 / side_px + gsd_m
        assert math.hypot(o.x_m - v.x_m, o.y_m - v.y_m) < tolerance_m


def test_a_biased_altimeter_moves_pinhole_points_but_not_marker_scaled_ones(rendered):
    frame, pose, vehicles = rendered
    biased = dataclasses.replace(pose, altitude_m=pose.altitude_m + BIAS_M)
    scaled = SensorPipeline("wide", CAMERA, _detectors(), [ARUCO_SCALE, PINHOLE])
    pinhole = SensorPipeline("wide", CAMERA, _detectors(), [PINHOLE])
    a0, a1 = _by_id(scaled.process(frame, pose)), _by_id(scaled.process(frame, biased))
    p0, p1 = _by_id(pinhole.process(frame, pose)), _by_id(pinhole.process(frame, biased))
    shifts = {}
    for v in vehicles:
        i = v.marker_id
        assert math.hypot(a1[i].x_m - a0[i].x_m, a1[i].y_m - a0[i].y_m) < 0.1
        assert p0[i].source == "pinhole"
        # A pinhole point lies on its ray at the altimeter's height: a biased height moves it
        # away from the drone by the bias's share of its distance.
        offset_m = math.hypot(p0[i].x_m - pose.x_m, p0[i].y_m - pose.y_m)
        shift_m = math.hypot(p1[i].x_m - p0[i].x_m, p1[i].y_m - p0[i].y_m)
        assert shift_m == pytest.approx(offset_m * BIAS_M / pose.altitude_m, rel=1e-6)
        shifts[offset_m] = shift_m
    far = max(shifts)
    assert far > 3.0
    assert shifts[far] > 0.3


@pytest.mark.parametrize("image", [
    np.zeros((0, 0, 3), np.uint8), np.zeros((720, 1280, 3), np.float32),
    np.zeros((72, 128, 3, 1), np.uint8)], ids=["empty", "float", "4-d"])
def test_bad_frames_give_nothing_and_no_fault(image):
    pipe = SensorPipeline("wide", CAMERA, _detectors(), [ARUCO_SCALE, PINHOLE])
    result = pipe.process(Frame(image, 0.0, "wide"), POSE)
    assert result.detections == result.observations == result.faults == ()


class _OneByOne:
    """The pinhole localizer without ``locate_frames``: the pipeline must call it per frame."""

    def __init__(self) -> None:
        self.inner = PinholeLocalizer({})
        self.calls = 0

    def locate(self, detections, pose, camera):
        self.calls += 1
        return self.inner.locate(detections, pose, camera)


def test_locating_several_frames_at_once_is_locating_them_one_by_one():
    frames = []
    for k in range(6):
        pose = VehicleAttitude(1.0 * k, 2.0, 10.0 + k, 0.02 * k, -0.01, 0.3 * k, 2.5, 0.03)
        dets = [_det(200 + 30 * k, 300, area_px=400.0), _marker(700, 100 + 20 * k, 1)]
        frames.append((dets if k != 2 else [], pose, 0.1 * k))
    one_by_one = _OneByOne()
    pipeline = SensorPipeline("cam", CAMERA, [], [ARUCO_SCALE, ("pinhole", one_by_one)])
    batched, faults = pipeline.locate_frames(frames)
    assert faults == []
    expected = []
    for dets, pose, t in frames:
        placed, more = pipeline.locate(dets, pose, t)
        assert more == []
        expected.extend(placed)
    assert batched == expected
    assert len(batched) == 10  # five frames with a marker and a blob each
    assert one_by_one.calls == 5 + 5  # the fallback: once per frame with detections, twice over
    assert {o.source for o in batched} == {"aruco_scale", "pinhole"}
