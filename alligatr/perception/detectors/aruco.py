"""The ``aruco`` detector: ArUco markers with their ids, corners, centroid and heading."""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

from alligatr.api import Detection, Frame
from alligatr.perception.detectors.windows import Window, clip_windows, usable_image

if TYPE_CHECKING:
    import cv2

#: The predefined dictionaries of OpenCV 4.7 and later, by the name of their ``cv2.aruco``
#: constant.
DICTIONARIES: tuple[str, ...] = tuple(
    [f"DICT_{n}X{n}_{k}" for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)]
    + ["DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9",
       "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11", "DICT_ARUCO_MIP_36h12"])


class ArucoDetector:
    """ArUco markers by ``cv2.aruco.ArucoDetector``, with sub-pixel corners.

    OpenCV bounds a marker's perimeter by rates of the image's larger side, so its default
    minimum (3%) rejects every marker under about 35 px at 4608 x 2592. Here the bounds are
    side lengths in pixels (``min_marker_px``, ``max_marker_px``), turned into rates for each
    frame's (or search window's) size; a mission derives them from its altitude band, the
    marker's side and the camera (:func:`marker_limits_px`). Each marker's bits are read with
    ``perspectiveRemovePixelPerCell`` = ``cell_px`` (8: at OpenCV's default of 4, 17-px
    markers were misread 8% of the time), and its corners refined by
    ``CORNER_REFINE_SUBPIX``. Markers under about 14 px are read more reliably on an
    enlarged image (``upscale``; 11-px markers: 2 in 10 found at 1, 39 in 40 at 3), best
    with search windows, since enlarging a whole frame costs ``upscale^2`` times as much.

    Each detection has the marker's id, its four corners in OpenCV's order (the marker's
    top-left first, clockwise), the centroid (where the diagonals cross, the marker centre's
    image under perspective), the heading (direction from corner 0 to corner 1, averaged with
    3 to 2, from the image's x-axis towards its y-axis, radians) and confidence 1. Pixels
    count from the top-left pixel's corner (OpenCV's plus half a pixel).

    Args:
        params: ``dictionary``, ``min_marker_px``, ``max_marker_px``, ``cell_px`` and
            ``ids`` (the ids to keep; all when absent), as the registry converts them.

    Raises:
        ValueError: An unknown dictionary, or limits that are not positive and ordered.
    """

    description: ClassVar[str] = (
        "ArUco markers (cv2.aruco) with sub-pixel corners: id, corners, centroid, heading; "
        "size limits in pixels.")
    params_schema: ClassVar[Mapping[str, Any]] = {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "dictionary": {"type": "string", "enum": list(DICTIONARIES),
                           "default": "DICT_4X4_50",
                           "description": "The OpenCV predefined dictionary of the markers."},
            "min_marker_px": {"x-quantity": "number", "x-exclusive-min": 0, "default": 12,
                              "description": "Smallest marker side to look for, pixels."},
            "max_marker_px": {"x-quantity": "number", "x-exclusive-min": 0,
                              "description": "Largest marker side to look for, pixels "
                                             "(no limit when absent)."},
            "cell_px": {"x-quantity": "number", "x-min": 2, "x-max": 32, "default": 8,
                        "description": "Pixels per marker cell when reading its bits "
                                       "(OpenCV's perspectiveRemovePixelPerCell)."},
            "upscale": {"type": "integer", "minimum": 1, "maximum": 4, "default": 1,
                        "description": "Enlarge the image (or window) this many times, bicubic, "
                                       "before detection: 3 reads 11-px markers that fail at 1."},
            "ids": {"type": "array", "items": {"type": "integer", "minimum": 0},
                    "description": "The marker ids to report (all when absent)."},
        },
    }
    name: ClassVar[str] = "aruco"

    def __init__(self, params: Mapping[str, Any]) -> None:
        self.dictionary = str(params.get("dictionary", "DICT_4X4_50"))
        if self.dictionary not in DICTIONARIES:
            raise ValueError(f"unknown ArUco dictionary {self.dictionary!r}; known: "
                             f"{', '.join(DICTIONARIES)}")
        self.min_marker_px = float(params.get("min_marker_px", 12))
        max_px = params.get("max_marker_px")
        self.max_marker_px = None if max_px is None else float(max_px)
        self.cell_px = round(float(params.get("cell_px", 8)))
        if not (math.isfinite(self.min_marker_px) and self.min_marker_px > 0):
            raise ValueError(f"min_marker_px={self.min_marker_px!r} must be > 0")
        if self.max_marker_px is not None and not self.max_marker_px >= self.min_marker_px:
            raise ValueError(f"max_marker_px={self.max_marker_px!r} must be at least "
                             f"min_marker_px={self.min_marker_px!r}")
        self.upscale = int(params.get("upscale", 1))
        if not 1 <= self.upscale <= 4:
            raise ValueError(f"upscale={self.upscale!r} must be 1 to 4")
        ids = params.get("ids")
        self.ids: frozenset[int] | None = None if ids is None else frozenset(int(i) for i in ids)
        # One OpenCV detector per thread and search size: its parameters hold the size's rates.
        self._local = threading.local()

    # -- OpenCV's objects

    def parameters(self, width: int, height: int) -> cv2.aruco.DetectorParameters:
        """OpenCV's detector parameters for an image (or window) of ``width x height``.

        The size is the one OpenCV sees: after ``upscale``.
        """
        import cv2

        p = cv2.aruco.DetectorParameters()
        p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        p.perspectiveRemovePixelPerCell = self.cell_px
        side = float(max(width, height, 1))
        k = float(self.upscale)
        if self.upscale > 1:  # thresholding windows for the enlarged marker (found on 45 ft
            # frames at upscale 3: 20 of 20 markers with these, 18 with OpenCV's 3 to 23 by 10)
            p.adaptiveThreshWinSizeMin = 5
            p.adaptiveThreshWinSizeMax = 12 * self.upscale - 1
            p.adaptiveThreshWinSizeStep = 6
        p.minMarkerPerimeterRate = 4.0 * k * self.min_marker_px / side
        if self.max_marker_px is not None:
            p.maxMarkerPerimeterRate = max(4.0 * k * self.max_marker_px / side,
                                           p.minMarkerPerimeterRate)
        return p

    def opencv_detector(self, width: int, height: int) -> cv2.aruco.ArucoDetector:
        """The ``cv2.aruco.ArucoDetector`` this thread uses for ``width x height`` images."""
        cache: dict[tuple[int, int], Any] | None = getattr(self._local, "detectors", None)
        if cache is None:
            cache = self._local.detectors = {}
        detector = cache.get((width, height))
        if detector is None:
            import cv2

            dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
            detector = cv2.aruco.ArucoDetector(dictionary, self.parameters(width, height))
            if len(cache) >= 16:
                cache.clear()
            cache[(width, height)] = detector
        return detector

    # -- detection

    def detect(self, frame: Frame, windows: Sequence[Window] | None = None) -> list[Detection]:
        """The markers in ``frame``, or only in ``windows`` (``(x, y, w, h)`` each).

        A marker seen in two overlapping windows is reported once. An image that is not a
        non-empty uint8 grey, BGR or BGRA array gives no detections.
        """
        image: Any = getattr(frame, "image", None)
        if not usable_image(image, (1, 3, 4)):
            return []
        import cv2
        import numpy as np

        height, width = image.shape[:2]
        out: list[Detection] = []
        seen: list[tuple[int, float, float]] = []
        for x, y, w, h in clip_windows(windows, width, height):
            crop = image if (w, h) == (width, height) else image[y:y + h, x:x + w]
            k = self.upscale
            try:
                if k > 1:
                    crop = cv2.resize(crop, (w * k, h * k), interpolation=cv2.INTER_CUBIC)
                corners, ids, _ = self.opencv_detector(w * k, h * k).detectMarkers(crop)
            except cv2.error:
                continue
            if ids is None:
                continue
            for quad, marker in zip(corners, ids.ravel(), strict=True):
                mid = int(marker)
                if self.ids is not None and mid not in self.ids:
                    continue
                # OpenCV's centre-origin pixels of the enlarged crop to corner-origin ones.
                c = (np.asarray(quad, dtype=np.float64).reshape(4, 2) + 0.5) / k + (x, y)
                if not np.all(np.isfinite(c)):
                    continue
                u, v = _diagonals_cross(c)
                if any(s == mid and abs(su - u) < 2 and abs(sv - v) < 2 for s, su, sv in seen):
                    continue
                seen.append((mid, u, v))
                out.append(Detection(
                    u_px=u, v_px=v, confidence=1.0, time_s=float(frame.time_s),
                    sensor=str(frame.sensor), marker_id=mid,
                    corners_px=tuple((float(a), float(b)) for a, b in c),
                    heading_rad=_heading(c),
                    area_px=_quad_area(c)))
        return out


def _diagonals_cross(c: Any) -> tuple[float, float]:
    """Where the quadrilateral's diagonals (0-2 and 1-3) cross; the corners' mean if parallel."""
    p, r = c[0], c[2] - c[0]
    q, s = c[1], c[3] - c[1]
    den = float(r[0] * s[1] - r[1] * s[0])
    if abs(den) < 1e-9:
        m = c.mean(axis=0)
        return float(m[0]), float(m[1])
    t = float((q[0] - p[0]) * s[1] - (q[1] - p[1]) * s[0]) / den
    return float(p[0] + t * r[0]), float(p[1] + t * r[1])


def _heading(c: Any) -> float:
    """Direction of the marker's top edge (corner 0 to 1), averaged with its bottom edge's.

    The bottom edge (3 to 2) is parallel to the top on the ground: half the noise of one edge.
    """
    d = (c[1] - c[0]) + (c[2] - c[3])
    return math.atan2(float(d[1]), float(d[0]))


def _quad_area(c: Any) -> float:
    x, y = c[:, 0], c[:, 1]
    return 0.5 * abs(float((x * (y[[1, 2, 3, 0]]) - y * (x[[1, 2, 3, 0]])).sum()))


def marker_limits_px(camera: Any, altitude_band_m: tuple[float, float], marker_side_m: float,
                     *, margin: float = 1.5, max_tilt_rad: float = 0.0) -> tuple[float, float]:
    """``(min_marker_px, max_marker_px)`` for a marker seen from an altitude band.

    A camera looking straight down at flat ground sees it at ``f / altitude`` pixels per metre
    all over the image; a tilt of up to ``max_tilt_rad`` shrinks the far side's scale by up to
    ``cos(tilt + half fov)^2 / cos(half fov)`` or so, covered here by shrinking the minimum by
    ``cos(max_tilt_rad)^2``. ``margin`` widens both ends.

    Args:
        camera: A :class:`~alligatr.perception.camera.CameraModel` (``fx``, ``fy``).
        altitude_band_m: The lowest and highest camera height above the ground.
        marker_side_m: The marker's black square's side.
        margin: Divides the smallest side and multiplies the largest.
        max_tilt_rad: The largest roll or pitch expected.
    """
    lo, hi = sorted(float(a) for a in altitude_band_m)
    f_lo, f_hi = sorted((float(camera.fx), float(camera.fy)))
    tilt = math.cos(max_tilt_rad) ** 2
    return (marker_side_m * f_lo / hi * tilt / margin, marker_side_m * f_hi / lo * margin)
