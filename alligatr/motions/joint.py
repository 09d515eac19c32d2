"""Joint localization: ``joint``, every estimated target in one footprint, from low."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

from alligatr.api import MotionContext, Setpoint
from alligatr.geometry import wrap_angle
from alligatr.mission.model import Sensor
from alligatr.mission.schema import quantity_property as _quantity
from alligatr.motions.common import (
    XY,
    Motion,
    estimate,
    horizontal_distance,
    params_object,
    sensor_property,
)

JointStage = Literal["rise", "spin", "descend"]

# Joint's rise counts as done within this height of the top of the band: the band is metres
# deep and the autopilot's altitude hold wanders by decimetres, so 1 m is reached but tight.
_VERTICAL_TOLERANCE_M = 1.0

# Joint's yaw: the yaws tried over the half turn (3 degrees apart) before a golden-section
# search, and how close to the best altitude (or ground left) counts as equally good.
_YAW_STEPS = 60
_YAW_TOLERANCE_M = 0.5
# Joint's descent: the share of climb_step it comes down by on a tick with every target in view.
_SETTLE_SHARE = 0.2
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_GOLDEN_ITERATIONS = 12


def _estimates(ctx: MotionContext) -> list[tuple[XY, bool]]:
    """Every target's estimate with whether it is in view, in pursuit order."""
    out: list[tuple[XY, bool]] = []
    for view in ctx.targets.values():
        xy = estimate(view)
        if xy is not None:
            out.append((xy, view.in_view))
    return out


def _image_spread(points: Sequence[XY], yaw_rad: float) -> tuple[float, float]:
    """The half-sizes along image x and y of the points' bounding box at ``yaw_rad``."""
    cos_y, sin_y = math.cos(yaw_rad), math.sin(yaw_rad)
    x0, y0 = points[0]
    lo_a = hi_a = x0 * cos_y + y0 * sin_y
    lo_b = hi_b = -x0 * sin_y + y0 * cos_y
    for x, y in points[1:]:
        a = x * cos_y + y * sin_y
        b = -x * sin_y + y * cos_y
        if a < lo_a:
            lo_a = a
        elif a > hi_a:
            hi_a = a
        if b < lo_b:
            lo_b = b
        elif b > hi_b:
            hi_b = b
    return (hi_a - lo_a) / 2.0, (hi_b - lo_b) / 2.0


def _image_extents(points: Sequence[XY], yaw_rad: float) -> tuple[XY, float, float]:
    """The points' bounding box in the image frame of a camera yawed ``yaw_rad``.

    Returns:
        The box's centre (x, y) in the field frame and its half-sizes along image x and y,
        metres.
    """
    cos_y, sin_y = math.cos(yaw_rad), math.sin(yaw_rad)
    a = [x * cos_y + y * sin_y for x, y in points]     # along image x
    b = [-x * sin_y + y * cos_y for x, y in points]    # along image y
    mid_a, mid_b = (max(a) + min(a)) / 2.0, (max(b) + min(b)) / 2.0
    centre = (mid_a * cos_y - mid_b * sin_y, mid_a * sin_y + mid_b * cos_y)
    return centre, (max(a) - min(a)) / 2.0, (max(b) - min(b)) / 2.0


class Joint(Motion):
    """Joint localization: see every estimated target at once, from as low as possible.

    Stages (report 2.3.4), in ``stage``:

    - ``rise``: to the top of the band over the centre of the estimates, at the yaw from
      which the footprint holds them all lowest (not always the long axis along the line
      between them: towards the diagonal is lower, see :meth:`_fitted_yaw`).
      Once there (within ``tolerance`` horizontally and 1 m vertically), ``descend`` if every
      estimated target is in view, else ``spin``.
    - ``spin``: turn at ``yaw_rate``, counter-clockwise, until every estimated target is in
      view, then ``descend``.
    - ``descend``: to the lowest altitude, within the band, at which every estimate with
      ``margin`` of ground around it lies inside the footprint at that yaw; stays. A
      tick on which some target is out of view raises that altitude by ``climb_step`` (an
      altimeter that reads high puts the camera lower than the drone believes, and a target
      may have driven off), and a tick with all in view lowers it by a fifth of that (a
      footprint that lost a target once will again, so it comes back down slowly); at the
      top of the band with some target unseen for ``patience`` (seen now and then is enough:
      near the edge of the footprint a target flickers), ``spin`` again.

    The altimeter's declared error (:attr:`~alligatr.mission.model.Field.flying_band_m`) keeps
    it inside the band: ``rise`` and ``spin`` fly that far below the top whenever the
    estimates fit in the footprint from there (only targets further apart, or a full turn of
    ``spin`` that did not find them all, need the very top), and ``descend`` stays that far
    above the bottom; climbing to find a target lost from view may still take it to the top.

    The centre is that of the estimates' bounding box in the image frame, which for two
    targets is their midpoint. With fewer than two estimates, hover at the top of the band
    over the one estimate, or the field's centre; the stage waits.

    Attributes:
        stage: ``rise``, ``spin`` or ``descend``.
    """

    description = "Rise, spin until every target is in view, then descend as low as that allows."
    params_schema = params_object({
        "sensor": sensor_property("whose footprint must hold every target"),
        "margin": _quantity("length", "Ground kept between a target and the footprint's edge.",
                            default="3 m", minimum=0.0),
        "yaw_rate": _quantity("angular rate", "Turn rate while spinning to find the targets.",
                              default="20 deg/s", above=0.0, maximum=math.radians(1080),
                              usual=(None, math.radians(90)),
                              why="ArduCopter's yaw rate (ATC_RATE_Y_MAX) goes to 1080 deg/s; "
                              "a camera turning faster than 90 deg/s blurs its frames"),
        "tolerance": _quantity("length", "Horizontal distance at which the point over the "
                               "targets counts as reached.", default="1 m", above=0.0),
        "climb_step": _quantity("length", "How much higher to go, per tick, while a target is "
                                "out of view during the descent.", default="0.5 m",
                                minimum=0.0),
        "patience": _quantity("time", "How long a target may stay out of view at the top of "
                              "the band before spinning to find it again.", default="5 s",
                              minimum=0.0),
    }, "sensor")
    _entry_point = "joint"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._margin_m = float(params["margin"])
        self._yaw_rate_radps = float(params["yaw_rate"])
        self._tolerance_m = float(params["tolerance"])
        self._climb_step_m = float(params.get("climb_step", 0.5))
        self._patience_s = float(params.get("patience", 5.0))
        self._stage: JointStage = "rise"
        self._spin_yaw_rad = 0.0
        self._extra_m = 0.0
        self._unseen_s: dict[str, float] = {}
        self._spun_rad = 0.0  # turned in this spin
        self._to_top = False  # the flying band's top was not enough: use the band's

    @property
    def stage(self) -> JointStage:
        """The current stage: ``rise``, ``spin`` or ``descend``."""
        return self._stage

    def _reset(self, ctx: MotionContext) -> None:
        self._stage = "rise"
        self._extra_m = 0.0
        self._unseen_s = {}
        self._spun_rad = 0.0
        self._to_top = False

    def _setpoint(self, ctx: MotionContext, dt_s: float) -> Setpoint:
        field = ctx.field
        floor_m, flying_top_m = field.flying_band_m
        top_m = field.altitude_max_m
        seen = _estimates(ctx)
        points = [xy for xy, _ in seen]
        if len(points) < 2:
            x, y = points[0] if points else field.center_m
            return Setpoint(x, y, flying_top_m)
        sensor = self._sensor(ctx)
        yaw_rad = self._fitted_yaw(points, sensor, top_m, ctx.drone.yaw_rad)
        centre, half_x_m, half_y_m = _image_extents(points, yaw_rad)
        all_in_view = all(in_view for _, in_view in seen)
        # The footprint's half-size along each image axis is altitude * tan(fov / 2); each
        # axis needs the estimates' half-spread plus the margin, so the higher need wins.
        tan_x, tan_y = (math.tan(f / 2.0) for f in sensor.fov_rad)
        need_m = max((half_x_m + self._margin_m) / tan_x, (half_y_m + self._margin_m) / tan_y)
        # Rise and spin inside the flying band (the altimeter's error below the top) when the
        # estimates fit under it; only targets further apart need the band's very top.
        # A full turn there without every target in view (an altimeter reading high puts the
        # camera lower than planned) sends it to the top.
        rise_m = flying_top_m if need_m <= flying_top_m and not self._to_top else top_m
        if self._stage == "rise":
            if (horizontal_distance(ctx, centre) <= self._tolerance_m
                    and abs(ctx.drone.z_m - rise_m) <= _VERTICAL_TOLERANCE_M):
                self._stage = "descend" if all_in_view else "spin"
                self._spin_yaw_rad, self._spun_rad = yaw_rad, 0.0
        elif self._stage == "spin":
            if all_in_view:
                self._stage = "descend"
                self._unseen_s = {}
            else:
                self._spin_yaw_rad = wrap_angle(self._spin_yaw_rad + self._yaw_rate_radps * dt_s)
                self._spun_rad += self._yaw_rate_radps * dt_s
                if self._spun_rad >= 2.0 * math.pi and rise_m < top_m:
                    self._to_top, self._stage = True, "rise"
        if self._stage == "spin":
            return Setpoint(*centre, rise_m, yaw_rad=self._spin_yaw_rad)
        if self._stage == "rise":
            return Setpoint(*centre, rise_m, yaw_rad=yaw_rad)
        unseen = self._unseen_s
        for name, view in ctx.targets.items():
            if view.has_estimate:
                unseen[name] = 0.0 if view.in_view else unseen.get(name, 0.0) + dt_s
        if all_in_view:
            self._extra_m = max(0.0, self._extra_m - _SETTLE_SHARE * self._climb_step_m)
        else:
            self._extra_m += self._climb_step_m
            if (need_m + self._extra_m >= top_m
                    and max(unseen.values(), default=0.0) >= self._patience_s):
                self._stage, self._spin_yaw_rad, self._spun_rad = "spin", yaw_rad, 0.0
                self._extra_m = 0.0
                self._unseen_s = {}
                return Setpoint(*centre, rise_m, yaw_rad=yaw_rad)
        self._extra_m = min(self._extra_m, max(0.0, top_m - need_m))
        altitude_m = min(max(need_m + self._extra_m, floor_m), top_m)
        return Setpoint(*centre, altitude_m, yaw_rad=yaw_rad)

    def _fitted_yaw(self, points: Sequence[XY], sensor: Sensor, top_m: float,
                    current_rad: float) -> float:
        """The yaw from which the footprint holds every estimate, with margin, lowest.

        The footprint's half-sizes grow with altitude by the tangents of the half fields of
        view, so at each yaw the need is the higher of the two axes' ``(half-spread + margin)
        / tangent``. Laying two targets along the long axis is not the best: turning the line
        towards the diagonal uses the short axis too, and brings the drone lower (for 20 m
        apart and a 3 m margin on the primary camera, about 21 degrees off the long axis and
        5 % lower). When no yaw fits them below the top of the band, the one that leaves the
        most ground around them at the top: two targets too far apart for the long axis often
        fit along the diagonal. A grid of :data:`_YAW_STEPS` over the half turn (the footprint
        is symmetric), then a golden-section search within a step of the chosen grid point: of the
        grid's local optima within :data:`_YAW_TOLERANCE_M` of the best, the one nearest the
        drone's heading, so noisy estimates never flip it between mirror-image optima.
        """
        tan_x, tan_y = (math.tan(f / 2.0) for f in sensor.fov_rad)
        margin_m = self._margin_m

        def need(yaw_rad: float) -> float:
            half_x, half_y = _image_spread(points, yaw_rad)
            return max((half_x + margin_m) / tan_x, (half_y + margin_m) / tan_y)

        def crowding(yaw_rad: float) -> float:  # minus the ground left at the top
            half_x, half_y = _image_spread(points, yaw_rad)
            return -min(top_m * tan_x - half_x, top_m * tan_y - half_y)

        step = math.pi / _YAW_STEPS
        grid = [k * step for k in range(_YAW_STEPS)]
        values = [need(y) for y in grid]
        cost = need
        if min(values) > top_m:
            cost = crowding
            values = [crowding(y) for y in grid]
        best = min(values)
        n = len(values)
        k = min((k for k, v in enumerate(values) if v <= best + _YAW_TOLERANCE_M
                 and v <= values[k - 1] and v <= values[(k + 1) % n]),
                key=lambda k: abs(wrap_angle(2.0 * (grid[k] - current_rad))))
        lo, hi = grid[k] - step, grid[k] + step
        for _ in range(_GOLDEN_ITERATIONS):
            a, b = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
            if cost(a) <= cost(b):
                hi = b
            else:
                lo = a
        yaw_rad = wrap_angle((lo + hi) / 2.0)
        if abs(wrap_angle(yaw_rad - current_rad)) > math.pi / 2.0:
            yaw_rad = wrap_angle(yaw_rad + math.pi)
        return yaw_rad
