"""Rasters with mip levels (the ground's and the sprites'), and the array types of the renderer."""

from __future__ import annotations

import math
import threading

import cv2
import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
F32 = npt.NDArray[np.float32]
U8 = npt.NDArray[np.uint8]
MAX_LEVELS = 8


class Mip:
    """A raster, its halvings, and the map from level-0 pixels to a plane (3 x 3)."""

    def __init__(self, image: U8, plane_from_px: F64) -> None:
        self.levels = [image]
        self.plane_from_px = plane_from_px
        self._lock = threading.Lock()

    def level(self, scale: float) -> tuple[U8, F64]:
        """The level for ``scale`` image pixels per level-0 pixel, and its pixel map."""
        want = 0 if scale >= 1 else min(math.floor(math.log2(1.0 / scale)), MAX_LEVELS)
        with self._lock:
            while len(self.levels) <= want:
                last = self.levels[-1]
                h, w = last.shape[0] // 2, last.shape[1] // 2
                if h < 2 or w < 2:
                    break
                # An exact 2 x 2 box average: level-L pixel c covers level-0 pixels
                # [c 2^L, (c + 1) 2^L), so its centre is at (c + 0.5) 2^L - 0.5.
                self.levels.append(to_u8(cv2.resize(last[:2 * h, :2 * w], (w, h),
                                                   interpolation=cv2.INTER_AREA)))
            n = min(want, len(self.levels) - 1)
        f = float(2**n)
        to_level0 = np.array([[f, 0, (f - 1) / 2], [0, f, (f - 1) / 2], [0, 0, 1]])
        return self.levels[n], self.plane_from_px @ to_level0


def to_u8(a: object) -> U8:
    """``a`` (an OpenCV result) as a uint8 array."""
    result: U8 = np.asarray(a, dtype=np.uint8)
    return result


def homography_scale(H: F64, at: tuple[float, float]) -> float:
    """Image pixels per source pixel of the homography ``H`` at source point ``at``."""
    x, y = at
    w = H[2, 0] * x + H[2, 1] * y + H[2, 2]
    u = (H[0, 0] * x + H[0, 1] * y + H[0, 2]) / w
    v = (H[1, 0] * x + H[1, 1] * y + H[1, 2]) / w
    jac = np.array([[H[0, 0] - u * H[2, 0], H[0, 1] - u * H[2, 1]],
                    [H[1, 0] - v * H[2, 0], H[1, 1] - v * H[2, 1]]]) / w
    return math.sqrt(abs(float(np.linalg.det(jac))))
