"""Plane and box geometry in the field frame (ENU metres). Pure math, no mission types."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the field frame, metres."""

    x_min: float
    y_min: float
    z_min: float
    x_max: float
    y_max: float
    z_max: float

    def contains(self, x: float, y: float, z: float, tol: float = 1e-9) -> bool:
        """True if the point is inside the box (faces included, within ``tol`` metres)."""
        return (self.x_min - tol <= x <= self.x_max + tol
                and self.y_min - tol <= y <= self.y_max + tol
                and self.z_min - tol <= z <= self.z_max + tol)

    def clamp(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """The nearest point inside the box.

        A non-finite coordinate becomes the box's centre on that axis, so a NaN can never pass.
        """
        return (clamp_axis(x, self.x_min, self.x_max), clamp_axis(y, self.y_min, self.y_max),
                clamp_axis(z, self.z_min, self.z_max))


def clamp_axis(value: float, low: float, high: float) -> float:
    """``value`` limited to [low, high]; NaN and infinities map to the middle."""
    if not math.isfinite(value):
        return (low + high) / 2.0
    return min(max(value, low), high)


def wrap_angle(angle_rad: float) -> float:
    """``angle_rad`` wrapped to [-pi, pi); an angle already in range is returned exactly."""
    if -math.pi <= angle_rad < math.pi:
        return angle_rad
    wrapped = (angle_rad + math.pi) % (2.0 * math.pi) - math.pi
    # Rounding can land on +pi (or just outside) for inputs a hair below -pi.
    return wrapped if -math.pi <= wrapped < math.pi else -math.pi


def rect_corners(width_m: float, length_m: float) -> list[tuple[float, float]]:
    """The corners of the rectangle [0, width] x [0, length], counter-clockwise from (0, 0)."""
    return [(0.0, 0.0), (width_m, 0.0), (width_m, length_m), (0.0, length_m)]


def nearest(points: list[tuple[float, float]], x: float, y: float) -> tuple[float, float]:
    """The point of ``points`` nearest to (x, y); ties go to the earlier point."""
    return min(points, key=lambda p: (p[0] - x) ** 2 + (p[1] - y) ** 2)
