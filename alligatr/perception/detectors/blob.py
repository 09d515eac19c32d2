"""The ``blob`` detector: the ground vehicles by colour and shape, with no identity."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from alligatr.api import Detection, Frame
from alligatr.perception.detectors.windows import Window, clip_windows, usable_image

_FRACTION = {"x-quantity": "number", "x-min": 0.0, "x-max": 1.0}


class BlobDetector:
    """Vehicles as body-coloured rectangles carrying a pale marker panel.

    One HSV conversion per frame (or per search window), then two masks: the body colours
    (``hue_ranges`` with ``min_saturation`` and ``min_value``) and the pale panel
    (saturation at most ``panel_max_saturation``, value at least ``panel_min_value``: the
    marker's white quiet zone). Their union's outer contours (``cv2.findContours``) are the
    candidates, so the marker's black cells, a hole inside the panel, do not split a body.
    A candidate is kept when

    - its area (the outer contour's, holes included) is within ``min_area_px`` to
      ``max_area_px``: a mission derives these from its altitude band, the vehicles' size and
      the camera (:func:`area_limits_px`), so decoys that are too small or too large go;
    - its ``cv2.minAreaRect`` has an aspect ratio up to ``max_aspect`` (long strips go) and it
      fills at least ``min_rectangularity`` of that rectangle (discs fill pi/4 of theirs);
    - it is at least ``min_solidity`` of its convex hull;
    - between ``min_panel_fraction`` and ``max_panel_fraction`` of its area is not body
      colour (the panel and the marker): a disc or rectangle of body colour alone goes, as
      does a pale patch with no body around it.

    A candidate cut by a search window's edge (inside the image) is dropped: its window is
    too small or misplaced. The centroid is the outer contour's (polygon moments), shifted to
    corner-origin pixels; the confidence is the product of the rectangularity, the
    solidity and ``exp(-|log(aspect / body_aspect)|)``.

    Args:
        params: As :attr:`params_schema`, in SI (hues in radians, from 0 at red through green
            at 2 pi / 3; a range whose start exceeds its end wraps through red).
    """

    description: ClassVar[str] = (
        "Ground vehicles by body colour (HSV) and shape, with the marker panel: area, aspect, "
        "rectangularity and solidity gates; no identity.")
    params_schema: ClassVar[Mapping[str, Any]] = {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "hue_ranges": {
                "type": "array", "minItems": 1,
                "items": {"type": "array", "prefixItems": [{"x-quantity": "angle"},
                                                           {"x-quantity": "angle"}],
                          "minItems": 2, "maxItems": 2},
                "default": [["-15 deg", "15 deg"], ["195 deg", "235 deg"]],
                "description": "The body colours' hue ranges, [from, to] each; a range that "
                               "starts above its end (or below 0) wraps through red."},
            "min_saturation": {**_FRACTION, "default": 0.3,
                               "description": "Least saturation of a body pixel, 0 to 1."},
            "min_value": {**_FRACTION, "default": 0.2,
                          "description": "Least value (brightness) of a body pixel, 0 to 1."},
            "panel_max_saturation": {**_FRACTION, "default": 0.3,
                                     "description": "Most saturation of a panel pixel."},
            "panel_min_value": {**_FRACTION, "default": 0.6,
                                "description": "Least value of a panel pixel, 0 to 1."},
            "min_area_px": {"x-quantity": "number", "x-min": 1, "default": 100,
                            "description": "Least body area, square pixels (from the altitude "
                                           "band, vehicle size and camera: area_limits_px)."},
            "max_area_px": {"x-quantity": "number", "x-min": 1, "default": 50000,
                            "description": "Largest body area, square pixels."},
            "body_aspect": {"x-quantity": "number", "x-min": 1, "default": 1.333,
                            "description": "The body's length over its width."},
            "max_aspect": {"x-quantity": "number", "x-min": 1, "default": 2.2,
                           "description": "Largest aspect ratio of a body's minAreaRect."},
            "min_rectangularity": {**_FRACTION, "default": 0.82,
                                   "description": "Least fraction of its minAreaRect a body "
                                                  "fills."},
            "min_solidity": {**_FRACTION, "default": 0.85,
                             "description": "Least fraction of its convex hull a body fills."},
            "min_panel_fraction": {**_FRACTION, "default": 0.2,
                                   "description": "Least fraction of a body that is not body "
                                                  "colour (its marker panel)."},
            "max_panel_fraction": {**_FRACTION, "default": 0.85,
                                   "description": "Most fraction of a body that is not body "
                                                  "colour."},
            "coarse_search": {"type": "boolean", "default": True,
                              "description": "On a whole frame, find candidates on a half-size "
                                             "copy first and check only those at full size "
                                             "(about twice as fast; off: search every pixel)."},
        },
    }
    name: ClassVar[str] = "blob"

    def __init__(self, params: Mapping[str, Any]) -> None:
        def number(key: str, default: float) -> float:
            value = float(params.get(key, default))
            if not math.isfinite(value):
                raise ValueError(f"{key}={value!r} is not finite")
            return value

        raw = params.get("hue_ranges")
        ranges = ([(-math.radians(15), math.radians(15)),
                   (math.radians(195), math.radians(235))] if raw is None else
                  [(float(a), float(b)) for a, b in raw])
        if not ranges:
            raise ValueError("hue_ranges must hold at least one [from, to] range")
        #: OpenCV hue intervals (0 to 180, half degrees), inclusive, wrapped ranges split.
        self.hue_intervals: tuple[tuple[int, int], ...] = _hue_intervals(ranges)
        self.min_saturation = number("min_saturation", 0.3)
        self.min_value = number("min_value", 0.2)
        self.panel_max_saturation = number("panel_max_saturation", 0.3)
        self.panel_min_value = number("panel_min_value", 0.6)
        self.min_area_px = number("min_area_px", 100)
        self.max_area_px = number("max_area_px", 50000)
        self.body_aspect = number("body_aspect", 1.333)
        self.max_aspect = number("max_aspect", 2.2)
        self.min_rectangularity = number("min_rectangularity", 0.82)
        self.min_solidity = number("min_solidity", 0.85)
        self.min_panel_fraction = number("min_panel_fraction", 0.2)
        self.max_panel_fraction = number("max_panel_fraction", 0.85)
        self.coarse_search = bool(params.get("coarse_search", True))
        if not 0 < self.min_area_px <= self.max_area_px:
            raise ValueError(f"need 0 < min_area_px <= max_area_px; got {self.min_area_px} "
                             f"and {self.max_area_px}")

    def detect(self, frame: Frame, windows: Sequence[Window] | None = None) -> list[Detection]:
        """The vehicles in ``frame``, or only in ``windows`` (``(x, y, w, h)`` each).

        A vehicle seen in two overlapping windows is reported once. An image that is not a
        non-empty ``H x W x 3`` uint8 (BGR) array gives no detections.
        """
        image: Any = getattr(frame, "image", None)
        if not usable_image(image, (3,)):
            return []
        import cv2

        height, width = image.shape[:2]
        if windows is None and self.coarse_search and min(width, height) >= _COARSE_MIN_SIDE:
            try:
                windows = self._candidates(cv2, image)
            except cv2.error:
                return []
        out: list[Detection] = []
        for win in clip_windows(windows, width, height):
            try:
                found = self._search(cv2, image, win, width, height)
            except cv2.error:
                continue
            for u, v, conf, area in found:
                if any(abs(d.u_px - u) < 2 and abs(d.v_px - v) < 2 for d in out):
                    continue
                out.append(Detection(u_px=u, v_px=v, confidence=conf,
                                     time_s=float(frame.time_s), sensor=str(frame.sensor),
                                     area_px=area))
        return out

    def masks(self, bgr: Any) -> tuple[Any, Any]:
        """The body-colour mask and the union of it with the panel mask (uint8, 0 or 255).

        Exactly ``cv2.inRange`` of the HSV image with the body's and the panel's bounds, but
        channel by channel: OpenCV's three-channel ``inRange`` costs as much as the HSV
        conversion itself (about 1 ms at 1280 x 720 here, for each hue interval), its
        one-channel threshold and a 256-entry hue table a twentieth of that.
        """
        import cv2

        hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
        h, s, v = cv2.split(hsv)
        s_min, v_min = round(255 * self.min_saturation), round(255 * self.min_value)
        s_max = round(255 * self.panel_max_saturation)
        v_panel = round(255 * self.panel_min_value)
        body = cv2.LUT(h, self._hue_table())
        body = cv2.bitwise_and(body, cv2.threshold(s, s_min - 1, 255, cv2.THRESH_BINARY)[1],
                               dst=body)
        body = cv2.bitwise_and(body, cv2.threshold(v, v_min - 1, 255, cv2.THRESH_BINARY)[1],
                               dst=body)
        panel = cv2.threshold(s, s_max, 255, cv2.THRESH_BINARY_INV)[1]
        panel = cv2.bitwise_and(panel, cv2.threshold(v, v_panel - 1, 255, cv2.THRESH_BINARY)[1],
                                dst=panel)
        return body, cv2.bitwise_or(body, panel, dst=panel)

    def _hue_table(self) -> Any:
        """255 for the OpenCV hues (0 to 179) inside ``hue_intervals``, 0 for the others."""
        table = getattr(self, "_hue_lut", None)
        if table is None:
            import numpy as np

            table = np.zeros(256, dtype=np.uint8)
            for lo, hi in self.hue_intervals:
                table[lo:hi + 1] = 255
            self._hue_lut = table
        return table

    def _candidates(self, cv2: Any, image: Any) -> list[Window]:
        """Full-size windows around the blobs of a half-size copy that could be vehicles.

        The copy averages 2 x 2 pixels (``INTER_AREA``), which can break a small body's mask
        in two (its marker's cells turn grey), so its union mask is dilated by a pixel before
        its outer contours are taken. Those whose area, scaled back, is within an eighth of
        the least to half the largest body area are candidates; each window gets a margin of
        half its size (at least :data:`_COARSE_PAD_PX`) and windows that overlap are merged,
        so that the full-size search sees each body whole.
        """
        height, width = image.shape[:2]
        small = cv2.resize(image, (width // 2, height // 2), interpolation=cv2.INTER_AREA)
        _, union = self.masks(small)
        union = cv2.dilate(union, _kernel3())
        contours, _ = cv2.findContours(union, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        lo, hi = self.min_area_px / 8.0, self.max_area_px / 2.0  # in half-size pixels
        boxes: list[list[int]] = []
        for contour in contours:
            bx, by, bw, bh = cv2.boundingRect(contour)
            if bw * bh < lo or float(cv2.contourArea(contour)) > hi:
                continue
            pad = max(_COARSE_PAD_PX, max(bw, bh))
            boxes.append([2 * bx - pad, 2 * by - pad, 2 * (bx + bw) + pad, 2 * (by + bh) + pad])
        return [(x0, y0, x1 - x0, y1 - y0) for x0, y0, x1, y1 in _merged(boxes)]

    def _search(self, cv2: Any, image: Any, win: Window, width: int,
                height: int) -> list[tuple[float, float, float, float]]:
        import numpy as np

        x, y, w, h = win
        crop = image if (w, h) == (width, height) else image[y:y + h, x:x + w]
        body, union = self.masks(crop)
        contours, _ = cv2.findContours(union, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        # Edges of the window that are not the image's: a blob touching one is cut.
        left, top = x > 0, y > 0
        right, bottom = x + w < width, y + h < height
        found: list[tuple[float, float, float, float]] = []
        for contour in contours:
            if len(contour) < 4:
                continue
            area = float(cv2.contourArea(contour))
            # The contour runs through the boundary pixels' centres: about half a pixel of
            # the perimeter is outside it.
            full = area + 0.5 * float(cv2.arcLength(contour, True))
            if not self.min_area_px <= full <= self.max_area_px or area <= 0:
                continue
            bx, by, bw, bh = cv2.boundingRect(contour)
            if (left and bx == 0) or (top and by == 0) or (right and bx + bw >= w) \
                    or (bottom and by + bh >= h):
                continue
            (_, _), (rw, rh), _ = cv2.minAreaRect(contour)
            # minAreaRect also runs through pixel centres: grow it by a pixel each way.
            rw, rh = rw + 1.0, rh + 1.0
            aspect = max(rw, rh) / max(min(rw, rh), 1e-9)
            if aspect > self.max_aspect:
                continue
            rectangularity = min(1.0, full / (rw * rh))
            if rectangularity < self.min_rectangularity:
                continue
            hull = float(cv2.contourArea(cv2.convexHull(contour)))
            solidity = min(1.0, area / hull) if hull > 0 else 0.0
            if solidity < self.min_solidity:
                continue
            inside = np.zeros((bh, bw), dtype=np.uint8)
            cv2.drawContours(inside, [contour], 0, 255, cv2.FILLED, offset=(-bx, -by))
            filled = cv2.countNonZero(inside)
            coloured = cv2.countNonZero(cv2.bitwise_and(inside, body[by:by + bh, bx:bx + bw]))
            panel = 1.0 - coloured / max(filled, 1)
            if not self.min_panel_fraction <= panel <= self.max_panel_fraction:
                continue
            m = cv2.moments(contour)
            if m["m00"] <= 0:
                continue
            u = m["m10"] / m["m00"] + x + 0.5
            v = m["m01"] / m["m00"] + y + 0.5
            fit = math.exp(-abs(math.log(aspect / self.body_aspect)))
            found.append((float(u), float(v), float(rectangularity * solidity * fit), full))
        return found


#: A whole frame smaller than this (either side, pixels) is searched at full size only.
_COARSE_MIN_SIDE = 64
#: The least margin around a coarse candidate's window, full-size pixels.
_COARSE_PAD_PX = 6


def _kernel3() -> Any:
    import numpy as np

    return np.ones((3, 3), dtype=np.uint8)


def _merged(boxes: list[list[int]]) -> list[list[int]]:
    """Boxes ``[x0, y0, x1, y1]`` with every overlapping pair replaced by their union."""
    out: list[list[int]] = []
    for box in sorted(boxes):
        merged = True
        while merged:
            merged = False
            for other in out:
                if (box[0] < other[2] and other[0] < box[2] and box[1] < other[3]
                        and other[1] < box[3]):
                    out.remove(other)
                    box = [min(box[0], other[0]), min(box[1], other[1]),
                           max(box[2], other[2]), max(box[3], other[3])]
                    merged = True
                    break
        out.append(box)
    return out


def _hue_intervals(ranges: Sequence[tuple[float, float]]) -> tuple[tuple[int, int], ...]:
    """Hue ranges in radians as OpenCV's inclusive hue intervals (0 to 179), wraps split."""
    out: list[tuple[int, int]] = []
    for lo_rad, hi_rad in ranges:
        if not (math.isfinite(lo_rad) and math.isfinite(hi_rad)):
            raise ValueError(f"hue range ({lo_rad}, {hi_rad}) is not finite")
        lo = math.degrees(lo_rad) % 360.0 / 2.0
        hi = math.degrees(hi_rad) % 360.0 / 2.0
        if math.degrees(hi_rad - lo_rad) >= 360.0:
            out.append((0, 179))
        elif lo <= hi:
            out.append((math.ceil(lo), math.floor(hi)))
        else:  # through red: lo to 179 and 0 to hi
            out += [(math.ceil(lo), 179), (0, math.floor(hi))]
    return tuple((a, b) for a, b in out if a <= b)


def area_limits_px(camera: Any, altitude_band_m: tuple[float, float],
                   body_size_m: tuple[float, float], *, margin: float = 1.6,
                   max_tilt_rad: float = 0.0) -> tuple[float, float]:
    """``(min_area_px, max_area_px)`` of a vehicle's body seen from an altitude band.

    Looking straight down at flat ground, a camera sees ``fx fy / altitude^2`` square pixels
    per square metre all over the image; a tilt of up to ``max_tilt_rad`` shrinks that on the
    far side, covered by shrinking the minimum by ``cos(max_tilt_rad)^3``. ``margin`` widens
    both ends (blur, pixelation, a vehicle's roof standing above the ground).

    Args:
        camera: A :class:`~alligatr.perception.camera.CameraModel` (``fx``, ``fy``).
        altitude_band_m: The lowest and highest camera height above the ground.
        body_size_m: The body's length and width.
        margin: Divides the smallest area and multiplies the largest.
        max_tilt_rad: The largest roll or pitch expected.
    """
    lo, hi = sorted(float(a) for a in altitude_band_m)
    area_m2 = float(body_size_m[0]) * float(body_size_m[1])
    per_m2 = float(camera.fx) * float(camera.fy)
    tilt = math.cos(max_tilt_rad) ** 3
    return (area_m2 * per_m2 / hi**2 * tilt / margin, area_m2 * per_m2 / lo**2 * margin)
