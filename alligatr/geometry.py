"""Plane and box geometry in the field frame (ENU metres). Pure math, no mission types.

:class:`FieldFrame` places the field frame on an autopilot's LOCAL_NED frame (north, east,
down): the MAVLink vehicle's one conversion, here so that it needs no pymavlink.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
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


# A mean resultant length this short is rounding: angles that cancel out (0 and pi).
_CANCELLED = 1e-12


def circular_mean(angles_rad: Iterable[float]) -> tuple[float, float] | None:
    """The mean direction of angles and their spread, or None for no angles.

    The mean is the direction of the sum of the angles' unit vectors, in [-pi, pi]; the spread
    is the circular standard deviation ``sqrt(-2 ln R)``, ``R`` the length of their mean
    (close to the ordinary standard deviation for angles close together, in radians;
    infinite for angles that cancel out, whose mean is then 0). Angles that are not finite
    are left out.
    """
    n, east, north = 0, 0.0, 0.0
    for angle in angles_rad:
        if math.isfinite(angle):
            n += 1
            east += math.cos(angle)
            north += math.sin(angle)
    if n == 0:
        return None
    resultant = min(math.hypot(east, north) / n, 1.0)  # rounding can reach past 1
    if resultant < _CANCELLED:
        return (0.0, math.inf)
    return (math.atan2(north, east), math.sqrt(-2.0 * math.log(resultant)))


def rect_corners(width_m: float, length_m: float) -> list[tuple[float, float]]:
    """The corners of the rectangle [0, width] x [0, length], counter-clockwise from (0, 0)."""
    return [(0.0, 0.0), (width_m, 0.0), (width_m, length_m), (0.0, length_m)]


def nearest(points: list[tuple[float, float]], x: float, y: float) -> tuple[float, float]:
    """The point of ``points`` nearest to (x, y); ties go to the earlier point."""
    return min(points, key=lambda p: (p[0] - x) ** 2 + (p[1] - y) ** 2)


@dataclass(frozen=True)
class FieldFrame:
    """The mission's field frame on the autopilot's LOCAL_NED frame: the one conversion.

    LOCAL_NED is north, east, down from the EKF origin; the field frame is x, y along the
    field's sides and z up, from its south-west corner (the mission's frame). ``origin`` is
    where the EKF origin lies in the field frame; ``heading_rad`` is the bearing of the
    field's y axis from true north, clockwise (0: the field's sides run north-south and
    east-west, its x axis east).

    Attributes:
        origin: The EKF origin's field coordinates ``(x, y)``, metres.
        heading_rad: The field's y axis, clockwise from north.
    """

    origin: tuple[float, float]
    heading_rad: float = 0.0

    def to_field(self, north_m: float, east_m: float, down_m: float
                 ) -> tuple[float, float, float]:
        """A LOCAL_NED point as field coordinates ``(x, y, z up)``."""
        dx, dy = self.vector_to_field(north_m, east_m)
        return self.origin[0] + dx, self.origin[1] + dy, -down_m

    def to_ned(self, x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
        """A field point as LOCAL_NED ``(north, east, down)`` from the EKF origin."""
        dx, dy = x_m - self.origin[0], y_m - self.origin[1]
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return dy * c - dx * s, dy * s + dx * c, -z_m

    def vector_to_field(self, north: float, east: float) -> tuple[float, float]:
        """A horizontal NED vector (a displacement, a velocity) along the field's axes."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return east * c - north * s, north * c + east * s

    def yaw_to_field(self, yaw_ned_rad: float) -> float:
        """A NED yaw (from north, clockwise) as a field yaw (from the x axis, counter-)."""
        return math.remainder(math.pi / 2.0 - yaw_ned_rad + self.heading_rad, 2.0 * math.pi)

    def yaw_to_ned(self, yaw_rad: float) -> float:
        """A field yaw as a NED yaw."""
        return math.remainder(math.pi / 2.0 - yaw_rad + self.heading_rad, 2.0 * math.pi)
