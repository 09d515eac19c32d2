"""Rendered frames: ms per frame against a bare ``cv2.warpPerspective`` of the same raster.

The mock camera renders one frame per detector call, so the renderer must stay well under the
detectors' budget (20 ms at 1280 x 720). The baseline is the one call every frame cannot avoid:
warping the scene's ground raster to the frame's size by the same homography. Measured on one
core (``cv2.setNumThreads(1)``), rasters and undistortion grids built before timing.

    python benchmarks/bench_render.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np
from _timing import best_of

from alligatr.sim.render import Renderer, camera_rotation
from alligatr.sim.scene import alligatr_scene

FT = 0.3048


def intrinsics(size: tuple[int, int], hfov_deg: float, vfov_deg: float) -> np.ndarray:
    w, h = size
    return np.array([[w / 2 / math.tan(math.radians(hfov_deg) / 2), 0, (w - 1) / 2],
                     [0, h / 2 / math.tan(math.radians(vfov_deg) / 2), (h - 1) / 2],
                     [0, 0, 1]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args()
    repeats, number = (3, 10) if args.quick else (7, 20)
    cv2.setNumThreads(1)

    start = time.perf_counter()
    scene = alligatr_scene(0)
    renderer = Renderer(scene)
    build_s = time.perf_counter() - start
    ground = renderer._ground.levels[0]  # the raster the baseline warps
    target = scene.vehicles[0]
    position = (target.x_m + 1.5, target.y_m - 1.0, 30 * FT)
    rotation = camera_rotation(math.radians(3), math.radians(-2), 0.4)
    barrel = np.array([-0.08, 0.01, 0.0, 0.0, 0.0])
    print(f"scene build (ground {ground.shape[1]} x {ground.shape[0]} px, "
          f"{len(scene.clutter)} clutter items, sprites): {build_s * 1e3:.0f} ms, once")
    print(f"{'frame':>11} {'lens':>8} {'noise+blur':>10} {'render ms':>10} {'warp ms':>8} "
          f"{'ratio':>6}")
    for size in ((1280, 720), (2304, 1296)):
        K = intrinsics(size, 102, 67)
        t = -rotation @ np.array(position)
        homography = K @ np.column_stack([rotation[:, 0], rotation[:, 1], t]) \
            @ renderer._ground.plane_from_px

        def baseline(size: tuple[int, int] = size, homography: np.ndarray = homography) -> None:
            cv2.warpPerspective(ground, homography, size, flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_REFLECT)

        base = best_of(baseline, repeats, number)
        for lens, dist in (("pinhole", np.zeros(5)), ("barrel", barrel)):
            for post in (True, False):
                rng = np.random.default_rng(0)

                def frame(size: tuple[int, int] = size, K: np.ndarray = K,
                          dist: np.ndarray = dist, post: bool = post,
                          rng: np.random.Generator = rng) -> None:
                    renderer.render(K, dist, size, position, rotation, rng,
                                    noise_sigma=2.0 if post else 0.0,
                                    blur_px=0.7 if post else 0.0)

                measured = best_of(frame, repeats, number)
                print(f"{size[0]:>5} x {size[1]:<4} {lens:>8} {'yes' if post else 'no':>10} "
                      f"{measured * 1e3:>10.2f} {base * 1e3:>8.2f} {measured / base:>6.2f}")


if __name__ == "__main__":
    main()
