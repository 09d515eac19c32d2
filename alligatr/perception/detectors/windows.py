"""Shared by the detectors: checking a frame's image and clipping search windows.

Imports nothing heavy at module level; the helpers take numpy arrays but only look at their
attributes, so the layering of ``validate`` holds.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: A search window: ``(x, y, width, height)`` in whole pixels, from the top-left pixel.
Window = tuple[int, int, int, int]


def usable_image(image: Any, channels: Sequence[int]) -> bool:
    """True when ``image`` is a non-empty uint8 array of ``H x W`` or ``H x W x C``.

    ``channels`` lists the accepted ``C``; 1 stands for a 2-D (grey) image too.
    """
    shape = getattr(image, "shape", None)
    dtype = getattr(image, "dtype", None)
    if shape is None or dtype is None or str(dtype) != "uint8":
        return False
    if len(shape) == 2:
        ok = 1 in channels
    elif len(shape) == 3:
        ok = shape[2] in channels
    else:
        return False
    return bool(ok and shape[0] > 0 and shape[1] > 0)


def clip_windows(windows: Sequence[Sequence[float]] | None, width: int,
                 height: int) -> list[Window]:
    """The windows clipped to the image, empty ones dropped; the whole image for None."""
    if windows is None:
        return [(0, 0, width, height)]
    out: list[Window] = []
    for win in windows:
        try:
            x, y, w, h = (round(float(c)) for c in win)
        except (TypeError, ValueError):
            continue
        x0, y0 = max(0, x), max(0, y)
        x1, y1 = min(width, x + w), min(height, y + h)
        if x1 > x0 and y1 > y0:
            out.append((x0, y0, x1 - x0, y1 - y0))
    return out


def window_around(u_px: float, v_px: float, side_px: int, width: int,
                  height: int) -> Window:
    """A ``side_px`` square window centred on ``(u_px, v_px)``, clipped to the image."""
    half = side_px // 2
    x, y = round(u_px) - half, round(v_px) - half
    [win] = clip_windows([(x, y, side_px, side_px)], width, height) or [(0, 0, 0, 0)]
    return win
