"""The mock camera's detections mode: the projection, markers and blobs, noise, misses, seeds."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from alligatr.api import VehicleAttitude
from alligatr.perception.camera import PRESETS, CameraModel
from alligatr.perception.localizers import ArucoScaleLocalizer, PinholeLocalizer
from alligatr.sim.detections import BLOB_CONFIDENCE, DetectionsCamera
from alligatr.sim.render import Renderer, camera_rotation
from alligatr.sim.scene import Scene, VehicleLook
from alligatr.sim.world import GroundVehicle

DEG = math.pi / 180.0
WIDE = PRESETS["imx708-wide-binned"]
NARROW = PRESETS["imx708-binned"]
WIDE_BARREL = dataclasses.replace(WIDE, distortion=(-0.05, 0.01, 0.0003, -0.0002, -0.001),
                                  name="wide-barrel")
TILTED = NARROW.with_mount((2 * DEG, -8 * DEG, 5 * DEG))
CAMERAS = [WIDE, WIDE_BARREL, NARROW, TILTED]
MARKER_M = 0.3
# The height at which the wide camera sees a 0.3 m marker 12 px wide, looking straight down.
THRESHOLD_M = 0.5 * (WIDE.fx + WIDE.fy) * MARKER_M / 12.0
# The renderer's ground truth (its own projection, through OpenCV); a tiny ground raster.
TRUTH = Renderer(Scene((4.0, 4.0), margin_m=0.0))

poses = st.tuples(st.floats(0.0, 45.0), st.floats(0.0, 45.0), st.floats(3.0, 40.0),
                  st.floats(-30 * DEG, 30 * DEG), st.floats(-30 * DEG, 30 * DEG),
                  st.floats(-math.pi, math.pi))
cameras = st.sampled_from(CAMERAS)


def _camera(cam: CameraModel = WIDE, seed: int = 0, **options) -> DetectionsCamera:
    options.setdefault("pixel_sigma_px", 0.0)
    options.setdefault("corner_sigma_px", 0.0)
    return DetectionsCamera("primary", cam, random.Random(seed), **options)


def _reference(cam: CameraModel, pose, points_xy) -> np.ndarray:
    """camera.project of ground points through camera.camera_to_enu (N x 2, NaN behind)."""
    rotation = cam.camera_to_enu(*pose[3:])
    world = np.column_stack([np.asarray(points_xy, dtype=float), np.zeros(len(points_xy))])
    return cam.project((world - np.asarray(pose[:3])) @ rotation)


def _ground_at(cam: CameraModel, pose, pixel) -> tuple[float, float] | None:
    """The ground point a pixel sees (through the camera's own undistortion), if any."""
    n = cam.undistort([pixel])[0]
    ray = cam.camera_to_enu(*pose[3:]) @ np.array([n[0], n[1], 1.0])
    if ray[2] >= -1e-3:
        return None
    t = pose[2] / -ray[2]
    return (pose[0] + t * ray[0], pose[1] + t * ray[1])


def _attitude(pose) -> VehicleAttitude:
    return VehicleAttitude(pose[0], pose[1], pose[2], pose[3], pose[4], pose[5])


def _shoelace(corners) -> float:
    return 0.5 * sum(u0 * v1 - u1 * v0 for (u0, v0), (u1, v1)
                     in zip(corners, corners[1:] + corners[:1], strict=True))


def _diagonals_cross(corners) -> tuple[float, float]:
    (u0, v0), (u1, v1), (u2, v2), (u3, v3) = corners
    a = np.array([[u2 - u0, -(u3 - u1)], [v2 - v0, -(v3 - v1)]])
    t, _ = np.linalg.solve(a, [u1 - u0, v1 - v0])
    return (u0 + t * (u2 - u0), v0 + t * (v2 - v0))


# --- the projection -----------------------------------------------------------------------------


def _reach(cam: CameraModel) -> float:
    """The largest normalized radius the image shows (its corners'); infinite for a pinhole.

    Beyond it a distortion polynomial folds points back into the image that the lens does not
    show there.
    """
    if not cam.is_distorted:
        return math.inf
    w, h = cam.width_px, cam.height_px
    return float(np.hypot(*cam.undistort([[0, 0], [w, 0], [0, h], [w, h]]).T).max())


@settings(max_examples=120, deadline=None)
@given(pose=poses, cam=cameras, aim=st.tuples(st.floats(-0.2, 1.2), st.floats(-0.2, 1.2)),
       far=st.tuples(st.floats(-60.0, 60.0), st.floats(-60.0, 60.0)))
def test_the_projection_is_the_camera_models(pose, cam, aim, far):
    mock = _camera(cam)
    rotation = cam.camera_to_enu(*pose[3:])
    np.testing.assert_allclose(mock.rotation(*pose[3:]), rotation, atol=1e-14)
    target = _ground_at(cam, pose, (aim[0] * cam.width_px, aim[1] * cam.height_px))
    points = [(pose[0] + far[0], pose[1] + far[1])] + ([target] if target else [])
    reference = _reference(cam, pose, points)
    for (x, y), ref in zip(points, reference, strict=True):
        pixel = mock.project_ground(pose, x, y)
        assert mock.in_view(pose, x, y) == (pixel is not None)
        xc, yc, zc = (np.array([x, y, 0.0]) - pose[:3]) @ rotation
        shown = bool(zc > 0 and np.isfinite(ref).all() and 0 <= ref[0] <= cam.width_px
                     and 0 <= ref[1] <= cam.height_px
                     and math.hypot(xc / zc, yc / zc) <= _reach(cam))
        if pixel is not None:
            assert shown or _at_edge(cam, ref)
            assert pixel == pytest.approx(tuple(ref), abs=1e-6)
        else:
            assert not shown or _at_edge(cam, ref), (pose, x, y, ref)


def _at_edge(cam: CameraModel, ref) -> bool:
    """Within rounding of the image's border, where either answer is right."""
    return bool(min(abs(ref[0]), abs(cam.width_px - ref[0]), abs(ref[1]),
                    abs(cam.height_px - ref[1])) < 1e-6)


def test_a_distorting_lens_does_not_see_points_its_polynomial_folds_back_into_the_image():
    lens = dataclasses.replace(WIDE, distortion=(-0.05, 0.0, 0.0, 0.0, 0.0))
    level = (10.0, 10.0, 10.0, 0.0, 0.0, 0.0)
    # Four heights ahead (normalized x = 4): 4 (1 - 0.05 * 16) = 0.8, inside the image.
    far = (10.0 + 40.0, 10.0)
    [ref] = _reference(lens, level, [far])
    assert 0 <= ref[0] <= lens.width_px
    assert 0 <= ref[1] <= lens.height_px
    mock = _camera(lens)
    assert not mock.in_view(level, *far)
    assert mock.frame(0.0, level, [GroundVehicle("a", 1, *far)]) == []


def test_nothing_behind_the_lens_or_outside_the_image_is_seen():
    upside_down = (10.0, 10.0, 10.0, 180 * DEG, 0.0, 0.0)
    level = (10.0, 10.0, 10.0, 0.0, 0.0, 0.0)
    below, beside = GroundVehicle("a", 1, 10.0, 10.0), GroundVehicle("b", 2, 30.0, 10.0)
    mock = _camera(WIDE, false_positive=0.0)
    assert np.isnan(_reference(WIDE, upside_down, [(10.0, 10.0)])).all()
    assert not mock.in_view(upside_down, 10.0, 10.0)
    assert mock.frame(0.0, upside_down, [below, beside]) == []
    assert mock.in_view(level, 10.0, 10.0)
    assert not mock.in_view(level, 30.0, 10.0)
    assert [d.marker_id for d in mock.frame(0.0, level, [below, beside])] == [1]


# --- markers and blobs --------------------------------------------------------------------------


def test_markers_carry_ids_only_while_they_are_large_enough_to_read():
    vehicle = GroundVehicle("a", 7, 20.0, 20.0, heading_rad=0.4)
    mock = _camera(WIDE)
    for factor, readable in ((0.97, True), (1.03, False)):
        h = THRESHOLD_M * factor
        [det] = mock.frame(1.0, (20.0, 20.0, h, 0.0, 0.0, 0.0), [vehicle])
        assert (det.marker_id == 7) is readable
        assert (det.corners_px is not None) is readable
        assert det.confidence == (1.0 if readable else BLOB_CONFIDENCE)
        if readable:  # the side the threshold speaks of
            side = math.sqrt(det.area_px)
            assert 12.0 <= side <= 12.0 / 0.97 * 1.01
    # A higher threshold for reading ids moves the height down in proportion.
    strict = _camera(WIDE, min_marker_px=24.0)
    for factor, readable in ((0.97, True), (1.03, False)):
        [det] = strict.frame(1.0, (20.0, 20.0, THRESHOLD_M / 2 * factor, 0.0, 0.0, 0.0),
                             [vehicle])
        assert (det.marker_id == 7) is readable


def test_vehicles_without_markers_and_sensors_without_a_detector():
    pose = (20.0, 20.0, 8.0, 0.0, 0.0, 0.0)
    plain = GroundVehicle("a", None, 20.0, 20.0)
    marked = GroundVehicle("b", 2, 21.0, 20.0)
    [a, b] = _camera(WIDE).frame(0.0, pose, [plain, marked])
    assert a.marker_id is None
    assert a.corners_px is None
    assert b.marker_id == 2
    assert all(d.marker_id is None for d in _camera(WIDE, markers=False).frame(
        0.0, pose, [plain, marked]))
    only_markers = _camera(WIDE, blobs=False)
    assert [d.marker_id for d in only_markers.frame(0.0, pose, [plain, marked])] == [2]
    high = (20.0, 20.0, 2 * THRESHOLD_M, 0.0, 0.0, 0.0)
    assert only_markers.frame(0.0, high, [plain, marked]) == []


def test_a_marker_cut_by_the_image_edge_is_seen_as_a_blob():
    pose = (20.0, 20.0, 6.0, 0.0, 0.0, 0.0)
    mock = _camera(WIDE)
    # The image's left edge (u = 0) looks back along the nose: find the ground there.
    edge = _ground_at(WIDE, pose, (2.0, WIDE.height_px / 2))
    assert edge is not None
    [det] = mock.frame(0.0, pose, [GroundVehicle("a", 3, *edge)])
    assert det.marker_id is None
    assert det.u_px == pytest.approx(2.0, abs=1e-6)


def test_blob_area_and_centroid_are_the_bodys_image():
    pose = (20.0, 20.0, 10.0, 0.0, 0.0, 0.3)
    vehicle = GroundVehicle("a", None, 20.0, 20.0, length_m=0.8, width_m=0.5)
    [det] = _camera(WIDE).frame(3.5, pose, [vehicle])
    assert det.area_px == pytest.approx(WIDE.fx * WIDE.fy * 0.8 * 0.5 / 100.0, rel=1e-12)
    assert (det.u_px, det.v_px) == pytest.approx(WIDE.principal_point, abs=1e-9)
    assert (det.time_s, det.sensor, det.confidence) == (3.5, "primary", BLOB_CONFIDENCE)


@settings(max_examples=60, deadline=None)
@given(pose=poses, cam=cameras, heading=st.floats(-math.pi, math.pi),
       aim=st.tuples(st.floats(0.15, 0.85), st.floats(0.15, 0.85)))
def test_noise_free_detections_localize_onto_the_vehicle(pose, cam, heading, aim):
    target = _ground_at(cam, pose, (aim[0] * cam.width_px, aim[1] * cam.height_px))
    if target is None:
        return
    vehicle = GroundVehicle("a", 4, target[0], target[1], heading_rad=heading)
    attitude = _attitude(pose)
    [marker] = _camera(cam, min_marker_px=1.0).frame(0.0, pose, [vehicle])
    assert marker.marker_id == 4
    assert marker.corners_px is not None
    assert _shoelace(list(marker.corners_px)) > 0  # clockwise in the image (v points down)
    [placed] = ArucoScaleLocalizer({"marker_size": MARKER_M}).locate([marker], attitude, cam)
    assert math.hypot(placed.x_m - target[0], placed.y_m - target[1]) < 0.01
    # the vehicle's heading on the ground, whatever the drone's attitude and the image's
    assert placed.heading_rad is not None
    assert math.remainder(placed.heading_rad - heading, 2 * math.pi) == pytest.approx(
        0.0, abs=1e-6)
    [blob] = _camera(cam, markers=False).frame(0.0, pose, [vehicle])
    [placed] = PinholeLocalizer({}).locate([blob], attitude, cam)
    assert math.hypot(placed.x_m - target[0], placed.y_m - target[1]) < 0.01
    assert placed.heading_rad is None  # a blob shows no orientation


@settings(max_examples=40, deadline=None)
@given(pose=poses, heading=st.floats(-math.pi, math.pi),
       aim=st.tuples(st.floats(0.2, 0.8), st.floats(0.2, 0.8)))
@example(pose=(0.0, 0.0, 3.0, -0.5, 0.5, 0.0), heading=0.0, aim=(0.203125, 0.25))
def test_marker_corners_are_the_renderers_ground_truth(pose, heading, aim):
    # The renderer draws the marker's top edge (corners 0 to 1) towards the vehicle's front;
    # the mock must report the corners the aruco detector would find in its image.
    target = _ground_at(WIDE_BARREL, pose, (aim[0] * WIDE.width_px, aim[1] * WIDE.height_px))
    if target is None:
        return
    [truth] = TRUTH.truth(WIDE_BARREL.camera_matrix, WIDE_BARREL.dist_coeffs,
                          (WIDE.width_px, WIDE.height_px), pose[:3], camera_rotation(*pose[3:]),
                          vehicles=[VehicleLook(target[0], target[1], heading, marker_id=5)])
    [det] = _camera(WIDE_BARREL, min_marker_px=1.0).frame(
        0.0, pose, [GroundVehicle("a", 5, target[0], target[1], heading_rad=heading)])
    assert det.corners_px is not None
    np.testing.assert_allclose(det.corners_px, truth.marker_corners_px, atol=1e-6)
    # The centroid is where the diagonals cross, as the aruco detector has it: the centre's
    # image but for the lens's bending of the diagonals, which grows with the marker's size
    # in the image (0.2 px for a 137 px marker 3 m below, tilted 29 degrees, near the edge).
    corners = truth.marker_corners_px
    assert (det.u_px, det.v_px) == pytest.approx(_diagonals_cross(corners), abs=1e-6)
    side_px = max(math.dist(corners[i], corners[i - 1]) for i in range(4))
    assert (det.u_px, det.v_px) == pytest.approx(truth.marker_px, abs=max(0.2, 0.002 * side_px))


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5])
@pytest.mark.parametrize("heading", [0.0, 0.7, 2.0, -1.2])
def test_the_marker_heading_is_the_top_edge_in_the_image(yaw, heading):
    # Level, the image's u runs along the nose (yaw) and v along the right wing; the marker's
    # top edge runs from the vehicle's front-left to its front-right, i.e. along its right,
    # (sin(heading - yaw), cos(heading - yaw)) in (u, v), stretched by fx and fy.
    pose = (20.0, 20.0, 10.0, 0.0, 0.0, yaw)
    [det] = _camera(WIDE).frame(0.0, pose, [GroundVehicle("a", 1, 21.0, 19.5, heading)])
    expected = math.atan2(WIDE.fy * math.cos(heading - yaw), WIDE.fx * math.sin(heading - yaw))
    assert det.heading_rad is not None
    assert math.remainder(det.heading_rad - expected, 2 * math.pi) == pytest.approx(0.0,
                                                                                    abs=1e-9)
    side = 0.5 * (WIDE.fx + WIDE.fy) * MARKER_M / 10.0
    assert det.area_px == pytest.approx(WIDE.fx * WIDE.fy * MARKER_M**2 / 100.0, rel=1e-6)
    assert side > 12.0


@pytest.mark.parametrize("cam", CAMERAS, ids=["wide", "wide-barrel", "narrow", "tilted"])
@pytest.mark.parametrize("heading", [-2.8, -0.9, 0.0, 1.3, 3.1])
def test_a_vehicle_seen_at_an_angle_shows_its_heading_within_the_corner_noise(cam, heading):
    # Banked, pitched and turned, the vehicle towards a corner of the image: its marker is a
    # trapezium there, and its top edge in the image is turned by the yaw, the attitude and the
    # lens; on the ground it points where the vehicle does.
    pose = (10.0, 12.0, 12.0, 12 * DEG, -9 * DEG, 0.8)
    target = _ground_at(cam, pose, (0.75 * cam.width_px, 0.3 * cam.height_px))
    assert target is not None
    vehicle = GroundVehicle("a", 2, target[0], target[1], heading_rad=heading)
    mock = _camera(cam, seed=7, corner_sigma_px=0.5)
    localizer = ArucoScaleLocalizer({"marker_size": MARKER_M, "pixel_sigma": 0.5})
    frames = [(mock.frame(i / 30, pose, [vehicle]), _attitude(pose)) for i in range(200)]

    placed = [o for obs in localizer.locate_frames(frames, cam) for o in obs]

    assert len(placed) == 200
    errors = [math.remainder(o.heading_rad - heading, 2 * math.pi) for o in placed
              if o.heading_rad is not None]
    assert len(errors) == 200
    assert abs(sum(errors) / len(errors)) < 0.2 * DEG  # unbiased
    assert max(map(abs, errors)) < 4 * DEG  # a marker 22 to 44 px wide, corners 0.5 px off


# --- noise, misses, false positives -------------------------------------------------------------


def _in_view_pair() -> tuple[tuple[float, ...], list[GroundVehicle]]:
    pose = (20.0, 20.0, 10.0, 0.0, 0.0, 0.0)
    return pose, [GroundVehicle("a", 1, 19.0, 20.0, 0.3), GroundVehicle("b", None, 22.0, 21.0)]


def test_misses_and_false_positives_happen_at_their_rates():
    pose, vehicles = _in_view_pair()
    mock = _camera(WIDE, seed=11, detection_failure=0.3, false_positive=0.2)
    hits = 0
    fps = []
    for i in range(3000):
        frame = mock.frame(i / 30, pose, vehicles)
        real = [d for d in frame if _near(d, mock, pose, vehicles)]
        false = [d for d in frame if not _near(d, mock, pose, vehicles)]
        assert len(false) <= 1
        assert frame[len(real):] == false
        assert all(d.marker_id is None and d.confidence == BLOB_CONFIDENCE for d in false)
        hits += len(real)
        fps += false
    # 6000 chances of a miss (sigma 0.006), 3000 of a false positive (sigma 0.007).
    assert 1 - hits / 6000 == pytest.approx(0.3, abs=0.025)
    assert len(fps) / 3000 == pytest.approx(0.2, abs=0.03)
    # Uniform over the image, with a vehicle's area at that height (level: depth = height).
    assert all(0 <= d.u_px <= WIDE.width_px and 0 <= d.v_px <= WIDE.height_px for d in fps)
    assert np.mean([d.u_px for d in fps]) == pytest.approx(WIDE.width_px / 2, rel=0.06)
    assert np.mean([d.v_px for d in fps]) == pytest.approx(WIDE.height_px / 2, rel=0.06)
    assert np.std([d.u_px for d in fps]) == pytest.approx(WIDE.width_px / math.sqrt(12),
                                                          rel=0.08)
    assert all(d.area_px == pytest.approx(WIDE.fx * WIDE.fy * 0.6 * 0.45 / 100.0)
               for d in fps)


def _near(det, mock: DetectionsCamera, pose, vehicles) -> bool:
    """The detection is within 8 px of a vehicle's image (a real detection, not a false one)."""
    for v in vehicles:
        pixel = mock.project_ground(pose, v.x_m, v.y_m)
        if pixel and math.hypot(det.u_px - pixel[0], det.v_px - pixel[1]) < 8.0:
            return True
    return False


def test_no_misses_and_no_false_positives_by_default():
    pose, vehicles = _in_view_pair()
    mock = DetectionsCamera("primary", WIDE, random.Random(1))
    assert all(len(mock.frame(i / 30, pose, vehicles)) == 2 for i in range(500))


def test_pixel_and_corner_noise_have_their_sigmas():
    pose, vehicles = _in_view_pair()
    mock = _camera(WIDE, seed=3, pixel_sigma_px=1.3, corner_sigma_px=0.7)
    exact = _camera(WIDE).frame(0.0, pose, vehicles)
    corner_errors, blob_errors = [], []
    for i in range(2000):
        marker, blob = mock.frame(i / 30, pose, vehicles)
        for (u, v), (u0, v0) in zip(marker.corners_px, exact[0].corners_px, strict=True):
            corner_errors += [u - u0, v - v0]
        blob_errors += [blob.u_px - exact[1].u_px, blob.v_px - exact[1].v_px]
        assert marker.area_px == pytest.approx(0.5 * abs(
            (marker.corners_px[0][0] - marker.corners_px[2][0])
            * (marker.corners_px[1][1] - marker.corners_px[3][1])
            - (marker.corners_px[1][0] - marker.corners_px[3][0])
            * (marker.corners_px[0][1] - marker.corners_px[2][1])))
    assert np.std(corner_errors) == pytest.approx(0.7, rel=0.05)
    assert np.std(blob_errors) == pytest.approx(1.3, rel=0.05)
    assert abs(np.mean(corner_errors)) < 0.02
    assert abs(np.mean(blob_errors)) < 0.06
    # Coordinates are independent: u and v errors uncorrelated.
    pairs = np.array(corner_errors).reshape(-1, 2)
    assert abs(np.corrcoef(pairs.T)[0, 1]) < 0.03


def test_the_same_seed_gives_identical_detections():
    pose, vehicles = _in_view_pair()

    def run(seed: int) -> list[object]:
        mock = DetectionsCamera("primary", WIDE_BARREL, random.Random(seed),
                                detection_failure=0.2, false_positive=0.3)
        return [mock.frame(i / 30, pose, vehicles) for i in range(300)]

    assert run(5) == run(5)
    assert run(5) != run(6)


# --- arguments ------------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "value"), [
    ("detection_failure", -0.1), ("detection_failure", 1.5), ("false_positive", math.nan),
    ("false_positive", 2.0), ("pixel_sigma_px", -1.0), ("corner_sigma_px", -0.1),
    ("corner_sigma_px", math.inf), ("min_marker_px", 0.0), ("min_marker_px", -3.0),
    ("marker_side_m", 0.0),
])
def test_bad_arguments_raise_a_value_error_naming_them(name, value):
    with pytest.raises(ValueError, match=name):
        DetectionsCamera("primary", WIDE, random.Random(0), **{name: value})


def test_a_tilted_sensor_is_refused():
    tilted = dataclasses.replace(WIDE, distortion=(0.0,) * 12 + (0.01, 0.0))
    with pytest.raises(ValueError, match="tau_x"):
        DetectionsCamera("primary", tilted, random.Random(0))
