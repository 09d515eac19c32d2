"""An expanding square search (IAMSAR) motion primitive for alligatr, through an entry point.

The expanding square is the search pattern of the IAMSAR manual for a target lost near a
known position, the datum: starting over it, the drone flies legs of ``d, d, 2d, 2d, 3d, 3d,
...`` turning 90 degrees after each, so that the track spirals outwards in squares ``d``
apart, where ``d`` is the track spacing. Here ``d`` comes from the mission's camera (its
footprint's width at the search altitude, less the overlap), as for the built-in lawnmower,
or is given outright; the datum is the focus target's last estimate.

Frames and units: the field frame (ENU metres from the field's south-west corner, x east,
y north), radians from east, counter-clockwise; parameters arrive in SI units.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any, ClassVar, Protocol

from alligatr.api import MotionContext, ParamProblem, Setpoint
from alligatr.errors import PluginError
from alligatr.geometry import wrap_angle
from alligatr.mission.model import Field, Sensor
from alligatr.units import LENGTH, format_quantity

__all__ = ["EDGE_SLACK_M", "SETTLE_MPS", "ExpandingSquare", "square_waypoints"]

XY = tuple[float, float]

#: A waypoint beyond the field's edge, or this close to it, counts as reached this much
#: farther from the field's nearest point to it than ``tolerance``: the engine clamps every
#: setpoint to a point inside the geofence (a metre inside its sides, so 1.4 m from a corner),
#: so the drone stops short of such a waypoint and would otherwise never reach it.
EDGE_SLACK_M = 2.0
#: A waypoint counts as reached only once the drone's horizontal speed is below this: each
#: corner is flown, not cut, so the drone does not carry its speed (metres of braking at
#: 5 m/s) past a corner at the fence and out of the field while it turns onto the next leg.
SETTLE_MPS = 0.5
# Slack for comparing lengths that went through unit conversion (as the built-ins do).
_EPS_M = 1e-9
_NAME = "expanding_square"


class _MissionView(Protocol):
    """The part of a mission that ``check`` reads (a Mission has it)."""

    @property
    def field(self) -> Field: ...

    @property
    def sensors(self) -> Mapping[str, Sensor]: ...


def square_waypoints(datum: XY, spacing_m: float, legs: int, heading_rad: float = 0.0,
                     clockwise: bool = True) -> list[XY]:
    """The corners of an expanding square: the datum, then the end of each leg.

    Leg ``k`` (from 1) is ``ceil(k / 2) * spacing_m`` long; the first points along
    ``heading_rad`` and each turns 90 degrees from the one before, to the right when
    ``clockwise`` (seen from above). The turns are exact: the direction is rotated by swapping
    its components, so a heading of 0 gives corners on a grid of ``spacing_m``.

    Returns:
        ``legs + 1`` points (x, y): ``datum`` first.
    """
    x, y = datum
    ux, uy = math.cos(heading_rad), math.sin(heading_rad)
    points = [(x, y)]
    for k in range(1, legs + 1):
        length = ((k + 1) // 2) * spacing_m
        x, y = x + length * ux, y + length * uy
        points.append((x, y))
        ux, uy = (uy, -ux) if clockwise else (-uy, ux)
    return points


class ExpandingSquare:
    """Fly an expanding square search about a datum, then start over from the datum.

    On ``start`` the pattern is built (see ``waypoints``): the datum, then ``max_legs`` legs
    of ``spacing, spacing, 2 spacing, 2 spacing, ...``, the first along ``heading`` and each
    turned 90 degrees (``direction``). Each step flies to the current waypoint and moves on
    once the drone is within ``tolerance`` of it horizontally and has slowed below
    ``SETTLE_MPS`` (one waypoint per tick at most); after the last leg it flies back to the
    datum and starts over.

    The datum is fixed at ``start``: with ``datum: focus``, the focus target's estimate then
    (the last one, for a target just lost), or the drone's position when there is none; with
    ``datum: here``, the drone's position. The spacing is ``spacing`` if given, else the
    width of ``sensor``'s footprint at ``altitude`` (its wider image axis, which the yaw puts
    across each leg, as the lawnmower does) times ``1 - overlap``. With a sensor the setpoint's
    yaw turns with each leg; without one it is left alone.

    The legs grow past the field quickly; the engine clamps the setpoints to the geofence, and a
    waypoint beyond the field counts as reached at the field's edge (``EDGE_SLACK_M``).

    ``uses_focus`` is True (the registry reads it from the class, not an instance): a phase
    that flies this primitive with ``datum: here`` where no focus is set still gets W203.

    Attributes:
        waypoints: The (x, y) waypoints, datum first (empty before ``start``).
        waypoint_index: The index of the waypoint being flown to.
        datum: The datum (x, y), or None before ``start``.
        spacing_m: The track spacing in use, or None before ``start``.
    """

    description: ClassVar[str] = (
        "Expanding square search (IAMSAR) about the focus target's last estimate.")
    params_schema: ClassVar[Mapping[str, Any]] = {
        "type": "object",
        "properties": {
            "altitude": {"x-quantity": "length", "x-exclusive-min": 0.0,
                         "description": "Altitude of the search."},
            "spacing": {"x-quantity": "length", "x-exclusive-min": 0.0,
                        "description": "Track spacing: the first two legs' length and the "
                        "distance between neighbouring tracks; absent: the sensor's footprint "
                        "width at the altitude, times 1 - overlap."},
            "sensor": {"type": "string", "minLength": 1,
                       "description": "The sensor (a name under sensors:) whose footprint "
                       "sets the spacing and whose wide axis is yawed across each leg."},
            "overlap": {"x-quantity": "number", "default": 0.2, "x-min": 0.0, "x-max": 0.9,
                        "description": "Fraction of the footprint's width that neighbouring "
                        "tracks share, from 0 to 0.9 (with sensor and no spacing)."},
            "speed": {"x-quantity": "speed", "x-exclusive-min": 0.0,
                      "description": "Speed limit along the legs; absent: the vehicle's "
                      "default."},
            "datum": {"enum": ["focus", "here"], "default": "focus",
                      "description": "focus: about the focus target's last estimate (the "
                      "drone's position without one); here: about the drone's position when "
                      "the phase starts."},
            "max_legs": {"type": "integer", "minimum": 1, "maximum": 1000, "default": 12,
                         "description": "Legs flown before starting over from the datum."},
            "heading": {"x-quantity": "angle", "default": "0 deg",
                        "description": "Direction of the first leg, from east, "
                        "counter-clockwise."},
            "direction": {"enum": ["cw", "ccw"], "default": "cw",
                          "description": "cw: turn right after each leg, as in IAMSAR's "
                          "diagrams; ccw: turn left (seen from above)."},
            "tolerance": {"x-quantity": "length", "x-exclusive-min": 0.0, "default": "1 m",
                          "description": "Horizontal distance at which a waypoint counts as "
                          "reached."},
        },
        "required": ["altitude"],
        "additionalProperties": False,
    }
    # Flies about the focus target's estimate: validate warns (W203) where a phase flying it
    # can be entered before a focus is set.
    uses_focus: ClassVar[bool] = True

    def __init__(self, params: Mapping[str, Any]) -> None:
        self._altitude_m = float(params["altitude"])
        spacing = params.get("spacing")
        self._spacing_param_m = None if spacing is None else float(spacing)
        sensor = params.get("sensor")
        self._sensor_name = None if sensor is None else str(sensor)
        self._overlap = float(params["overlap"])
        speed = params.get("speed")
        self._speed_mps = None if speed is None else float(speed)
        self._datum_mode = str(params["datum"])
        self._max_legs = int(params["max_legs"])
        self._heading_rad = float(params["heading"])
        self._clockwise = params["direction"] == "cw"
        self._tolerance_m = float(params["tolerance"])
        self._started = False
        self._waypoints: list[XY] = []
        self._yaws: list[float | None] = []
        self._index = 0
        self._datum: XY | None = None
        self._spacing_m: float | None = None

    # -- read-only state, for tests and displays

    @property
    def waypoints(self) -> list[XY]:
        """The pattern's (x, y) waypoints, datum first (a copy)."""
        return list(self._waypoints)

    @property
    def waypoint_index(self) -> int:
        """The index in ``waypoints`` of the waypoint being flown to."""
        return self._index

    @property
    def datum(self) -> XY | None:
        """The datum the pattern is centred on, or None before ``start``."""
        return self._datum

    @property
    def spacing_m(self) -> float | None:
        """The track spacing, metres, or None before ``start``."""
        return self._spacing_m

    # -- validate

    def check(self, mission: _MissionView) -> list[ParamProblem]:
        """An altitude outside the band, an unknown sensor (E204), or no way to a spacing.

        Called by ``validate``, offline; reads only ``mission.field`` and ``mission.sensors``.
        """
        problems: list[ParamProblem] = []
        f = mission.field
        low, high = f.altitude_min_m, f.altitude_max_m
        if not low - _EPS_M <= self._altitude_m <= high + _EPS_M:
            where = "above the band's top" if self._altitude_m > high else (
                "below the band's bottom")
            bound = high if self._altitude_m > high else low
            problems.append(ParamProblem(
                "altitude", f"altitude {format_quantity(self._altitude_m, LENGTH)} is {where}, "
                f"{format_quantity(bound, LENGTH)}",
                f"choose an altitude from {format_quantity(low, LENGTH)} to "
                f"{format_quantity(high, LENGTH)}, the field's altitude band"))
        name = self._sensor_name
        if name is not None and name not in mission.sensors:
            problems.append(_unknown_sensor(name, list(mission.sensors)))
        if name is None and self._spacing_param_m is None:
            problems.append(ParamProblem(
                "spacing", "no track spacing: give spacing, or a sensor whose footprint sets it",
                "add spacing (such as spacing: 40 ft) or sensor (such as sensor: primary)"))
        return problems

    # -- the lifecycle

    def start(self, ctx: MotionContext) -> None:
        """Called when the phase is entered: fix the datum and build the pattern.

        Raises:
            PluginError: The sensor is not in ``ctx.sensors``, or there is neither a spacing
                nor a sensor (``check`` reports both beforehand).
        """
        sensor = self._sensor(ctx)
        yaw_offset: float | None = None
        if sensor is not None:
            along_x_m, along_y_m = sensor.footprint_m(self._altitude_m)
            wide_is_x = along_x_m >= along_y_m
            # The wide image axis goes across the leg: image x is the body's x (the yaw).
            yaw_offset = math.pi / 2.0 if wide_is_x else 0.0
        if self._spacing_param_m is not None:
            spacing_m = self._spacing_param_m
        elif sensor is not None:
            spacing_m = max(sensor.footprint_m(self._altitude_m)) * (1.0 - self._overlap)
        else:
            raise PluginError(f"{_NAME}: no spacing, and no sensor to derive it from",
                              kind="motions", name=_NAME)
        datum = (ctx.drone.x_m, ctx.drone.y_m)
        focus = ctx.focus_target
        if (self._datum_mode == "focus" and focus is not None and focus.x_m is not None
                and focus.y_m is not None):
            datum = (focus.x_m, focus.y_m)
        self._datum = datum
        self._spacing_m = spacing_m
        self._waypoints = square_waypoints(datum, spacing_m, self._max_legs,
                                           self._heading_rad, self._clockwise)
        self._yaws = [self._yaw(i, yaw_offset) for i in range(len(self._waypoints))]
        self._index = 0
        self._started = True

    def step(self, ctx: MotionContext) -> Setpoint:
        """Called every tick: the waypoint being flown to, moving on once it is reached.

        Starts the pattern first if ``start`` was not called.
        """
        if not self._started:
            self.start(ctx)
        if self._reached(ctx, self._waypoints[self._index]):
            self._index = (self._index + 1) % len(self._waypoints)
        x, y = self._waypoints[self._index]
        return Setpoint(x, y, self._altitude_m, yaw_rad=self._yaws[self._index],
                        speed_mps=self._speed_mps)

    def stop(self) -> None:
        """Called when the phase is left; the next ``start`` takes a new datum."""
        self._started = False

    # -- helpers

    def _sensor(self, ctx: MotionContext) -> Sensor | None:
        if self._sensor_name is None:
            return None
        sensor = ctx.sensors.get(self._sensor_name)
        if sensor is None:
            raise PluginError(f"{_NAME}: no sensor named {self._sensor_name!r} in the mission",
                              kind="motions", name=_NAME)
        return sensor

    def _yaw(self, index: int, offset: float | None) -> float | None:
        """The yaw flown towards waypoint ``index``: along its leg, plus ``offset``.

        Towards the datum (on the way in, and back after the last leg) it is the first leg's,
        ready for it. None without a sensor.
        """
        if offset is None:
            return None
        leg = max(index, 1)
        (x0, y0), (x1, y1) = self._waypoints[leg - 1], self._waypoints[leg]
        return wrap_angle(math.atan2(y1 - y0, x1 - x0) + offset)

    def _reached(self, ctx: MotionContext, waypoint: XY) -> bool:
        """Within ``tolerance`` of ``waypoint`` (see ``EDGE_SLACK_M``) and slowed down."""
        drone = ctx.drone
        if math.hypot(drone.vx_mps, drone.vy_mps) > SETTLE_MPS:
            return False
        f = ctx.field
        x, y = waypoint
        nx, ny = min(max(x, 0.0), f.width_m), min(max(y, 0.0), f.length_m)
        to_edge_m = min(x, y, f.width_m - x, f.length_m - y)
        slack_m = EDGE_SLACK_M if to_edge_m < EDGE_SLACK_M else 0.0
        return math.hypot(drone.x_m - nx, drone.y_m - ny) <= self._tolerance_m + slack_m


def _unknown_sensor(name: str, known: list[str]) -> ParamProblem:
    if not known:
        return ParamProblem("sensor", f"no sensor named {name!r}: the mission has none",
                            "declare the camera under sensors:", code="E204")
    close = difflib.get_close_matches(name, known, n=1)
    listing = f"sensors: {', '.join(known)}"
    hint = f"did you mean {close[0]!r}? {listing}" if close else listing
    return ParamProblem("sensor", f"no sensor named {name!r}", hint, code="E204")
