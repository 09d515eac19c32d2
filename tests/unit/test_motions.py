"""The built-in motion primitives: setpoints, tracked variables, checks and schemas."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from alligatr.api import DroneState, MotionContext, Setpoint, TargetView
from alligatr.errors import PluginError, Span
from alligatr.geometry import nearest, rect_corners, wrap_angle
from alligatr.mission.model import Field, Sensor
from alligatr.mission.schema import check_schema, resolve_params
from alligatr.motions import (
    Climb,
    GotoCenter,
    Hold,
    Joint,
    Lawnmower,
    Orbit,
    ReturnHome,
    Trail,
)
from alligatr.safety import FENCE_MARGIN_M, clamp, reachable_xy
from alligatr.sim.drone import SimDrone
from alligatr.validation import validate_text

FT = 0.3048
SIDE = 150 * FT  # 45.72 m
BOTTOM = 30 * FT  # 9.144 m
TOP = 60 * FT  # 18.288 m
SPAN = Span("t.yaml", 1, 1)
FIELD = Field(SIDE, SIDE, BOTTOM, TOP, (-30 * FT, -30 * FT), 30 * FT)
PRIMARY = Sensor("primary", (2304, 1296), (math.radians(102), math.radians(67)), 30.0,
                 (0.0, 0.0, 0.0), (), SPAN)
SECONDARY = Sensor("secondary", (2304, 1296), (math.radians(66), math.radians(41)), 30.0,
                   (0.0, 0.0, 0.0), (), SPAN)
# A camera mounted portrait: its wide axis is the image's y-axis.
PORTRAIT = Sensor("portrait", (1296, 2304), (math.radians(67), math.radians(102)), 30.0,
                  (0.0, 0.0, 0.0), (), SPAN)
SENSORS = {"primary": PRIMARY, "secondary": SECONDARY, "portrait": PORTRAIT}
MISSION = SimpleNamespace(field=FIELD, sensors={"primary": PRIMARY, "secondary": SECONDARY})

ALL_CLASSES = [Climb, GotoCenter, Lawnmower, Trail, Orbit, Hold, Joint, ReturnHome]
# Valid raw parameters for each class, as a mission writes them.
GOOD_PARAMS: dict[type[Any], dict[str, str]] = {
    Climb: {"altitude": "30 ft"},
    GotoCenter: {},
    Lawnmower: {"sensor": "primary"},
    Trail: {},
    Orbit: {"radius": "25 ft", "speed": "3 m/s", "altitude": "40 ft"},
    Hold: {},
    Joint: {"sensor": "primary"},
    ReturnHome: {"altitude": "40 ft"},
}


def build(cls: type[Any], **raw: str) -> Any:
    return cls(resolve_params(cls.params_schema, raw))


def target(name: str, xy: tuple[float, float] | None = None, *, velocity: tuple[float, float]
           = (0.0, 0.0), in_view: bool = False) -> TargetView:
    x, y = xy if xy is not None else (None, None)
    return TargetView(name, x, y, velocity[0], velocity[1], in_view=in_view)


def context(time_s: float = 0.0, *, at: Sequence[float] = (0.0, 0.0, 0.0), yaw: float = 0.0,
            targets: Sequence[TargetView] = (), focus: str | None = None,
            field: Field = FIELD) -> MotionContext:
    drone = DroneState(at[0], at[1], at[2], yaw_rad=yaw)
    return MotionContext(time_s, drone, field, {t.name: t for t in targets}, focus, SENSORS)


def focused(xy: tuple[float, float] | None, time_s: float = 0.0, *,
            at: Sequence[float] = (0.0, 0.0, TOP),
            velocity: tuple[float, float] = (0.0, 0.0)) -> MotionContext:
    return context(time_s, at=at, targets=[target("rgv_a", xy, velocity=velocity)],
                   focus="rgv_a")


def in_image(point: tuple[float, float], sp: Setpoint, sensor: Sensor) -> tuple[float, float]:
    """``point`` in the image frame of a camera at ``sp`` (along image x, along image y)."""
    assert sp.yaw_rad is not None
    dx, dy = point[0] - sp.x_m, point[1] - sp.y_m
    c, s = math.cos(sp.yaw_rad), math.sin(sp.yaw_rad)
    return dx * c + dy * s, -dx * s + dy * c


# --- climb, goto_center, return_home -------------------------------------------------------


def test_climb_rises_straight_up_from_where_it_started_and_is_transit() -> None:
    climb = build(Climb, altitude="30 ft")
    home = FIELD.home_m
    climb.start(context(at=(home[0], home[1], 0.0)))

    first = climb.step(context(at=(home[0], home[1], 0.0)))
    drifted = climb.step(context(1.0, at=(home[0] + 2.0, home[1] - 1.0, 4.0)))

    assert first == Setpoint(home[0], home[1], BOTTOM, transit=True)
    assert drifted == first


def test_goto_center_flies_to_the_field_centre_mid_band_by_default() -> None:
    sp = build(GotoCenter).step(context(at=(-5.0, 60.0, 12.0)))

    assert (sp.x_m, sp.y_m) == pytest.approx((SIDE / 2, SIDE / 2))
    assert sp.z_m == pytest.approx((BOTTOM + TOP) / 2)
    assert sp.speed_mps is None
    assert not sp.transit


def test_goto_center_uses_the_given_altitude_and_speed() -> None:
    sp = build(GotoCenter, altitude="50 ft", speed="2 m/s").step(context())

    assert sp.z_m == pytest.approx(50 * FT)
    assert sp.speed_mps == pytest.approx(2.0)


def test_return_home_flies_over_the_pad_and_is_transit() -> None:
    sp = build(ReturnHome, altitude="40 ft", speed="3 m/s").step(context(at=(20.0, 20.0, TOP)))

    assert (sp.x_m, sp.y_m, sp.z_m) == pytest.approx((*FIELD.home_m, 40 * FT))
    assert sp.speed_mps == pytest.approx(3.0)
    assert sp.transit


# --- lawnmower -----------------------------------------------------------------------------

CORNERS = rect_corners(SIDE, SIDE)
NEAR_CORNERS = [(-5.0, -3.0), (SIDE + 2.0, -6.0), (SIDE + 1.0, SIDE + 4.0), (-2.0, SIDE + 7.0)]


def swath(sensor: Sensor, altitude_m: float) -> float:
    return max(sensor.footprint_m(altitude_m))


@pytest.mark.parametrize(("drone_xy", "corner"), list(zip(NEAR_CORNERS, CORNERS, strict=True)))
def test_lawnmower_starts_at_the_corner_nearest_the_drone(
    drone_xy: tuple[float, float], corner: tuple[float, float]
) -> None:
    mower = build(Lawnmower, sensor="secondary", altitude="30 ft")

    sp = mower.step(context(at=(*drone_xy, TOP)))

    first = mower.waypoints[0]
    assert (sp.x_m, sp.y_m) == first
    assert nearest(CORNERS, *first) == corner
    # Half a spacing in from the first edge, on the corner along the leg.
    assert math.dist(first, corner) == pytest.approx(swath(SECONDARY, BOTTOM) * 0.8 / 2)


def covered(point: tuple[float, float], legs: Sequence[tuple[tuple[float, float], ...]],
            yaw_rad: float, footprint: tuple[float, float]) -> bool:
    """True if some position along some leg puts ``point`` inside the camera's footprint."""
    for a, b in legs:
        length = math.dist(a, b)
        ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        t = min(max((point[0] - a[0]) * ux + (point[1] - a[1]) * uy, 0.0), length)
        drone = Setpoint(a[0] + t * ux, a[1] + t * uy, 0.0, yaw_rad=yaw_rad)
        along_x, along_y = in_image(point, drone, PRIMARY)
        if abs(along_x) <= footprint[0] / 2 + 1e-9 and abs(along_y) <= footprint[1] / 2 + 1e-9:
            return True
    return False


@pytest.mark.parametrize(("sensor", "altitude", "overlap"), [
    (PRIMARY, "60 ft", "0.2"),
    (SECONDARY, "30 ft", "0.2"),
    (SECONDARY, "45 ft", "0"),
    (PORTRAIT, "40 ft", "0.5"),
])
@pytest.mark.parametrize("drone_xy", NEAR_CORNERS)
def test_lawnmower_legs_cover_every_point_of_the_field(
    sensor: Sensor, altitude: str, overlap: str, drone_xy: tuple[float, float]
) -> None:
    mower = build(Lawnmower, sensor=sensor.name, altitude=altitude, overlap=overlap)
    sp = mower.step(context(at=(*drone_xy, TOP)))
    wps = mower.waypoints
    legs = list(zip(wps[0::2], wps[1::2], strict=True))
    assert sp.yaw_rad is not None
    footprint = sensor.footprint_m(sp.z_m)

    grid = [i * SIDE / 60 for i in range(61)]
    missed = [(x, y) for x in grid for y in grid
              if not covered((x, y), legs, sp.yaw_rad, footprint)]

    assert missed == []
    assert all(FIELD.contains(*wp) for wp in wps)


@pytest.mark.parametrize("overlap", ["0", "0.2", "0.5", "0.9"])
def test_lawnmower_spaces_legs_at_most_swath_times_one_minus_overlap(overlap: str) -> None:
    mower = build(Lawnmower, sensor="secondary", altitude="30 ft", overlap=overlap)
    mower.step(context(at=(-1.0, -1.0, 0.0)))
    spacing = swath(SECONDARY, BOTTOM) * (1 - float(overlap))

    rows = [wp[1] for wp in mower.waypoints[0::2]]
    gaps = [b - a for a, b in itertools.pairwise(rows)]

    assert rows[0] == pytest.approx(spacing / 2)
    assert rows[-1] == pytest.approx(SIDE - spacing / 2)
    assert all(0 < gap <= spacing + 1e-9 for gap in gaps)
    assert len(rows) == math.ceil(SIDE / spacing)


def test_lawnmower_flies_at_the_top_of_the_band_by_default() -> None:
    sp = build(Lawnmower, sensor="primary").step(context())

    assert sp.z_m == pytest.approx(TOP)


def test_lawnmower_puts_the_wide_image_axis_across_the_legs() -> None:
    for sensor in (PRIMARY, PORTRAIT):
        mower = build(Lawnmower, sensor=sensor.name)
        sp = mower.step(context())
        a, b = mower.waypoints[0], mower.waypoints[1]
        leg = ((b[0] - a[0]) / math.dist(a, b), (b[1] - a[1]) / math.dist(a, b))
        assert sp.yaw_rad is not None
        image_x = (math.cos(sp.yaw_rad), math.sin(sp.yaw_rad))
        dot = abs(leg[0] * image_x[0] + leg[1] * image_x[1])
        wide_is_x = sensor.fov_rad[0] > sensor.fov_rad[1]
        assert dot == pytest.approx(0.0 if wide_is_x else 1.0, abs=1e-9)


@pytest.mark.parametrize(("width", "length"), [(60.0, 20.0), (20.0, 60.0)])
def test_lawnmower_legs_run_along_the_longer_side_of_the_field(width: float,
                                                               length: float) -> None:
    field = Field(width, length, BOTTOM, TOP, (-5.0, -5.0), 5.0)
    mower = build(Lawnmower, sensor="secondary", altitude="30 ft")

    mower.step(context(at=(width + 1.0, 0.0, 0.0), field=field))

    a, b = mower.waypoints[0], mower.waypoints[1]
    assert math.dist(a, b) == pytest.approx(60.0)
    assert nearest(rect_corners(width, length), *a) == (width, 0.0)
    assert all(field.contains(*wp) for wp in mower.waypoints)


def test_lawnmower_advances_only_within_tolerance_of_the_waypoint() -> None:
    mower = build(Lawnmower, sensor="secondary", altitude="30 ft", tolerance="2 m")
    mower.start(context(at=(-1.0, -1.0, 0.0)))
    wps = mower.waypoints

    # distances from where the engine really sends the drone: the waypoint kept in the fence
    rx, ry = reachable_xy(*wps[0], FIELD)
    far = mower.step(context(0.5, at=(rx + 2.5, ry, BOTTOM)))
    near = mower.step(context(1.0, at=(rx + 1.5, ry, BOTTOM)))

    assert (far.x_m, far.y_m) == wps[0]
    assert (near.x_m, near.y_m) == wps[1]
    assert mower.waypoint_index == 1


def test_a_lawnmower_waypoint_on_the_edge_is_reached_where_the_clamp_sends_the_drone() -> None:
    # The legs run edge to edge; the engine keeps setpoints a margin inside the fence, so a
    # tolerance under that margin must still move on once the drone is where it was sent.
    mower = build(Lawnmower, sensor="secondary", altitude="30 ft", tolerance="0.2 m")
    mower.start(context(at=(-1.0, -1.0, 0.0)))
    wps = mower.waypoints
    on_edge = [i for i, (x, y) in enumerate(wps) if x in (0.0, SIDE) or y in (0.0, SIDE)]
    assert on_edge
    i = on_edge[0]
    for k in range(i):
        mower.step(context(float(k), at=(*reachable_xy(*wps[k], FIELD), BOTTOM)))
    assert mower.waypoint_index == i
    sent = clamp(mower.step(context(50.0, at=(20.0, 20.0, BOTTOM))), FIELD,
                 margin_m=FENCE_MARGIN_M)
    assert mower.waypoint_index == i
    mower.step(context(51.0, at=(sent.x_m, sent.y_m, BOTTOM)))
    assert mower.waypoint_index == (i + 1) % len(wps)


def test_lawnmower_restarts_from_the_first_waypoint_after_the_last() -> None:
    mower = build(Lawnmower, sensor="secondary", altitude="30 ft")
    mower.start(context(at=(-1.0, -1.0, 0.0)))
    wps = mower.waypoints

    flown = [mower.step(context(float(i), at=(*wp, BOTTOM))) for i, wp in enumerate(wps)]

    assert [(sp.x_m, sp.y_m) for sp in flown] == wps[1:] + wps[:1]
    assert mower.waypoint_index == 0


def test_lawnmower_rebuilds_its_pattern_when_restarted_after_stop() -> None:
    mower = build(Lawnmower, sensor="secondary", altitude="30 ft")
    mower.step(context(at=(-1.0, -1.0, 0.0)))
    mower.stop()

    mower.step(context(5.0, at=(SIDE + 1.0, SIDE + 1.0, TOP)))

    assert nearest(CORNERS, *mower.waypoints[0]) == (SIDE, SIDE)


def test_lawnmower_without_its_sensor_raises_a_plugin_error() -> None:
    mower = build(Lawnmower, sensor="thermal")

    with pytest.raises(PluginError, match="no sensor named 'thermal'"):
        mower.step(context())


# --- trail and hold ------------------------------------------------------------------------


def test_trail_flies_over_the_focus_estimate_at_30_ft_by_default() -> None:
    sp = build(Trail).step(focused((10.0, 20.0), velocity=(1.0, 0.0)))

    assert (sp.x_m, sp.y_m, sp.z_m) == pytest.approx((10.0, 20.0, BOTTOM))
    assert sp.yaw_rad is None


def test_trail_leads_the_estimate_by_velocity_times_lead() -> None:
    trail = build(Trail, lead="2 s", altitude="40 ft")

    sp = trail.step(focused((10.0, 20.0), velocity=(1.5, -0.5)))

    assert (sp.x_m, sp.y_m, sp.z_m) == pytest.approx((13.0, 19.0, 40 * FT))


@pytest.mark.parametrize("cls", [Trail, Hold])
def test_without_an_estimate_trail_and_hold_keep_where_the_drone_was(cls: type[Any]) -> None:
    motion = build(cls)

    lost = motion.step(focused(None, at=(3.0, 4.0, 12.0)))
    still_lost = motion.step(focused(None, 1.0, at=(5.0, 6.0, 12.0)))
    found = motion.step(focused((30.0, 30.0), 2.0, at=(5.0, 6.0, 12.0)))

    assert (lost.x_m, lost.y_m) == (3.0, 4.0)
    assert (still_lost.x_m, still_lost.y_m) == (3.0, 4.0)
    assert (found.x_m, found.y_m) == (30.0, 30.0)


def test_trail_without_a_focus_holds_the_drones_position() -> None:
    ctx = context(at=(7.0, 8.0, 10.0), targets=[target("rgv_a", (30.0, 30.0))], focus=None)

    sp = build(Trail).step(ctx)

    assert (sp.x_m, sp.y_m, sp.z_m) == pytest.approx((7.0, 8.0, BOTTOM))


def test_hold_hovers_directly_over_the_estimate_ignoring_velocity() -> None:
    sp = build(Hold, altitude="35 ft").step(focused((12.0, 14.0), velocity=(2.0, 2.0)))

    assert (sp.x_m, sp.y_m, sp.z_m) == pytest.approx((12.0, 14.0, 35 * FT))


# --- orbit ---------------------------------------------------------------------------------


def orbit(direction: str = "ccw", **params: str) -> Orbit:
    built: Orbit = build(Orbit, radius="5 m", speed="2 m/s", altitude="40 ft",
                         direction=direction, **params)
    return built


def test_orbit_starts_at_the_drones_bearing_from_the_estimate() -> None:
    motion = orbit(facing="fixed")
    motion.start(focused((20.0, 20.0), at=(20.0, 30.0, TOP)))

    sp = motion.step(focused((20.0, 20.0), at=(20.0, 30.0, TOP)))

    assert motion.theta_rad == pytest.approx(math.pi / 2)
    assert (sp.x_m, sp.y_m, sp.z_m) == pytest.approx((20.0, 25.0, 40 * FT))
    assert sp.speed_mps == pytest.approx(2.0)
    assert sp.yaw_rad is None


def test_orbit_points_the_nose_at_the_target() -> None:
    # Drone north-east of the target: the nose points south-west, at it.
    motion = orbit()

    sp = motion.step(focused((20.0, 20.0), at=(23.0, 24.0, TOP)))

    assert sp.yaw_rad == pytest.approx(math.atan2(-4.0, -3.0))


def test_orbit_keeps_the_target_on_the_wide_image_axis_with_a_biased_altimeter() -> None:
    # An altimeter 6 m high: the camera is 6.2 m up, not 12.2 m. Nose on the target, the
    # target stays in the primary camera's view all the way round the circle; with the
    # heading fixed, it leaves the 67 degree side for part of it.
    def share_in_view(facing: str) -> float:
        motion = build(Orbit, radius="15 ft", speed="2 m/s", altitude="40 ft", facing=facing)
        drone = SimDrone((20.0, 24.6))
        drone.arm()
        drone.command(Setpoint(20.0, 24.6, 40 * FT))
        drone.step(20.0)
        half_x, half_y = (f / 2 for f in PRIMARY.fov_rad)
        inside = total = 0
        for k in range(60):
            x, y, z = drone.position
            drone.command(motion.step(focused((20.0, 20.0), 0.5 * k, at=(x, y, z))))
            drone.step(0.5)
            x, y, _ = drone.position
            yaw = drone.yaw_rad
            dx, dy = 20.0 - x, 20.0 - y
            along, across = dx * math.cos(yaw) + dy * math.sin(yaw), \
                -dx * math.sin(yaw) + dy * math.cos(yaw)
            height = 40 * FT - 6.0
            total += 1
            inside += (abs(math.atan2(along, height)) < half_x
                       and abs(math.atan2(across, height)) < half_y)
        return inside / total

    assert share_in_view("target") == 1.0
    assert share_in_view("fixed") < 0.8


@pytest.mark.parametrize(("direction", "sign"), [("ccw", 1.0), ("cw", -1.0)])
def test_orbit_advances_theta_by_speed_over_radius(direction: str, sign: float) -> None:
    motion = orbit(direction)
    motion.step(focused((20.0, 20.0), 10.0, at=(25.0, 20.0, TOP)))
    before = motion.theta_rad
    assert before is not None

    motion.step(focused((20.0, 20.0), 10.5, at=(25.0, 20.0, TOP)))

    assert motion.theta_rad is not None
    assert wrap_angle(motion.theta_rad - before) == pytest.approx(sign * 2.0 / 5.0 * 0.5)


def test_orbit_stays_on_the_circle_around_a_moving_estimate() -> None:
    motion = orbit()
    for i in range(40):
        centre = (10.0 + 0.3 * i, 15.0 - 0.1 * i)
        sp = motion.step(focused(centre, 0.5 * i, at=(0.0, 0.0, TOP)))

        assert math.dist((sp.x_m, sp.y_m), centre) == pytest.approx(5.0)


def test_orbit_without_an_estimate_holds_and_forgets_theta() -> None:
    motion = orbit()
    motion.step(focused((20.0, 20.0), at=(25.0, 20.0, TOP)))

    sp = motion.step(focused(None, 1.0, at=(24.0, 21.0, TOP)))

    assert motion.theta_rad is None
    assert (sp.x_m, sp.y_m) == (24.0, 21.0)


def test_orbit_step_without_start_starts_lazily() -> None:
    motion = orbit()

    motion.step(focused((0.0, 0.0), 100.0, at=(-3.0, 0.0, TOP)))

    assert motion.theta_rad == pytest.approx(-math.pi)


def test_orbit_never_counts_time_backwards_or_twice() -> None:
    motion = orbit()
    motion.step(focused((20.0, 20.0), 10.0, at=(25.0, 20.0, TOP)))
    first = motion.theta_rad
    assert first is not None

    motion.step(focused((20.0, 20.0), 9.0, at=(25.0, 20.0, TOP)))
    after_backstep = motion.theta_rad
    motion.step(focused((20.0, 20.0), 11.0, at=(25.0, 20.0, TOP)))

    assert after_backstep == pytest.approx(first)
    assert motion.theta_rad is not None
    assert wrap_angle(motion.theta_rad - first) == pytest.approx(2.0 / 5.0 * 1.0)


# --- joint ---------------------------------------------------------------------------------

PAIR = [(10.0, 20.0), (30.0, 20.0)]


def pair(*, in_view: bool, points: Sequence[tuple[float, float]] = PAIR) -> list[TargetView]:
    return [target(f"rgv_{i}", xy, in_view=in_view) for i, xy in enumerate(points)]


def need_m(points: Sequence[tuple[float, float]], yaw_rad: float, sensor: Sensor = PRIMARY,
           margin_m: float = 3.0) -> float:
    """The lowest altitude from which a camera yawed ``yaw_rad`` holds ``points`` with margin."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    a = [x * c + y * s for x, y in points]
    b = [-x * s + y * c for x, y in points]
    tan_x, tan_y = (math.tan(f / 2) for f in sensor.fov_rad)
    return max(((max(a) - min(a)) / 2 + margin_m) / tan_x,
               ((max(b) - min(b)) / 2 + margin_m) / tan_y)


def test_joint_rises_to_the_top_over_the_midpoint_at_the_yaw_that_fits_them_lowest() -> None:
    # 20 m apart along x: the long axis along the line needs 10.5 m; turned about 21 degrees
    # towards the diagonal, the short axis takes some of the spread and 9.98 m will do.
    joint = build(Joint, sensor="primary")

    sp = joint.step(context(at=(0.0, 0.0, BOTTOM), targets=pair(in_view=False)))

    assert joint.stage == "rise"
    assert (sp.x_m, sp.y_m, sp.z_m) == pytest.approx((20.0, 20.0, TOP))
    assert sp.yaw_rad is not None
    best = min(need_m(PAIR, math.radians(k / 10)) for k in range(1800))
    assert need_m(PAIR, sp.yaw_rad) <= best + 1e-3
    assert need_m(PAIR, sp.yaw_rad) < need_m(PAIR, 0.0) - 0.4
    assert 15.0 < abs(math.degrees(wrap_angle(2 * sp.yaw_rad))) / 2 < 25.0


def test_joint_of_the_two_mirror_image_yaws_takes_the_one_nearer_the_heading() -> None:
    for heading in (0.3, -0.3, 3.0, -3.0):
        sp = build(Joint, sensor="primary").step(
            context(at=(0.0, 0.0, BOTTOM), yaw=heading, targets=pair(in_view=False)))

        assert sp.yaw_rad is not None
        assert abs(wrap_angle(sp.yaw_rad - heading)) < math.radians(30)


def test_joint_lays_targets_too_far_apart_for_the_long_axis_along_the_diagonal() -> None:
    # 41 m apart: more than the footprint's 45.2 m long side less two margins at the top,
    # less than its 51.2 m diagonal. The yaw leaves ground on both axes.
    points = [(2.0, 22.0), (43.0, 22.0)]
    joint = build(Joint, sensor="primary")

    sp = joint.step(context(at=(0.0, 0.0, BOTTOM), targets=pair(in_view=False, points=points)))

    assert sp.yaw_rad is not None
    assert need_m(points, 0.0) > TOP
    half_x, half_y = (f / 2 for f in PRIMARY.footprint_m(TOP))
    spare = min(min(half_x - abs(a), half_y - abs(b))
                for a, b in (in_image(p, sp, PRIMARY) for p in points))
    assert spare > 1.0


def test_joint_descends_at_the_top_when_both_targets_are_in_view() -> None:
    joint = build(Joint, sensor="primary")
    joint.step(context(at=(0.0, 0.0, BOTTOM), targets=pair(in_view=True)))

    sp = joint.step(context(1.0, at=(20.5, 20.0, TOP - 0.5), targets=pair(in_view=True)))

    assert joint.stage == "descend"
    assert sp.z_m < TOP


def test_joint_spins_at_its_yaw_rate_until_both_are_in_view_then_descends() -> None:
    joint = build(Joint, sensor="primary", yaw_rate="30 deg/s")
    over = (20.0, 20.0, TOP)

    arrived = joint.step(context(0.0, at=over, targets=pair(in_view=False)))
    spinning = joint.step(context(2.0, at=over, targets=pair(in_view=False)))
    assert joint.stage == "spin"
    found = joint.step(context(3.0, at=over, targets=pair(in_view=True)))

    assert arrived.yaw_rad is not None
    assert spinning.yaw_rad is not None
    assert wrap_angle(spinning.yaw_rad - arrived.yaw_rad) == pytest.approx(math.radians(60))
    assert (spinning.x_m, spinning.y_m, spinning.z_m) == pytest.approx(over)
    assert joint.stage == "descend"
    assert found.z_m < TOP


def test_joint_does_not_spin_before_it_has_risen() -> None:
    joint = build(Joint, sensor="primary")

    joint.step(context(0.0, at=(20.0, 20.0, BOTTOM), targets=pair(in_view=False)))
    joint.step(context(5.0, at=(25.0, 20.0, TOP), targets=pair(in_view=False)))

    assert joint.stage == "rise"


def descend_setpoint(points: Sequence[tuple[float, float]], sensor: str = "primary",
                     margin: str = "3 m") -> Setpoint:
    joint = build(Joint, sensor=sensor, margin=margin)
    targets = pair(in_view=True, points=points)
    rise = joint.step(context(0.0, at=(0.0, 0.0, BOTTOM), targets=targets))
    sp: Setpoint = joint.step(context(1.0, at=(rise.x_m, rise.y_m, TOP), targets=targets))
    assert joint.stage == "descend"
    return sp


def fits(points: Sequence[tuple[float, float]], sp: Setpoint, sensor: Sensor, margin: float,
         altitude_m: float) -> bool:
    half_x, half_y = (f / 2 for f in sensor.footprint_m(altitude_m))
    return all(abs(a) + margin <= half_x + 1e-9 and abs(b) + margin <= half_y + 1e-9
               for a, b in (in_image(p, sp, sensor) for p in points))


# Targets that fit in the footprint somewhere in the band.
@pytest.mark.parametrize(("sensor", "margin", "points"), [
    (PRIMARY, "3 m", [(10.0, 20.0), (30.0, 20.0)]),
    (PRIMARY, "3 m", [(5.0, 5.0), (20.0, 25.0)]),
    (PRIMARY, "3 m", [(22.0, 10.0), (18.0, 30.0)]),
    (PRIMARY, "3 m", [(10.0, 10.0), (25.0, 20.0), (15.0, 22.0)]),
    (PRIMARY, "0 m", [(20.0, 20.0), (26.0, 21.0)]),
    (SECONDARY, "1 m", [(10.0, 20.0), (30.0, 20.0)]),
    (SECONDARY, "1 m", [(22.0, 10.0), (18.0, 30.0)]),
    (SECONDARY, "1 m", [(10.0, 10.0), (25.0, 20.0), (15.0, 22.0)]),
    (SECONDARY, "2 m", [(15.0, 15.0), (25.0, 22.0)]),
])
def test_joint_descends_to_the_lowest_altitude_that_keeps_every_target_in_the_footprint(
    sensor: Sensor, margin: str, points: list[tuple[float, float]]
) -> None:
    margin_m = resolve_params(Joint.params_schema, {"sensor": "x", "margin": margin})["margin"]

    sp = descend_setpoint(points, sensor.name, margin)

    assert BOTTOM - 1e-9 <= sp.z_m <= TOP + 1e-9
    assert fits(points, sp, sensor, margin_m, sp.z_m)
    if sp.z_m > BOTTOM + 1e-9:
        assert not fits(points, sp, sensor, margin_m, sp.z_m * 0.99)


def test_joint_climbs_while_a_target_is_out_of_view_and_spins_again_at_the_top() -> None:
    # A biased altimeter puts the camera lower than the drone believes: the footprint the
    # descent computed may not hold the targets. Each tick with one out of view climbs by
    # climb_step; all back in view, it comes down again; stuck at the top, it spins.
    joint = build(Joint, sensor="primary", climb_step="1 m", patience="2 s")
    seen, lost = pair(in_view=True), pair(in_view=False)
    rise = joint.step(context(0.0, at=(0.0, 0.0, BOTTOM), targets=seen))
    low = joint.step(context(0.5, at=(rise.x_m, rise.y_m, TOP), targets=seen))
    assert joint.stage == "descend"
    over = (low.x_m, low.y_m, low.z_m)
    heights = [joint.step(context(1.0 + 0.5 * k, at=over, targets=lost)).z_m for k in range(3)]
    assert heights == pytest.approx([low.z_m + 1.0, low.z_m + 2.0, low.z_m + 3.0])
    back = joint.step(context(2.5, at=over, targets=seen))
    assert back.z_m == pytest.approx(low.z_m + 3.0 - 0.2)  # down by a fifth of the step
    t = 3.0
    while joint.stage == "descend" and t < 30.0:
        sp = joint.step(context(t, at=over, targets=lost))
        assert sp.z_m <= TOP + 1e-9
        t += 0.5
    assert joint.stage == "spin"
    # the top reached at about (TOP - low) / 1 m ticks, then 2 s of patience
    assert t - 3.0 <= 0.5 * math.ceil(TOP - low.z_m) + 2.0 + 1.0


def test_joint_never_descends_below_the_band() -> None:
    sp = descend_setpoint([(20.0, 20.0), (20.5, 20.0)], margin="0 m")

    assert sp.z_m == pytest.approx(BOTTOM)


def test_joint_stays_at_the_top_when_the_targets_cannot_fit_lower() -> None:
    sp = descend_setpoint([(1.0, 1.0), (44.0, 44.0)])

    assert sp.z_m == pytest.approx(TOP)


def test_joint_with_one_estimate_hovers_at_the_top_over_it() -> None:
    joint = build(Joint, sensor="primary")
    targets = [target("rgv_a", (12.0, 30.0), in_view=True), target("rgv_b")]

    sp = joint.step(context(at=(12.0, 30.0, TOP), targets=targets))

    assert (sp.x_m, sp.y_m, sp.z_m) == pytest.approx((12.0, 30.0, TOP))
    assert joint.stage == "rise"


def test_joint_with_no_estimate_hovers_at_the_top_over_the_centre() -> None:
    sp = build(Joint, sensor="primary").step(context(targets=[target("rgv_a")]))

    assert (sp.x_m, sp.y_m, sp.z_m) == pytest.approx((SIDE / 2, SIDE / 2, TOP))


def test_joint_restarts_from_rise_after_stop() -> None:
    joint = build(Joint, sensor="primary")
    joint.step(context(0.0, at=(20.0, 20.0, TOP), targets=pair(in_view=True)))
    assert joint.stage == "descend"

    joint.stop()
    joint.step(context(5.0, at=(0.0, 0.0, BOTTOM), targets=pair(in_view=True)))

    assert joint.stage == "rise"


# --- check ---------------------------------------------------------------------------------


def test_check_reports_an_altitude_above_the_band() -> None:
    problems = build(Hold, altitude="70 ft").check(MISSION)

    assert [p.param for p in problems] == ["altitude"]
    assert problems[0].message == ("altitude 21.336 m (70 ft) is above the band's top, "
                                   "18.288 m (60 ft)")
    assert "9.144 m" in problems[0].hint
    assert "18.288 m" in problems[0].hint


def test_check_reports_an_altitude_below_the_band() -> None:
    problems = build(Orbit, radius="5 m", speed="1 m/s", altitude="20 ft").check(MISSION)

    assert [p.message for p in problems] == ["altitude 6.096 m (20 ft) is below the band's "
                                             "bottom, 9.144 m (30 ft)"]


@pytest.mark.parametrize("cls", [Lawnmower, Joint])
def test_check_reports_an_unknown_sensor_with_a_suggestion(cls: type[Any]) -> None:
    problems = build(cls, sensor="primry").check(MISSION)

    assert [p.param for p in problems] == ["sensor"]
    assert "'primry'" in problems[0].message
    assert problems[0].hint == "did you mean 'primary'? sensors: primary, secondary"


def test_check_lists_the_sensors_when_nothing_is_close() -> None:
    problems = build(Lawnmower, sensor="thermal").check(MISSION)

    assert problems[0].hint == "sensors: primary, secondary"


@pytest.mark.parametrize("radius", ["75 ft", "30 m"])
def test_check_reports_an_orbit_radius_that_leaves_no_room(radius: str) -> None:
    problems = build(Orbit, radius=radius, speed="3 m/s", altitude="40 ft").check(MISSION)

    assert [p.param for p in problems] == ["radius"]
    assert "leaves no room" in problems[0].message
    assert problems[0].hint == "use a radius below 22.86 m (75 ft)"


@pytest.mark.parametrize("cls", ALL_CLASSES)
def test_check_finds_nothing_wrong_with_good_params(cls: type[Any]) -> None:
    assert build(cls, **GOOD_PARAMS[cls]).check(MISSION) == []


def test_check_accepts_altitudes_at_the_band_edges() -> None:
    assert build(Climb, altitude="30 ft").check(MISSION) == []
    assert build(ReturnHome, altitude="60 ft").check(MISSION) == []


# --- schemas -------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ALL_CLASSES)
def test_params_schema_is_a_closed_valid_json_schema_with_descriptions(cls: type[Any]) -> None:
    schema = cls.params_schema

    assert check_schema(schema) is None
    assert schema["type"] == "object"
    assert schema["additionalProperties"] is False
    assert all(prop.get("description") for prop in schema["properties"].values())
    assert set(schema.get("required", [])) <= set(schema["properties"])
    assert cls.description
    assert "\n" not in cls.description


@pytest.mark.parametrize("cls", ALL_CLASSES)
def test_params_schema_rejects_unknown_keys(cls: type[Any]) -> None:
    with pytest.raises(ValueError, match="unknown key 'altitud'"):
        resolve_params(cls.params_schema, {**GOOD_PARAMS[cls], "altitud": "30 ft"})


@pytest.mark.parametrize(("cls", "raw", "problem"), [
    (Climb, {}, "needs 'altitude'"),
    (Orbit, {"radius": "0 m", "speed": "1 m/s", "altitude": "40 ft"}, "more than 0 m"),
    (Orbit, {"radius": "5 m", "speed": "1 m/s", "altitude": "40 ft", "direction": "left"},
     "not one of ccw, cw"),
    (Lawnmower, {"sensor": "primary", "overlap": "0.95"}, "at most 0.9"),
    (Trail, {"altitude": "3 s"}, "not a length"),
])
def test_params_schema_rejects_bad_params(cls: type[Any], raw: dict[str, str],
                                          problem: str) -> None:
    with pytest.raises(ValueError, match=problem):
        resolve_params(cls.params_schema, raw)


def test_params_schema_defaults_are_filled_in_si() -> None:
    assert resolve_params(Joint.params_schema, {"sensor": "primary"}) == {
        "sensor": "primary", "margin": 3.0, "yaw_rate": pytest.approx(math.radians(20)),
        "tolerance": 1.0, "climb_step": 0.5, "patience": 5.0}
    assert resolve_params(Lawnmower.params_schema, {"sensor": "primary"}) == {
        "sensor": "primary", "overlap": 0.2, "tolerance": 1.0}
    assert resolve_params(Trail.params_schema, {}) == {"altitude": pytest.approx(BOTTOM),
                                                       "lead": 0.0}


# --- every primitive, any state ------------------------------------------------------------

coordinate = st.floats(-1e4, 1e4, allow_nan=False)
speed = st.floats(-30.0, 30.0, allow_nan=False)
estimate = st.one_of(st.none(), st.tuples(coordinate, coordinate))
views = st.lists(st.builds(
    lambda xy, v, seen: (xy, v, seen), estimate, st.tuples(speed, speed), st.booleans()),
    min_size=0, max_size=3)
ticks = st.lists(st.tuples(
    st.floats(0.0, 1e6, allow_nan=False),
    st.tuples(coordinate, coordinate, st.floats(-10.0, 100.0, allow_nan=False)),
    st.floats(-math.pi, math.pi, allow_nan=False), views), min_size=1, max_size=6)


@pytest.mark.parametrize("cls", ALL_CLASSES)
@settings(max_examples=60, deadline=None, database=None)
@given(ticks=ticks)
def test_every_primitive_returns_finite_setpoints_for_any_state(
    cls: type[Any], ticks: list[Any]
) -> None:
    motion = build(cls, **GOOD_PARAMS[cls])

    for time_s, at, yaw, seen in ticks:
        targets = [target(f"rgv_{i}", xy, velocity=v, in_view=in_view)
                   for i, (xy, v, in_view) in enumerate(seen)]
        sp = motion.step(context(time_s, at=at, yaw=yaw, targets=targets,
                                 focus="rgv_0" if targets else None))

        assert all(math.isfinite(v) for v in (sp.x_m, sp.y_m, sp.z_m))
        assert sp.yaw_rad is None or math.isfinite(sp.yaw_rad)
        assert sp.speed_mps is None or (math.isfinite(sp.speed_mps) and sp.speed_mps > 0)


# --- lawnmower: a footprint too small is found by check, not in flight ----------------------


def narrow(fov_deg: float) -> Sensor:
    return Sensor("narrow", (2304, 1296), (math.radians(fov_deg), math.radians(fov_deg)), 30.0,
                  (0.0, 0.0, 0.0), (), SPAN)


def test_lawnmower_check_reports_a_field_of_view_too_small_to_sweep_the_field() -> None:
    mission = SimpleNamespace(field=FIELD, sensors={"narrow": narrow(0.001)})
    mower = build(Lawnmower, sensor="narrow", altitude="50 ft")

    [problem] = mower.check(mission)

    assert problem.param == "sensor"
    assert problem.code == "E404"
    assert "field of view of sensor 'narrow' is too small" in problem.message
    assert "at most 10000" in problem.message
    assert "sensors.narrow.fov" in problem.hint
    ctx = MotionContext(0.0, DroneState(0.0, 0.0, 0.0), FIELD, {}, None, mission.sensors)
    with pytest.raises(ValueError, match="footprint is too small"):
        mower.step(ctx)


@settings(max_examples=200, deadline=None)
@given(fov_deg=st.floats(min_value=1e-4, max_value=5.0),
       altitude_ft=st.floats(min_value=30.0, max_value=60.0),
       overlap=st.floats(min_value=0.0, max_value=0.9))
def test_lawnmower_check_reports_exactly_the_patterns_start_cannot_build(
        fov_deg: float, altitude_ft: float, overlap: float) -> None:
    sensors = {"narrow": narrow(fov_deg)}
    mower = build(Lawnmower, sensor="narrow", altitude=f"{altitude_ft!r} ft",
                  overlap=repr(overlap))
    ctx = MotionContext(0.0, DroneState(0.0, 0.0, 0.0), FIELD, {}, None, sensors)

    reported = bool(mower.check(SimpleNamespace(field=FIELD, sensors=sensors)))
    try:
        mower.step(ctx)
        failed = False
    except ValueError:
        failed = True

    assert reported == failed


def test_validate_reports_a_lawnmower_footprint_too_small_at_its_sensor() -> None:
    text = (Path(__file__).resolve().parents[2] / "missions" / "alligatr.yaml").read_text(
        encoding="utf-8")
    tiny = text.replace("fov: [66 deg, 41 deg]", "fov: [0.001 deg, 0.001 deg]").replace(
        "{use: lawnmower, sensor: primary", "{use: lawnmower, sensor: secondary")
    assert tiny.count("0.001 deg") == 2
    assert "sensor: secondary, altitude: 45 ft" in tiny

    result = validate_text(tiny, "m.yaml")

    assert [d.code for d in result.errors] == ["E404"], [d.format() for d in result.errors]
    [d] = result.errors
    lines = tiny.splitlines()
    line = next(i for i, x in enumerate(lines, 1) if "use: lawnmower" in x)
    assert d.span is not None
    assert (d.span.line, d.span.col) == (line, lines[line - 1].index("secondary") + 1)
    assert "field of view" in d.message
