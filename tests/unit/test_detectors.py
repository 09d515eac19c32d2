"""The blob and ArUco detectors on rendered frames: rates, pixel errors, decoys, bad frames."""

from __future__ import annotations

import math
import subprocess
import sys
from functools import cache

import numpy as np
import pytest

from alligatr.api import Detection, Detector, Frame
from alligatr.perception.camera import CameraModel
from alligatr.perception.detectors.aruco import ArucoDetector, marker_limits_px
from alligatr.perception.detectors.blob import BlobDetector, area_limits_px
from alligatr.sim.render import Renderer, Rendering, camera_rotation
from alligatr.sim.scene import Scene, alligatr_scene

FT = 0.3048
SIZE = (1280, 720)
CAMERA = CameraModel.from_fov(*SIZE, math.radians(102), math.radians(67))
BAND_M = (30 * FT, 45 * FT)
TILT = math.radians(10)
SEEDS = range(10)


@cache
def _renderer(seed: int) -> Renderer:
    return Renderer(alligatr_scene(seed))


def _decoy(scene: Scene, seed: int) -> tuple[float, float]:
    decoys = [c for c in scene.clutter if c.kind == "decoy"]
    d = decoys[seed % len(decoys)]
    return d.x_m, d.y_m


@cache
def _frame(seed: int, altitude_ft: float, roll_deg: float) -> Rendering:
    """Both vehicles, moved beside one of the scene's decoys, with the camera above it."""
    renderer = _renderer(seed)
    scene = renderer.scene
    x, y = _decoy(scene, seed)
    a, b = scene.vehicles
    vehicles = [a.moved(x + 3.0, y + 0.5), b.moved(x - 2.5, y - 2.0)]
    position = (x + 0.5, y, altitude_ft * FT)
    rotation = camera_rotation(math.radians(roll_deg), 0.0, 0.7 * seed)
    return renderer.render(CAMERA.camera_matrix, np.zeros(5), SIZE, position, rotation,
                           np.random.default_rng(seed), vehicles=vehicles)


def _decoys_in_view(seed: int, altitude_ft: float, roll_deg: float) -> int:
    scene = _renderer(seed).scene
    x, y = _decoy(scene, seed)
    rotation = camera_rotation(math.radians(roll_deg), 0.0, 0.7 * seed)
    centre = np.array([x + 0.5, y, altitude_ft * FT])
    count = 0
    for c in scene.clutter:
        if c.kind != "decoy":
            continue
        p = rotation @ (np.array([c.x_m, c.y_m, 0.0]) - centre)
        if p[2] <= 0:
            continue
        u, v, _ = CAMERA.camera_matrix @ (p / p[2])
        count += int(0 <= u < SIZE[0] and 0 <= v < SIZE[1])
    return count


CASES = [(30, 0), (45, 0), (30, 10), (45, 10)]


def _aruco(altitude_ft: float) -> ArucoDetector:
    lo, hi = marker_limits_px(CAMERA, BAND_M, 0.3, max_tilt_rad=TILT)
    # 11-px markers at 45 ft are read reliably only on an enlarged image.
    return ArucoDetector({"min_marker_px": lo, "max_marker_px": hi,
                          "upscale": 3 if altitude_ft > 40 else 1})


def _blob() -> BlobDetector:
    lo, hi = area_limits_px(CAMERA, BAND_M, (0.6, 0.45), max_tilt_rad=TILT)
    return BlobDetector({"min_area_px": lo, "max_area_px": hi})


@pytest.mark.parametrize(("altitude_ft", "roll_deg"), CASES)
def test_aruco_reads_both_markers_with_their_corners(altitude_ft: float, roll_deg: float) -> None:
    detector = _aruco(altitude_ft)
    both = 0
    for seed in SEEDS:
        rendering = _frame(seed, altitude_ft, roll_deg)
        assert all(t.marker_in_view for t in rendering.truth)
        found = detector.detect(Frame(rendering.image, 1.5, "wide"))
        truth = {t.marker_id: t for t in rendering.truth}
        assert {d.marker_id for d in found} <= set(truth)  # never a wrong id
        both += {d.marker_id for d in found} == set(truth)
        for d in found:
            t = truth[d.marker_id]
            assert d.corners_px is not None
            assert d.heading_rad is not None
            assert np.abs(np.array(d.corners_px) - np.array(t.marker_corners_px)).max() < 1.5
            assert math.hypot(d.u_px - t.marker_px[0], d.v_px - t.marker_px[1]) < 1.0
            (x0, y0), (x1, y1) = t.marker_corners_px[:2]
            error = d.heading_rad - math.atan2(y1 - y0, x1 - x0)
            assert abs(math.remainder(error, math.tau)) < math.radians(4)
            assert d.confidence == 1.0
            assert d.time_s == 1.5
            assert d.sensor == "wide"
    assert both >= 9


@pytest.mark.parametrize(("altitude_ft", "roll_deg"), CASES)
def test_blob_finds_both_bodies_and_rejects_every_decoy(altitude_ft: float,
                                                        roll_deg: float) -> None:
    detector = _blob()
    decoys = 0
    for seed in SEEDS:
        rendering = _frame(seed, altitude_ft, roll_deg)
        decoys += _decoys_in_view(seed, altitude_ft, roll_deg)
        found = detector.detect(Frame(rendering.image, 0.0, "wide"))
        bodies = [t.body_px for t in rendering.truth]
        for u, v in bodies:
            assert min(math.hypot(d.u_px - u, d.v_px - v) for d in found) < 2.0
        for d in found:
            assert min(math.hypot(d.u_px - u, d.v_px - v) for u, v in bodies) < 3.0
            assert 0 < d.confidence <= 1
            assert d.marker_id is None
    assert decoys >= 10  # the rejection was put to the test


def test_windows_find_what_the_full_frame_finds() -> None:
    rendering = _frame(3, 30, 10)
    frame = Frame(rendering.image, 0.0, "wide")
    windows = [(round(t.body_px[0]) - 150, round(t.body_px[1]) - 150, 300, 300)
               for t in rendering.truth]
    for detector in (_blob(), _aruco(30)):
        full = detector.detect(frame)
        windowed = detector.detect(frame, windows)
        assert len(full) == len(windowed) == 2
        for d in windowed:
            assert min(math.hypot(d.u_px - f.u_px, d.v_px - f.v_px) for f in full) < 0.05
        # Overlapping windows report each vehicle once; a window that cuts a body finds none.
        assert len(detector.detect(frame, windows + windows)) == 2
        assert detector.detect(frame, [(0, 0, 0, 0), (-50, -50, 10, 10)]) == []


def test_the_masks_are_opencvs_hsv_inrange_channel_by_channel() -> None:
    # The one-channel thresholds and the hue table compute exactly what cv2.inRange of the HSV
    # image with the body's bounds (per hue interval) and the panel's bounds would.
    import cv2

    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, (97, 131, 3), dtype=np.uint8)
    image[:40] = _frame(2, 30, 0).image[300:340, 500:631]  # real colours too
    for detector in (_blob(), BlobDetector({"hue_ranges": [[-0.3, 0.1]], "min_saturation": 0.0,
                                            "min_value": 1.0, "panel_max_saturation": 1.0,
                                            "panel_min_value": 0.0})):
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        s_min, v_min = round(255 * detector.min_saturation), round(255 * detector.min_value)
        want_body = np.zeros(image.shape[:2], dtype=np.uint8)
        for lo, hi in detector.hue_intervals:
            want_body |= cv2.inRange(hsv, (lo, s_min, v_min), (hi, 255, 255))
        panel = cv2.inRange(hsv, (0, 0, round(255 * detector.panel_min_value)),
                            (180, round(255 * detector.panel_max_saturation), 255))
        body, union = detector.masks(image)
        assert np.array_equal(body, want_body)
        assert np.array_equal(union, want_body | panel)


@pytest.mark.parametrize(("altitude_ft", "roll_deg"), [*CASES, (60, 0), (60, 10)])
def test_the_coarse_search_finds_what_every_pixel_finds(altitude_ft: float,
                                                        roll_deg: float) -> None:
    # The half-size pass only chooses where to look; the full-size check decides, so the
    # detections are the same (to rounding: a window's offset is added after the moments) from
    # 30 ft to the band's 60 ft top (the smallest bodies, about 140 px).
    lo, hi = area_limits_px(CAMERA, (30 * FT, 60 * FT), (0.6, 0.45), max_tilt_rad=TILT)
    coarse = BlobDetector({"min_area_px": lo, "max_area_px": hi})
    fine = BlobDetector({"min_area_px": lo, "max_area_px": hi, "coarse_search": False})
    assert coarse.coarse_search
    assert not fine.coarse_search
    found = 0
    for seed in SEEDS:
        frame = Frame(_frame(seed, altitude_ft, roll_deg).image, 0.0, "wide")
        every = sorted(fine.detect(frame), key=lambda d: d.u_px)
        some = sorted(coarse.detect(frame), key=lambda d: d.u_px)
        assert len(some) == len(every)
        for a, b in zip(some, every, strict=True):
            assert (a.u_px, a.v_px, a.confidence, a.area_px) == pytest.approx(
                (b.u_px, b.v_px, b.confidence, b.area_px), abs=1e-9)
        found += len(every)
    assert found >= 2 * len(SEEDS) - 1  # both bodies, so the comparison is not of nothing


def test_the_aruco_dictionary_and_id_filter() -> None:
    rendering = _frame(0, 30, 0)
    frame = Frame(rendering.image, 0.0, "wide")
    assert [d.marker_id for d in ArucoDetector({"ids": [2]}).detect(frame)] == [2]
    assert ArucoDetector({"dictionary": "DICT_6X6_250"}).detect(frame) == []
    with pytest.raises(ValueError, match="dictionary"):
        ArucoDetector({"dictionary": "DICT_NONE"})
    with pytest.raises(ValueError, match="max_marker_px"):
        ArucoDetector({"min_marker_px": 20, "max_marker_px": 10})
    with pytest.raises(ValueError, match="min_area_px"):
        BlobDetector({"min_area_px": 500, "max_area_px": 100})


def test_aruco_size_limits_become_perimeter_rates_for_the_frame() -> None:
    detector = ArucoDetector({"min_marker_px": 16, "max_marker_px": 200})
    p = detector.parameters(4608, 2592)
    assert p.minMarkerPerimeterRate == pytest.approx(64 / 4608)
    assert p.maxMarkerPerimeterRate == pytest.approx(800 / 4608)
    assert p.perspectiveRemovePixelPerCell == 8
    rendering = _frame(0, 30, 0)
    small = Frame(rendering.image, 0.0, "wide")
    # 17-px markers: kept by a 12 px minimum, dropped by a 25 px one.
    assert len(ArucoDetector({}).detect(small)) == 2
    assert ArucoDetector({"min_marker_px": 25}).detect(small) == []


@pytest.mark.parametrize("image", [
    np.zeros((0, 0, 3), np.uint8), np.zeros((720, 0, 3), np.uint8),
    np.zeros((72, 128, 3), np.float32), np.zeros((72, 128, 2), np.uint8),
    np.zeros((72, 128, 3, 1), np.uint8), np.zeros(10, np.uint8), None, "image", [[1, 2]],
    np.zeros((72, 128, 3), np.uint8), np.full((5, 5, 3), 255, np.uint8)])
def test_bad_frames_give_nothing(image: object) -> None:
    for detector in (BlobDetector({}), ArucoDetector({"upscale": 2})):
        assert detector.detect(Frame(image, 0.0, "wide")) == []  # type: ignore[arg-type]
    assert BlobDetector({}).detect(None) == []  # type: ignore[arg-type]


def test_grey_frames_work_for_aruco_only() -> None:
    import cv2

    grey = cv2.cvtColor(_frame(0, 30, 0).image, cv2.COLOR_BGR2GRAY)
    assert len(ArucoDetector({}).detect(Frame(grey, 0.0, "wide"))) == 2
    assert BlobDetector({}).detect(Frame(grey, 0.0, "wide")) == []


def test_plugins_are_declared_and_light() -> None:
    for cls in (BlobDetector, ArucoDetector):
        assert isinstance(cls({}), Detector)
        assert cls.description
        assert cls.params_schema["type"] == "object"
    code = ("import sys; from alligatr.perception.detectors.blob import BlobDetector; "
            "from alligatr.perception.detectors.aruco import ArucoDetector; BlobDetector({}); "
            "ArucoDetector({}); print(sorted({'numpy', 'cv2'} & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


def test_the_registry_finds_and_converts_them() -> None:
    from alligatr.mission import schema
    from alligatr.registry import Registry

    registry = Registry()
    for name in ("blob", "aruco"):
        info = registry.find("detectors", name)
        assert registry.load(info) is {"blob": BlobDetector, "aruco": ArucoDetector}[name]
    params = schema.convert(BlobDetector.params_schema,
                            {"hue_ranges": [["350 deg", "10 deg"]], "min_area_px": 10})
    blob = registry.build(registry.find("detectors", "blob"), params)
    assert blob.hue_intervals == ((175, 179), (0, 5))


def test_detectors_run_in_worker_threads() -> None:
    from concurrent.futures import ThreadPoolExecutor

    frame = Frame(_frame(1, 30, 0).image, 0.0, "wide")
    detectors = (_blob(), _aruco(30))
    expected = [sorted((round(d.u_px, 3), round(d.v_px, 3)) for d in x.detect(frame))
                for x in detectors]
    with ThreadPoolExecutor(4) as pool:
        runs = list(pool.map(lambda i: detectors[i % 2].detect(frame), range(8)))
    for i, found in enumerate(runs):
        assert all(isinstance(d, Detection) for d in found)
        assert sorted((round(d.u_px, 3), round(d.v_px, 3)) for d in found) == expected[i % 2]
