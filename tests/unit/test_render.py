"""The synthetic aerial renderer: real pixels, checked against its own ground truth and OpenCV."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from alligatr.sim.render import Renderer, camera_rotation, ground_truth, render
from alligatr.sim.scene import Clutter, Scene, VehicleLook, alligatr_scene, scatter_clutter

FT = 0.3048
ALTITUDE = 30 * FT
SIZE = (1280, 720)
NO_LENS = np.zeros(5)
CENTRE = (10.0, 10.0)  # where the test camera hovers, metres ENU
RED = (40, 40, 190)
# Geometry tests use a large roof: its colour mask is then thousands of pixels, not a ring a
# pixel or two wide around the marker, and its centroid is not at the mercy of edge pixels.
BIG = {"length_m": 1.2, "width_m": 0.9}


def intrinsics(hfov_deg: float, vfov_deg: float, size: tuple[int, int] = SIZE) -> np.ndarray:
    """A pinhole K from the field of view: fx = (W / 2) / tan(hfov / 2), centred.

    Pixels count from the top-left pixel's corner (alligatr.api.Detection), so the image's
    centre is (W / 2, H / 2).
    """
    w, h = size
    return np.array([[w / 2 / math.tan(math.radians(hfov_deg / 2)), 0, w / 2],
                     [0, h / 2 / math.tan(math.radians(vfov_deg / 2)), h / 2],
                     [0, 0, 1]])


def from_opencv(px):
    """OpenCV's pixel coordinates (from the top-left pixel's centre) in the API's."""
    return np.asarray(px, dtype=np.float64) + 0.5


WIDE = intrinsics(102, 67)  # IMX708 wide: fx = 640 / tan(51 deg)
NARROW = intrinsics(66, 41)  # IMX708 standard


@pytest.fixture(scope="module")
def renderer() -> Renderer:
    """A small field with no clutter, so colour masks see only the vehicles."""
    return Renderer(Scene((20.0, 20.0), texture_seed=7, margin_m=15.0))


def clean(renderer, vehicles, K=WIDE, dist=NO_LENS, position=(*CENTRE, ALTITUDE),
          R=None, size=SIZE):
    """A frame without noise or blur."""
    R = camera_rotation(0, 0, 0) if R is None else R
    return renderer.render(K, dist, size, position, R, np.random.default_rng(0),
                           vehicles=vehicles, noise_sigma=0.0, blur_px=0.0)


def colour_mask(image, bgr=RED, tolerance=40):
    return (np.abs(image.astype(int) - bgr).max(axis=2) < tolerance).astype(np.uint8)


def mask_centroid(mask):
    m = cv2.moments(mask, binaryImage=True)
    assert m["m00"] > 0, "the colour is nowhere in the image"
    return tuple(from_opencv([m["m10"] / m["m00"], m["m01"] / m["m00"]]))


def aruco_detector(min_side_px: float) -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    # OpenCV's minimum is a fraction of the image's larger side; set it from the marker's size.
    params.minMarkerPerimeterRate = 4 * min_side_px / max(SIZE)
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    # Read the bits from an 8 px cell, not 4: a 17 px marker at 45 deg otherwise misreads.
    params.perspectiveRemovePixelPerCell = 8
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    return cv2.aruco.ArucoDetector(dictionary, params)


# --- the frame itself -----------------------------------------------------------------------


@pytest.mark.parametrize("size", [(1280, 720), (2304, 1296)])
def test_frame_is_bgr_uint8_of_the_camera_size(renderer, size):
    out = renderer.render(intrinsics(102, 67, size), NO_LENS, size, (*CENTRE, ALTITUDE),
                          camera_rotation(0, 0, 0), np.random.default_rng(1),
                          vehicles=[VehicleLook(*CENTRE)])
    assert out.image.shape == (size[1], size[0], 3)
    assert out.image.dtype == np.uint8
    assert out.image.std() > 5  # a textured field, not a flat fill


def test_same_seed_gives_the_same_frame_and_another_seed_other_noise(renderer):
    def frame(seed):
        return renderer.render(WIDE, NO_LENS, SIZE, (*CENTRE, ALTITUDE),
                               camera_rotation(0.02, -0.01, 0.3), np.random.default_rng(seed),
                               vehicles=[VehicleLook(*CENTRE)]).image

    a, b, c = frame(5), frame(5), frame(6)
    assert np.array_equal(a, b)
    diff = a.astype(int) - c
    assert 1.5 < diff.std() < 4.0  # two independent N(0, 2) noises differ by about 2.8
    assert abs(diff.mean()) < 0.1


def test_exposure_scales_brightness_and_blur_softens_edges(renderer):
    def frame(**post):
        return renderer.render(NARROW, NO_LENS, SIZE, (*CENTRE, ALTITUDE),
                               camera_rotation(0, 0, 0), np.random.default_rng(0),
                               vehicles=[VehicleLook(*CENTRE)], **{"noise_sigma": 0.0,
                                                               "blur_px": 0.0} | post).image

    sharp, dim, soft = frame(), frame(exposure=0.5), frame(blur_px=1.5)
    assert np.abs(dim.astype(float) - sharp * 0.5).max() <= 0.5 + 1e-9
    laplacian = [cv2.Laplacian(cv2.cvtColor(im, cv2.COLOR_BGR2GRAY), cv2.CV_64F).var()
                 for im in (sharp, soft)]
    assert laplacian[1] < 0.5 * laplacian[0]


def test_the_one_call_form_and_ground_truth_agree_with_the_renderer():
    scene = Scene((10.0, 10.0), texture_seed=3, vehicles=[VehicleLook(5.0, 5.0, 0.4, name="a")],
                  margin_m=5.0)
    pose = (5.5, 4.0, ALTITUDE), camera_rotation(0.05, 0.0, 1.0)
    first = render(scene, NARROW, NO_LENS, SIZE, *pose, np.random.default_rng(2))
    again = render(scene, NARROW, NO_LENS, SIZE, *pose, np.random.default_rng(2))
    assert np.array_equal(first.image, again.image)
    fresh = Renderer(scene).render(NARROW, NO_LENS, SIZE, *pose, np.random.default_rng(2))
    assert np.array_equal(first.image, fresh.image)  # nothing carried over between renderers
    assert ground_truth(scene, NARROW, NO_LENS, SIZE, *pose) == first.truth
    assert first.truth[0].name == "a"
    assert first.truth[0].marker_in_view


# --- geometry: where things appear -----------------------------------------------------------


@pytest.mark.parametrize(("heading", "yaw", "offset", "altitude"), [
    (0.0, 0.0, (0.0, 0.0), ALTITUDE),
    (0.6, 0.3, (2.5, -1.5), ALTITUDE),
    (2.0, -1.2, (-4.0, 3.0), 60 * FT),
    (1.0, 0.0, (6.0, 2.0), 60.0),  # far up: the sprite is drawn from a small mip level
])
def test_body_colour_appears_where_the_truth_says(renderer, heading, yaw, offset, altitude):
    vehicle = VehicleLook(CENTRE[0] + offset[0], CENTRE[1] + offset[1], heading, **BIG)
    out = clean(renderer, [vehicle], position=(*CENTRE, altitude), R=camera_rotation(0, 0, yaw))
    u, v = mask_centroid(colour_mask(out.image))
    truth = out.truth[0]
    assert truth.body_in_view
    assert math.hypot(u - truth.body_px[0], v - truth.body_px[1]) < 1.0


@pytest.mark.parametrize("K", [WIDE, NARROW], ids=["wide", "narrow"])
def test_pixels_count_from_the_top_left_pixels_corner(renderer, K):
    # Straight below a level camera, the body is centred on the principal point, which is
    # (W / 2, H / 2) in the API's pixels: OpenCV's centroid is half a pixel less.
    out = clean(renderer, [VehicleLook(*CENTRE, 0.0, **BIG)], K=K)
    assert out.truth[0].body_px == pytest.approx((SIZE[0] / 2, SIZE[1] / 2), abs=1e-9)
    assert math.dist(mask_centroid(colour_mask(out.image)), out.truth[0].body_px) < 0.25


@pytest.mark.parametrize(("yaw", "east", "north", "expect"), [
    (0.0, 2.0, 0.0, "right"),  # nose east: east is along u
    (0.0, 0.0, -2.0, "down"),  # nose east: south is along v (the right wing)
    (math.pi / 2, 2.0, 0.0, "down"),  # nose north: east is the right wing, along v
    (math.pi / 2, 0.0, 2.0, "right"),  # nose north: north is along u
])
def test_anchor_orientation(renderer, yaw, east, north, expect):
    vehicle = VehicleLook(CENTRE[0] + east, CENTRE[1] + north, **BIG)
    out = clean(renderer, [vehicle], R=camera_rotation(0, 0, yaw))
    cx, cy = WIDE[0, 2], WIDE[1, 2]
    u, v = mask_centroid(colour_mask(out.image))
    truth = out.truth[0].body_px
    for du, dv in ((u - cx, v - cy), (truth[0] - cx, truth[1] - cy)):
        along, across = (du, dv) if expect == "right" else (dv, du)
        assert along > 100  # 2 m at 9.1 m is about 110 px
        assert abs(across) < 1.0


@pytest.mark.parametrize(("roll", "pitch", "du_sign", "dv_sign"), [
    (10.0, 0.0, 0, +1),  # right wing down: the lens looks left, the nadir moves down the image
    (-10.0, 0.0, 0, -1),
    (0.0, 10.0, -1, 0),  # nose up: the lens looks ahead, the nadir moves back (u < cx)
])
def test_tilt_shifts_the_vehicle_the_right_way(renderer, roll, pitch, du_sign, dv_sign):
    out = clean(renderer, [VehicleLook(*CENTRE, **BIG)],  # straight below the drone
                R=camera_rotation(math.radians(roll), math.radians(pitch), 0.0))
    u, v = mask_centroid(colour_mask(out.image))
    fx, fy, cx, cy = WIDE[0, 0], WIDE[1, 1], WIDE[0, 2], WIDE[1, 2]
    tan10 = math.tan(math.radians(10))
    assert u - cx == pytest.approx(du_sign * fx * tan10, abs=1.0)
    assert v - cy == pytest.approx(dv_sign * fy * tan10, abs=1.0)


def test_barrel_distortion_pulls_off_centre_points_in_and_undistort_puts_them_back(renderer):
    # OpenCV's model: x_d = x (1 + k1 r^2 + ...). With k1 < 0 (barrel) a point appears closer
    # to the principal point than through a pinhole; cv2.undistortPoints moves it back out.
    barrel = np.array([-0.25, 0.05, 0.0005, -0.0005, 0.0])
    vehicle = VehicleLook(CENTRE[0] + 5.0, CENTRE[1] - 2.5, 0.3, marker_id=7)
    pinhole = np.array(clean(renderer, [vehicle], K=NARROW).truth[0].marker_corners_px)
    out = renderer.render(NARROW, barrel, SIZE, (*CENTRE, ALTITUDE), camera_rotation(0, 0, 0),
                          np.random.default_rng(3), vehicles=[vehicle])
    truth = np.array(out.truth[0].marker_corners_px)
    centre = NARROW[:2, 2]
    pulled_in = np.linalg.norm(pinhole - centre, axis=1) - np.linalg.norm(truth - centre, axis=1)
    assert (pulled_in > 30).all()  # pixels, this far out with k1 = -0.25
    corners, ids, _ = aruco_detector(15).detectMarkers(out.image)
    assert ids is not None
    assert ids.ravel().tolist() == [7]
    seen = from_opencv(corners[0].reshape(4, 2))
    assert np.abs(seen - truth).max() < 1.0  # the pixels follow the lens model
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)

    def undistort(px):
        return cv2.undistortPoints(px.reshape(-1, 1, 2).astype(np.float64), NARROW, barrel,
                                   P=NARROW, criteria=criteria).reshape(-1, 2)

    assert np.abs(undistort(truth) - pinhole).max() < 0.01  # the truth is OpenCV's model
    # The lens shrinks the image here by about 0.8, so undistorting magnifies detector error.
    assert np.abs(undistort(seen) - pinhole).max() < 1.5


def test_a_distorting_lens_keeps_the_body_where_the_truth_says(renderer):
    # Near the centre the lens is almost linear over the vehicle, so the colour's centroid is
    # the image of the body's centre (further out, barrel compresses the outer half more).
    lens = np.array([-0.1, 0.01, 0.0, 0.0, 0.0])
    vehicle = VehicleLook(CENTRE[0] + 1.5, CENTRE[1] + 1.0, 0.5, **BIG)
    out = clean(renderer, [vehicle], dist=lens)
    assert math.dist(mask_centroid(colour_mask(out.image)), out.truth[0].body_px) < 1.0


# --- markers -----------------------------------------------------------------------------------


@pytest.mark.parametrize(("K", "found_at_least", "tolerance_px"),
                         [(WIDE, 9, 1.5), (NARROW, 10, 1.0)], ids=["wide", "narrow"])
def test_aruco_reads_the_marker_at_30_ft_with_corners_on_the_truth(renderer, K, found_at_least,
                                                                   tolerance_px):
    # The wide camera sees the 0.3 m marker 17 px across (2.8 px per bit): OpenCV misreads
    # about 1 frame in 100 there, so it is held to 9 frames of 10; the narrow one to all.
    rng = np.random.default_rng(11)
    detector = aruco_detector(min_side_px=0.3 / (ALTITUDE / K[0, 0]) / 2)
    errors = []
    for _ in range(10):
        vehicle = VehicleLook(CENTRE[0] + rng.uniform(-2, 2), CENTRE[1] + rng.uniform(-1, 1),
                              rng.uniform(-math.pi, math.pi), marker_id=int(rng.integers(0, 50)))
        R = camera_rotation(*rng.uniform(-0.05, 0.05, 2), rng.uniform(-math.pi, math.pi))
        out = renderer.render(K, NO_LENS, SIZE, (*CENTRE, ALTITUDE), R, rng, vehicles=[vehicle])
        assert out.truth[0].marker_in_view
        corners, ids, _ = detector.detectMarkers(out.image)
        if ids is not None:
            assert ids.ravel().tolist() == [vehicle.marker_id]  # never a wrong id
            errors.append(np.abs(from_opencv(corners[0].reshape(4, 2))
                                 - out.truth[0].marker_corners_px))
    assert len(errors) >= found_at_least
    errors_px = np.array(errors)
    assert errors_px.max() < tolerance_px
    assert errors_px.mean() < 0.6


def test_marker_corners_follow_opencv_order_with_the_top_towards_the_front(renderer):
    # Heading north, camera nose north: the vehicle's front is along +u (image right).
    out = clean(renderer, [VehicleLook(*CENTRE, math.pi / 2)], K=NARROW,
                R=camera_rotation(0, 0, math.pi / 2))
    tl, tr, br, bl = np.array(out.truth[0].marker_corners_px)
    assert tl[0] > bl[0] + 10
    assert tr[0] > br[0] + 10
    assert tr[1] > tl[1] + 10  # clockwise on screen: TL (upper right), TR below it


# --- clutter and visibility --------------------------------------------------------------------


def test_clutter_has_the_body_colour_but_not_its_size():
    vehicle = VehicleLook(8.0, 10.0, 0.0, color_bgr=RED)
    decoy = Clutter(12.5, 10.0, 2.5 * 0.6, 2.5 * 0.45, 0.0, RED, "rectangle", 0.0, "decoy")
    scene = Scene((20.0, 20.0), texture_seed=7, vehicles=[vehicle], clutter=[decoy],
                  margin_m=15.0)
    out = render(scene, NARROW, NO_LENS, SIZE, (*CENTRE, ALTITUDE), camera_rotation(0, 0, 0),
                 np.random.default_rng(0), noise_sigma=0.0, blur_px=0.0)
    count, _labels, stats, centroids = cv2.connectedComponentsWithStats(
        colour_mask(out.image))
    assert count == 3  # the background, the vehicle's body (around its marker) and the decoy
    blobs = sorted(range(1, count), key=lambda i: stats[i, cv2.CC_STAT_AREA])
    body, big = blobs
    gsd_m = ALTITUDE / NARROW[0, 0]  # metres per pixel at the nadir
    body_area_px = (0.6 * 0.45 - 0.4 * 0.4) / gsd_m**2  # the roof less marker and quiet zone
    decoy_area_px = decoy.length_m * decoy.width_m / gsd_m**2
    assert stats[body, cv2.CC_STAT_AREA] == pytest.approx(body_area_px, rel=0.1)
    assert stats[big, cv2.CC_STAT_AREA] == pytest.approx(decoy_area_px, rel=0.05)
    assert math.dist(from_opencv(centroids[body]), out.truth[0].body_px) < 1.0


def test_scattered_clutter_mimics_the_vehicles():
    scene = alligatr_scene(4)
    kinds = [c.kind for c in scene.clutter]
    assert kinds.count("decoy") == 12
    assert kinds.count("shadow") == 6
    colours = {v.color_bgr for v in scene.vehicles}
    body_area = 0.6 * 0.45
    for decoy in (c for c in scene.clutter if c.kind == "decoy"):
        nearest = min(colours, key=lambda c: np.abs(np.subtract(c, decoy.color_bgr)).max())
        assert np.abs(np.subtract(nearest, decoy.color_bgr)).max() <= 8  # the body's hue
        area = decoy.length_m * decoy.width_m * (math.pi / 4 if decoy.shape == "ellipse" else 1)
        aspect = decoy.length_m / decoy.width_m
        wrong_size = not 0.5 < area / body_area < 2.0
        wrong_shape = decoy.shape == "ellipse" or aspect > 2.5
        assert wrong_size or wrong_shape
    assert scatter_clutter(np.random.default_rng(1), (45.0, 45.0), scene.vehicles) \
        == scatter_clutter(np.random.default_rng(1), (45.0, 45.0), scene.vehicles)


def test_vehicle_outside_the_footprint_is_not_in_view_and_not_drawn(renderer):
    far = VehicleLook(CENTRE[0] + 40.0, CENTRE[1])
    edge = VehicleLook(CENTRE[0] + ALTITUDE * WIDE[0, 2] / WIDE[0, 0], CENTRE[1], 0.0, name="edge")
    out = clean(renderer, [far, edge])
    assert not out.truth[0].marker_in_view
    assert not out.truth[0].body_in_view
    assert not out.truth[1].marker_in_view
    assert not out.truth[1].body_in_view
    assert out.truth[1].body_px[0] == pytest.approx(WIDE[0, 2] * 2, abs=1.0)  # on the edge
    visible = colour_mask(out.image)
    assert visible[:, :1200].sum() == 0  # only the half vehicle at the right edge shows
    assert visible[:, 1240:].sum() > 50


def test_a_point_far_outside_a_barrel_lens_is_not_folded_into_view(renderer):
    # r (1 - 0.2 r^2) peaks at r = 1.29 and comes back through zero: at r = 2.3 a point far
    # outside the field of view lands near the image centre, mirrored.
    lens = np.array([-0.2, 0.0, 0.0, 0.0, 0.0])
    far = VehicleLook(CENTRE[0] + 2.3 * ALTITUDE, CENTRE[1])
    out = clean(renderer, [far], K=NARROW, dist=lens)
    u, v = out.truth[0].body_px
    assert 0 < u < SIZE[0]
    assert 0 < v < SIZE[1]
    assert not out.truth[0].marker_in_view
    assert not out.truth[0].body_in_view
    assert colour_mask(out.image).sum() == 0


def test_looking_above_the_horizon_paints_sky(renderer):
    out = clean(renderer, [VehicleLook(*CENTRE)], R=camera_rotation(0.0, math.radians(75), 0.0))
    sky = np.all(out.image == (235, 215, 195), axis=2)
    assert sky[:, -50:].all()  # nose up: the sky is ahead, along +u
    assert not sky[:, :50].any()
    assert not out.truth[0].body_in_view


# --- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"K": np.eye(2)}, "3 x 3"),
    ({"distortion": [0.1, 0.2]}, "coefficients"),
    ({"position_enu": (0.0, 0.0, -1.0)}, "above the ground"),
    ({"R_world_to_cam": np.diag([1.0, 1.0, 2.0])}, "rotation"),
    ({"size": (1280.5, 720)}, "whole pixels"),
])
def test_malformed_cameras_and_poses_are_refused(renderer, kwargs, message):
    args = {"K": WIDE, "distortion": NO_LENS, "size": SIZE,
            "position_enu": (*CENTRE, ALTITUDE), "R_world_to_cam": np.eye(3)} | kwargs
    with pytest.raises(ValueError, match=message):
        renderer.render(args["K"], args["distortion"], args["size"], args["position_enu"],
                        args["R_world_to_cam"], np.random.default_rng(0))


def test_unknown_markers_are_refused(renderer):
    with pytest.raises(ValueError, match="unknown ArUco dictionary"):
        clean(renderer, [VehicleLook(*CENTRE, marker_dictionary="DICT_9X9_1")])
    with pytest.raises(ValueError, match="not in DICT_4X4_50"):
        clean(renderer, [VehicleLook(*CENTRE, marker_id=50)])
    with pytest.raises(ValueError, match="does not fit"):
        VehicleLook(*CENTRE, width_m=0.3)


def test_camera_rotation_is_a_rotation_with_the_anchor_axes():
    level_east = camera_rotation(0, 0, 0)
    # camera x (u) = east, camera y (v) = south, camera z (lens) = down
    assert np.allclose(level_east, [[1, 0, 0], [0, -1, 0], [0, 0, -1]])
    R = camera_rotation(0.3, -0.2, 2.0)
    assert np.allclose(R @ R.T, np.eye(3))
    assert np.linalg.det(R) == pytest.approx(1.0)
