"""The expanding square primitive: its legs and turns, spacing, datum, checks and schema."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from types import SimpleNamespace

import pytest
from alligatr_expanding_square import SETTLE_MPS, ExpandingSquare, square_waypoints

from alligatr.api import DroneState, MotionContext, Setpoint, TargetView
from alligatr.errors import PluginError, Span
from alligatr.mission.model import Field, Sensor
from alligatr.mission.schema import check_schema, resolve_params
from alligatr.safety import clamp
from alligatr.validation import validate_text

FT = 0.3048
MISSION_PATH = Path(__file__).parents[3] / "missions" / "expanding_square.yaml"
SPAN = Span("t.yaml", 1, 1)
# The reference mission's field: 150 ft square, band 30 ft to 60 ft.
FIELD = Field(150 * FT, 150 * FT, 30 * FT, 60 * FT, (-30 * FT, -30 * FT), 30 * FT)
# A field large enough that no leg of the tests' patterns reaches its edge.
BIG = Field(400.0, 400.0, 30 * FT, 60 * FT, (-10.0, -10.0), 10.0)
PRIMARY = Sensor("primary", (2304, 1296), (math.radians(102), math.radians(67)), 30.0,
                 (0.0, 0.0, 0.0), (), SPAN)
SECONDARY = Sensor("secondary", (2304, 1296), (math.radians(66), math.radians(41)), 30.0,
                   (0.0, 0.0, 0.0), (), SPAN)
# A camera mounted portrait: its wide axis is the image's y-axis.
PORTRAIT = Sensor("portrait", (1296, 2304), (math.radians(67), math.radians(102)), 30.0,
                  (0.0, 0.0, 0.0), (), SPAN)
SENSORS = {"primary": PRIMARY, "secondary": SECONDARY, "portrait": PORTRAIT}
MISSION = SimpleNamespace(field=FIELD, sensors={"primary": PRIMARY, "secondary": SECONDARY})


def make(**raw: object) -> ExpandingSquare:
    return ExpandingSquare(resolve_params(ExpandingSquare.params_schema, raw))


def context(time_s: float = 0.0, *, at: tuple[float, float] = (200.0, 200.0),
            velocity: tuple[float, float] = (0.0, 0.0),
            estimate: tuple[float, float] | None = None, focus: str | None = "rgv_a",
            field: Field = BIG) -> MotionContext:
    x, y = estimate if estimate is not None else (None, None)
    views = {"rgv_a": TargetView("rgv_a", x, y)}
    drone = DroneState(at[0], at[1], 12.0, velocity[0], velocity[1])
    return MotionContext(time_s, drone, field, views, focus, SENSORS)


class FakeDrone:
    """Flies straight at each setpoint at up to ``speed``, stopping on it; reports velocity."""

    def __init__(self, at: tuple[float, float], speed_mps: float = 4.0, dt_s: float = 0.5,
                 field: Field = BIG) -> None:
        self.x, self.y = at
        self.vx = self.vy = 0.0
        self.speed_mps, self.dt_s, self.field = speed_mps, dt_s, field
        self.time_s = 0.0

    def context(self, estimate: tuple[float, float] | None = None) -> MotionContext:
        return context(self.time_s, at=(self.x, self.y), velocity=(self.vx, self.vy),
                       estimate=estimate, field=self.field)

    def fly(self, sp: Setpoint) -> None:
        # As the engine does: every setpoint is clamped a metre inside the fence.
        sp = clamp(sp, self.field, margin_m=1.0, vertical_margin_m=0.3)
        dx, dy = sp.x_m - self.x, sp.y_m - self.y
        dist = math.hypot(dx, dy)
        step = min(dist, self.speed_mps * self.dt_s)
        mx, my = (dx / dist * step, dy / dist * step) if dist > 0 else (0.0, 0.0)
        self.x, self.y = self.x + mx, self.y + my
        self.vx, self.vy = mx / self.dt_s, my / self.dt_s
        self.time_s += self.dt_s


def trace(motion: ExpandingSquare, drone: FakeDrone, ticks: int,
          estimate: tuple[float, float] | None = None) -> list[Setpoint]:
    """The distinct setpoints, in order, over ``ticks`` ticks of ``drone`` flying them."""
    seen: list[Setpoint] = []
    for _ in range(ticks):
        sp = motion.step(drone.context(estimate))
        if not seen or (sp.x_m, sp.y_m) != (seen[-1].x_m, seen[-1].y_m):
            seen.append(sp)
        drone.fly(sp)
    return seen


# -- the pattern ---------------------------------------------------------------------------


def test_legs_are_d_d_2d_2d_3d_3d_turning_right_then_it_starts_over_from_the_datum() -> None:
    motion = make(altitude="40 ft", spacing="10 m", max_legs=8)
    drone = FakeDrone((185.0, 205.0))  # the drone is off the datum: it flies there first
    motion.start(drone.context((200.0, 200.0)))
    points = [(sp.x_m, sp.y_m) for sp in trace(motion, drone, 400, (200.0, 200.0))]
    square = [(200, 200), (210, 200), (210, 190), (190, 190), (190, 210), (220, 210),
              (220, 180), (180, 180), (180, 220)]
    # The datum, one whole pattern, back to the datum, and round again.
    assert points[:len(square) + 3] == [*square, (200, 200), (210, 200), (210, 190)]
    legs = [(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(square)]
    assert [math.hypot(*leg) for leg in legs] == [10, 10, 20, 20, 30, 30, 40, 40]
    for (ax, ay), (bx, by) in itertools.pairwise(legs):
        assert ax * bx + ay * by == 0  # a right angle
        assert ax * by - ay * bx < 0  # to the right (clockwise seen from above)


def test_heading_and_direction_set_the_first_leg_and_the_turns() -> None:
    motion = make(altitude="40 ft", spacing="5 m", max_legs=6, heading="90 deg",
                  direction="ccw")
    motion.start(context(estimate=(100.0, 100.0)))
    expected = [(100, 100), (100, 105), (95, 105), (95, 95), (105, 95), (105, 110), (90, 110)]
    assert motion.waypoints == [pytest.approx(p, abs=1e-9) for p in expected]


def test_square_waypoints_counts_legs_and_keeps_exact_grid_corners() -> None:
    points = square_waypoints((0.0, 0.0), 3.0, 5)
    assert points == [(0, 0), (3, 0), (3, -3), (-3, -3), (-3, 3), (6, 3)]
    assert square_waypoints((1.0, 2.0), 3.0, 1, clockwise=False) == [(1, 2), (4, 2)]


def test_a_waypoint_counts_only_once_reached_and_slowed_one_per_tick() -> None:
    motion = make(altitude="40 ft", spacing="10 m", tolerance="1 m")
    motion.start(context(at=(150.0, 150.0), estimate=(150.0, 150.0)))
    # Over the datum but still fast: not reached.
    sp = motion.step(context(at=(150.0, 150.0), velocity=(3.0, 0.0)))
    assert (sp.x_m, sp.y_m, motion.waypoint_index) == (150.0, 150.0, 0)
    # Slowed, within the tolerance: on to the end of the first leg.
    sp = motion.step(context(at=(150.5, 150.0), velocity=(SETTLE_MPS / 2, 0.0)))
    assert (sp.x_m, sp.y_m, motion.waypoint_index) == (160.0, 150.0, 1)
    # Stopped 1.5 m short of it: not there yet.
    motion.step(context(at=(158.5, 150.0)))
    assert motion.waypoint_index == 1


def test_a_wide_tolerance_still_moves_on_one_waypoint_per_tick() -> None:
    motion = make(altitude="40 ft", spacing="10 m", tolerance="100 m")
    motion.start(context(estimate=(200.0, 200.0)))
    assert [(motion.step(context()), motion.waypoint_index)[1] for _ in range(4)] == [
        1, 2, 3, 4]


def test_corners_beyond_the_field_are_taken_at_its_edge_so_the_pattern_goes_on() -> None:
    # About a datum near the field's south-west corner, most corners lie outside the field:
    # the engine's clamp stops the drone a metre inside the fence, short of them.
    motion = make(altitude="40 ft", sensor="primary", max_legs=6)
    drone = FakeDrone((20.0, 20.0), field=FIELD)
    motion.start(drone.context((8.0, 8.0)))
    assert any(not FIELD.contains(x, y) for x, y in motion.waypoints)
    indices = []
    for _ in range(400):
        sp = motion.step(drone.context((8.0, 8.0)))
        indices.append(motion.waypoint_index)
        drone.fly(sp)
        assert FIELD.contains(drone.x, drone.y)
    # Every waypoint in turn, then round again from the datum.
    assert sorted(set(indices), key=indices.index) == list(range(7))
    assert (6, 0) in set(itertools.pairwise(indices))


# -- spacing and yaw -----------------------------------------------------------------------


@pytest.mark.parametrize("overlap", [0.0, 0.2, 0.5, 0.9])
def test_spacing_is_the_footprints_width_at_the_altitude_less_the_overlap(overlap: float) -> None:
    motion = make(altitude="40 ft", sensor="primary", overlap=overlap)
    motion.start(context(estimate=(200.0, 200.0)))
    swath = 2.0 * 40 * FT * math.tan(math.radians(102) / 2.0)  # the wide axis, image x
    assert motion.spacing_m == pytest.approx(swath * (1.0 - overlap))
    (x0, y0), (x1, y1) = motion.waypoints[:2]
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(swath * (1.0 - overlap))


def test_the_spacing_grows_with_the_altitude() -> None:
    low, high = make(altitude="30 ft", sensor="secondary"), make(altitude="60 ft",
                                                                 sensor="secondary")
    for m in (low, high):
        m.start(context())
    assert high.spacing_m == pytest.approx(2.0 * low.spacing_m)


def test_an_explicit_spacing_wins_over_the_sensor() -> None:
    motion = make(altitude="40 ft", sensor="primary", spacing="30 ft")
    motion.start(context())
    assert motion.spacing_m == pytest.approx(30 * FT)


@pytest.mark.parametrize(("sensor", "offset"), [("primary", math.pi / 2.0), ("portrait", 0.0)])
def test_the_wide_image_axis_lies_across_each_leg(sensor: str, offset: float) -> None:
    motion = make(altitude="40 ft", sensor=sensor, spacing="10 m", max_legs=4)
    drone = FakeDrone((190.0, 190.0))
    motion.start(drone.context((200.0, 200.0)))
    setpoints = trace(motion, drone, 100)
    wps = motion.waypoints
    assert len(setpoints) > len(wps)  # round the pattern and back to the datum
    for sp in setpoints:
        # Towards the datum (first, and after the last leg) the yaw is the first leg's.
        i = max(wps.index((sp.x_m, sp.y_m)), 1)
        leg = math.atan2(wps[i][1] - wps[i - 1][1], wps[i][0] - wps[i - 1][0])
        assert sp.yaw_rad is not None
        assert math.cos(sp.yaw_rad - leg - offset) == pytest.approx(1.0)


def test_without_a_sensor_the_yaw_is_left_alone_and_speed_and_altitude_pass_through() -> None:
    sp = make(altitude="40 ft", spacing="10 m", speed="3 m/s").step(context())
    assert (sp.yaw_rad, sp.speed_mps, sp.z_m, sp.transit) == (None, 3.0,
                                                              pytest.approx(40 * FT), False)


# -- the datum -----------------------------------------------------------------------------


def test_the_datum_is_the_focus_targets_last_estimate() -> None:
    motion = make(altitude="40 ft", spacing="10 m")
    sp = motion.step(context(at=(50.0, 60.0), estimate=(120.0, 130.0)))
    assert motion.datum == (120.0, 130.0)
    assert (sp.x_m, sp.y_m) == (120.0, 130.0)
    # Fixed for the phase: a new estimate does not move the pattern...
    motion.step(context(at=(60.0, 60.0), estimate=(140.0, 140.0)))
    assert motion.datum == (120.0, 130.0)
    # ...until the phase is entered again.
    motion.stop()
    motion.start(context(at=(60.0, 60.0), estimate=(140.0, 140.0)))
    assert motion.datum == (140.0, 140.0)
    assert motion.waypoint_index == 0


@pytest.mark.parametrize("focus", ["rgv_a", None])
def test_without_an_estimate_the_datum_is_the_drones_position(focus: str | None) -> None:
    motion = make(altitude="40 ft", spacing="10 m")
    motion.start(context(at=(50.0, 60.0), estimate=None, focus=focus))
    assert motion.datum == (50.0, 60.0)


def test_datum_here_is_the_drones_position_whatever_the_focus() -> None:
    motion = make(altitude="40 ft", spacing="10 m", datum="here")
    motion.start(context(at=(50.0, 60.0), estimate=(120.0, 130.0)))
    assert motion.datum == (50.0, 60.0)


def test_it_declares_that_it_follows_the_focus() -> None:
    assert ExpandingSquare.uses_focus is True


# -- check ---------------------------------------------------------------------------------


def test_check_accepts_good_parameters() -> None:
    assert make(altitude="40 ft", sensor="primary").check(MISSION) == []
    assert make(altitude="30 ft", spacing="20 ft").check(MISSION) == []
    assert make(altitude="60 ft", sensor="secondary").check(MISSION) == []


@pytest.mark.parametrize(("altitude", "words"), [("90 ft", "above the band's top"),
                                                 ("20 ft", "below the band's bottom")])
def test_check_reports_an_altitude_outside_the_band(altitude: str, words: str) -> None:
    problems = make(altitude=altitude, sensor="primary").check(MISSION)
    assert [(p.param, p.code) for p in problems] == [("altitude", "E404")]
    assert words in problems[0].message
    assert "30 ft" in problems[0].hint
    assert "60 ft" in problems[0].hint


def test_check_reports_an_unknown_sensor_as_e204() -> None:
    problems = make(altitude="40 ft", sensor="primray").check(MISSION)
    assert [(p.param, p.code) for p in problems] == [("sensor", "E204")]
    assert "'primray'" in problems[0].message
    assert "did you mean 'primary'?" in problems[0].hint


def test_check_reports_a_pattern_with_no_way_to_a_spacing() -> None:
    problems = make(altitude="40 ft").check(MISSION)
    assert [(p.param, p.code) for p in problems] == [("spacing", "E404")]


def test_validate_reports_the_checks_at_their_places_in_the_mission() -> None:
    text = MISSION_PATH.read_text()
    line = "motion: {use: expanding_square, altitude: 40 ft, sensor: primary}"
    assert text.count(line) == 1
    bad_sensor = validate_text(text.replace(line, line.replace("primary", "front")), "m.yaml")
    assert [d.code for d in bad_sensor.diagnostics] == ["E204"]
    high = text.replace(line, line.replace("40 ft", "70 ft"))
    bad_altitude = validate_text(high, "m.yaml")
    assert [d.code for d in bad_altitude.diagnostics] == ["E404"]
    span = bad_altitude.diagnostics[0].span
    assert high.splitlines()[span.line - 1][span.col - 1:].startswith("70 ft")


def test_start_without_the_sensor_raises_a_plugin_error() -> None:
    motion = make(altitude="40 ft", sensor="front")
    with pytest.raises(PluginError, match="no sensor named 'front'"):
        motion.step(context())


# -- the schema ----------------------------------------------------------------------------


def test_the_schema_is_valid_and_converts_units_to_si_with_defaults() -> None:
    assert check_schema(ExpandingSquare.params_schema) is None
    params = resolve_params(ExpandingSquare.params_schema,
                            {"altitude": "40 ft", "spacing": "30 ft", "speed": "2 kn",
                             "heading": "90 deg"})
    assert params == {
        "altitude": pytest.approx(12.192), "spacing": pytest.approx(9.144),
        "speed": pytest.approx(1852 / 3600 * 2), "heading": pytest.approx(math.pi / 2),
        "overlap": 0.2, "datum": "focus", "max_legs": 12, "direction": "cw",
        "tolerance": 1.0,
    }


@pytest.mark.parametrize("raw", [
    {},                                                   # altitude is required
    {"altitude": "40 ft", "overlap": 0.95},               # overlap above 0.9
    {"altitude": "40 ft", "spacing": "0 m"},              # no spacing
    {"altitude": "40 ft", "spacing": "3 s"},              # not a length
    {"altitude": "40 ft", "max_legs": 0},                 # at least one leg
    {"altitude": "40 ft", "max_legs": 2.5},               # a whole number
    {"altitude": "40 ft", "datum": "target"},             # focus or here
    {"altitude": "40 ft", "size": "10 m"},                # no such parameter
])
def test_the_schema_refuses_bad_parameters(raw: dict[str, object]) -> None:
    with pytest.raises(ValueError, match=r"."):
        resolve_params(ExpandingSquare.params_schema, raw)
