"""The simulated drone's kinematics and the mock vehicle plugin."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import pytest

from alligatr.api import Setpoint, Vehicle
from alligatr.mission.model import Mission
from alligatr.mission.schema import resolve_params
from alligatr.registry import Registry
from alligatr.sim.drone import GRAVITY_MPS2, DroneLimits, SimDrone
from alligatr.units import LENGTH, parse_quantity
from alligatr.validation import load
from alligatr.vehicles import MockVehicle

FT = 0.3048
DEG = math.pi / 180.0
THIRTY_FT = parse_quantity("30 ft", LENGTH).value  # as the mission's guards read it
MISSION_PATH = Path(__file__).resolve().parents[2] / "missions" / "alligatr.yaml"
TICK = 1.0 / 30.0


@pytest.fixture(scope="module")
def mission() -> Mission:
    return load(MISSION_PATH)


def _airborne(home=(0.0, 0.0), z=10.0, seconds=10.0, dt=0.02) -> SimDrone:
    drone = SimDrone(home)
    drone.arm()
    drone.command(Setpoint(home[0], home[1], z))
    for _ in range(round(seconds / dt)):
        drone.step(dt)
    assert drone.position == (home[0], home[1], z)
    return drone


def _started(mission: Mission, **params) -> MockVehicle:
    vehicle = MockVehicle(resolve_params(MockVehicle.params_schema, params))
    vehicle.start(mission)
    return vehicle


def _fly(vehicle: MockVehicle, seconds: float) -> None:
    for _ in range(round(seconds / TICK)):
        vehicle.advance(TICK)


# --- kinematics -------------------------------------------------------------------------------


def test_takes_off_from_the_pad_and_reaches_30_ft_exactly(mission):
    vehicle = _started(mission)
    home = mission.field.home_m
    first = vehicle.state()
    assert (first.x_m, first.y_m, first.z_m) == (home[0], home[1], 0.0)
    assert first.armed
    assert first.guided
    assert first.mode == "GUIDED"
    vehicle.command(Setpoint(home[0], home[1], THIRTY_FT, transit=True))
    _fly(vehicle, 4.0)
    assert 0.0 < vehicle.state().z_m < THIRTY_FT  # still climbing at 2 m/s
    _fly(vehicle, 8.0)
    state = vehicle.state()
    assert state.z_m == THIRTY_FT  # exactly: the guard `altitude >= 30 ft` becomes true
    assert (state.x_m, state.y_m) == home
    assert (state.vx_mps, state.vy_mps, state.vz_mps) == (0.0, 0.0, 0.0)


def test_a_disarmed_drone_stays_on_the_pad_and_no_setpoint_takes_it_below_ground():
    drone = SimDrone((1.0, 2.0))
    drone.command(Setpoint(1.0, 2.0, 10.0))
    drone.step(2.0)
    assert drone.position == (1.0, 2.0, 0.0)
    drone.arm()
    drone.step(2.0)
    assert drone.position[2] > 0.0
    assert drone.disarm() is False  # refused in the air
    drone.command(Setpoint(1.0, 2.0, -5.0))
    lowest = math.inf
    for _ in range(1000):
        drone.step(0.02)
        lowest = min(lowest, drone.position[2])
    assert lowest == 0.0
    assert drone.position == (1.0, 2.0, 0.0)


@pytest.mark.parametrize("dt", [0.01, 0.02, 1 / 30, 0.05, 0.2])
def test_limits_hold_at_every_step(dt):
    limits = DroneLimits()
    drone = SimDrone((0.0, 0.0))
    drone.arm()
    legs = [Setpoint(0, 0, 18), Setpoint(80, 60, 18), Setpoint(-30, 10, 2, yaw_rad=3.0),
            Setpoint(10, -10, 15, speed_mps=1.0), Setpoint(10.5, -10, 0.5)]
    eps = 1e-9
    for leg in legs:
        drone.command(leg)
        cap = min(leg.speed_mps or math.inf, limits.max_speed_mps)
        for _ in range(round(60.0 / dt)):
            previous = drone.velocity
            drone.step(dt)
            vx, vy, vz = drone.velocity
            assert math.hypot(vx, vy) <= cap + eps
            assert -min(limits.max_descent_rate_mps, cap) - eps <= vz
            assert vz <= min(limits.max_climb_rate_mps, cap) + eps
            ax, ay, _ = drone.acceleration
            assert math.hypot(ax, ay) <= limits.max_acceleration_mps2 + eps
            dv = math.hypot(vx - previous[0], vy - previous[1])
            assert dv <= limits.max_acceleration_mps2 * dt + eps
            assert drone.position[2] >= 0.0
        assert drone.position == (leg.x_m, leg.y_m, leg.z_m)


@pytest.mark.parametrize("dt", [0.02, 0.05])
@pytest.mark.parametrize(("dx", "dy"), [(120.0, 0.0), (-70.0, 90.0)])
def test_a_long_horizontal_move_does_not_overshoot(dt, dx, dy):
    drone = _airborne()
    target = (dx, dy)
    distance = math.hypot(dx, dy)
    drone.command(Setpoint(dx, dy, 10.0))
    overshoot = 0.0
    for _ in range(round(60.0 / dt)):
        drone.step(dt)
        x, y, _ = drone.position
        along = (x * dx + y * dy) / distance  # distance travelled along the line
        overshoot = max(overshoot, along - distance)
    assert overshoot <= 0.05
    assert drone.position == (*target, 10.0)
    assert drone.velocity == (0.0, 0.0, 0.0)


def test_yaw_turns_at_the_yaw_rate_the_shortest_way():
    drone = _airborne()
    rate = DroneLimits().max_yaw_rate_radps
    dt = 0.02
    drone.command(Setpoint(0.0, 0.0, 10.0, yaw_rad=170 * DEG))
    steps = 0
    while drone.yaw_rad != 170 * DEG:
        before = drone.yaw_rad
        drone.step(dt)
        assert 0.0 < drone.yaw_rad - before <= rate * dt + 1e-12
        steps += 1
    assert steps == pytest.approx(170 / 90 / dt, abs=1)
    # From 170 deg to -170 deg is 20 deg counter-clockwise through 180, not 340 clockwise.
    drone.command(Setpoint(0.0, 0.0, 10.0, yaw_rad=-170 * DEG))
    for _ in range(round(20 / 90 / dt) + 1):
        drone.step(dt)
        assert abs(drone.yaw_rad) >= 170 * DEG - 1e-12
    assert drone.yaw_rad == pytest.approx(-170 * DEG, abs=1e-12)
    drone.command(Setpoint(0.0, 0.0, 10.0, yaw_rad=170 * DEG))  # and back, clockwise
    for _ in range(round(20 / 90 / dt) + 1):
        drone.step(dt)
        assert abs(drone.yaw_rad) >= 170 * DEG - 1e-12
    assert drone.yaw_rad == pytest.approx(170 * DEG, abs=1e-12)
    drone.command(Setpoint(0.0, 0.0, 10.0, yaw_rad=-170 * DEG))
    for _ in range(round(20 / 90 / dt) + 1):
        drone.step(dt)
    # No yaw in the setpoint keeps the heading.
    drone.command(Setpoint(5.0, 5.0, 10.0))
    for _ in range(500):
        drone.step(dt)
    assert drone.yaw_rad == pytest.approx(-170 * DEG, abs=1e-12)


def test_hold_brakes_without_turning_back():
    drone = _airborne()
    drone.command(Setpoint(200.0, 0.0, 10.0))
    for _ in range(300):
        drone.step(0.02)
    assert drone.velocity[0] == pytest.approx(5.0)
    at_hold = drone.position[0]
    drone.hold()
    for _ in range(500):
        drone.step(0.02)
        assert drone.velocity[0] >= 0.0
    assert drone.velocity == (0.0, 0.0, 0.0)
    assert at_hold < drone.position[0] < at_hold + 5.0


# --- attitude -----------------------------------------------------------------------------------


def test_accelerating_forward_pitches_nose_down_and_right_rolls_right_wing_down():
    drone = _airborne()  # yaw 0: facing east, body right is south
    drone.command(Setpoint(100.0, 0.0, 10.0))
    drone.step(0.02)
    assert drone.acceleration[0] == pytest.approx(3.0)
    assert drone.pitch_rad == pytest.approx(-math.atan(3.0 / GRAVITY_MPS2))
    assert drone.roll_rad == pytest.approx(0.0, abs=1e-12)
    for _ in range(2000):
        drone.step(0.02)
    assert drone.position == (100.0, 0.0, 10.0)
    assert (drone.roll_rad, drone.pitch_rad) == (0.0, 0.0)  # at rest, level

    drone = _airborne()
    drone.command(Setpoint(0.0, -100.0, 10.0))  # south: to the right of an east heading
    drone.step(0.02)
    assert drone.roll_rad == pytest.approx(math.atan(3.0 / GRAVITY_MPS2))
    assert drone.pitch_rad == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(("every", "spread_deg", "pitch_deg"), [(1, 0.01, 1.5), (2, 1.0, 4.0)])
def test_a_counter_clockwise_orbit_banks_left(every, spread_deg, pitch_deg):
    # A new setpoint every physics step, or every other one (a 30 Hz runner, 50 Hz physics):
    # the bank is steady either way, not a step-by-step jerk to full acceleration and back.
    centre, radius, speed, dt = (20.0, 30.0), 4.6, 2.0, 0.02
    drone = _airborne(home=(centre[0] + radius, centre[1]))
    theta = 0.0
    rolls, pitches = [], []
    for i in range(round(40.0 / dt)):  # as the orbit primitive: a point moving on the circle
        if i % every == 0:
            theta += speed / radius * dt * every
            drone.command(Setpoint(centre[0] + radius * math.cos(theta),
                                   centre[1] + radius * math.sin(theta), 10.0,
                                   yaw_rad=theta + math.pi / 2, speed_mps=speed))
        drone.step(dt)
        if i * dt > 20.0:  # steady state
            rolls.append(drone.roll_rad)
            pitches.append(drone.pitch_rad)
    expected = -math.atan(speed**2 / (radius * GRAVITY_MPS2))  # a left turn: right wing up
    assert expected == pytest.approx(-5.07 * DEG, abs=0.01 * DEG)
    assert max(rolls) < 0.0
    assert statistics.fmean(rolls) == pytest.approx(expected, abs=0.3 * DEG)
    assert max(rolls) - min(rolls) < spread_deg * DEG
    assert max(abs(p) for p in pitches) < pitch_deg * DEG  # far below 17 deg: full braking


# --- the mock vehicle ---------------------------------------------------------------------------


def _script(vehicle: MockVehicle) -> list[object]:
    """A short flight; everything the vehicle reports and the truth, at every tick."""
    out: list[object] = []
    legs = [Setpoint(-9.144, -9.144, 12.0), Setpoint(20.0, 25.0, 15.0, yaw_rad=1.0)]
    for leg in legs:
        vehicle.command(leg)
        for _ in range(90):
            vehicle.advance(TICK)
            out += [vehicle.state(), vehicle.truth()]
    return out


def test_a_seed_gives_the_same_run_bit_for_bit_and_another_seed_another_bias(mission):
    first = _started(mission, seed=7)
    again = _started(mission, seed=7)
    other = _started(mission, seed=8)
    assert _script(first) == _script(again)
    assert first.bias_m == again.bias_m
    assert other.bias_m != first.bias_m
    first.start(mission)  # a new run from the same seed repeats it
    assert _script(first) == _script(_started(mission, seed=7))


def test_the_trajectory_does_not_depend_on_how_the_clock_is_cut(mission):
    fine, coarse = _started(mission), _started(mission)
    for vehicle in (fine, coarse):
        vehicle.command(Setpoint(10.0, 5.0, 12.0, yaw_rad=2.0))
    for _ in range(300):
        fine.advance(TICK)
    for _ in range(20):
        coarse.advance(0.5)
    assert fine.time_s == pytest.approx(10.0)
    assert fine.truth() == coarse.truth()
    assert fine.state().time_s == coarse.state().time_s == pytest.approx(10.0)


def test_reported_height_minus_true_height_is_the_bias(mission):
    vehicle = _started(mission, seed=3, altitude_sigma="8.2 ft")
    bias = vehicle.bias_m
    assert bias != 0.0
    assert abs(bias) < 4 * 8.2 * FT
    home = mission.field.home_m
    vehicle.command(Setpoint(home[0], home[1], 50 * FT))
    _fly(vehicle, 15.0)
    state = vehicle.state()
    truth = vehicle.truth()
    assert state.z_m == 50 * FT  # the autopilot reaches its setpoint in its own estimate
    assert state.z_m - truth[2] == pytest.approx(bias, abs=1e-12)
    assert (truth[0], truth[1]) == (state.x_m, state.y_m)
    assert state.altitude_sigma_m == pytest.approx(8.2 * FT)
    assert _started(mission, altitude_sigma="0 ft").bias_m == 0.0


def test_the_reported_attitude_has_the_configured_noise(mission):
    vehicle = _started(mission, seed=11, attitude_sigma="1.5 deg")
    _, _, _, roll, pitch, yaw = vehicle.truth()
    states = [vehicle.state() for _ in range(4000)]
    assert {s.attitude_sigma_rad for s in states} == {states[0].attitude_sigma_rad}
    assert states[0].attitude_sigma_rad == pytest.approx(1.5 * DEG)
    for errors in ([s.roll_rad - roll for s in states], [s.pitch_rad - pitch for s in states],
                   [s.yaw_rad - yaw for s in states]):
        assert statistics.fmean(errors) == pytest.approx(0.0, abs=0.1 * DEG)
        assert statistics.stdev(errors) == pytest.approx(1.5 * DEG, rel=0.05)
    assert vehicle.truth()[3:] == (roll, pitch, yaw)  # the truth has no noise


def test_outside_guided_setpoints_are_ignored_and_the_drone_holds(mission):
    vehicle = _started(mission)
    vehicle.command(Setpoint(0.0, 0.0, 12.0))
    _fly(vehicle, 10.0)
    vehicle.command(Setpoint(45.0, 45.0, 12.0))
    _fly(vehicle, 6.0)
    moving = vehicle.state()
    assert math.hypot(moving.vx_mps, moving.vy_mps) == pytest.approx(5.0)
    assert vehicle.events() == []
    vehicle.set_mode("LOITER")
    for _ in range(300):
        vehicle.command(Setpoint(0.0, 45.0, 20.0))
        vehicle.advance(TICK)
    held = vehicle.state()
    assert (held.mode, held.guided) == ("LOITER", False)
    assert (held.vx_mps, held.vy_mps, held.vz_mps) == (0.0, 0.0, 0.0)
    assert held.z_m == 12.0
    braking = math.hypot(held.x_m - moving.x_m, held.y_m - moving.y_m)
    assert 0.0 < braking < 5.0  # it stopped near where it was, on its way
    assert vehicle.events() == ["mode GUIDED -> LOITER", "setpoint refused: in mode LOITER"]
    vehicle.set_mode("GUIDED")
    vehicle.command(Setpoint(0.0, 45.0, 20.0))
    _fly(vehicle, 20.0)
    back = vehicle.state()
    assert (back.x_m, back.y_m, back.z_m, back.guided) == (0.0, 45.0, 20.0, True)
    assert vehicle.events() == ["mode LOITER -> GUIDED"]


def test_battery_drains_and_state_is_none_before_start(mission):
    vehicle = MockVehicle({})
    assert vehicle.state() is None
    vehicle.command(Setpoint(0.0, 0.0, 10.0))  # ignored, never raises
    vehicle.advance(1.0)
    vehicle.start(mission)
    assert vehicle.state().battery == 1.0
    _fly(vehicle, 60.0)
    assert vehicle.state().battery == pytest.approx(1.0 - 60.0 / 1200.0)


# --- the plugin ---------------------------------------------------------------------------------


def test_the_registry_finds_and_builds_it_with_units_converted():
    registry = Registry()
    info = registry.find("vehicles", "mock")
    assert info.distribution == "alligatr"
    cls = registry.load(info)
    assert cls is MockVehicle
    params = resolve_params(cls.params_schema, {
        "seed": 4, "max_speed": "10 ft/s", "max_acceleration": "2 m/s^2",
        "max_climb_rate": "1 m/s", "altitude_sigma": "1 m",
        "attitude_sigma": "0.5 deg", "rate": "100 Hz", "max_yaw_rate": "45 deg/s"})
    vehicle = registry.build(info, params)
    assert isinstance(vehicle, MockVehicle)
    assert vehicle.seed == 4
    assert vehicle.limits.max_speed_mps == pytest.approx(3.048)
    assert vehicle.limits.max_acceleration_mps2 == 2.0
    assert vehicle.limits.max_climb_rate_mps == 1.0
    assert vehicle.limits.max_yaw_rate_radps == pytest.approx(math.pi / 4)
    assert vehicle.altitude_sigma_m == 1.0
    assert vehicle.attitude_sigma_rad == pytest.approx(0.5 * DEG)
    assert vehicle.rate_hz == 100.0


def test_defaults_are_converted_and_bad_units_are_refused():
    params = resolve_params(MockVehicle.params_schema, {})
    assert params["altitude_sigma"] == pytest.approx(8.2 * FT)
    assert params["attitude_sigma"] == pytest.approx(2 * DEG)
    assert params["max_speed"] == 5.0
    assert params["max_acceleration"] == 3.0
    assert params["rate"] == 50.0
    assert params["seed"] == 0
    built, bare = MockVehicle(params), MockVehicle({})
    assert (built.limits, built.altitude_sigma_m, built.attitude_sigma_rad, built.rate_hz) == (
        bare.limits, bare.altitude_sigma_m, bare.attitude_sigma_rad, bare.rate_hz)
    with pytest.raises(ValueError, match="max_speed"):
        resolve_params(MockVehicle.params_schema, {"max_speed": "5 m"})
    with pytest.raises(ValueError, match="rate"):
        resolve_params(MockVehicle.params_schema, {"rate": "0 Hz"})
    with pytest.raises(ValueError, match="wind"):
        resolve_params(MockVehicle.params_schema, {"wind": "3 m/s"})


def test_it_is_a_vehicle():
    vehicle = MockVehicle({})
    assert isinstance(vehicle, Vehicle)
    assert MockVehicle.name == "mock"
    assert "\n" not in MockVehicle.description
