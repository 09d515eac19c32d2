"""The simulated flight's error models (``seed`` and ``field``): each error does what it says."""

from __future__ import annotations

import math
import random
import re
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

from alligatr.api import Setpoint
from alligatr.campaign.campaign import run_options
from alligatr.campaign.outcome import fly
from alligatr.sim.errors import ERROR_MODELS, CameraErrors, GaussMarkov, error_model
from alligatr.validation import load
from alligatr.vehicles import MockVehicle

ROOT = Path(__file__).resolve().parents[2]
MISSION = load(ROOT / "missions" / "alligatr.yaml")
DEG = math.pi / 180.0
FIELD_ADDITIONS = ("position_sigma", "attitude_bias", "yaw_bias", "mount_bias", "frame_delay",
                   "frame_jitter", "wind_speed", "wind_gust")


def _mock(**params: object) -> MockVehicle:
    vehicle = MockVehicle({"seed": 7, **params})  # SI, as the registry converts them
    vehicle.start(MISSION)
    return vehicle


def _hover(vehicle: MockVehicle, seconds: float, altitude_m: float = 13.7) -> None:
    """Climb over the pad, then fly to the field and hold there for ``seconds``."""
    vehicle.command(Setpoint(20.0, 20.0, altitude_m))
    t = 0.0
    while t < seconds:
        vehicle.advance(1 / 30)
        t += 1 / 30


def test_the_named_models_carry_the_documented_figures() -> None:
    seed, field = ERROR_MODELS["seed"], ERROR_MODELS["field"]
    assert seed.altitude_sigma == pytest.approx(8.2 * 0.3048)
    assert seed.attitude_sigma == pytest.approx(2 * DEG)
    assert all(getattr(seed, name) == 0.0 for name in FIELD_ADDITIONS)
    # field adds to the seed's errors, it does not replace them
    assert (field.altitude_sigma, field.attitude_sigma) == (seed.altitude_sigma,
                                                            seed.attitude_sigma)
    assert field.position_sigma == 1.0
    assert field.yaw_bias == pytest.approx(2 * DEG)
    assert field.wind_speed == pytest.approx(4.5)  # 10 mph, UAS 9.5
    assert all(getattr(field, name) > 0.0 for name in FIELD_ADDITIONS)


def test_a_parameter_set_on_its_own_overrides_the_models() -> None:
    model = error_model("field", {"position_sigma": 3.0, "wind_speed": None})
    assert model.position_sigma == 3.0
    assert model.wind_speed == ERROR_MODELS["field"].wind_speed  # None: the model's


@pytest.mark.parametrize(("name", "overrides", "words"), [
    ("gps", {}, "the error models are seed, field"),
    ("field", {"position_sigma": -1.0}, "position_sigma=-1.0 must be a finite number >= 0"),
    ("field", {"position_time": 0.0}, "position_time=0.0 must be a finite number > 0"),
    ("field", {"wind_speed": math.inf}, "wind_speed=inf"),
    ("field", {"wind_tilt": math.pi / 2}, "less than a right angle"),
    ("field", {"colour": 1.0}, "colour: not an error model's parameter"),
])
def test_a_bad_model_or_figure_is_refused_with_its_name(name, overrides, words) -> None:
    with pytest.raises(ValueError, match=re.escape(words)):
        error_model(name, overrides)


def test_a_gauss_markov_error_wanders_with_its_sigma_and_forgets_over_its_time() -> None:
    walk = GaussMarkov(2.0, 10.0, random.Random(1))
    xs = []
    for _ in range(20_000):
        walk.step(0.5)
        xs.append(walk.x)
    assert statistics.pstdev(xs) == pytest.approx(2.0, rel=0.1)
    # correlation after one tau is about 1/e, after ten taus about none
    lag = 20  # 10 s
    pairs = list(zip(xs, xs[lag:], strict=False))
    mean = statistics.fmean(xs)
    var = statistics.pvariance(xs)
    corr = statistics.fmean((a - mean) * (b - mean) for a, b in pairs) / var
    assert corr == pytest.approx(math.exp(-1.0), abs=0.08)


def test_the_seed_model_flies_the_same_as_a_field_model_with_its_additions_at_zero() -> None:
    # The field model's errors draw from generators of their own: switched off, not one of the
    # seed model's draws moves.
    zero = {name: 0.0 for name in FIELD_ADDITIONS}
    a, b = _mock(), _mock(errors="field", **zero)
    _hover(a, 40.0)
    _hover(b, 40.0)
    assert a.truth() == b.truth()
    assert a.state() == b.state()


def test_the_field_model_reports_a_position_off_the_truth_by_a_wandering_metre() -> None:
    offsets = []
    for seed in range(12):
        v = MockVehicle({"seed": seed, "errors": "field", "wind_speed": 0.0, "wind_gust": 0.0})
        v.start(MISSION)
        _hover(v, 20.0)
        state, truth = v.state(), v.truth()
        assert state is not None
        offsets.append((state.x_m - truth[0], state.y_m - truth[1]))
        assert offsets[-1] == pytest.approx(v.position_error_m)
    spread = statistics.pstdev([c for o in offsets for c in o])
    assert 0.5 < spread < 1.6  # about the model's 1 m
    seed_model = _mock()
    _hover(seed_model, 20.0)
    state = seed_model.state()
    assert state is not None
    assert (state.x_m, state.y_m) == seed_model.truth()[:2]  # the seed model: exact


def test_the_attitude_bias_stays_for_the_flight() -> None:
    v = _mock(errors="field", attitude_sigma=0.0, attitude_bias=1 * DEG, yaw_bias=3 * DEG,
              wind_speed=0.0, wind_gust=0.0)
    _hover(v, 5.0)
    first = v.state()
    assert first is not None
    bias = (first.roll_rad - v.truth()[3], first.yaw_rad - v.truth()[5])
    assert bias != (0.0, 0.0)
    _hover(v, 30.0)
    later = v.state()
    assert later is not None
    assert (later.roll_rad - v.truth()[3], later.yaw_rad - v.truth()[5]) == pytest.approx(bias)


def test_a_steady_wind_tilts_the_hovering_copter_by_its_tilt() -> None:
    v = _mock(errors="field", wind_speed=4.5, wind_gust=0.0, wind_tilt=3 * DEG)
    _hover(v, 40.0)
    drone = v.drone
    assert drone is not None
    tilt = math.hypot(drone.roll_rad, drone.pitch_rad)
    assert tilt == pytest.approx(3 * DEG, rel=0.02)
    calm = _mock()
    _hover(calm, 40.0)
    assert calm.drone is not None
    assert (calm.drone.roll_rad, calm.drone.pitch_rad) == (0.0, 0.0)


def test_a_delayed_frame_is_exposed_at_the_pose_of_its_delay_earlier() -> None:
    model = error_model("field", {"frame_delay": 1 / 30, "frame_jitter": 0.0, "mount_bias": 0.0})
    cams = CameraErrors(model, seed=3)
    poses = [(float(i), 0.0, 10.0, 0.0, 0.0, 0.1 * i) for i in range(5)]
    out = [cams.delayed(i / 30, p) for i, p in enumerate(poses)]
    assert out[0] == poses[0]  # nothing older yet
    for i in range(1, 5):
        assert out[i] == pytest.approx(poses[i - 1])
    half = CameraErrors(error_model("field", {"frame_delay": 0.5 / 30, "frame_jitter": 0.0}),
                        seed=3)
    half.delayed(0.0, poses[0])
    assert half.delayed(1 / 30, poses[1])[0] == pytest.approx(0.5)


def test_each_camera_has_its_own_mounting_error_for_the_flight() -> None:
    cams = CameraErrors(error_model("field"), seed=5)
    pose = (1.0, 2.0, 10.0, 0.0, 0.0, 0.0)
    a, b = cams.pose("primary", pose), cams.pose("secondary", pose)
    assert a[:3] == b[:3] == pose[:3]
    assert a[3:] != b[3:]
    assert cams.pose("primary", pose) == a  # drawn once
    assert all(abs(x) < 5 * DEG for x in a[3:])
    assert CameraErrors(error_model("field"), seed=5).pose("primary", pose) == a  # the seed's


def test_a_field_run_misses_by_more_than_a_seed_run_and_is_reproducible() -> None:
    seed = fly(MISSION, 0, 0, {})
    field = fly(MISSION, 0, 0, {"field-errors": 1.0})
    again = fly(MISSION, 0, 0, {"field-errors": 1.0})
    assert field.error_m == again.error_m
    worst_seed = max(e for k in seed.error_m.values() for e in k.values() if e is not None)
    worst_field = max(e for k in field.error_m.values() for e in k.values() if e is not None)
    assert worst_field > 3 * worst_seed
    assert run_options(0, {"field-errors": 1.0}).vehicle_params == {"errors": "field"}


def test_a_campaigns_position_sigma_sets_the_mocks_position_error() -> None:
    options = run_options(0, {"field-errors": 1.0, "position-sigma": 0.02})
    assert options.vehicle_params == {"errors": "field", "position_sigma": "0.02 m"}
    from alligatr.mission.schema import resolve_params

    # as the run builds it (alligatr.run.assembly), units converted by the schema
    vehicle = MockVehicle(resolve_params(MockVehicle.params_schema,
                                         {**options.vehicle_params, "seed": 0}))
    assert vehicle.errors.position_sigma == pytest.approx(0.02)
    assert vehicle.errors.mount_bias == ERROR_MODELS["field"].mount_bias  # the rest: field's


def test_the_mock_says_how_large_its_lasting_attitude_errors_are() -> None:
    # what the estimator needs to count them: the autopilot's bias with the mount's
    field = _mock(errors="field")
    _hover(field, 1.0)
    state = field.state()
    assert state is not None
    m = ERROR_MODELS["field"]
    assert state.tilt_bias_sigma_rad == pytest.approx(math.hypot(m.attitude_bias, m.mount_bias))
    assert state.heading_bias_sigma_rad == pytest.approx(math.hypot(m.yaw_bias, m.mount_bias))
    pose = state.attitude()
    assert (pose.tilt_bias_sigma_rad, pose.heading_bias_sigma_rad) == (
        state.tilt_bias_sigma_rad, state.heading_bias_sigma_rad)
    seed = _mock()
    _hover(seed, 1.0)
    plain = seed.state()
    assert plain is not None
    assert (plain.tilt_bias_sigma_rad, plain.heading_bias_sigma_rad) == (0.0, 0.0)


def test_run_flies_the_field_model_on_the_mock_and_refuses_it_for_a_live_vehicle() -> None:
    cli = [sys.executable, "-m", "alligatr.cli"]
    mission = str(ROOT / "missions" / "alligatr.yaml")
    live = subprocess.run([*cli, "run", mission, "--vehicle", "mavlink", "--errors", "field",
                           "--connect", "tcp:127.0.0.1:9", "--no-record"],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert live.returncode == 2, live.stderr
    assert "--errors: the mavlink vehicle has no error model" in live.stderr
    assert "Traceback" not in live.stderr


def test_an_estimate_counts_the_drones_own_position_error_once_fully() -> None:
    from dataclasses import replace

    from alligatr.api import Observation
    from alligatr.tracking.estimation import estimate_moving, estimate_stationary

    rng = random.Random(2)
    obs = [Observation(10.0 + rng.gauss(0, 0.1), 5.0 + rng.gauss(0, 0.1),
                       ((0.01, 0.0), (0.0, 0.01)), i / 30, "primary") for i in range(300)]
    plain = estimate_stationary(obs)
    assert plain is not None
    assert plain.two_drms_m < 0.05  # 300 observations of 0.1 m average down
    shifted = [replace(o, position_error_m=1.0) for o in obs]
    counted = estimate_stationary(shifted)
    assert counted is not None
    assert (counted.x_m, counted.y_m) == (plain.x_m, plain.y_m)  # the same estimate
    (cxx, _), (_, cyy) = plain.covariance_m2
    assert counted.covariance_m2[0][0] == pytest.approx(cxx + 1.0)
    assert counted.two_drms_m == pytest.approx(2 * math.sqrt(cxx + cyy + 2.0))
    moving = estimate_moving(shifted)
    assert moving is not None
    assert moving.two_drms_m > 2 * math.sqrt(2.0)


def test_the_pipeline_stamps_the_poses_position_error_on_whatever_a_localizer_places() -> None:
    from alligatr.api import Observation, VehicleAttitude
    from alligatr.perception.pipeline import _with_lasting_errors

    placed = [Observation(1.0, 2.0, ((0.1, 0.0), (0.0, 0.1)), 0.0, "primary")]
    pose = VehicleAttitude(0.0, 0.0, 10.0, position_sigma_m=0.7)
    assert [o.position_error_m for o in _with_lasting_errors(placed, pose)] == [0.7]
    exact = VehicleAttitude(0.0, 0.0, 10.0)
    assert _with_lasting_errors(placed, exact) is placed
    v = _mock(errors="field")
    _hover(v, 5.0)
    state = v.state()
    assert state is not None
    assert state.position_sigma_m == pytest.approx(1.0)
    assert state.attitude().position_sigma_m == state.position_sigma_m
    seed_model = _mock()
    _hover(seed_model, 5.0)
    assert seed_model.state().position_sigma_m == 0.0  # type: ignore[union-attr]
