"""The camera model: intrinsics, presets, distortion, calibration files, rotations, calibrate."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from alligatr.errors import Span
from alligatr.mission.model import Calibration, Sensor
from alligatr.perception.camera import (
    PRESETS,
    CalibrationError,
    CameraModel,
    as_camera,
    body_to_enu,
    body_to_enu_columns,
    calibrate,
    preset,
    read_intrinsics,
)

DEG = math.pi / 180.0
BARREL = (-0.12, 0.03, 0.0005, -0.0004, -0.004)
SMALL = CameraModel(800, 600, ((700.0, 0.0, 400.0), (0.0, 690.0, 300.0), (0.0, 0.0, 1.0)))
DISTORTED = dataclasses.replace(SMALL, distortion=BARREL, name="barrel")
SPAN = Span("t.yaml", 1, 1)
ROOT = Path(__file__).resolve().parents[2]


def _sensor(mount=(0.0, 0.0, 0.0)) -> Sensor:
    return Sensor("primary", (2304, 1296), (102 * DEG, 67 * DEG), 30.0, mount, (), SPAN)


# --- intrinsics -------------------------------------------------------------------------------


def test_from_fov_follows_seed_equations_3_and_4_with_the_principal_point_at_the_centre():
    cam = CameraModel.from_fov(4608, 2592, 66 * DEG, 41 * DEG)

    assert cam.fx == pytest.approx(2304 / math.tan(33 * DEG))
    assert cam.fy == pytest.approx(1296 / math.tan(20.5 * DEG))
    assert cam.principal_point == (2304.0, 1296.0)
    assert cam.distortion == (0.0,) * 5
    assert not cam.is_distorted


def test_fov_of_a_camera_built_from_fov_gives_the_fov_back():
    cam = CameraModel.from_fov(1280, 720, 1.2, 0.7)

    assert cam.fov_rad == pytest.approx((1.2, 0.7))


@pytest.mark.parametrize("fov", [0.0, -0.1, math.pi, 4.0])
def test_from_fov_rejects_a_field_of_view_outside_zero_to_pi(fov):
    with pytest.raises(ValueError, match="field of view"):
        CameraModel.from_fov(640, 480, fov, 0.5)


@pytest.mark.parametrize(("name", "size", "fov_deg"), [
    ("imx708", (4608, 2592), (66, 41)),
    ("imx708-wide", (4608, 2592), (102, 67)),
    ("imx708-binned", (2304, 1296), (66, 41)),
    ("imx708-wide-binned", (2304, 1296), (102, 67)),
])
def test_presets_are_the_camera_module_3_modes(name, size, fov_deg):
    cam = PRESETS[name]

    assert (cam.width_px, cam.height_px) == size
    assert cam.fov_rad == pytest.approx((fov_deg[0] * DEG, fov_deg[1] * DEG))
    assert cam.name == name
    assert preset(name) is cam


def test_a_binned_preset_has_half_the_focal_length_of_the_full_mode():
    assert PRESETS["imx708-wide-binned"].fx == pytest.approx(PRESETS["imx708-wide"].fx / 2)
    assert PRESETS["imx708-binned"].fy == pytest.approx(PRESETS["imx708"].fy / 2)


def test_presets_cannot_be_replaced_by_a_caller():
    with pytest.raises(TypeError):
        PRESETS["imx708"] = SMALL  # type: ignore[index]


def test_an_unknown_preset_names_the_presets():
    with pytest.raises(KeyError, match="imx708-wide"):
        preset("imx709")


def test_from_sensor_takes_resolution_fov_and_mount_from_the_mission():
    cam = CameraModel.from_sensor(_sensor((0.0, 0.1, 0.0)))

    assert (cam.width_px, cam.height_px) == (2304, 1296)
    assert cam.fov_rad == pytest.approx((102 * DEG, 67 * DEG))
    assert cam.mount_rad == (0.0, 0.1, 0.0)
    assert cam.name == "primary"


def test_from_sensor_with_a_calibration_read_at_load_takes_its_lens_and_the_sensors_mount(
        tmp_path):
    path = tmp_path / "barrel.yaml"
    DISTORTED.save_calibration(path)
    calibration = Calibration(str(path), "barrel.yaml", SPAN, read_intrinsics(path))
    sensor = dataclasses.replace(_sensor((0.0, 0.1, 0.0)), calibration=calibration)
    path.unlink()  # read when the mission loaded: not read again

    cam = CameraModel.from_sensor(sensor)

    assert cam == dataclasses.replace(DISTORTED, name="primary", mount_rad=(0.0, 0.1, 0.0))


def test_from_sensor_reads_a_calibration_the_mission_was_loaded_without_reading(tmp_path):
    path = tmp_path / "barrel.yaml"
    DISTORTED.save_calibration(path)
    sensor = dataclasses.replace(_sensor((0.1, 0.0, 0.0)),
                                 calibration=Calibration(str(path), "barrel.yaml", SPAN))

    cam = CameraModel.from_sensor(sensor)

    assert cam == dataclasses.replace(DISTORTED, name="primary", mount_rad=(0.1, 0.0, 0.0))
    path.unlink()
    with pytest.raises(CalibrationError, match=r"barrel\.yaml"):
        CameraModel.from_sensor(sensor)


def test_as_camera_accepts_a_model_a_sensor_or_a_preset_name_and_nothing_else():
    assert as_camera(SMALL) is SMALL
    assert as_camera("imx708") is PRESETS["imx708"]
    assert as_camera(_sensor()).width_px == 2304
    with pytest.raises(TypeError, match="CameraModel"):
        as_camera(3.0)  # type: ignore[arg-type]


def test_a_camera_is_immutable_and_hashable_even_when_built_from_numpy_arrays():
    k = np.array([[700.0, 0.0, 400.0], [0.0, 690.0, 300.0], [0.0, 0.0, 1.0]])
    cam = CameraModel(800, 600, k, np.array(BARREL))  # type: ignore[arg-type]

    assert cam == CameraModel(800, 600, SMALL.matrix, BARREL)
    assert hash(cam) == hash(CameraModel(800, 600, SMALL.matrix, BARREL))
    assert isinstance(cam.matrix, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cam.width_px = 10  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        cam.camera_matrix[0, 0] = 1.0
    k[0, 0] = 1.0
    assert cam.fx == 700.0


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"matrix": ((-1.0, 0.0, 1.0), (0.0, 1.0, 1.0), (0.0, 0.0, 1.0))}, "focal"),
    ({"matrix": ((1.0, 0.0), (0.0, 1.0))}, "3 x 3"),
    ({"matrix": ((1.0, 0.0, 1.0), (0.0, 1.0, 1.0), (0.0, 0.0, 2.0))}, "upper triangular"),
    ({"matrix": ((math.nan, 0.0, 1.0), (0.0, 1.0, 1.0), (0.0, 0.0, 1.0))}, "finite"),
    ({"distortion": (0.1, 0.2, 0.3)}, "coefficients"),
    ({"width_px": 0}, "positive"),
    ({"mount_rad": (0.0, 0.0)}, "mount"),
])
def test_a_camera_that_cannot_exist_is_refused(kwargs, message):
    args = {"width_px": 640, "height_px": 480, "matrix": SMALL.matrix, **kwargs}

    with pytest.raises(ValueError, match=message):
        CameraModel(**args)


# --- points -------------------------------------------------------------------------------------


def test_undistort_of_an_ideal_pinhole_is_the_normalized_offset_from_the_principal_point():
    cam = CameraModel.from_fov(640, 480, 90 * DEG, 60 * DEG)

    n = cam.undistort([[320.0, 240.0], [640.0, 240.0], [320.0, 0.0]])

    assert n == pytest.approx(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, -math.tan(30 * DEG)]]))


def test_undistort_and_project_are_inverse_with_distortion():
    rng = np.random.default_rng(3)
    pixels = rng.uniform([0.0, 0.0], [800.0, 600.0], size=(500, 2))

    n = DISTORTED.undistort(pixels)
    back = DISTORTED.project(np.column_stack([n * 2.5, np.full(len(n), 2.5)]))

    assert np.abs(back - pixels).max() < 1e-6


def test_barrel_distortion_pulls_a_corner_pixel_inwards_so_undistorting_pushes_it_out():
    corner = [[800.0, 600.0]]

    ideal = SMALL.undistort(corner)
    undistorted = DISTORTED.undistort(corner)

    assert np.hypot(*undistorted[0]) > np.hypot(*ideal[0]) * 1.02


def test_undistort_leaves_rows_that_are_not_finite_as_nan_and_keeps_the_others():
    n = DISTORTED.undistort([[math.nan, 10.0], [400.0, 300.0], [math.inf, 0.0]])

    assert np.isnan(n[0]).all()
    assert np.isnan(n[2]).all()
    assert n[1] == pytest.approx([0.0, 0.0], abs=1e-12)


def test_undistort_of_no_pixels_is_an_empty_array():
    assert DISTORTED.undistort(np.zeros((0, 2))).shape == (0, 2)
    assert SMALL.undistort(np.zeros((0, 2))).shape == (0, 2)


def test_normalize_is_the_undistortion_of_an_ideal_pinhole_whichever_axis_holds_u_and_v():
    skewed = CameraModel(800, 600, ((700.0, 3.5, 400.0), (0.0, 690.0, 300.0), (0.0, 0.0, 1.0)))
    pixels = np.random.default_rng(4).uniform([0.0, 0.0], [800.0, 600.0], size=(3, 4, 2))

    for cam in (SMALL, skewed):
        want = cam.undistort(pixels.reshape(-1, 2)).reshape(pixels.shape)
        assert np.array_equal(cam.normalize(pixels), want)
        assert np.array_equal(cam.normalize(np.moveaxis(pixels, -1, 0), axis=0),
                              np.moveaxis(want, -1, 0))


LENSES = [DISTORTED,
          dataclasses.replace(SMALL, distortion=(*BARREL, 0.01, -0.002, 0.001)),  # rational
          dataclasses.replace(SMALL, distortion=(*BARREL, 0.01, -0.002, 0.001, 1e-3, -1e-3,
                                                 2e-3, 1e-4, 0.01, -0.02))]  # prism, tilt


@pytest.mark.parametrize("cam", [SMALL, *LENSES], ids=["pinhole", "barrel", "rational", "tilt"])
def test_the_undistortion_jacobian_is_the_derivative_of_undistort(cam):
    pixels = np.random.default_rng(5).uniform([0.0, 0.0], [800.0, 600.0], size=(200, 2))
    step = 0.05

    jac = cam.undistortion_jacobian(cam.undistort(pixels))
    # Central differences are good to about 1e-9 here: the undistortion converges to 1e-10 px.
    du, dv = np.array([step, 0.0]), np.array([0.0, step])
    numeric = np.stack([cam.undistort(pixels + du) - cam.undistort(pixels - du),
                        cam.undistort(pixels + dv) - cam.undistort(pixels - dv)],
                       axis=-1) / (2 * step)

    assert jac.shape == (200, 2, 2)
    assert np.abs(jac - numeric).max() < 1e-7 * np.abs(jac).max()


def test_the_undistortion_jacobian_of_an_ideal_pinhole_is_k_inverse_and_nan_where_not_finite():
    jac = SMALL.undistortion_jacobian([[0.1, 0.2], [math.nan, 0.0], [math.inf, 1.0]])
    lens = DISTORTED.undistortion_jacobian([[0.1, 0.2], [math.nan, 0.0]])

    assert jac[0] == pytest.approx(np.linalg.inv(SMALL.camera_matrix)[:2, :2])
    assert np.isnan(jac[1:]).all()
    assert np.isfinite(lens[0]).all()
    assert np.isnan(lens[1]).all()


@pytest.mark.parametrize("cam", [SMALL, DISTORTED], ids=["pinhole", "distorted"])
def test_project_gives_nan_for_points_behind_the_lens(cam):
    px = cam.project([[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.1, 0.0, 1.0]])

    assert np.isnan(px[:2]).all()
    assert np.isfinite(px[2]).all()


def test_project_of_an_ideal_pinhole_is_k_times_the_normalized_point():
    px = SMALL.project([[0.2, -0.1, 2.0]])

    assert px[0] == pytest.approx([400.0 + 700.0 * 0.1, 300.0 - 690.0 * 0.05])


def test_scaled_keeps_the_lens_so_a_ray_lands_on_the_proportional_pixel():
    binned = DISTORTED.scaled(400, 300)
    ray = np.array([[0.3, -0.2, 1.0]])

    assert binned.project(ray)[0] == pytest.approx(DISTORTED.project(ray)[0] / 2.0)
    assert binned.distortion == DISTORTED.distortion
    assert binned.fov_rad == pytest.approx(DISTORTED.fov_rad)


def test_footprint_of_an_ideal_pinhole_matches_the_sensors_footprint():
    sensor = _sensor()

    assert CameraModel.from_sensor(sensor).footprint_m(9.144) == pytest.approx(
        sensor.footprint_m(9.144))


def test_footprint_with_barrel_distortion_is_wider_than_the_ideal_lens():
    wide, ideal = DISTORTED.footprint_m(10.0), SMALL.footprint_m(10.0)

    assert wide[0] > ideal[0]
    assert wide[1] > ideal[1]


def test_the_equivalent_fov_of_an_ideal_pinhole_is_its_fov():
    for cam in (*PRESETS.values(), SMALL):
        assert cam.equivalent_fov_rad == pytest.approx(cam.fov_rad, abs=1e-12)


def test_the_equivalent_fov_is_the_one_whose_footprint_is_the_lenss():
    hfov, vfov = DISTORTED.equivalent_fov_rad
    along_x, along_y = DISTORTED.footprint_m(10.0)

    assert 2 * 10.0 * math.tan(hfov / 2) == pytest.approx(along_x)
    assert 2 * 10.0 * math.tan(vfov / 2) == pytest.approx(along_y)
    assert hfov > SMALL.fov_rad[0]  # barrel distortion: the edges see further out


# --- calibration files ------------------------------------------------------------------------


@pytest.mark.parametrize(("file", "preset_name"), [
    ("imx708-wide-binned.yaml", "imx708-wide-binned"), ("imx708-binned.yaml", "imx708-binned")])
def test_the_example_calibrations_are_the_presets_as_save_calibration_writes_them(
        tmp_path, file, preset_name):
    written = tmp_path / file
    PRESETS[preset_name].save_calibration(written)

    assert (ROOT / "missions" / "cameras" / file).read_bytes() == written.read_bytes()
    back = CameraModel.from_calibration_file(ROOT / "missions" / "cameras" / file)
    assert (back.matrix, back.distortion) == (PRESETS[preset_name].matrix,
                                            PRESETS[preset_name].distortion)


def test_intrinsics_are_the_lens_as_pure_data_with_its_equivalent_fov(tmp_path):
    path = tmp_path / "barrel.yaml"
    DISTORTED.save_calibration(path)

    lens = read_intrinsics(path)

    assert (lens.width_px, lens.height_px) == (800, 600)
    assert (lens.matrix, lens.distortion) == (DISTORTED.matrix, DISTORTED.distortion)
    assert lens.fov_rad == DISTORTED.equivalent_fov_rad
    assert lens == DISTORTED.intrinsics




@pytest.mark.parametrize("suffix", [".yaml", ".xml", ".json"])
def test_a_saved_calibration_reads_back_as_the_same_camera(tmp_path, suffix):
    path = tmp_path / f"cam{suffix}"

    DISTORTED.save_calibration(path)
    back = CameraModel.from_calibration_file(path, name="barrel")

    assert back == DISTORTED


def test_a_calibration_file_as_opencv_users_write_it_is_read(tmp_path):
    path = tmp_path / "calib.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 1280)
    fs.write("image_height", 720)
    fs.write("camera_matrix", np.array([[900.0, 0, 641.5], [0, 905.0, 359.0], [0, 0, 1]]))
    fs.write("distortion_coefficients", np.array([[0.1], [-0.2], [0.0], [0.001], [0.05]]))
    fs.release()

    cam = CameraModel.from_calibration_file(path, mount_rad=(0.0, 0.0, 0.1))

    assert (cam.width_px, cam.height_px, cam.fx, cam.fy) == (1280, 720, 900.0, 905.0)
    assert cam.principal_point == (641.5, 359.0)
    assert cam.distortion == (0.1, -0.2, 0.0, 0.001, 0.05)
    assert cam.name == "calib"
    assert cam.mount_rad == (0.0, 0.0, 0.1)


def test_a_missing_calibration_file_is_a_calibration_error_naming_it(tmp_path):
    with pytest.raises(CalibrationError, match=r"nope\.yaml"):
        CameraModel.from_calibration_file(tmp_path / "nope.yaml")


def test_a_calibration_file_without_a_camera_matrix_says_which_node_is_missing(tmp_path):
    path = tmp_path / "partial.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.release()

    with pytest.raises(CalibrationError, match="camera_matrix, image_height"):
        CameraModel.from_calibration_file(path)


@pytest.mark.parametrize("text", [
    "%YAML:1.0\n---\ncamera_matrix: 3\nimage_width: 640\nimage_height: 480\n",
    '{"camera_matrix": 3, "image_width": 640, "image_height": 480}',
], ids=["yaml", "json"])
def test_a_camera_matrix_that_is_not_a_matrix_is_a_calibration_error(tmp_path, text):
    path = tmp_path / ("calib.json" if text.startswith("{") else "calib.yaml")
    path.write_text(text)

    with pytest.raises(CalibrationError, match="calib"):
        CameraModel.from_calibration_file(path)


def test_a_file_opencv_cannot_parse_is_a_calibration_error(tmp_path):
    path = tmp_path / "junk.yaml"
    path.write_text("%YAML:1.0\n: : [\n")

    with pytest.raises(CalibrationError, match=r"junk\.yaml") as caught:
        CameraModel.from_calibration_file(path)
    # OpenCV's words, without its version and the source file of its own that raised them
    assert "OpenCV(" not in str(caught.value)
    assert ".cpp:" not in str(caught.value)


# --- rotations ----------------------------------------------------------------------------------


def _columns(r):
    return [np.round(r[:, i], 12) + 0.0 for i in range(3)]  # body x, y, z in ENU


def test_level_with_yaw_zero_the_nose_points_east_the_right_wing_south_and_z_down():
    x, y, z = _columns(body_to_enu(0.0, 0.0, 0.0))

    assert (x.tolist(), y.tolist(), z.tolist()) == ([1, 0, 0], [0, -1, 0], [0, 0, -1])


def test_yaw_ninety_degrees_points_the_nose_north_and_the_right_wing_east():
    x, y, _ = _columns(body_to_enu(0.0, 0.0, 90 * DEG))

    assert (x.tolist(), y.tolist()) == ([0, 1, 0], [1, 0, 0])


def test_positive_roll_puts_the_right_wing_down_and_the_belly_to_the_left():
    _, y, z = _columns(body_to_enu(90 * DEG, 0.0, 0.0))  # nose east: left is north

    assert (y.tolist(), z.tolist()) == ([0, 0, -1], [0, 1, 0])


def test_positive_pitch_puts_the_nose_up_and_the_belly_forward():
    x, _, z = _columns(body_to_enu(0.0, 90 * DEG, 0.0))

    assert (x.tolist(), z.tolist()) == ([0, 0, 1], [1, 0, 0])


def test_a_mount_pitch_turns_the_camera_like_a_body_pitch_of_the_same_angle():
    tilted = SMALL.with_mount((0.0, 0.2, 0.0))

    assert tilted.camera_to_enu(0.0, 0.0, 0.5) == pytest.approx(body_to_enu(0.0, 0.2, 0.5))


@settings(max_examples=50, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5), st.floats(-10.0, 10.0))
def test_body_to_enu_is_a_proper_rotation(roll, pitch, yaw):
    r = body_to_enu(roll, pitch, yaw)

    assert r @ r.T == pytest.approx(np.eye(3), abs=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_body_to_enu_broadcasts_over_arrays_of_angles():
    rolls = np.array([0.0, 0.1, 0.2])

    stacked = body_to_enu(rolls, 0.3, 0.4)

    assert stacked.shape == (3, 3, 3)
    assert stacked[1] == pytest.approx(body_to_enu(0.1, 0.3, 0.4))


def test_body_to_enu_columns_are_body_to_enu_column_by_column_to_the_bit():
    angles = np.random.default_rng(6).uniform(-3.0, 3.0, size=(3, 2, 5))

    columns, trig = body_to_enu_columns(angles)
    heading = np.stack([angles[0], angles[1], np.pi / 2 - angles[2]])

    assert np.array_equal(columns, np.moveaxis(body_to_enu(*angles), (-1, -2), (0, 1)))
    assert np.array_equal(trig, np.stack([np.sin(heading), np.cos(heading), -np.sin(heading),
                                          -np.cos(heading)]))


# --- calibrate ----------------------------------------------------------------------------------


BOARD = (9, 6)
SQUARE_M = 0.03


def _checkerboard_views(k: np.ndarray, size: tuple[int, int], count: int, seed: int):
    """Render a 10 x 7 checkerboard (9 x 6 inner corners) with a white margin, at poses."""
    cols, rows = BOARD
    px = 40  # texture pixels per square
    texture = np.full(((rows + 3) * px, (cols + 3) * px), 255, np.uint8)
    for j in range(rows + 1):
        for i in range(cols + 1):
            if (i + j) % 2 == 0:
                texture[(j + 1) * px:(j + 2) * px, (i + 1) * px:(i + 2) * px] = 0
    # Texture pixels to board metres: the first inner corner is at texture (2 px, 2 px) squares.
    to_board = np.array([[SQUARE_M / px, 0, -2 * SQUARE_M], [0, SQUARE_M / px, -2 * SQUARE_M],
                         [0, 0, 1]])
    centre = np.array([(cols - 1) * SQUARE_M / 2, (rows - 1) * SQUARE_M / 2, 0.0])
    rng = np.random.default_rng(seed)
    views = []
    for _ in range(count):
        rotation, _ = cv2.Rodrigues(rng.uniform([-0.45, -0.45, -0.3], [0.45, 0.45, 0.3]))
        t = rng.uniform([-0.05, -0.04, 0.55], [0.05, 0.04, 0.75]) - rotation @ centre
        homography = k @ np.column_stack([rotation[:, 0], rotation[:, 1], t]) @ to_board
        image = cv2.warpPerspective(texture, homography, size, flags=cv2.INTER_LINEAR,
                                    borderValue=170)
        views.append(cv2.GaussianBlur(image, (0, 0), 0.7))
    return views


def test_calibrate_recovers_the_focal_length_from_rendered_checkerboards(tmp_path):
    k = np.array([[700.0, 0.0, 400.0], [0.0, 690.0, 300.0], [0.0, 0.0, 1.0]])
    paths = []
    for i, view in enumerate(_checkerboard_views(k, (800, 600), 8, seed=1)):
        paths.append(tmp_path / f"view{i}.png")
        cv2.imwrite(str(paths[-1]), view)

    cam = calibrate(paths, BOARD, SQUARE_M, name="bench")

    assert (cam.width_px, cam.height_px, cam.name) == (800, 600, "bench")
    assert cam.fx == pytest.approx(700.0, rel=0.02)
    assert cam.fy == pytest.approx(690.0, rel=0.02)
    assert cam.principal_point == pytest.approx((400.0, 300.0), abs=8.0)


def test_calibrate_without_enough_boards_in_view_says_how_many_were_found():
    blank = [np.full((480, 640), 128, np.uint8)] * 4

    with pytest.raises(CalibrationError, match="found in 0 of 4 images"):
        calibrate(blank, BOARD, SQUARE_M)


def test_calibrate_refuses_images_of_different_sizes():
    images = [np.zeros((480, 640), np.uint8), np.zeros((240, 320), np.uint8)]

    with pytest.raises(CalibrationError, match="320 x 240"):
        calibrate(images, BOARD, SQUARE_M)


def test_calibrate_refuses_a_file_that_is_not_an_image(tmp_path: Path):
    bad = tmp_path / "notes.png"
    bad.write_text("not an image")

    with pytest.raises(CalibrationError, match=r"notes\.png"):
        calibrate([bad], BOARD, SQUARE_M)
