"""The localizers: exact ray-ground intersection, marker scale, covariance, the seed's oracle."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from alligatr.api import Detection, Localizer, Observation, VehicleAttitude
from alligatr.errors import Span
from alligatr.mission.model import Sensor
from alligatr.mission.schema import resolve_params
from alligatr.perception.camera import PRESETS, CameraModel
from alligatr.perception.localizers import ArucoScaleLocalizer, PinholeLocalizer
from alligatr.perception.localizers.ground import (
    POSE_FIELDS,
    aruco_points,
    pinhole_points,
    pose_is_usable,
    pose_table,
    rows_are_usable,
)
from alligatr.perception.localizers.rays import MAX_RANGE_RATIO, ground_offsets, seed_ground_point
from alligatr.registry import Registry

DEG = math.pi / 180.0
FT = 0.3048
WIDE = PRESETS["imx708-wide-binned"]     # the primary camera's mode
NARROW = PRESETS["imx708-binned"]        # the secondary camera's mode
WIDE_BARREL = dataclasses.replace(WIDE, distortion=(-0.05, 0.01, 0.0003, -0.0002, -0.001),
                                  name="wide-barrel")
MARKER_M = 0.3
PINHOLE = PinholeLocalizer(resolve_params(PinholeLocalizer.params_schema, {}))
ARUCO = ArucoScaleLocalizer(resolve_params(ArucoScaleLocalizer.params_schema,
                                           {"marker_size": f"{MARKER_M} m"}))


# --- helpers ------------------------------------------------------------------------------------


def _pixels_of(points_enu, pose: VehicleAttitude, cam: CameraModel) -> np.ndarray:
    """Ground truth: project ENU points into the camera with the pose (N x 3 -> N x 2)."""
    rotation = cam.camera_to_enu(pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
    centre = np.array([pose.x_m, pose.y_m, pose.altitude_m])
    return cam.project((np.asarray(points_enu, dtype=float) - centre) @ rotation)


def _in_view(points_enu, pose: VehicleAttitude, cam: CameraModel) -> np.ndarray:
    """Which points the camera sees inside its image (and inside the lens model's reach)."""
    rotation = cam.camera_to_enu(pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
    in_cam = (np.asarray(points_enu) - [pose.x_m, pose.y_m, pose.altitude_m]) @ rotation
    pixels = cam.project(in_cam)
    edge = cam.undistort([[0, 0], [cam.width_px, 0], [0, cam.height_px],
                          [cam.width_px, cam.height_px]])
    with np.errstate(invalid="ignore", divide="ignore"):
        radius = np.hypot(in_cam[:, 0] / in_cam[:, 2], in_cam[:, 1] / in_cam[:, 2])
    inside = ((pixels[:, 0] >= 0) & (pixels[:, 0] <= cam.width_px) & (pixels[:, 1] >= 0)
              & (pixels[:, 1] <= cam.height_px))
    return inside & (radius <= np.hypot(*edge.T).max()) & (in_cam[:, 2] > 0)


def _detections(pixels, **extra) -> list[Detection]:
    return [Detection(float(u), float(v), 0.9, 12.5, "primary", **extra) for u, v in pixels]


def _marker_corners_enu(centre_xy, heading_rad: float, side_m: float = MARKER_M) -> np.ndarray:
    """A square marker's corners on the ground (4 x 3), in order around it."""
    half = side_m / 2.0
    local = np.array([[-half, half], [half, half], [half, -half], [-half, -half]])
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    xy = local @ np.array([[c, s], [-s, c]]) + np.asarray(centre_xy)
    return np.column_stack([xy, np.zeros(4)])


def _marker_detection(centre_xy, heading_rad, pose, cam, marker_id=1) -> Detection:
    corners = _pixels_of(_marker_corners_enu(centre_xy, heading_rad), pose, cam)
    u, v = corners.mean(axis=0)
    return Detection(float(u), float(v), 1.0, 3.0, "secondary", marker_id=marker_id,
                     corners_px=tuple((float(a), float(b)) for a, b in corners))


def _covariance(obs) -> np.ndarray:
    return np.array(obs.covariance_m2)


def _relative_difference(scatter: np.ndarray, predicted: np.ndarray) -> float:
    """The worst relative error of the predicted variance over 16 directions in the plane.

    Direction by direction, so that a term missing from one direction only (yaw's, across
    the line of sight) cannot hide behind the larger ones.
    """
    angles = np.linspace(0.0, np.pi, 16, endpoint=False)
    e = np.column_stack([np.cos(angles), np.sin(angles)])
    want = np.einsum("ni,ij,nj->n", e, predicted, e)
    got = np.einsum("ni,ij,nj->n", e, scatter, e)
    return float(np.max(np.abs(got - want) / want))


# --- plugins ------------------------------------------------------------------------------------


def test_both_localizers_are_registered_under_the_names_missions_use():
    registry = Registry()

    found = registry.available("localizers")

    assert {"pinhole", "aruco_scale"} <= set(found)
    assert registry.load(registry.find("localizers", "pinhole")) is PinholeLocalizer
    assert registry.load(registry.find("localizers", "aruco_scale")) is ArucoScaleLocalizer
    assert isinstance(PINHOLE, Localizer)
    assert isinstance(ARUCO, Localizer)


def test_pinhole_pixel_sigma_defaults_to_one_pixel():
    assert resolve_params(PinholeLocalizer.params_schema, {}) == {"pixel_sigma": 1.0}
    assert PinholeLocalizer.params_schema["properties"]["pixel_sigma"]["x-quantity"] == "number"


def test_aruco_scale_needs_the_markers_side_as_a_length():
    schema = ArucoScaleLocalizer.params_schema

    params = resolve_params(schema, {"marker_size": "20 cm", "pixel_sigma": 0.5})

    assert params == {"marker_size": pytest.approx(0.2), "pixel_sigma": 0.5}
    assert schema["properties"]["marker_size"]["x-quantity"] == "length"
    with pytest.raises(ValueError, match="marker_size"):
        resolve_params(schema, {})
    with pytest.raises(ValueError, match="more than"):
        resolve_params(schema, {"marker_size": "0 m"})


def test_an_observation_keeps_the_detections_time_sensor_id_and_names_its_localizer():
    pose = VehicleAttitude(1.0, 2.0, 10.0)

    [obs] = PINHOLE.locate(_detections([(600, 300)], marker_id=7), pose, WIDE)

    assert (obs.time_s, obs.sensor, obs.marker_id, obs.source) == (12.5, "primary", 7,
                                                                    "pinhole")


def test_the_camera_may_be_a_mission_sensor_or_a_preset_name():
    sensor = Sensor("primary", (2304, 1296), (102 * DEG, 67 * DEG), 30.0, (0.0, 0.0, 0.0), (),
                    Span("t.yaml", 1, 1))
    pose = VehicleAttitude(0.0, 0.0, 10.0, 0.05, -0.02, 1.0)
    detections = _detections([(100, 1000), (2000, 50)])

    by_model = PINHOLE.locate(detections, pose, WIDE)

    assert np.array([(o.x_m, o.y_m) for o in PINHOLE.locate(detections, pose, sensor)]) == (
        pytest.approx(np.array([(o.x_m, o.y_m) for o in by_model])))
    assert PINHOLE.locate(detections, pose, "imx708-wide-binned") == by_model


# --- the frames, hand-checked -------------------------------------------------------------------


def test_level_with_nose_east_a_pixel_right_of_centre_lands_east_and_one_below_lands_south():
    pose = VehicleAttitude(10.0, 20.0, 10.0)
    cx, cy = WIDE.principal_point

    right, below = PINHOLE.locate(_detections([(cx + 100, cy), (cx, cy + 100)]), pose, WIDE)

    assert (right.x_m - 10.0, right.y_m - 20.0) == pytest.approx((100 / WIDE.fx * 10, 0.0))
    assert (below.x_m - 10.0, below.y_m - 20.0) == pytest.approx((0.0, -100 / WIDE.fy * 10))


def test_with_the_nose_north_a_pixel_right_of_centre_lands_north():
    pose = VehicleAttitude(0.0, 0.0, 10.0, yaw_rad=90 * DEG)
    cx, cy = WIDE.principal_point

    [obs] = PINHOLE.locate(_detections([(cx + 100, cy)]), pose, WIDE)

    assert (obs.x_m, obs.y_m) == pytest.approx((0.0, 100 / WIDE.fx * 10), abs=1e-9)


def test_positive_roll_looks_left_and_positive_pitch_looks_ahead():
    centre = _detections([WIDE.principal_point])
    rolled = VehicleAttitude(0.0, 0.0, 10.0, roll_rad=10 * DEG)      # nose east: left is north
    pitched = VehicleAttitude(0.0, 0.0, 10.0, pitch_rad=10 * DEG)

    [left] = PINHOLE.locate(centre, rolled, WIDE)
    [ahead] = PINHOLE.locate(centre, pitched, WIDE)

    assert (left.x_m, left.y_m) == pytest.approx((0.0, 10 * math.tan(10 * DEG)), abs=1e-9)
    assert (ahead.x_m, ahead.y_m) == pytest.approx((10 * math.tan(10 * DEG), 0.0), abs=1e-9)


def test_a_camera_mounted_pitched_forward_looks_ahead_of_a_level_drone():
    tilted = WIDE.with_mount((0.0, 10 * DEG, 0.0))
    pose = VehicleAttitude(0.0, 0.0, 10.0, yaw_rad=90 * DEG)  # nose north

    [obs] = PINHOLE.locate(_detections([WIDE.principal_point]), pose, tilted)

    assert (obs.x_m, obs.y_m) == pytest.approx((0.0, 10 * math.tan(10 * DEG)), abs=1e-9)


def test_at_thirty_degrees_of_bank_an_edge_pixel_lands_where_the_tilted_ray_meets_the_ground():
    # Nose east, right wing down 30 deg: the ray of the pixel at normalized (x_n, 0) is
    # (x_n, -sin 30, cos 30) in the level FRD frame, so it lands h x_n / cos 30 ahead and
    # h tan 30 to the left (north). The seed puts it h x_n ahead.
    h = 30 * FT
    pose = VehicleAttitude(0.0, 0.0, h, roll_rad=30 * DEG)
    pixel = np.array([[WIDE.width_px - 1.0, WIDE.principal_point[1]]])
    x_n = WIDE.undistort(pixel)[0, 0]
    truth = (h * x_n / math.cos(30 * DEG), h * math.tan(30 * DEG))

    exact = pinhole_points(pixel, pose, WIDE).xy_m[0]
    seed = seed_ground_point(pixel, pose, WIDE)[0]

    assert exact == pytest.approx(truth, abs=1e-9)
    assert np.hypot(*(seed - truth)) > 1.5


# --- against the seed's formula -----------------------------------------------------------------


@pytest.mark.parametrize("cam", [WIDE, NARROW, WIDE_BARREL], ids=lambda c: c.name)
def test_exact_and_seed_agree_for_level_flight_at_any_pixel(cam):
    pose = VehicleAttitude(5.0, -3.0, 30 * FT, yaw_rad=2.1)
    u, v = np.meshgrid(np.linspace(0, cam.width_px, 9), np.linspace(0, cam.height_px, 7))
    pixels = np.column_stack([u.ravel(), v.ravel()])

    exact = pinhole_points(pixels, pose, cam).xy_m

    assert exact == pytest.approx(seed_ground_point(pixels, pose, cam), abs=1e-9)


@pytest.mark.parametrize(("cam", "limit_m"), [(WIDE, 0.025), (NARROW, 0.01)],
                         ids=["wide", "narrow"])
def test_exact_and_seed_agree_within_centimetres_at_small_angles_near_the_centre(cam, limit_m):
    # Central fifth of the image, 2 deg of roll and pitch either way, from 30 ft: the seed's
    # axis-by-axis shortcut is good here (worst measured: 1.9 cm wide, 0.6 cm narrow).
    w, h = cam.width_px, cam.height_px
    u, v = np.meshgrid(np.linspace(0.4 * w, 0.6 * w, 11), np.linspace(0.4 * h, 0.6 * h, 11))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    worst = 0.0
    for roll in (-2 * DEG, 2 * DEG):
        for pitch in (-2 * DEG, 2 * DEG):
            for yaw in (0.0, 1.0, 2.5):
                pose = VehicleAttitude(3.0, 4.0, 30 * FT, roll, pitch, yaw)
                exact = pinhole_points(pixels, pose, cam).xy_m
                worst = max(worst, float(np.hypot(*(exact - seed_ground_point(
                    pixels, pose, cam)).T).max()))

    assert 0.0 < worst < limit_m


def test_the_seed_is_most_of_a_metre_wrong_at_the_corners_with_3_deg_roll_and_4_deg_pitch():
    # The issue measured up to 0.84 m from 30 m; with the standard Camera Module 3 we measure
    # 0.50 to 0.81 m over the four corners (the wide one: 1.7 to 2.8 m; it is 0.85 m from 30 ft).
    pose = VehicleAttitude(0.0, 0.0, 30.0, 3 * DEG, 4 * DEG, 0.3)
    corners = np.array([[0, 0], [NARROW.width_px, 0], [0, NARROW.height_px],
                        [NARROW.width_px, NARROW.height_px]], dtype=float)

    exact = pinhole_points(corners, pose, NARROW).xy_m
    error = np.hypot(*(exact - seed_ground_point(corners, pose, NARROW)).T)

    assert error.max() == pytest.approx(0.81, abs=0.01)
    assert error.min() == pytest.approx(0.50, abs=0.01)


def test_at_thirty_degrees_of_bank_only_the_exact_localizer_matches_ground_truth():
    pose = VehicleAttitude(20.0, 20.0, 30 * FT, 30 * DEG, 3 * DEG, 0.8)
    rotation = WIDE.camera_to_enu(pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
    aim = np.array([pose.x_m, pose.y_m]) + pose.altitude_m * rotation[:2, 2] / -rotation[2, 2]
    grid = np.stack(np.meshgrid(np.linspace(-6, 6, 9), np.linspace(-6, 6, 9)), -1)
    truth = np.column_stack([grid.reshape(-1, 2) + aim, np.zeros(81)])
    truth = truth[_in_view(truth, pose, WIDE)]
    pixels = _pixels_of(truth, pose, WIDE)

    exact = pinhole_points(pixels, pose, WIDE).xy_m
    seed = seed_ground_point(pixels, pose, WIDE)

    assert len(truth) > 40
    assert np.abs(exact - truth[:, :2]).max() < 1e-6
    assert np.hypot(*(seed - truth[:, :2]).T).max() > 1.0


@settings(max_examples=150, deadline=None)
@given(
    roll=st.floats(-45 * DEG, 45 * DEG), pitch=st.floats(-45 * DEG, 45 * DEG),
    yaw=st.floats(-math.pi, math.pi), altitude=st.floats(3.0, 60.0),
    x=st.floats(-50.0, 50.0), y=st.floats(-50.0, 50.0),
    cam=st.sampled_from([WIDE, NARROW, WIDE_BARREL]),
    mount=st.tuples(*[st.floats(-5 * DEG, 5 * DEG)] * 3),
)
def test_a_projected_ground_point_is_located_back_within_a_micrometre(
        roll, pitch, yaw, altitude, x, y, cam, mount):
    cam = cam.with_mount(mount)
    pose = VehicleAttitude(x, y, altitude, roll, pitch, yaw, 0.5, 1 * DEG)
    rotation = cam.camera_to_enu(roll, pitch, yaw)
    aim = np.array([x, y]) + altitude * rotation[:2, 2] / -rotation[2, 2]
    offsets = np.stack(np.meshgrid(*[np.linspace(-0.8, 0.8, 5)] * 2), -1).reshape(-1, 2)
    truth = np.column_stack([aim + offsets * altitude, np.zeros(len(offsets))])
    truth = truth[_in_view(truth, pose, cam)]
    truth = truth[np.hypot(truth[:, 0] - x, truth[:, 1] - y) < 0.99 * MAX_RANGE_RATIO * altitude]

    located = pinhole_points(_pixels_of(truth, pose, cam), pose, cam)

    assert len(truth) >= 1  # the aim point itself is always in view
    assert located.ok.all()
    assert np.abs(located.xy_m - truth[:, :2]).max() < 1e-6
    cov = located.covariance_m2
    assert np.array_equal(cov, np.swapaxes(cov, 1, 2))
    assert (np.linalg.eigvalsh(cov) >= -1e-12 * np.trace(cov, axis1=1, axis2=2)[:, None]).all()


def test_locating_a_batch_gives_what_locating_each_detection_alone_gives():
    rng = np.random.default_rng(5)
    pose = VehicleAttitude(1.0, 2.0, 12.0, 0.1, -0.05, 2.0, 0.3, 0.01)
    pixels = rng.uniform([0, 0], [WIDE_BARREL.width_px, WIDE_BARREL.height_px], (50, 2))
    detections = _detections(pixels)

    batch = PINHOLE.locate(detections, pose, WIDE_BARREL)
    alone = [o for d in detections for o in PINHOLE.locate([d], pose, WIDE_BARREL)]

    assert len(batch) == 50
    assert np.array([(o.x_m, o.y_m) for o in batch]) == pytest.approx(
        np.array([(o.x_m, o.y_m) for o in alone]), abs=1e-9)
    assert np.array([o.covariance_m2 for o in batch]) == pytest.approx(
        np.array([o.covariance_m2 for o in alone]), rel=1e-6)


# --- many frames in one call -------------------------------------------------------------------


def _assert_same_observations(got: list[Observation], want: list[Observation]) -> None:
    """The same observations in the same order: fields equal, floats within 1e-9."""
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert (a.time_s, a.sensor, a.marker_id, a.source) == (b.time_s, b.sensor, b.marker_id,
                                                                b.source)
        floats_a = [a.x_m, a.y_m, *np.ravel(a.covariance_m2), *a.altitude_error_m]
        floats_b = [b.x_m, b.y_m, *np.ravel(b.covariance_m2), *b.altitude_error_m]
        for x, y in zip(floats_a, floats_b, strict=True):
            assert math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-9), (a, b)


USABLE_POSES = st.builds(
    VehicleAttitude, x_m=st.floats(-50.0, 50.0), y_m=st.floats(-50.0, 50.0),
    altitude_m=st.floats(2.0, 60.0), roll_rad=st.floats(-35 * DEG, 35 * DEG),
    pitch_rad=st.floats(-35 * DEG, 35 * DEG), yaw_rad=st.floats(-math.pi, math.pi),
    altitude_sigma_m=st.floats(0.0, 3.0), attitude_sigma_rad=st.floats(0.0, 3 * DEG))
# NaN roll places nothing; no height above the ground stops pinhole only (aruco_scale does not
# read the altimeter).
POSES = st.one_of(USABLE_POSES, USABLE_POSES, USABLE_POSES,
                  USABLE_POSES.map(lambda p: dataclasses.replace(p, roll_rad=math.nan)),
                  USABLE_POSES.map(lambda p: dataclasses.replace(p, altitude_m=0.0)))


@st.composite
def _frame_detections(draw, cam: CameraModel) -> list[Detection]:
    """0 to 4 detections anywhere around the image: squares of four corners (rotated, any
    size), and some with three corners or none."""
    out = []
    for marker_id in range(draw(st.integers(0, 4))):
        u = draw(st.floats(-0.1 * cam.width_px, 1.1 * cam.width_px))
        v = draw(st.floats(-0.1 * cam.height_px, 1.1 * cam.height_px))
        turn = draw(st.floats(0.0, 2 * math.pi))
        radius = draw(st.floats(2.0, 150.0))
        corners = tuple((u + radius * math.cos(turn + k * math.pi / 2),
                         v + radius * math.sin(turn + k * math.pi / 2)) for k in range(4))
        kind = draw(st.sampled_from(["four", "four", "four", "three", "none"]))
        corners_px = {"four": corners, "three": corners[:3], "none": None}[kind]
        out.append(Detection(u, v, 0.9, draw(st.floats(0.0, 100.0)), "primary",
                             marker_id=marker_id, corners_px=corners_px))
    return out


@st.composite
def _frames(draw) -> tuple[CameraModel, list[tuple[list[Detection], VehicleAttitude]]]:
    cam = draw(st.sampled_from([WIDE, NARROW, WIDE_BARREL]))
    frames = draw(st.lists(st.tuples(_frame_detections(cam), POSES), min_size=1, max_size=20))
    return cam, frames


@settings(max_examples=150, deadline=None)
@given(case=_frames())
def test_locating_many_frames_at_once_gives_what_locating_each_frame_gives(case):
    cam, frames = case

    for localizer in (PINHOLE, ARUCO):
        batched = localizer.locate_frames(frames, cam)
        one_by_one = [localizer.locate(detections, pose, cam) for detections, pose in frames]

        assert isinstance(batched, list)
        assert len(batched) == len(frames)
        for got, want in zip(batched, one_by_one, strict=True):
            _assert_same_observations(got, want)


def test_locate_frames_places_markers_seen_from_different_poses_where_they_are():
    poses = [VehicleAttitude(0.0, 0.0, 9.0, 5 * DEG, -3 * DEG, 0.3, 0.5, 1 * DEG),
             VehicleAttitude(4.0, -2.0, 12.0, -20 * DEG, 8 * DEG, 2.0, 0.5, 1 * DEG)]
    targets = [(1.0, 1.0), (5.0, -1.5)]
    frames = [([_marker_detection(xy, 0.4, pose, NARROW, marker_id=i)], pose)
              for i, (xy, pose) in enumerate(zip(targets, poses, strict=True))]
    frames.append((frames[0][0], dataclasses.replace(poses[0], roll_rad=math.nan)))

    pinhole = PINHOLE.locate_frames(frames, NARROW)
    aruco = ARUCO.locate_frames(frames, NARROW)

    for placed in (pinhole, aruco):
        assert [len(frame) for frame in placed] == [1, 1, 0]
        for frame, xy in zip(placed[:2], targets, strict=True):
            # The pinhole places the marker's centroid in the image, a little off its centre.
            assert (frame[0].x_m, frame[0].y_m) == pytest.approx(xy, abs=0.02)
    assert [o.source for frame in aruco for o in frame] == ["aruco_scale"] * 2


@pytest.mark.parametrize("localizer", [PINHOLE, ARUCO], ids=["pinhole", "aruco_scale"])
def test_locate_frames_of_nothing_gives_nothing_and_does_not_read_the_camera(localizer):
    assert localizer.locate_frames([], NARROW) == []
    assert localizer.locate_frames([([], LEVEL), ([], LEVEL)], 42) == [[], []]
    with pytest.raises(TypeError, match="CameraModel"):
        localizer.locate_frames([([], LEVEL), (_detections([(1.0, 1.0)]), LEVEL)], 42)


def test_ground_offsets_take_one_attitude_per_pixel():
    rng = np.random.default_rng(21)
    pixels = rng.uniform([0, 0], [WIDE_BARREL.width_px, WIDE_BARREL.height_px], (12, 2))
    roll, pitch, yaw = rng.uniform(-0.4, 0.4, (3, 12))

    together = ground_offsets(pixels, roll, pitch, yaw, WIDE_BARREL)
    alone = [ground_offsets(pixels[i], roll[i], pitch[i], yaw[i], WIDE_BARREL)
             for i in range(12)]

    assert together.offset.shape == (12, 2)
    assert together.jac_pixel.shape == (12, 2, 2)
    assert together.jac_attitude.shape == (12, 2, 3)
    for field in range(4):
        assert np.array_equal(together[field], np.concatenate([a[field] for a in alone]))
    with pytest.raises(ValueError, match="broadcast"):
        ground_offsets(pixels, roll[None], pitch, yaw, WIDE_BARREL)


SKEWED = CameraModel(2304, 1296, ((1000.0, 4.0, 1150.0), (0.0, 990.0, 650.0), (0.0, 0.0, 1.0)),
                     name="skewed", mount_rad=(0.02, -0.1, 0.05))


@pytest.mark.parametrize("cam", [WIDE, WIDE_BARREL, WIDE.with_mount((0.03, -0.08, 0.05)),
                                 SKEWED], ids=["wide", "barrel", "mounted", "skewed"])
def test_the_jacobians_are_the_derivatives_of_the_ground_offsets(cam):
    # The Jacobians are analytic; central differences of the offsets check them (good to
    # about 1e-9 here, from rounding and, with the lens, the undistortion's convergence).
    rng = np.random.default_rng(23)
    pixels = rng.uniform([0, 0], [cam.width_px, cam.height_px], (40, 2))
    attitude = rng.uniform(-0.4, 0.4, (3, 40))
    here = ground_offsets(pixels, *attitude, cam)
    px_step, rad_step = 0.01, 1e-6

    def offset(pixel_step=(0.0, 0.0), angle_step=(0.0, 0.0, 0.0)):
        return ground_offsets(pixels + pixel_step, *(attitude + np.array(angle_step)[:, None]),
                              cam).offset

    pixel = np.stack([offset((px_step, 0.0)) - offset((-px_step, 0.0)),
                      offset((0.0, px_step)) - offset((0.0, -px_step))], axis=-1) / (2 * px_step)
    angles = np.stack([offset(angle_step=step) - offset(angle_step=-np.array(step))
                       for step in np.eye(3) * rad_step], axis=-1) / (2 * rad_step)

    assert here.ok.sum() > 30
    ok = here.ok
    assert np.abs(here.jac_pixel[ok] - pixel[ok]).max() < 1e-6 * np.abs(pixel[ok]).max()
    assert np.abs(here.jac_attitude[ok] - angles[ok]).max() < 1e-6 * np.abs(angles[ok]).max()


def test_a_pose_table_places_each_row_with_its_own_pose():
    rng = np.random.default_rng(22)
    poses = [VehicleAttitude(*rng.uniform(-9, 9, 2), rng.uniform(5, 30),
                             *rng.uniform(-0.3, 0.3, 2), rng.uniform(-3, 3), 0.5, 0.01)
             for _ in range(6)]
    corners = np.array([_pixels_of(_marker_corners_enu(
        (p.x_m + 1.0, p.y_m - 0.5), 0.3), p, NARROW) for p in poses])
    poses[2] = dataclasses.replace(poses[2], altitude_m=-1.0)   # not for pinhole
    poses[4] = dataclasses.replace(poses[4], yaw_rad=math.inf)  # for neither
    table = pose_table(poses)

    pinhole = pinhole_points(corners[:, 0], table, NARROW, 0.7)
    aruco = aruco_points(corners, table, NARROW, MARKER_M, 0.7)

    assert table.shape == (6, len(POSE_FIELDS))
    assert rows_are_usable(table).tolist() == [pose_is_usable(p) for p in poses]
    assert rows_are_usable(table, needs_altitude=False).tolist() == [
        pose_is_usable(p, needs_altitude=False) for p in poses]
    assert pinhole.ok.tolist() == [True, True, False, True, False, True]
    assert aruco.ok.tolist() == [True, True, True, True, False, True]
    for i, pose in enumerate(poses):
        one = pinhole_points(corners[i, :1], pose, NARROW, 0.7)
        assert np.array_equal(pinhole.xy_m[i], one.xy_m[0], equal_nan=True)
        assert np.array_equal(pinhole.covariance_m2[i], one.covariance_m2[0], equal_nan=True)
        assert np.array_equal(pinhole.altitude_error_m[i], one.altitude_error_m[0],
                              equal_nan=True)
        marker = aruco_points(corners[i:i + 1], pose, NARROW, MARKER_M, 0.7)
        assert np.array_equal(aruco.xy_m[i], marker.xy_m[0], equal_nan=True)
        assert np.array_equal(aruco.covariance_m2[i], marker.covariance_m2[0], equal_nan=True)
    # One row is every row's pose.
    assert np.array_equal(pinhole_points(corners[:, 0], table[:1], NARROW).xy_m,
                          pinhole_points(corners[:, 0], poses[0], NARROW).xy_m)
    with pytest.raises(ValueError, match="pose table"):
        pinhole_points(corners[:, 0], table[:2], NARROW)


# --- covariance ---------------------------------------------------------------------------------


def test_pinhole_covariance_predicts_the_scatter_from_pixel_noise():
    rng = np.random.default_rng(11)
    pose = VehicleAttitude(0.0, 0.0, 15.0, 10 * DEG, -5 * DEG, 1.0)
    pixel = np.array([[0.85 * WIDE_BARREL.width_px, 0.2 * WIDE_BARREL.height_px]])
    noisy = pixel + rng.normal(0.0, 2.0, (20000, 2))

    predicted = pinhole_points(pixel, pose, WIDE_BARREL, pixel_sigma_px=2.0).covariance_m2[0]
    scatter = np.cov(pinhole_points(noisy, pose, WIDE_BARREL).xy_m.T)

    assert _relative_difference(scatter, predicted) < 0.05


def test_pinhole_covariance_predicts_the_scatter_from_altitude_and_attitude_noise():
    rng = np.random.default_rng(12)
    truth = VehicleAttitude(0.0, 0.0, 9.144, 3 * DEG, 4 * DEG, 0.5)
    pixel = np.array([[0.1 * WIDE.width_px, 0.75 * WIDE.height_px]])
    sigma_h, sigma_a = 0.5, 0.5 * DEG
    points = []
    for dh, dr, dp, dy in rng.normal(0.0, 1.0, (4000, 4)):
        measured = dataclasses.replace(truth, altitude_m=truth.altitude_m + sigma_h * dh,
                                       roll_rad=truth.roll_rad + sigma_a * dr,
                                       pitch_rad=truth.pitch_rad + sigma_a * dp,
                                       yaw_rad=truth.yaw_rad + sigma_a * dy)
        points.append(pinhole_points(pixel, measured, WIDE).xy_m[0])
    noisy = dataclasses.replace(truth, altitude_sigma_m=sigma_h, attitude_sigma_rad=sigma_a)

    predicted = pinhole_points(pixel, noisy, WIDE, pixel_sigma_px=0.0).covariance_m2[0]

    assert _relative_difference(np.cov(np.array(points).T), predicted) < 0.1


def test_pinhole_names_the_part_of_its_error_an_altimeter_bias_shares():
    # Moving the altimeter by one sigma moves the point by altitude_error_m, exactly (the point
    # is linear in the height), and its outer product is inside the covariance.
    pose = VehicleAttitude(3.0, -2.0, 12.0, 2 * DEG, -3 * DEG, 0.7, altitude_sigma_m=2.5,
                           attitude_sigma_rad=2 * DEG)
    pixels = np.array([[200.0, 150.0], [1152.0, 648.0], [2000.0, 1100.0]])
    [here, *_] = [PINHOLE.locate(_detections(pixels), pose, WIDE)]
    raised = PINHOLE.locate(_detections(pixels),
                            dataclasses.replace(pose, altitude_m=pose.altitude_m + 2.5), WIDE)
    for a, b in zip(here, raised, strict=True):
        assert a.altitude_error_m == pytest.approx((b.x_m - a.x_m, b.y_m - a.y_m), abs=1e-9)
        independent = _covariance(a) - np.outer(a.altitude_error_m, a.altitude_error_m)
        assert np.linalg.eigvalsh(independent).min() > 0.0
    # The image's corner is farther off the nadir than its centre: it moves more.
    assert math.hypot(*here[0].altitude_error_m) > 5 * math.hypot(*here[1].altitude_error_m)
    # The marker-scaled localizer does not read the altimeter, so shares nothing with it.
    marker = _marker_detection((5.0, -1.0), 0.3, pose, NARROW)
    [placed] = ARUCO.locate([marker], pose, NARROW)
    assert placed.altitude_error_m == (0.0, 0.0)


def test_pinhole_covariance_grows_with_the_distance_from_the_nadir():
    pose = VehicleAttitude(0.0, 0.0, 9.144, 0.0, 0.0, 0.0, 0.3, 1 * DEG)
    cx, cy = WIDE.principal_point

    near, far = PINHOLE.locate(_detections([(cx + 10, cy), (WIDE.width_px - 5, cy)]), pose, WIDE)

    assert np.trace(_covariance(far)) > 4 * np.trace(_covariance(near))


def test_aruco_covariance_predicts_the_scatter_from_corner_noise():
    rng = np.random.default_rng(13)
    pose = VehicleAttitude(0.0, 0.0, 9.144, 4 * DEG, -3 * DEG, 0.4)
    corners = _pixels_of(_marker_corners_enu((4.0, -2.0), 0.6), pose, NARROW)[None]
    noisy = corners + rng.normal(0.0, 1.0, (20000, 4, 2))

    predicted = aruco_points(corners, pose, NARROW, MARKER_M, 1.0).covariance_m2[0]
    scatter = np.cov(aruco_points(noisy, pose, NARROW, MARKER_M).xy_m.T)

    assert _relative_difference(scatter, predicted) < 0.05


def test_aruco_covariance_predicts_the_scatter_from_attitude_noise():
    rng = np.random.default_rng(14)
    truth = VehicleAttitude(0.0, 0.0, 9.144, -2 * DEG, 5 * DEG, 2.0)
    corners = _pixels_of(_marker_corners_enu((-3.0, 1.0), 1.2), truth, NARROW)[None]
    sigma_a = 0.5 * DEG
    points = [aruco_points(corners, dataclasses.replace(
        truth, roll_rad=truth.roll_rad + sigma_a * dr, pitch_rad=truth.pitch_rad + sigma_a * dp,
        yaw_rad=truth.yaw_rad + sigma_a * dy), NARROW, MARKER_M).xy_m[0]
        for dr, dp, dy in rng.normal(0.0, 1.0, (4000, 3))]

    predicted = aruco_points(corners, dataclasses.replace(truth, attitude_sigma_rad=sigma_a),
                             NARROW, MARKER_M, 0.0).covariance_m2[0]

    assert _relative_difference(np.cov(np.array(points).T), predicted) < 0.1


def test_aruco_covariance_scales_with_the_square_of_the_pixel_sigma():
    pose = VehicleAttitude(0.0, 0.0, 9.144)
    corners = _pixels_of(_marker_corners_enu((2.0, 2.0), 0.3), pose, NARROW)[None]

    one = aruco_points(corners, pose, NARROW, MARKER_M, 1.0).covariance_m2[0]
    three = aruco_points(corners, pose, NARROW, MARKER_M, 3.0).covariance_m2[0]

    assert three == pytest.approx(9.0 * one)
    assert np.linalg.eigvalsh(one).min() > 0.0


# --- the marker's scale -------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(roll=st.floats(-30 * DEG, 30 * DEG), pitch=st.floats(-30 * DEG, 30 * DEG),
       yaw=st.floats(-math.pi, math.pi), heading=st.floats(-math.pi, math.pi),
       altitude=st.floats(5.0, 20.0), offset=st.tuples(st.floats(-0.3, 0.3),
                                                       st.floats(-0.3, 0.3)),
       cam=st.sampled_from([NARROW, WIDE_BARREL]))
def test_aruco_scale_places_a_noise_free_marker_exactly_whatever_the_altimeter_says(
        roll, pitch, yaw, heading, altitude, offset, cam):
    truth = VehicleAttitude(0.0, 0.0, altitude, roll, pitch, yaw)
    rotation = cam.camera_to_enu(roll, pitch, yaw)
    aim = altitude * (rotation[:2, 2] / -rotation[2, 2] + np.array(offset))
    detection = _marker_detection(aim, heading, truth, cam)
    lying = dataclasses.replace(truth, altitude_m=altitude * 1.7)

    [obs] = ARUCO.locate([detection], lying, cam)

    assert (obs.x_m, obs.y_m) == pytest.approx(tuple(aim), abs=1e-6)
    # _marker_corners_enu's top edge (corners 0 to 1) faces its local +y, a quarter turn
    # counter-clockwise from heading: the direction the marker shows, whatever the attitude
    assert obs.heading_rad is not None
    assert math.remainder(obs.heading_rad - heading - math.pi / 2, 2 * math.pi) == pytest.approx(
        0.0, abs=1e-6)


def test_with_the_altimeter_8_2_ft_high_pinhole_is_metres_off_at_the_edge_but_aruco_is_not():
    rng = np.random.default_rng(21)
    truth = VehicleAttitude(0.0, 0.0, 30 * FT, 3 * DEG, 4 * DEG, 0.7)
    biased = dataclasses.replace(truth, altitude_m=truth.altitude_m + 8.2 * FT)
    rotation = WIDE.camera_to_enu(truth.roll_rad, truth.pitch_rad, truth.yaw_rad)
    forward = rotation[:2, 0] / np.linalg.norm(rotation[:2, 0])
    target = 10.0 * forward  # near the image's right edge, along u
    corners = _pixels_of(_marker_corners_enu(target, 0.4, 0.4), truth, WIDE)
    noisy = corners + rng.normal(0.0, 0.5, (200, 4, 2))  # half a pixel on every corner

    pinhole = pinhole_points(noisy.mean(axis=1), biased, WIDE).xy_m
    aruco = aruco_points(noisy, biased, WIDE, 0.4, 0.5)

    assert _pixels_of([[*target, 0.0]], truth, WIDE)[0, 0] > 0.85 * WIDE.width_px
    assert np.hypot(*(pinhole - target).T).min() > 2.0
    assert np.hypot(*(aruco.xy_m.mean(axis=0) - target)) < 0.03
    spread = np.sqrt(np.trace(np.cov(aruco.xy_m.T)))
    assert spread == pytest.approx(np.sqrt(np.trace(aruco.covariance_m2.mean(axis=0))), rel=0.2)


def test_aruco_points_give_each_markers_heading_on_the_ground_and_pinhole_points_none():
    pose = VehicleAttitude(20.0, 20.0, 9.0, 0.05, -0.04, 1.9)
    shown = [-3.0, -1.0, 0.5, 2.9]  # the directions the markers' tops face
    centres = [(21.0, 19.0), (18.5, 21.5), (20.0, 20.0), (22.0, 21.0)]
    corners = np.array([_pixels_of(_marker_corners_enu(c, h - math.pi / 2), pose, WIDE_BARREL)
                        for c, h in zip(centres, shown, strict=True)])
    corners = np.concatenate([corners, corners[:1]])
    corners[-1, 2] = np.nan  # a marker that cannot be placed

    points = aruco_points(corners, pose, WIDE_BARREL, MARKER_M)

    assert points.heading_rad is not None
    assert points.ok.tolist() == [True] * 4 + [False]
    assert points.heading_rad[:4] == pytest.approx(shown, abs=1e-9)
    assert math.isnan(points.heading_rad[4])
    assert pinhole_points(corners.mean(axis=1), pose, WIDE_BARREL).heading_rad is None


def test_aruco_scale_drops_detections_without_four_corners_and_keeps_the_order_of_the_rest():
    pose = VehicleAttitude(0.0, 0.0, 9.144)
    good_a = _marker_detection((1.0, 1.0), 0.0, pose, NARROW, marker_id=1)
    good_b = _marker_detection((-2.0, 0.5), 1.0, pose, NARROW, marker_id=2)
    blob = Detection(100.0, 100.0, 0.8, 3.0, "secondary")
    three = dataclasses.replace(good_a, marker_id=3, corners_px=good_a.corners_px[:3])
    junk = dataclasses.replace(good_a, marker_id=4, corners_px=(("a", 1),) * 4)  # type: ignore[arg-type]
    nan = dataclasses.replace(good_a, marker_id=5,
                              corners_px=((math.nan, 1.0), *good_a.corners_px[1:]))

    found = ARUCO.locate([blob, good_b, three, junk, nan, good_a], pose, NARROW)

    assert [o.marker_id for o in found] == [2, 1]
    assert [o.source for o in found] == ["aruco_scale"] * 2


# --- bad inputs ---------------------------------------------------------------------------------


LEVEL = VehicleAttitude(0.0, 0.0, 9.144, 0.0, 0.0, 0.0, 0.3, 0.01)


@pytest.mark.parametrize("localizer", [PINHOLE, ARUCO], ids=["pinhole", "aruco_scale"])
def test_no_detections_give_no_observations(localizer):
    assert localizer.locate([], LEVEL, NARROW) == []


@pytest.mark.parametrize("localizer", [PINHOLE, ARUCO], ids=["pinhole", "aruco_scale"])
@pytest.mark.parametrize("field", ["x_m", "y_m", "roll_rad", "pitch_rad", "yaw_rad",
                                   "attitude_sigma_rad"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_pose_that_is_not_finite_places_nothing(localizer, field, value):
    detection = _marker_detection((1.0, 1.0), 0.0, LEVEL, NARROW)

    assert localizer.locate([detection], dataclasses.replace(LEVEL, **{field: value}),
                            NARROW) == []


@pytest.mark.parametrize(("field", "value"), [
    ("altitude_m", 0.0), ("altitude_m", -3.0), ("altitude_m", math.nan),
    ("altitude_m", math.inf), ("altitude_sigma_m", math.nan), ("altitude_sigma_m", -1.0),
    ("attitude_sigma_rad", -0.1),
])
def test_pinhole_places_nothing_without_a_height_above_the_ground(field, value):
    detections = _detections([NARROW.principal_point])

    assert PINHOLE.locate(detections, dataclasses.replace(LEVEL, **{field: value}),
                          NARROW) == []


def test_aruco_scale_does_not_need_the_altimeter_at_all():
    detection = _marker_detection((1.0, -1.0), 0.2, LEVEL, NARROW)
    no_altimeter = dataclasses.replace(LEVEL, altitude_m=math.nan, altitude_sigma_m=math.nan)

    [obs] = ARUCO.locate([detection], no_altimeter, NARROW)

    assert (obs.x_m, obs.y_m) == pytest.approx((1.0, -1.0), abs=1e-6)


def test_pinhole_drops_detections_whose_pixels_are_not_finite_and_keeps_the_others():
    pixels = [(math.nan, 10.0), (600.0, 300.0), (math.inf, 5.0), (700.0, 400.0)]
    detections = [dataclasses.replace(d, marker_id=i) for i, d in enumerate(_detections(pixels))]
    detections.append(Detection(None, 3.0, 1.0, 0.0, "x"))  # type: ignore[arg-type]

    found = PINHOLE.locate(detections, LEVEL, WIDE_BARREL)

    assert [o.marker_id for o in found] == [1, 3]


def test_rays_that_miss_the_ground_or_meet_it_beyond_ten_heights_are_dropped():
    cx, cy = WIDE.principal_point
    # Nose east, rolled 80 deg: the view swings north towards the horizon. Rows above the
    # centre (towards the left wing) look further up, past the horizon.
    pose = VehicleAttitude(0.0, 0.0, 10.0, roll_rad=80 * DEG)
    detections = _detections([(cx, cy), (cx, 0.3 * WIDE.height_px), (cx, 0.0)])

    found = PINHOLE.locate(detections, pose, WIDE)
    beyond = PINHOLE.locate(_detections([(cx, cy)]), dataclasses.replace(
        pose, roll_rad=85 * DEG), WIDE)   # tan 85 deg = 11.4 heights
    within = PINHOLE.locate(_detections([(cx, cy)]), dataclasses.replace(
        pose, roll_rad=84 * DEG), WIDE)   # tan 84 deg = 9.5 heights

    assert [round(o.y_m, 6) for o in found] == [round(10 * math.tan(80 * DEG), 6)]
    assert beyond == []
    assert len(within) == 1


def test_the_seed_oracle_gives_nan_for_a_pose_that_is_not_finite():
    pose = dataclasses.replace(LEVEL, yaw_rad=math.inf)

    assert np.isnan(seed_ground_point([[100.0, 100.0]], pose, NARROW)).all()


def test_a_camera_of_the_wrong_kind_is_a_type_error():
    with pytest.raises(TypeError, match="CameraModel"):
        PINHOLE.locate(_detections([(1.0, 1.0)]), LEVEL, 42)


ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=150, deadline=None)
@given(pose=st.builds(VehicleAttitude, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT,
                      ANY_FLOAT, ANY_FLOAT, ANY_FLOAT),
       pixels=st.lists(st.tuples(ANY_FLOAT, ANY_FLOAT), min_size=4, max_size=12),
       cam=st.sampled_from([WIDE, WIDE_BARREL]))
def test_any_numbers_at_all_give_finite_observations_or_none_and_never_raise(pose, pixels, cam):
    corners = tuple(pixels[:4])
    detections = [*_detections(pixels), Detection(1.0, 1.0, 1.0, 0.0, "s", corners_px=corners)]

    for localizer in (PINHOLE, ARUCO):
        for obs in localizer.locate(detections, pose, cam):
            cov = _covariance(obs)
            assert math.isfinite(obs.x_m)
            assert math.isfinite(obs.y_m)
            assert np.isfinite(cov).all()
            assert np.linalg.eigvalsh(cov).min() >= -1e-9 * max(1.0, np.trace(cov))
