"""The ground vehicles' world: the seed's stop-and-go model, bounces, scripts, reproducibility."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from alligatr.sim.world import GroundVehicle, World

FIELD = 150 * 0.3048  # the reference mission's field, 45.72 m square
TWO = [("rgv_a", 1), ("rgv_b", 2)]


def _state(world: World) -> list[tuple[object, ...]]:
    return [(v.x_m, v.y_m, v.heading_rad, v.speed_mps, v.stopped_until_s)
            for v in world.vehicles]


def _fleet(n: int) -> list[tuple[str, int | None]]:
    return [(f"rgv_{i}", i) for i in range(n)]


# --- the field's edges and the speed limit ----------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       steps=st.lists(st.floats(0.0, 30.0), min_size=1, max_size=40),
       side=st.floats(3.0, 60.0), top=st.floats(0.0, 5.0))
def test_vehicles_never_leave_the_field_nor_exceed_the_top_speed(seed, steps, side, top):
    # Small fields and long steps force many bounces within one step.
    world = World.random(side, side * 0.8, _fleet(4), random.Random(seed), margin_m=1.0,
                         max_speed_mps=top, stop_probability=0.2, stop_duration_s=5.0)
    for dt in steps:
        world.step(dt)
        for v in world.vehicles:
            assert 0.0 <= v.x_m <= world.width_m
            assert 0.0 <= v.y_m <= world.length_m
            assert 0.0 <= v.speed_mps <= top
            assert math.hypot(*v.velocity_mps) == pytest.approx(
                0.0 if v.stopped_until_s is not None else v.speed_mps, abs=1e-12)


def test_a_long_run_over_many_seeds_stays_inside():
    for seed in range(20):
        world = World.random(FIELD, FIELD, TWO, random.Random(seed))
        lo_x = lo_y = math.inf
        hi_x = hi_y = -math.inf
        for _ in range(1200):  # 20 minutes in half seconds
            world.step(1.0)
            for v in world.vehicles:
                lo_x, hi_x = min(lo_x, v.x_m), max(hi_x, v.x_m)
                lo_y, hi_y = min(lo_y, v.y_m), max(hi_y, v.y_m)
        assert lo_x >= 0.0
        assert hi_x <= FIELD
        assert lo_y >= 0.0
        assert hi_y <= FIELD


def test_a_vehicle_bounces_off_the_edge_exactly():
    v = GroundVehicle("a", 1, 10.0 - 1.0, 5.0, heading_rad=0.0, speed_mps=2.0)
    world = World(10.0, 10.0, [v], random.Random(0), stop_probability=0.0)
    world.step(1.0)  # 1 m to the edge, 1 m back
    assert v.x_m == pytest.approx(9.0, abs=1e-12)
    assert v.y_m == pytest.approx(5.0, abs=1e-12)
    assert math.cos(v.heading_rad) == pytest.approx(-1.0, abs=1e-12)
    assert v.velocity_mps[0] == pytest.approx(-2.0, abs=1e-12)
    # Into a corner at 45 degrees: both components reverse.
    w = GroundVehicle("b", 2, 9.5, 9.5, heading_rad=math.pi / 4, speed_mps=math.sqrt(2.0))
    World(10.0, 10.0, [w], random.Random(0), stop_probability=0.0).step(1.0)
    assert (w.x_m, w.y_m) == pytest.approx((9.5, 9.5), abs=1e-12)
    assert w.heading_rad == pytest.approx(-3 * math.pi / 4, abs=1e-12)


# --- the stop model -----------------------------------------------------------------------------


def _stopped_fraction(dt: float, seed: int, *, p: float = 0.05, duration: float = 60.0,
                      burn_in: float = 300.0, span: float = 2000.0, n: int = 20) -> float:
    world = World.random(FIELD, FIELD, _fleet(n), random.Random(seed), stop_probability=p,
                         stop_duration_s=duration)
    while world.time_s < burn_in - 1e-9:
        world.step(dt)
    stopped = samples = 0
    while world.time_s < burn_in + span - 1e-9:
        world.step(dt)
        stopped += sum(v.stopped_until_s is not None for v in world.vehicles)
        samples += n
    return stopped / samples


def _expected_fraction(p: float, duration: float) -> float:
    # Stops are a Poisson process of rate -ln(1 - p) per moving second: a vehicle moves for
    # 1 / rate seconds on average, then stands for `duration`.
    moving = 1.0 / -math.log1p(-p)
    return duration / (duration + moving)


@pytest.mark.parametrize(("dt", "seed"), [(0.25, 1), (1.0, 2), (5.0, 3)])
def test_the_fraction_of_time_stopped_matches_the_stop_model_whatever_the_step(dt, seed):
    # 20 vehicles x 2000 s is ~500 stop cycles: the fraction's sigma is ~0.01.
    assert _stopped_fraction(dt, seed) == pytest.approx(_expected_fraction(0.05, 60.0),
                                                        abs=0.035)


def test_the_stop_model_follows_its_parameters():
    # Stops half as long and less than half as likely: the fraction moves as the model says.
    expected = _expected_fraction(0.02, 30.0)
    assert abs(expected - _expected_fraction(0.05, 60.0)) > 0.05  # a change the test can see
    assert _stopped_fraction(0.5, 4, p=0.02, duration=30.0) == pytest.approx(expected,
                                                                            abs=0.035)


def test_a_vehicle_drives_off_again_after_the_stop_with_a_new_heading_and_speed():
    v = GroundVehicle("a", 1, 20.0, 20.0, heading_rad=0.5, speed_mps=0.0,
                      stopped_until_s=10.0)
    world = World(FIELD, FIELD, [v], random.Random(5), stop_probability=0.0)
    world.step(9.9)
    assert (v.x_m, v.y_m, v.stopped_until_s) == (20.0, 20.0, 10.0)
    assert v.velocity_mps == (0.0, 0.0)
    world.step(1.0)  # restarts at t = 10 and drives for 0.9 s
    assert v.stopped_until_s is None
    assert 0.0 < v.speed_mps <= 2.0
    moved = math.hypot(v.x_m - 20.0, v.y_m - 20.0)
    assert moved == pytest.approx(v.speed_mps * 0.9, rel=1e-9)


def test_no_stops_without_a_stop_probability_and_always_stopped_with_certainty():
    never = World.random(FIELD, FIELD, _fleet(5), random.Random(6), stop_probability=0.0)
    always = World.random(FIELD, FIELD, _fleet(5), random.Random(6), stop_probability=1.0)
    for _ in range(300):
        never.step(1.0)
        always.step(1.0)
        assert all(v.stopped_until_s is None for v in never.vehicles)
        assert all(v.stopped_until_s is not None for v in always.vehicles)
        assert all(v.velocity_mps == (0.0, 0.0) for v in always.vehicles)


# --- reproducibility and the step ---------------------------------------------------------------


def test_the_same_seed_and_step_give_bit_identical_runs():
    runs = []
    for _ in range(2):
        world = World.random(FIELD, FIELD, _fleet(3), random.Random(42))
        trace = []
        for _ in range(3000):
            world.step(1 / 30)
            trace.append(_state(world))
        runs.append(trace)
    assert runs[0] == runs[1]
    other = World.random(FIELD, FIELD, _fleet(3), random.Random(43))
    other.step(1 / 30)
    assert _state(other) != runs[0][0]


def test_a_vehicles_path_does_not_depend_on_the_step():
    # Events are placed exactly in time and each vehicle draws from its own stream, so the
    # paths agree to rounding, not only in distribution.
    def trace(steps_per_s: int, jitter: bool) -> list[list[tuple[object, ...]]]:
        world = World.random(FIELD, FIELD, _fleet(3), random.Random(9),
                             stop_probability=0.2, stop_duration_s=7.0)
        rng = random.Random(0)
        out = []
        for second in range(1, 301):
            while world.time_s < second - 1e-9:
                dt = 1.0 / steps_per_s
                if jitter:
                    dt *= rng.uniform(0.2, 1.8)
                world.step(min(dt, second - world.time_s))
            out.append(_state(world))
        return out

    coarse, fine, ragged = trace(1, False), trace(30, False), trace(10, True)
    for a, b, c in zip(coarse, fine, ragged, strict=True):
        for va, vb, vc in zip(a, b, c, strict=True):
            assert (va[4] is None) == (vb[4] is None) == (vc[4] is None)
            for i in range(4):
                assert va[i] == pytest.approx(vb[i], abs=1e-7)
                assert va[i] == pytest.approx(vc[i], abs=1e-7)


def test_world_random_is_deterministic_per_seed_and_spawns_inside_the_margin():
    a = World.random(FIELD, FIELD, [("rgv_a", 1), ("rgv_b", None)], random.Random(7))
    b = World.random(FIELD, FIELD, [("rgv_a", 1), ("rgv_b", None)], random.Random(7))
    assert _state(a) == _state(b)
    assert [(v.name, v.marker_id) for v in a.vehicles] == [("rgv_a", 1), ("rgv_b", None)]
    assert a.vehicle("rgv_b") is a.vehicles[1]
    spawns = [World.random(FIELD, FIELD, _fleet(10), random.Random(s), margin_m=2.0)
              for s in range(30)]
    vehicles = [v for w in spawns for v in w.vehicles]
    assert all(2.0 <= v.x_m <= FIELD - 2.0 and 2.0 <= v.y_m <= FIELD - 2.0 for v in vehicles)
    assert all(v.stopped_until_s is None and 0.0 <= v.speed_mps <= 2.0 for v in vehicles)
    assert len({round(v.x_m, 6) for v in vehicles}) == len(vehicles)  # not a fixed spawn
    # Uniform: about half of the vehicles spawn in the western half, and speeds average ~1.
    west = sum(v.x_m < FIELD / 2 for v in vehicles) / len(vehicles)
    assert west == pytest.approx(0.5, abs=0.1)
    assert sum(v.speed_mps for v in vehicles) / len(vehicles) == pytest.approx(1.0, abs=0.15)


# --- scripted vehicles --------------------------------------------------------------------------


def _drive_then_stop(t: float) -> tuple[float, float, float]:
    """East at 1.5 m/s from (5, 10) until t = 40 s, then parked."""
    return (5.0 + 1.5 * min(t, 40.0), 10.0, 0.0)


def test_a_scripted_vehicle_follows_its_script_and_its_velocity_is_the_difference():
    world = World.random(FIELD, FIELD, TWO, random.Random(3),
                         scripted={"rgv_a": _drive_then_stop})
    a = world.vehicle("rgv_a")
    assert (a.x_m, a.y_m) == (5.0, 10.0)
    while world.time_s < 60.0:
        world.step(0.5)
        assert (a.x_m, a.y_m, a.heading_rad) == _drive_then_stop(world.time_s)
        vx, vy = a.velocity_mps
        assert vy == 0.0
        if world.time_s <= 40.0:
            assert vx == pytest.approx(1.5, rel=1e-9)
        elif world.time_s >= 40.5:
            assert vx == 0.0
    # Scripting rgv_a did not change rgv_b's path.
    plain = World.random(FIELD, FIELD, TWO, random.Random(3))
    while plain.time_s < 60.0:
        plain.step(0.5)
    b, b_plain = world.vehicle("rgv_b"), plain.vehicle("rgv_b")
    assert (b.x_m, b.y_m, b.stopped_until_s) == (b_plain.x_m, b_plain.y_m,
                                                 b_plain.stopped_until_s)


# --- arguments ------------------------------------------------------------------------------------


def _vehicle(**changes: object) -> list[GroundVehicle]:
    v = GroundVehicle("a", 1, 5.0, 5.0, 0.0, 1.0)
    for key, value in changes.items():
        setattr(v, key, value)
    return [v]


@pytest.mark.parametrize(("args", "kwargs", "word"), [
    ((0.0, 10.0, _vehicle()), {}, "width_m"),
    ((10.0, math.nan, _vehicle()), {}, "length_m"),
    ((10.0, 10.0, _vehicle()), {"stop_probability": 1.5}, "stop_probability"),
    ((10.0, 10.0, _vehicle()), {"stop_probability": -0.1}, "stop_probability"),
    ((10.0, 10.0, _vehicle()), {"stop_duration_s": -1.0}, "stop_duration_s"),
    ((10.0, 10.0, _vehicle()), {"max_speed_mps": -1.0}, "max_speed_mps"),
    ((10.0, 10.0, _vehicle()), {"stop_probability": 1.0, "stop_duration_s": 0.0},
     "stop_duration_s"),
    ((10.0, 10.0, _vehicle(x_m=11.0)), {}, "outside the field"),
    ((10.0, 10.0, _vehicle(speed_mps=3.0)), {}, "speed_mps"),
    ((10.0, 10.0, _vehicle() + _vehicle()), {}, "unique"),
    ((10.0, 10.0, _vehicle()), {"scripted": {"zz": _drive_then_stop}}, "zz"),
])
def test_bad_arguments_are_refused_by_name(args, kwargs, word):
    with pytest.raises(ValueError, match=word):
        World(*args[:2], args[2], random.Random(0), **kwargs)


def test_bad_steps_and_margins_are_refused():
    world = World(10.0, 10.0, _vehicle(), random.Random(0))
    for dt in (-0.1, math.inf, math.nan):
        with pytest.raises(ValueError, match="dt_s"):
            world.step(dt)
    with pytest.raises(ValueError, match="margin_m"):
        World.random(10.0, 10.0, TWO, random.Random(0), margin_m=5.0)
    world.step(0.0)
    assert world.time_s == 0.0
