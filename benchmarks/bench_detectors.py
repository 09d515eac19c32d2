"""Detectors: ms per frame against the bare OpenCV calls they wrap, and frames per second.

For each frame size, on a rendered frame of both vehicles from 30 ft (wide camera): the
``aruco`` detector against ``cv2.aruco.ArucoDetector.detectMarkers`` with the same parameters,
and the ``blob`` detector against ``cvtColor`` + ``inRange`` + ``findContours`` (``blob``: its
default half-size candidate search then a full-size check of each candidate; ``blob-px``: with
``coarse_search: false``, every pixel at full size, two masks where the baseline makes one); then
both
detectors together at 1280 x 720, on the full frame and in a 300 x 300 px window around each
vehicle (a tracker's predicted position). One thread (``cv2.setNumThreads(1)``).

    python benchmarks/bench_detectors.py [--quick] [--no-12mp]
"""

from __future__ import annotations

import argparse
import math

import cv2
import numpy as np
from _timing import best_of

from alligatr.api import Frame
from alligatr.perception.camera import CameraModel
from alligatr.perception.detectors.aruco import ArucoDetector
from alligatr.perception.detectors.blob import BlobDetector, area_limits_px
from alligatr.sim.render import Renderer, camera_rotation
from alligatr.sim.scene import alligatr_scene

FT = 0.3048


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--no-12mp", action="store_true", help="skip 4608 x 2592")
    args = parser.parse_args()
    repeats = 3 if args.quick else 7
    cv2.setNumThreads(1)

    scene = alligatr_scene(0)
    renderer = Renderer(scene)
    a, b = scene.vehicles
    vehicles = [a, b.moved(a.x_m + 3.0, a.y_m - 1.5)]
    position = (a.x_m + 1.5, a.y_m - 0.5, 30 * FT)
    rotation = camera_rotation(math.radians(3), math.radians(-2), 0.4)
    sizes = [(1280, 720), (2304, 1296)] + ([] if args.no_12mp else [(4608, 2592)])

    print(f"{'frame':>11} {'detector':>8} {'found':>5} {'ms':>8} {'bare ms':>8} {'ratio':>6}")
    windows_case = None
    for size in sizes:
        camera = CameraModel.from_fov(*size, math.radians(102), math.radians(67))
        rendering = renderer.render(camera.camera_matrix, np.zeros(5), size, position, rotation,
                                    np.random.default_rng(1), vehicles=vehicles)
        image = rendering.image
        frame = Frame(image, 0.0, "wide")
        lo, hi = area_limits_px(camera, (30 * FT, 45 * FT), (0.6, 0.45),
                                max_tilt_rad=math.radians(10))
        blob = BlobDetector({"min_area_px": lo, "max_area_px": hi})
        blob_px = BlobDetector({"min_area_px": lo, "max_area_px": hi, "coarse_search": False})
        aruco = ArucoDetector({})
        bare_aruco = cv2.aruco.ArucoDetector(
            cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
            aruco.parameters(*size))
        (h_lo, h_hi) = blob.hue_intervals[-1]

        def bare_blob(image: np.ndarray = image, h_lo: int = h_lo, h_hi: int = h_hi) -> None:
            hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
            mask = cv2.inRange(hsv, (h_lo, 76, 51), (h_hi, 255, 255))
            cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)

        number = 3 if size[0] > 3000 else None
        for name, detector, bare in (
                ("aruco", aruco, lambda image=image, bare_aruco=bare_aruco:
                    bare_aruco.detectMarkers(image)),
                ("blob", blob, bare_blob), ("blob-px", blob_px, bare_blob)):
            found = len(detector.detect(frame))
            ms = best_of(lambda d=detector, f=frame: d.detect(f), repeats, number) * 1e3
            bare_ms = best_of(bare, repeats, number) * 1e3
            print(f"{size[0]:>5} x {size[1]:<4} {name:>8} {found:>5} {ms:8.2f} {bare_ms:8.2f} "
                  f"{ms / bare_ms:6.2f}")
        if size == (1280, 720):
            windows_case = (frame, blob, aruco, rendering)

    assert windows_case is not None
    frame, blob, aruco, rendering = windows_case
    windows = [(round(t.body_px[0]) - 150, round(t.body_px[1]) - 150, 300, 300)
               for t in rendering.truth]
    full_s = best_of(lambda: (blob.detect(frame), aruco.detect(frame)), repeats)
    win_s = best_of(lambda: (blob.detect(frame, windows), aruco.detect(frame, windows)), repeats)
    print("both detectors at 1280 x 720: "
          f"full frame {1 / full_s:.0f} fps ({full_s * 1e3:.1f} ms), "
          f"two 300 x 300 windows {1 / win_s:.0f} fps ({win_s * 1e3:.2f} ms) "
          f"(found {len(blob.detect(frame, windows))} bodies, "
          f"{len(aruco.detect(frame, windows))} markers in the windows)")


if __name__ == "__main__":
    main()
