"""``alligatr.safety.clamp``: the one place setpoints are kept inside the geofence."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from alligatr.api import Setpoint
from alligatr.geometry import Box
from alligatr.mission.model import Field
from alligatr.safety import clamp
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
REFERENCE_FIELD = load(ROOT / "missions" / "alligatr.yaml").field
FT = 0.3048

# A 40 m x 30 m field, band 5 m to 20 m, with the pad on each side and at two corners; each
# with the transit box it must have: the field and the pad, from the ground to the band's top.
PADS: dict[str, tuple[tuple[float, float], Box]] = {
    "west": ((-10.0, 15.0), Box(-10.0, 0.0, 0.0, 40.0, 30.0, 20.0)),
    "east": ((55.0, 15.0), Box(0.0, 0.0, 0.0, 55.0, 30.0, 20.0)),
    "south": ((20.0, -8.0), Box(0.0, -8.0, 0.0, 40.0, 30.0, 20.0)),
    "north": ((20.0, 42.0), Box(0.0, 0.0, 0.0, 40.0, 42.0, 20.0)),
    "south-west": ((-6.0, -7.0), Box(-6.0, -7.0, 0.0, 40.0, 30.0, 20.0)),
    "north-east": ((47.0, 36.0), Box(0.0, 0.0, 0.0, 47.0, 36.0, 20.0)),
}
HAND_MADE = {side: Field(40.0, 30.0, 5.0, 20.0, home, 5.0) for side, (home, _) in PADS.items()}
FIELDS = [REFERENCE_FIELD, *HAND_MADE.values()]
FIELD_IDS = ["reference", *(f"pad {side}" for side in HAND_MADE)]

any_float = st.floats()  # NaN, infinities, subnormals and all
maybe_float = st.none() | any_float
generated_fields = st.builds(
    lambda w, n, lo, gap, hx, hy: Field(w, n, lo, lo + gap, (hx, hy), 1.0),
    st.floats(1.0, 1e4), st.floats(1.0, 1e4), st.floats(0.1, 100.0), st.floats(0.5, 500.0),
    st.floats(-1e4, 2e4), st.floats(-1e4, 2e4))
fields = st.sampled_from(FIELDS) | generated_fields
NO_YAW: st.SearchStrategy[float | None] = st.none()
setpoints = st.builds(Setpoint, x_m=any_float, y_m=any_float, z_m=any_float,
                      yaw_rad=maybe_float, speed_mps=maybe_float, transit=st.booleans())


def box_for(setpoint: Setpoint, field: Field) -> Box:
    return field.transit if setpoint.transit else field.fence


def inside(box: Box, x: float, y: float, z: float) -> bool:
    return (box.x_min <= x <= box.x_max and box.y_min <= y <= box.y_max
            and box.z_min <= z <= box.z_max)


@st.composite
def inside_setpoints(draw: st.DrawFn, field: Field, transit: bool,
                     yaws: st.SearchStrategy[float | None] = NO_YAW) -> Setpoint:
    """A setpoint inside the fence (or transit box) with a valid speed or none."""
    box = field.transit if transit else field.fence
    return Setpoint(draw(st.floats(box.x_min, box.x_max)), draw(st.floats(box.y_min, box.y_max)),
                    draw(st.floats(box.z_min, box.z_max)), draw(yaws),
                    draw(st.none() | st.floats(min_value=0.0, exclude_min=True,
                                               allow_infinity=False)),
                    transit)


# -- properties over arbitrary floats ----------------------------------------------------


@given(setpoints, fields)
@example(Setpoint(math.nan, math.inf, -math.inf), REFERENCE_FIELD)
@example(Setpoint(math.nan, math.nan, math.nan, transit=True), REFERENCE_FIELD)
@example(Setpoint(-1e308, 1e308, 5e-324), REFERENCE_FIELD)
def test_the_clamped_position_is_finite_and_inside_the_fence_or_transit_box(
        setpoint: Setpoint, field: Field) -> None:
    result = clamp(setpoint, field)

    assert all(math.isfinite(v) for v in (result.x_m, result.y_m, result.z_m))
    assert inside(box_for(setpoint, field), result.x_m, result.y_m, result.z_m)
    assert result.transit == setpoint.transit


@given(setpoints, fields)
@example(Setpoint(0.0, 0.0, 0.0, yaw_rad=math.nextafter(-math.pi, -math.inf)), REFERENCE_FIELD)
@example(Setpoint(0.0, 0.0, 0.0, yaw_rad=math.pi), REFERENCE_FIELD)
@example(Setpoint(0.0, 0.0, 0.0, yaw_rad=-math.pi), REFERENCE_FIELD)
@example(Setpoint(0.0, 0.0, 0.0, yaw_rad=1e300), REFERENCE_FIELD)
def test_the_clamped_yaw_is_none_or_wrapped_into_minus_pi_to_pi(
        setpoint: Setpoint, field: Field) -> None:
    result = clamp(setpoint, field)

    assert result.yaw_rad is None or -math.pi <= result.yaw_rad < math.pi


@given(st.floats(-1e6, 1e6), fields)
def test_a_finite_yaw_is_kept_as_the_same_heading(yaw: float, field: Field) -> None:
    result = clamp(Setpoint(1.0, 1.0, 10.0, yaw_rad=yaw), field)

    assert result.yaw_rad is not None
    assert math.cos(result.yaw_rad) == pytest.approx(math.cos(yaw), abs=1e-9)
    assert math.sin(result.yaw_rad) == pytest.approx(math.sin(yaw), abs=1e-9)


@pytest.mark.parametrize("yaw", [math.nan, math.inf, -math.inf])
def test_a_non_finite_yaw_becomes_no_yaw(yaw: float) -> None:
    assert clamp(Setpoint(1.0, 1.0, 10.0, yaw_rad=yaw), REFERENCE_FIELD).yaw_rad is None


@given(setpoints, fields)
@example(Setpoint(0.0, 0.0, 0.0, speed_mps=0.0), REFERENCE_FIELD)
@example(Setpoint(0.0, 0.0, 0.0, speed_mps=-0.0), REFERENCE_FIELD)
@example(Setpoint(0.0, 0.0, 0.0, speed_mps=5e-324), REFERENCE_FIELD)
def test_the_clamped_speed_is_none_or_positive_and_finite(
        setpoint: Setpoint, field: Field) -> None:
    result = clamp(setpoint, field)

    assert result.speed_mps is None or (math.isfinite(result.speed_mps)
                                        and result.speed_mps > 0)


@given(st.floats(min_value=0.0, exclude_min=True, allow_infinity=False))
def test_a_positive_speed_is_kept(speed: float) -> None:
    assert clamp(Setpoint(1.0, 1.0, 10.0, speed_mps=speed), REFERENCE_FIELD).speed_mps == speed


@pytest.mark.parametrize("speed", [0.0, -0.0, -1.0, -math.inf, math.inf, math.nan])
def test_a_speed_that_is_not_positive_and_finite_becomes_no_limit(speed: float) -> None:
    assert clamp(Setpoint(1.0, 1.0, 10.0, speed_mps=speed), REFERENCE_FIELD).speed_mps is None


@pytest.mark.parametrize("transit", [False, True], ids=["fence", "transit"])
@pytest.mark.parametrize("axis", ["x_m", "y_m", "z_m"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_non_finite_coordinate_becomes_the_boxs_centre_on_that_axis(
        axis: str, value: float, transit: bool) -> None:
    field = HAND_MADE["east"]
    box = field.transit if transit else field.fence
    centre = {"x_m": (box.x_min + box.x_max) / 2, "y_m": (box.y_min + box.y_max) / 2,
              "z_m": (box.z_min + box.z_max) / 2}
    start = Setpoint(10.0, 10.0, 10.0, transit=transit)
    setpoint = replace(start, **{axis: value})

    result = clamp(setpoint, field)

    assert getattr(result, axis) == centre[axis]
    assert {a: getattr(result, a) for a in centre if a != axis} == {
        a: getattr(start, a) for a in centre if a != axis}


# -- inside stays put; outside goes to the nearest point ---------------------------------


@given(st.data(), fields, st.booleans())
def test_a_setpoint_already_inside_is_returned_unchanged(
        data: st.DataObject, field: Field, transit: bool) -> None:
    setpoint = data.draw(inside_setpoints(field, transit))

    assert clamp(setpoint, field) == setpoint


@given(st.data(), fields, st.booleans())
def test_a_setpoint_inside_with_a_yaw_already_in_range_is_returned_unchanged(
        data: st.DataObject, field: Field, transit: bool) -> None:
    in_range = st.floats(-math.pi, math.pi, exclude_max=True)
    setpoint = data.draw(inside_setpoints(field, transit, in_range))

    assert clamp(setpoint, field) == setpoint


@pytest.mark.parametrize("yaw", [0.1, -2.5, 1.0, math.pi / 2])
def test_a_yaw_already_in_range_is_kept_exactly(yaw: float) -> None:
    setpoint = Setpoint(20.0, 20.0, 12.0, yaw_rad=yaw)

    assert clamp(setpoint, REFERENCE_FIELD).yaw_rad == yaw


@given(setpoints, fields)
def test_clamping_twice_changes_no_position_the_first_clamp_chose(
        setpoint: Setpoint, field: Field) -> None:
    once = clamp(setpoint, field)
    twice = clamp(once, field)

    assert (twice.x_m, twice.y_m, twice.z_m) == (once.x_m, once.y_m, once.z_m)
    assert twice.speed_mps == once.speed_mps


finite = st.floats(-1e9, 1e9)


@given(st.data(), finite, finite, finite, fields, st.booleans())
def test_the_clamped_position_is_the_nearest_point_of_the_box(
        data: st.DataObject, x: float, y: float, z: float, field: Field, transit: bool) -> None:
    box = field.transit if transit else field.fence
    other = data.draw(inside_setpoints(field, transit))

    result = clamp(Setpoint(x, y, z, transit=transit), field)

    def dist(p: Setpoint) -> float:
        return math.dist((x, y, z), (p.x_m, p.y_m, p.z_m))

    assert dist(result) <= dist(other) * (1 + 1e-12) + 1e-9
    for value, low, high, got in ((x, box.x_min, box.x_max, result.x_m),
                                  (y, box.y_min, box.y_max, result.y_m),
                                  (z, box.z_min, box.z_max, result.z_m)):
        assert got == (low if value < low else high if value > high else value)


@pytest.mark.parametrize(("point", "expected"), [
    ((-5.0, 20.0, 12.0), (0.0, 20.0, 12.0)),  # west of the field: onto the west face
    ((20.0, 99.0, 12.0), (20.0, 45.72, 12.0)),  # north
    ((50.0, 20.0, 12.0), (45.72, 20.0, 12.0)),  # east
    ((20.0, -0.5, 12.0), (20.0, 0.0, 12.0)),  # south
    ((20.0, 20.0, 1.0), (20.0, 20.0, 30 * FT)),  # under the band: onto its bottom
    ((20.0, 20.0, 100.0), (20.0, 20.0, 60 * FT)),  # above it: onto its top
    ((-1e9, 1e9, -1e9), (0.0, 45.72, 30 * FT)),  # far off a corner: the corner
])
def test_a_point_outside_the_fence_moves_along_each_axis_to_the_face(
        point: tuple[float, float, float], expected: tuple[float, float, float]) -> None:
    result = clamp(Setpoint(*point, yaw_rad=None, speed_mps=1.5), REFERENCE_FIELD)

    assert (result.x_m, result.y_m, result.z_m) == pytest.approx(expected, abs=1e-9)
    assert result.speed_mps == 1.5


def test_the_reference_fence_is_the_150_ft_field_and_its_band() -> None:
    fence = REFERENCE_FIELD.fence

    assert (fence.x_min, fence.y_min, fence.x_max, fence.y_max) == pytest.approx(
        (0.0, 0.0, 150 * FT, 150 * FT))
    assert (fence.z_min, fence.z_max) == pytest.approx((30 * FT, 60 * FT))


# -- the transit box ---------------------------------------------------------------------


@pytest.mark.parametrize("side", list(PADS))
def test_the_transit_box_is_the_field_and_the_pad_from_the_ground_to_the_bands_top(
        side: str) -> None:
    assert HAND_MADE[side].transit == PADS[side][1]


def test_the_reference_transit_box_reaches_the_pad_south_west_of_the_field() -> None:
    box = REFERENCE_FIELD.transit

    assert (box.x_min, box.y_min, box.z_min) == pytest.approx((-30 * FT, -30 * FT, 0.0))
    assert (box.x_max, box.y_max, box.z_max) == pytest.approx((150 * FT, 150 * FT, 60 * FT))


@pytest.mark.parametrize("field", FIELDS, ids=FIELD_IDS)
@pytest.mark.parametrize("z_fraction", [0.0, 0.5, 1.0])
def test_a_transit_setpoint_over_the_pad_is_kept_from_the_ground_up(
        field: Field, z_fraction: float) -> None:
    hx, hy = field.home_m
    setpoint = Setpoint(hx, hy, z_fraction * field.altitude_max_m, transit=True)

    assert clamp(setpoint, field) == setpoint


@pytest.mark.parametrize("field", FIELDS, ids=FIELD_IDS)
def test_the_pad_on_the_ground_is_outside_the_fence(field: Field) -> None:
    hx, hy = field.home_m

    result = clamp(Setpoint(hx, hy, 0.0), field)

    assert (result.x_m, result.y_m, result.z_m) != (hx, hy, 0.0)
    assert result.z_m == field.altitude_min_m
    assert field.contains(result.x_m, result.y_m)


@pytest.mark.parametrize("field", FIELDS, ids=FIELD_IDS)
@pytest.mark.parametrize("corner", [(0, 0), (1, 0), (1, 1), (0, 1)])
def test_a_transit_setpoint_over_the_field_is_kept_down_to_the_ground(
        field: Field, corner: tuple[int, int]) -> None:
    setpoint = Setpoint(corner[0] * field.width_m, corner[1] * field.length_m, 0.0,
                        transit=True)

    assert clamp(setpoint, field) == setpoint


@pytest.mark.parametrize("field", FIELDS, ids=FIELD_IDS)
def test_a_transit_setpoint_beyond_the_pad_stops_at_the_pad(field: Field) -> None:
    hx, hy = field.home_m
    cx, cy = field.center_m
    # Ten metres past the pad, away from the field, on each axis the pad is off the field.
    beyond_x = hx + math.copysign(10.0, hx - cx) if not 0.0 <= hx <= field.width_m else hx
    beyond_y = hy + math.copysign(10.0, hy - cy) if not 0.0 <= hy <= field.length_m else hy
    assert (beyond_x, beyond_y) != (hx, hy)

    result = clamp(Setpoint(beyond_x, beyond_y, 1.0, transit=True), field)

    assert (result.x_m, result.y_m, result.z_m) == (hx, hy, 1.0)


@pytest.mark.parametrize("field", FIELDS, ids=FIELD_IDS)
def test_a_transit_setpoint_is_held_below_the_bands_top_and_above_the_ground(
        field: Field) -> None:
    high = clamp(Setpoint(*field.home_m, field.altitude_max_m + 50.0, transit=True), field)
    low = clamp(Setpoint(*field.home_m, -3.0, transit=True), field)

    assert high.z_m == field.altitude_max_m
    assert low.z_m == 0.0


@pytest.mark.parametrize("side", list(PADS))
def test_a_transit_setpoint_past_the_far_side_of_the_field_stops_at_the_field(
        side: str) -> None:
    field = HAND_MADE[side]
    hx, hy = field.home_m
    # Far from the pad, on the opposite side of the field.
    far_x = field.width_m + 25.0 if hx < 0 else -25.0 if hx > field.width_m else hx
    far_y = field.length_m + 25.0 if hy < 0 else -25.0 if hy > field.length_m else hy

    result = clamp(Setpoint(far_x, far_y, 10.0, transit=True), field)

    assert field.contains(result.x_m, result.y_m)
    assert field.distance_to_field(far_x, far_y) == pytest.approx(
        math.dist((far_x, far_y), (result.x_m, result.y_m)))
