"""The flight's lasting attitude errors: what they do to a point, and what an estimate keeps."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from alligatr.api import Detection, Observation, VehicleAttitude
from alligatr.flightdata.format import observation_from
from alligatr.mission.schema import resolve_params
from alligatr.perception.camera import PRESETS
from alligatr.perception.localizers import PinholeLocalizer
from alligatr.perception.pipeline import _with_lasting_errors, attitude_bias_m
from alligatr.tracking import estimate_moving, estimate_stationary

DEG = math.pi / 180.0
WIDE = PRESETS["imx708-wide-binned"]
PINHOLE = PinholeLocalizer(resolve_params(PinholeLocalizer.params_schema, {}))


def _placed(pixel: tuple[float, float], pose: VehicleAttitude) -> np.ndarray:
    [obs] = PINHOLE.locate([Detection(pixel[0], pixel[1], 0.9, 0.0, "primary")], pose, WIDE)
    return np.array([obs.x_m, obs.y_m])


@pytest.mark.parametrize("yaw_deg", [0.0, 37.0, 145.0, -100.0])
@pytest.mark.parametrize("pixel", [(1152.0, 648.0), (1900.0, 300.0), (200.0, 1100.0)])
def test_each_column_is_how_far_the_real_ray_moves_for_that_error(yaw_deg, pixel):
    # Against the pinhole localizer's exact rays: the same pixel placed with the pose's pitch,
    # roll or yaw off by a small angle lands where the column (times the angle) says.
    pose = VehicleAttitude(3.0, -2.0, 13.7, roll_rad=2 * DEG, pitch_rad=-1 * DEG,
                           yaw_rad=yaw_deg * DEG)
    at = _placed(pixel, pose)
    tilt, heading = 0.5 * DEG, 2.0 * DEG
    columns = np.array(attitude_bias_m(at[0], at[1], pose, tilt, heading))
    d = 1e-4
    moved = [_placed(pixel, dataclasses.replace(pose, pitch_rad=pose.pitch_rad + d)) - at,
             _placed(pixel, dataclasses.replace(pose, roll_rad=pose.roll_rad + d)) - at,
             _placed(pixel, dataclasses.replace(pose, yaw_rad=pose.yaw_rad + d)) - at]
    for column, shift, sigma in zip(columns, moved, (tilt, tilt, heading), strict=True):
        predicted = column * d / sigma
        # (an error is as likely either way: only the direction and size matter)
        sign = 1.0 if predicted @ shift >= 0 else -1.0
        # first order, at a few degrees of tilt: within 6% of the move
        assert np.linalg.norm(sign * predicted - shift) <= 0.06 * np.linalg.norm(shift) + 1e-9


def test_the_pipeline_stamps_the_columns_only_when_the_vehicle_has_lasting_errors():
    obs = Observation(1.0, 2.0, ((0.01, 0.0), (0.0, 0.01)), 0.0, "primary")
    plain = VehicleAttitude(0.0, 0.0, 10.0)
    assert _with_lasting_errors([obs], plain) == [obs]  # a seed model's flight: untouched
    biased = dataclasses.replace(plain, tilt_bias_sigma_rad=0.01, heading_bias_sigma_rad=0.03)
    [stamped] = _with_lasting_errors([obs], biased)
    assert stamped.attitude_bias_m == attitude_bias_m(1.0, 2.0, biased, 0.01, 0.03)
    # its covariance is the whole error's: the lasting errors' outer products are in it
    columns = np.array(stamped.attitude_bias_m)
    assert np.array(stamped.covariance_m2) == pytest.approx(
        np.array(obs.covariance_m2) + columns.T @ columns)
    # nadir: a tilt moves it by the height times the angle; a turn by the offset times it
    ahead, right, turn = np.array(stamped.attitude_bias_m)
    assert np.linalg.norm(turn) == pytest.approx(math.hypot(1.0, 2.0) * 0.03)
    assert np.linalg.norm(ahead) == pytest.approx(0.01 * (10.0 + 1.0 / 10.0), rel=0.05)
    assert np.linalg.norm(right) == pytest.approx(0.01 * (10.0 + 4.0 / 10.0), rel=0.05)
    # ... and the flight file keeps them
    assert observation_from(dataclasses.asdict(stamped)) == stamped


def _seen(bias: tuple[float, float, float], circling: bool, seed: int, n: int = 300,
          target: tuple[float, float] = (20.0, 20.0)) -> list[Observation]:
    """A stopped target seen ``n`` times from 13.7 m, by a drone hovering over it or circling
    it 3.7 m out facing it, with a lasting tilt (forward, right) and heading error ``bias``."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = i / 30.0
        if circling:
            theta = 2 * math.pi * i / n * 2  # two turns
            x, y = target[0] + 3.7 * math.cos(theta), target[1] + 3.7 * math.sin(theta)
            yaw = math.atan2(target[1] - y, target[0] - x)
        else:
            x, y, yaw = target[0] + 0.1, target[1] - 0.1, 0.3
        pose = VehicleAttitude(x, y, 13.7, yaw_rad=yaw, tilt_bias_sigma_rad=1.0,
                               heading_bias_sigma_rad=1.0)
        columns = np.array(attitude_bias_m(target[0], target[1], pose, 1.0, 1.0))
        shift = columns.T @ np.asarray(bias)
        noise = rng.normal(0.0, 0.05, 2)
        said = np.array(attitude_bias_m(target[0], target[1], pose, 1.1 * DEG, 2.2 * DEG))
        cov = 0.0025 * np.eye(2) + said.T @ said  # as the pipeline stamps it
        out.append(Observation(target[0] + shift[0] + noise[0], target[1] + shift[1] + noise[1],
                               ((cov[0, 0], cov[0, 1]), (cov[1, 0], cov[1, 1])), t,
                               "secondary", source="test",
                               attitude_bias_m=tuple(map(tuple, said))))
    return out


def test_a_hover_keeps_the_whole_bias_and_says_so_an_orbit_cancels_it():
    hover = estimate_stationary(_seen((0.0, 0.0, 0.0), circling=False, seed=1))
    orbit = estimate_stationary(_seen((0.0, 0.0, 0.0), circling=True, seed=1))
    assert hover is not None
    assert orbit is not None
    # From a hover the tilt's one sigma, 1.1 deg at 13.7 m, is 0.26 m per axis: 0.75 m 2DRMS.
    assert hover.two_drms_m == pytest.approx(2 * math.sqrt(2) * 13.7 * 1.1 * DEG, rel=0.05)
    # Facing the target round a circle, each lasting error pushes another way and cancels.
    assert orbit.two_drms_m < 0.1


@pytest.mark.parametrize("circling", [False, True])
def test_the_truth_lies_in_the_predicted_circle_as_often_as_it_claims(circling):
    rng = np.random.default_rng(7)
    inside, runs = 0, 200
    for k in range(runs):
        bias = (rng.normal(0, 1.1 * DEG), rng.normal(0, 1.1 * DEG), rng.normal(0, 2.2 * DEG))
        est = estimate_stationary(_seen(bias, circling, seed=k, n=90))
        assert est is not None
        inside += math.hypot(est.x_m - 20.0, est.y_m - 20.0) <= est.two_drms_m
    # 2DRMS holds the truth 95% to 98% of the time (the band allows for 200 runs)
    assert 0.92 <= inside / runs <= 1.0
    # without the lasting errors in it, a hover's prediction would hold it far less often


def test_the_moving_model_counts_them_too():
    obs = _seen((0.0, 0.0, 0.0), circling=False, seed=3)
    still = estimate_stationary(obs)
    moving = estimate_moving(obs)
    assert still is not None
    assert moving is not None
    assert moving.two_drms_m >= still.two_drms_m * 0.99
    # taken for independent errors, the same observations would claim far better
    bare = [dataclasses.replace(o, attitude_bias_m=()) for o in obs]
    assert estimate_moving(bare).two_drms_m < 0.2 * moving.two_drms_m
