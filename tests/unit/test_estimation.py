"""``alligatr.tracking.estimation``: robust batch and windowed least squares of observations."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from alligatr.api import Observation
from alligatr.sim.errors import GaussMarkov
from alligatr.sim.scoring import STRETCH_MIN, estimate_kind
from alligatr.tracking import (
    Estimate,
    WindowedEstimator,
    estimate_moving,
    estimate_stationary,
)

FIELD_M = 150 * 0.3048  # the reference field's side, 45.72 m
ROBUST = ["huber", "soft_l1", "cauchy"]
LOSSES = [*ROBUST, "linear"]


def observe(rng: np.random.Generator, n: int, start: tuple[float, float], *,
            velocity: tuple[float, float] = (0.0, 0.0), rate_hz: float = 30.0,
            outliers: int = 0) -> tuple[list[Observation], np.ndarray]:
    """``n`` observations of a target at ``start`` (moving at ``velocity``), one per frame.

    Each has its own anisotropic covariance: a major axis of 0.3 m to 1.5 m (one sigma), a minor
    axis of 0.2 to 1 times that, at a random angle; the error is drawn from exactly that
    covariance. The last ``outliers`` observations (at random frames) are false positives,
    uniform over the field, with a covariance like a real detection's. Returns the
    observations and a mask of the false ones.
    """
    major = rng.uniform(0.3, 1.5, n)
    minor = major * rng.uniform(0.2, 1.0, n)
    angle = rng.uniform(0.0, math.pi, n)
    c, s = np.cos(angle), np.sin(angle)
    cxx = c * c * major**2 + s * s * minor**2
    cyy = s * s * major**2 + c * c * minor**2
    cxy = c * s * (major**2 - minor**2)
    t = np.arange(n) / rate_hz
    e1, e2 = rng.standard_normal((2, n))
    x = start[0] + velocity[0] * t + c * major * e1 - s * minor * e2
    y = start[1] + velocity[1] * t + s * major * e1 + c * minor * e2
    false = np.zeros(n, dtype=bool)
    false[rng.choice(n, outliers, replace=False)] = True
    x[false] = rng.uniform(0.0, FIELD_M, outliers)
    y[false] = rng.uniform(0.0, FIELD_M, outliers)
    obs = [Observation(float(x[i]), float(y[i]), ((float(cxx[i]), float(cxy[i])),
                                                  (float(cxy[i]), float(cyy[i]))),
                       float(t[i]), "primary", source="test") for i in range(n)]
    return obs, false


def error(est: Estimate, truth: tuple[float, float]) -> np.ndarray:
    return np.array([est.x_m - truth[0], est.y_m - truth[1]])


def nees_band(dof_per_run: int, runs: int, p: float = 0.001) -> tuple[float, float]:
    """Where the mean NEES of ``runs`` consistent runs lies with probability 1 - p.

    If the covariance is right, each run's NEES is chi-square with ``dof_per_run`` degrees of
    freedom, so the sum over independent runs is chi-square with ``dof_per_run * runs``.
    """
    total = dof_per_run * runs
    return (stats.chi2.ppf(p / 2, total) / runs, stats.chi2.ppf(1 - p / 2, total) / runs)


# ---------------------------------------------------------------------------------------------
# Consistency: the predicted covariance is the real one


@pytest.mark.parametrize("loss", LOSSES)
def test_recovers_a_known_position_within_its_predicted_covariance(loss):
    rng = np.random.default_rng(20260101)
    runs = 200
    nees, squared_errors, traces = [], [], []
    for _ in range(runs):
        truth = (float(rng.uniform(5, 40)), float(rng.uniform(5, 40)))
        obs, _ = observe(rng, 100, truth)
        est = estimate_stationary(obs, loss=loss)
        assert est is not None
        assert est.converged
        assert (est.used, est.dropped) == (100, 0)
        e = error(est, truth)
        cov = np.array(est.covariance_m2)
        nees.append(float(e @ np.linalg.solve(cov, e)))
        squared_errors.append(float(e @ e))
        traces.append(float(np.trace(cov)))
    # The mean NEES of 200 consistent runs lies in [1.57, 2.50] with probability 99.9%;
    # the robust losses' covariance is the Huber-weighted normal matrix, which matches the
    # M-estimator's true variance on Gaussian data within 1% (so the band still applies).
    low, high = nees_band(2, runs)
    assert low < np.mean(nees) < high
    # Empirical against predicted 2DRMS. ||e||^2 of one run has a relative standard deviation
    # of at most sqrt(2) (1 for an isotropic error, sqrt(2) when one axis dominates), so the
    # mean over 200 runs has at most 0.10 and its square root 0.05: 15% is three sigmas.
    empirical = 2 * math.sqrt(np.mean(squared_errors))
    predicted = 2 * math.sqrt(np.mean(traces))
    assert empirical == pytest.approx(predicted, rel=0.15)


def test_the_moving_models_state_covariance_is_consistent():
    rng = np.random.default_rng(7)
    runs = 100
    nees = []
    for _ in range(runs):
        start = (float(rng.uniform(5, 40)), float(rng.uniform(5, 40)))
        velocity = (float(rng.normal(0, 1.5)), float(rng.normal(0, 1.5)))
        obs, _ = observe(rng, 100, start, velocity=velocity, rate_hz=10.0)
        est = estimate_moving(obs)
        assert est is not None
        assert est.is_moving_model
        assert est.vx_mps is not None
        assert est.vy_mps is not None
        t = obs[-1].time_s
        assert est.epoch_s == t
        truth = np.array([start[0] + velocity[0] * t, start[1] + velocity[1] * t, *velocity])
        e = np.array([est.x_m, est.y_m, est.vx_mps, est.vy_mps]) - truth
        nees.append(float(e @ np.linalg.solve(np.array(est.state_covariance), e)))
    low, high = nees_band(4, runs)
    assert low < np.mean(nees) < high


def hover_with_a_biased_altimeter(seed: int, *, shared: bool) -> list[Observation]:
    """A target at (5, 0), 5 m off the nadir of a hover at 9.4 m, seen in 150 frames.

    The altimeter has one bias for the whole run (sigma 2.5 m) and the attitude fresh noise
    each frame (2 deg), as the localizer's linearization puts them on the ground.

    ``shared=False`` leaves ``altitude_error_m`` at zero, as an estimator that does not know the
    altimeter's error is common to every frame would see them.
    """
    rng = np.random.default_rng(seed)
    h, sigma_h, sigma_a, offset = 9.4, 2.5, math.radians(2.0), 5.0
    bias = rng.normal(0.0, sigma_h)
    out = []
    for i in range(150):
        # the ray's ground offset per metre of height, tilted by the frame's attitude error
        g = offset / h + rng.normal(0.0, sigma_a) * (1 + (offset / h) ** 2)
        g_cross = rng.normal(0.0, sigma_a) * math.hypot(1.0, offset / h)
        x, y = (h + bias) * g, (h + bias) * g_cross  # the drone at the origin, target at (5, 0)
        s = (sigma_h * g, sigma_h * g_cross)
        att = (sigma_a * h) ** 2 * (1 + (offset / h) ** 2) ** 2
        cov = ((s[0] ** 2 + att, s[0] * s[1]), (s[0] * s[1], s[1] ** 2 + att))
        out.append(Observation(x, y, cov, i / 10.0, "primary", source="test",
                               altitude_error_m=s if shared else (0.0, 0.0)))
    return out


def test_a_bias_shared_by_every_frame_stays_in_the_predicted_covariance():
    # Averaging 150 frames shrinks the attitude's error, not the altimeter's bias: with
    # altitude_error_m the prediction keeps the bias at full size and covers the error about
    # as often as a 2DRMS should; without it, the same estimate claims sqrt(150) times better.
    covered = {True: 0, False: 0}
    runs = 200
    for seed in range(runs):
        for shared in (True, False):
            obs = hover_with_a_biased_altimeter(seed, shared=shared)
            est = estimate_stationary(obs)
            assert est is not None
            err = math.hypot(est.x_m - 5.0, est.y_m)
            covered[shared] += err <= est.two_drms_m
    assert covered[True] / runs >= 0.93  # a 2DRMS holds 95% to 98%
    assert covered[False] / runs <= 0.3


def test_a_shared_error_larger_than_the_covariance_is_not_an_observation():
    good = Observation(1.0, 2.0, ((1.0, 0.0), (0.0, 1.0)), 0.0, "primary",
                       altitude_error_m=(0.9, 0.0))
    bad = replace(good, x_m=50.0, altitude_error_m=(1.5, 0.0))  # 1.5^2 > 1
    est = estimate_stationary([good, bad])
    assert est is not None
    assert (est.used, est.dropped) == (1, 1)
    assert (est.x_m, est.y_m) == pytest.approx((1.0, 2.0))


def test_linear_loss_with_equal_covariances_is_the_seeds_estimate_the_mean():
    # The seed's cost (19) is unweighted: with equal isotropic covariances sigma^2 I the
    # whitened least squares is the sample mean, with covariance sigma^2 / n.
    rng = np.random.default_rng(3)
    xy = rng.normal([10.0, 20.0], 0.5, size=(40, 2))
    obs = [Observation(float(x), float(y), ((0.25, 0.0), (0.0, 0.25)), i / 30, "p")
           for i, (x, y) in enumerate(xy)]
    est = estimate_stationary(obs, loss="linear")
    assert est is not None
    assert (est.x_m, est.y_m) == pytest.approx(tuple(xy.mean(axis=0)), abs=1e-9)
    assert np.array(est.covariance_m2) == pytest.approx(np.eye(2) * 0.25 / 40, abs=1e-12)
    assert est.two_drms_m == pytest.approx(2 * math.sqrt(2 * 0.25 / 40))
    assert est.state_covariance == est.covariance_m2
    assert est.epoch_s == obs[-1].time_s
    assert est.vx_mps is None
    assert est.vy_mps is None


# ---------------------------------------------------------------------------------------------
# Robustness to false positives


@pytest.mark.parametrize("loss", ROBUST)
def test_not_dragged_by_ten_percent_outliers(loss):
    # The target sits off the field's centre, so uniform false positives all pull one way.
    rng = np.random.default_rng(42)
    truth = (12.0, 30.0)
    clean, robust, linear, excess = [], [], [], []
    for _ in range(30):
        obs, false = observe(rng, 100, truth, outliers=10)
        inliers = [o for o, f in zip(obs, false, strict=True) if not f]
        reference = estimate_stationary(inliers, loss=loss)
        contaminated = estimate_stationary(obs, loss=loss)
        plain = estimate_stationary(obs, loss="linear")
        assert reference is not None
        assert contaminated is not None
        assert plain is not None
        clean.append(np.linalg.norm(error(reference, truth)))
        robust.append(np.linalg.norm(error(contaminated, truth)))
        linear.append(np.linalg.norm(error(plain, truth)))
        excess.append(contaminated.rejected - 10)
    rms = {name: math.sqrt(np.mean(np.square(v)))
           for name, v in (("clean", clean), ("robust", robust), ("linear", linear))}
    # Measured: huber 1.2x, soft_l1 1.3x, cauchy 1.0x the clean error (~6 cm); linear ~30x.
    assert rms["robust"] < 2.0 * rms["clean"]
    assert rms["linear"] > 10.0 * rms["clean"]
    assert np.median(linear) > 5.0 * rms["clean"]
    assert np.mean(np.array(linear) > np.array(robust)) > 0.9  # nearly every run
    # The gate counts the false positives: a few of 90 inliers exceed the 99% gate (0.9 on
    # average) and a false positive may, rarely, land next to the target.
    assert all(-2 <= e <= 5 for e in excess)
    assert 0.0 <= np.mean(excess) <= 2.5


def test_the_robust_covariance_discounts_the_outliers():
    rng = np.random.default_rng(5)
    obs, false = observe(rng, 100, (12.0, 30.0), outliers=10)
    inliers = [o for o, f in zip(obs, false, strict=True) if not f]
    contaminated = estimate_stationary(obs)
    clean = estimate_stationary(inliers)
    assert contaminated is not None
    assert clean is not None
    # Ten outliers far out add almost no information: the predicted 2DRMS barely improves.
    assert contaminated.two_drms_m == pytest.approx(clean.two_drms_m, rel=0.05)
    assert contaminated.two_drms_m <= clean.two_drms_m


# ---------------------------------------------------------------------------------------------
# Moving targets


def driving(seed: int, outliers: int = 0) -> tuple[list[Observation], np.ndarray, np.ndarray]:
    """A target driving at 2 m/s, 30 degrees north of east, seen at 10 Hz for 10 s."""
    rng = np.random.default_rng(seed)
    velocity = 2.0 * np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    start = np.array([8.0, 10.0])
    obs, _ = observe(rng, 100, (8.0, 10.0), velocity=(float(velocity[0]), float(velocity[1])),
                     rate_hz=10.0, outliers=outliers)
    return obs, start + velocity * obs[-1].time_s, velocity


@pytest.mark.parametrize("outliers", [0, 10])
def test_the_moving_model_recovers_position_and_velocity(outliers):
    obs, end, velocity = driving(1, outliers)
    est = estimate_moving(obs)
    assert est is not None
    assert est.vx_mps is not None
    assert est.vy_mps is not None
    cov = np.array(est.state_covariance)
    e = np.array([est.x_m, est.y_m, est.vx_mps, est.vy_mps]) - np.r_[end, velocity]
    # Within the 99.9% ellipsoid of its own covariance (4 degrees of freedom).
    assert e @ np.linalg.solve(cov, e) < stats.chi2.ppf(0.999, 4)
    assert np.linalg.norm(e[2:]) < 0.15  # m/s, of 2 m/s
    assert np.linalg.norm(e[:2]) < 0.5
    assert est.converged
    assert outliers <= est.rejected <= outliers + 4
    assert est.chi2_per_dof == pytest.approx(0.95, abs=0.25)
    # Extrapolation follows the velocity, and its uncertainty grows.
    back = est.position_at(obs[0].time_s)
    assert back == pytest.approx((8.0, 10.0), abs=1.0)
    assert np.trace(est.covariance_at(est.epoch_s + 5.0)) > np.trace(est.covariance_m2)
    assert np.array(est.covariance_at(est.epoch_s)) == pytest.approx(np.array(est.covariance_m2))


def test_the_stationary_model_is_biased_by_a_moving_target():
    obs, end, velocity = driving(1)
    stationary = estimate_stationary(obs)
    moving = estimate_moving(obs)
    assert stationary is not None
    assert moving is not None
    # The stationary fit lands near the middle of the track: about v * (t_end - t_mean) = 9.9 m
    # behind the target at the epoch, where the moving model is within centimetres.
    t = np.array([o.time_s for o in obs])
    lag = velocity * (t[-1] - t.mean())
    bias = np.array([stationary.x_m, stationary.y_m]) - end
    assert np.linalg.norm(bias) > 8.0
    assert bias == pytest.approx(-lag, abs=1.0)
    assert np.linalg.norm(np.array([moving.x_m, moving.y_m]) - end) < 0.5
    # And it knows it is wrong: most observations fail its gate, its chi-square is high,
    # and its own covariance claims centimetres.
    assert stationary.rejected > 50
    assert stationary.chi2_per_dof is not None
    assert stationary.chi2_per_dof > 1.5  # bounded: it counts only residuals inside the gate
    assert np.linalg.norm(bias) > 20 * stationary.two_drms_m


def turning(seed: int) -> tuple[list[Observation], np.ndarray]:
    """A target driving east at 1.5 m/s for 6 s, then north for 6 s, seen at 15 Hz."""
    rng = np.random.default_rng(seed)
    east, _ = observe(rng, 90, (5.0, 5.0), velocity=(1.5, 0.0), rate_hz=15.0)
    north, _ = observe(rng, 90, (14.0, 5.0), velocity=(0.0, 1.5), rate_hz=15.0)
    obs = [*east, *(replace(o, time_s=o.time_s + 6.0) for o in north)]
    end = np.array([14.0, 5.0 + 1.5 * north[-1].time_s])
    return obs, end


def test_a_fit_that_holds_is_not_widened():
    obs, _, _ = driving(1, outliers=10)  # outliers are a minority: they do not widen it
    plain = estimate_moving(obs)
    widened = estimate_moving(obs, misfit=True)
    assert plain is not None
    assert widened is not None
    assert widened.misfit == 1.0
    assert widened == plain
    # nor does a stationary target
    rng = np.random.default_rng(3)
    still, _ = observe(rng, 60, (3.0, 4.0))
    assert estimate_stationary(still, misfit=True) == estimate_stationary(still)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_turning_target_widens_the_covariance_by_what_the_residuals_show(seed):
    obs, end = turning(seed)
    plain = estimate_moving(obs)
    widened = estimate_moving(obs, misfit=True)
    assert plain is not None
    assert widened is not None
    # The straight line through a right-angle turn misses the end by metres, while its
    # covariance, built from the observations' own, claims a quarter of a metre.
    assert np.linalg.norm(error(plain, tuple(end))) > 2.0
    assert plain.two_drms_m < 0.3
    assert plain.misfit == 1.0  # not asked for
    # The residuals show the misfit; the same estimate is widened by it.
    assert widened.misfit > 2.0
    assert widened.two_drms_m == pytest.approx(plain.two_drms_m * math.sqrt(widened.misfit))
    assert (widened.x_m, widened.y_m) == (plain.x_m, plain.y_m)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_turning_vehicle_is_placed_from_the_stretch_after_its_turn(seed):
    # What a run reports of a vehicle that never stood still: where it is at the end.
    obs, end = turning(seed)
    found = estimate_kind(obs, [])  # no truth: a real flight's data
    assert found is not None
    assert found.model == "moving"
    used = found.observations
    assert list(used) == obs[len(obs) - len(used):]  # a latest stretch of the data
    assert used[0].time_s >= 6.0 - 1e-9  # after the turn
    assert len(used) >= STRETCH_MIN
    est = found.estimate
    assert est.misfit == 1.0  # the straight line fits it
    off = np.linalg.norm(error(est, tuple(end)))
    assert off < 0.5
    assert off < est.two_drms_m


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_vehicle_that_turned_just_before_the_end_is_placed_from_after_its_turn(seed):
    # East for 9 s, then north for the last 3 s: the 45 observations after the turn are
    # outvoted by the 135 before it, and a robust fit of them all takes them for outliers
    # and carries the eastward line on; only the last seconds' residuals, all to one side of
    # it, show the turn.
    rng = np.random.default_rng(seed)
    east, _ = observe(rng, 135, (5.0, 5.0), velocity=(1.5, 0.0), rate_hz=15.0)
    north, _ = observe(rng, 45, (18.5, 5.0), velocity=(0.0, 1.5), rate_hz=15.0)
    obs = [*east, *(replace(o, time_s=o.time_s + 9.0) for o in north)]
    end = np.array([18.5, 5.0 + 1.5 * north[-1].time_s])
    whole = estimate_moving(obs, misfit=True)
    assert whole is not None
    assert np.linalg.norm(error(whole, tuple(end))) > 1.0
    found = estimate_kind(obs, [])
    assert found is not None
    assert found.observations[0].time_s >= 6.0 - 1e-9  # cut to a later stretch
    off = np.linalg.norm(error(found.estimate, tuple(end)))
    assert off < found.estimate.two_drms_m
    assert off < np.linalg.norm(error(whole, tuple(end))) / 2


@pytest.mark.parametrize("seed", range(8))
def test_a_vehicle_that_drove_straight_is_placed_from_all_its_data(seed):
    obs, end, _ = driving(seed)
    found = estimate_kind(obs, [])
    assert found is not None
    assert list(found.observations) == obs
    assert np.linalg.norm(error(found.estimate, tuple(end))) < found.estimate.two_drms_m


def test_a_false_detection_at_the_end_does_not_cut_a_straight_drive():
    rng = np.random.default_rng(4)
    t = np.arange(180) / 15.0
    x = 5.0 + 1.5 * t + rng.normal(0.0, 0.3, 180)
    y = 5.0 + rng.normal(0.0, 0.3, 180)
    obs = [Observation(float(x[i]), float(y[i]), ((0.09, 0.0), (0.0, 0.09)), float(t[i]),
                       "primary", source="test") for i in range(180)]
    end = np.array([5.0 + 1.5 * t[-1], 5.0])
    obs[-5] = replace(obs[-5], x_m=obs[-5].x_m + 10.0)  # one false detection, 10 m off
    found = estimate_kind(obs, [])
    assert found is not None
    assert list(found.observations) == obs  # the whole drive
    assert np.linalg.norm(error(found.estimate, tuple(end))) < found.estimate.two_drms_m


@pytest.mark.parametrize("seed", range(6))
def test_the_drones_wandering_position_error_is_not_taken_for_a_turn(seed):
    # A straight 40 s drive seen from a drone whose own position wanders by a metre over a
    # minute (a standalone GPS): every observation moves with it, slowly, off any line.
    rng = np.random.default_rng(seed)
    obs, _ = observe(rng, 400, (5.0, 5.0), velocity=(0.8, 0.3), rate_hz=10.0)
    wander = GaussMarkov(1.0, 60.0, random.Random(seed))
    moved = []
    for o in obs:
        wander.step(0.1)
        moved.append(replace(o, x_m=o.x_m + wander.x, y_m=o.y_m + wander.y,
                             position_error_m=1.0))
    found = estimate_kind(moved, [])
    assert found is not None
    assert len(found.observations) == len(moved)  # not cut
    assert found.estimate.misfit == 1.0


@pytest.mark.parametrize("columns", [
    np.zeros((3, 2)),                           # an array, not a tuple
    ((1e400, 0.0), (0.0, 0.0), (0.0, 0.0)),     # overflows to infinity
    ((10**400, 0.0), (0.0, 0.0), (0.0, 0.0)),   # too large for a float
    ((0.1, 0.0),),                              # one column, not three
    ((0.1, 0.0, 0.2), (0.0, 0.1, 0.2), (0.0, 0.0, 0.1)),
    "abc", 5, None,
])
def test_malformed_lasting_error_columns_drop_the_observation_never_raise(columns):
    rng = np.random.default_rng(5)
    obs, _ = observe(rng, 20, (3.0, 4.0))
    bad = [*obs, replace(obs[0], x_m=30.0, attitude_bias_m=columns)]
    for estimate in (estimate_stationary, estimate_moving):
        est = estimate(bad)
        assert est is not None
        assert est.used + est.dropped == len(bad)
    if isinstance(columns, np.ndarray) and not columns.any():
        return  # all-zero columns are no lasting error: a usable observation
    assert estimate_stationary(bad).dropped == 1


def test_a_stationary_fit_of_a_moving_target_is_widened():
    obs, _, _ = driving(1)
    plain = estimate_stationary(obs)
    widened = estimate_stationary(obs, misfit=True)
    assert plain is not None
    assert widened is not None
    assert widened.misfit > 10.0
    assert widened.two_drms_m == pytest.approx(plain.two_drms_m * math.sqrt(widened.misfit))


def test_the_moving_model_at_one_instant_is_the_stationary_estimate():
    rng = np.random.default_rng(2)
    obs, _ = observe(rng, 5, (3.0, 4.0))
    same_time = [replace(o, time_s=1.5) for o in obs]
    moving = estimate_moving(same_time, epoch_s=2.0)
    stationary = estimate_stationary(same_time)
    assert moving is not None
    assert stationary is not None
    assert moving.vx_mps is None
    assert not moving.is_moving_model
    assert moving == replace(stationary, epoch_s=2.0)


def test_the_moving_epoch_can_be_chosen():
    obs, _, _ = driving(4)
    at_end = estimate_moving(obs)
    at_start = estimate_moving(obs, epoch_s=0.0)
    assert at_end is not None
    assert at_start is not None
    assert at_start.epoch_s == 0.0
    assert at_start.position_at(at_end.epoch_s) == pytest.approx((at_end.x_m, at_end.y_m))
    assert (at_start.vx_mps, at_start.vy_mps) == pytest.approx((at_end.vx_mps, at_end.vy_mps))


# ---------------------------------------------------------------------------------------------
# Solvers


@pytest.mark.parametrize("loss", LOSSES)
@pytest.mark.parametrize("model", [estimate_stationary, estimate_moving])
def test_the_numpy_and_scipy_solvers_reach_the_same_minimum(loss, model):
    rng = np.random.default_rng(9)
    for n, outliers in ((3, 0), (15, 2), (100, 10), (300, 30)):
        obs, _ = observe(rng, n, (20.0, 20.0), velocity=(0.5, -0.3), outliers=outliers)
        a = model(obs, loss=loss, solver="scipy")
        b = model(obs, loss=loss, solver="irls")
        assert a is not None
        assert b is not None
        assert a.converged
        assert b.converged
        # A millionth of the estimate's own uncertainty; for Cauchy a thousandth: scipy's trust
        # region creeps along Cauchy's flat tails and stops on its ftol a little short (the
        # numpy solver's gradient there is 1e-13, scipy's 1e-5).
        tolerance = (1e-3 if loss == "cauchy" else 1e-6) * a.two_drms_m
        assert b.x_m == pytest.approx(a.x_m, abs=tolerance)
        assert b.y_m == pytest.approx(a.y_m, abs=tolerance)
        if a.vx_mps is not None:
            assert (b.vx_mps, b.vy_mps) == pytest.approx((a.vx_mps, a.vy_mps), abs=tolerance)
        assert np.array(b.state_covariance) == pytest.approx(np.array(a.state_covariance),
                                                             rel=1e-5, abs=1e-12)
        assert (b.used, b.rejected) == (a.used, a.rejected)


def test_estimates_are_deterministic_and_independent_of_order():
    rng = np.random.default_rng(11)
    obs, _ = observe(rng, 60, (5.0, 6.0), velocity=(1.0, 0.0), outliers=6)
    first = estimate_moving(obs)
    assert first == estimate_moving(list(obs))
    shuffled = estimate_moving([obs[i] for i in rng.permutation(len(obs))])
    assert first is not None
    assert shuffled is not None
    assert (shuffled.x_m, shuffled.y_m, shuffled.vx_mps) == pytest.approx(
        (first.x_m, first.y_m, first.vx_mps), abs=1e-8)


# ---------------------------------------------------------------------------------------------
# The windowed estimator


def frames_of(seed: int, count: int) -> list[list[Observation]]:
    """Camera frames with one observation each, some empty (25% detection failure), some
    with a second, false, observation (5%)."""
    rng = np.random.default_rng(seed)
    obs, _ = observe(rng, count, (15.0, 25.0), velocity=(1.0, 0.5))
    fakes, _ = observe(rng, count, (15.0, 25.0), outliers=count)
    frames: list[list[Observation]] = []
    for o, fake in zip(obs, fakes, strict=True):
        frame = [] if rng.random() < 0.25 else [o]
        if rng.random() < 0.05:
            frame.append(replace(fake, time_s=o.time_s))
        frames.append(frame)
    return frames


def test_the_window_keeps_exactly_the_last_n_frames():
    frames = frames_of(1, 40)
    window = WindowedEstimator(15)
    for i, frame in enumerate(frames, start=1):
        window.add(frame)
        assert len(window) == min(i, 15)
        assert window.frames == tuple(tuple(f) for f in frames[max(0, i - 15):i])
    assert window.window == 15
    window.clear()
    assert len(window) == 0
    assert window.estimate() is None


@pytest.mark.parametrize("moving", [False, True])
@pytest.mark.parametrize("loss", LOSSES)
def test_the_windowed_estimate_is_the_batch_estimate_over_its_frames(moving, loss):
    batch = estimate_moving if moving else estimate_stationary
    window = WindowedEstimator(15, moving=moving, loss=loss)
    assert window.moving is moving
    frames = frames_of(2, 40)
    for i, frame in enumerate(frames, start=1):
        window.add(frame)
        got = window.estimate()
        held = [o for f in frames[max(0, i - 15):i] for o in f]
        # The same numpy solver over the same observations: identical, bit for bit.
        assert got == batch(held, loss=loss, solver="irls")
        want = batch(held, loss=loss)  # scipy.optimize.least_squares
        if want is None:
            assert got is None
            continue
        assert got is not None
        tolerance = 1e-6 * want.two_drms_m
        assert (got.x_m, got.y_m) == pytest.approx((want.x_m, want.y_m), abs=tolerance)
        assert np.array(got.state_covariance) == pytest.approx(
            np.array(want.state_covariance), rel=1e-5, abs=1e-12)
        assert (got.used, got.rejected, got.epoch_s) == (want.used, want.rejected, want.epoch_s)


def test_a_window_of_empty_frames_has_no_estimate_and_empty_frames_take_their_place():
    window = WindowedEstimator(3)
    assert window.estimate() is None
    window.add([GOOD])
    assert window.estimate() is not None
    for _ in range(3):
        window.add([])
    assert len(window) == 3
    assert window.estimate() is None


def test_the_window_caches_its_estimate_until_a_frame_arrives():
    window = WindowedEstimator(15)
    for frame in frames_of(4, 15):
        window.add(frame)
    first = window.estimate()
    assert first is not None
    assert window.estimate() is first
    window.add([])
    assert window.estimate() is not first


@pytest.mark.parametrize("window", [0, -1, 1.5, True, "15"])
def test_a_window_must_be_a_positive_whole_number(window):
    with pytest.raises(ValueError, match="window="):
        WindowedEstimator(window)


# ---------------------------------------------------------------------------------------------
# Bad input


GOOD = Observation(10.0, 20.0, ((0.25, 0.05), (0.05, 0.16)), 1.0, "primary")
NAN = math.nan
INF = math.inf
BAD = {
    "nan x": replace(GOOD, x_m=NAN),
    "infinite y": replace(GOOD, y_m=-INF),
    "nan time": replace(GOOD, time_s=NAN),
    "nan variance": replace(GOOD, covariance_m2=((NAN, 0.0), (0.0, 1.0))),
    "nan covariance": replace(GOOD, covariance_m2=((1.0, NAN), (NAN, 1.0))),
    "infinite variance": replace(GOOD, covariance_m2=((INF, 0.0), (0.0, 1.0))),
    "negative variance": replace(GOOD, covariance_m2=((1.0, 0.0), (0.0, -0.1))),
    "correlation over 1": replace(GOOD, covariance_m2=((1.0, 2.0), (2.0, 1.0))),
    "asymmetric": replace(GOOD, covariance_m2=((1.0, 0.5), (-0.5, 1.0))),
    "implausibly far": replace(GOOD, x_m=1e300),
    "implausible variance": replace(GOOD, covariance_m2=((1e300, 0.0), (0.0, 1.0))),
    "covariance too short": replace(GOOD, covariance_m2=((1.0, 0.0),)),  # type: ignore[arg-type]
    "covariance too long": replace(GOOD, covariance_m2=((1.0, 0.0, 0.0), (0.0, 1.0))),  # type: ignore[arg-type]
    "covariance a number": replace(GOOD, covariance_m2=1.0),  # type: ignore[arg-type]
    "text": replace(GOOD, x_m="ten"),  # type: ignore[arg-type]
    "none": replace(GOOD, y_m=None),  # type: ignore[arg-type]
    "complex": replace(GOOD, x_m=1j),  # type: ignore[arg-type]
    "not an observation": None,
}


@pytest.mark.parametrize("model", [estimate_stationary, estimate_moving])
@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_observations_are_dropped_not_raised(model, name):
    rng = np.random.default_rng(0)
    good, _ = observe(rng, 20, (10.0, 20.0), velocity=(0.3, 0.1))
    polluted = [*good[:10], BAD[name], *good[10:]]
    est = model(polluted)
    assert est is not None
    assert (est.used, est.dropped) == (20, 1)
    assert replace(est, dropped=0) == model(good)
    assert model([BAD[name]] * 3) is None


def test_no_observations_give_no_estimate():
    assert estimate_stationary([]) is None
    assert estimate_moving(iter([])) is None
    window = WindowedEstimator(15)
    window.add([BAD["nan x"], BAD["negative variance"]])
    assert window.estimate() is None


@pytest.mark.parametrize("covariance", [
    ((0.0, 0.0), (0.0, 0.0)),  # a perfect measurement: no camera gives one
    ((1.0, 1.0), (1.0, 1.0)),  # perfectly correlated: singular
    ((1.0, 1.0 + 1e-9), (1.0 + 1e-9, 1.0)),  # rounding just past singular
    ((1e-30, 0.0), (0.0, 4.0)),  # one axis claimed exact
])
def test_near_singular_covariances_are_floored(covariance):
    obs = [Observation(3.0 + 0.01 * i, 4.0 - 0.01 * i, covariance, float(i), "p")
           for i in range(5)]
    for model in (estimate_stationary, estimate_moving):
        est = model(obs)
        assert est is not None
        assert est.dropped == 0
        assert math.isfinite(est.x_m)
        assert math.isfinite(est.y_m)
        eigenvalues = np.linalg.eigvalsh(np.array(est.state_covariance))
        assert np.isfinite(eigenvalues).all()
        assert eigenvalues.min() > 0.0


finite_or_not = st.floats(allow_nan=True, allow_infinity=True)
observations = st.builds(
    Observation, x_m=finite_or_not, y_m=finite_or_not,
    covariance_m2=st.tuples(st.tuples(finite_or_not, finite_or_not),
                            st.tuples(finite_or_not, finite_or_not)),
    time_s=finite_or_not, sensor=st.just("p"))
plausible = st.floats(-1e3, 1e3)
plausible_observations = st.builds(
    Observation, x_m=plausible, y_m=plausible,
    covariance_m2=st.tuples(st.floats(0, 1e3), st.floats(-10, 10)).map(
        lambda v: ((v[0], v[1]), (v[1], v[0] + 1.0))),
    time_s=st.floats(0, 1e4), sensor=st.just("p"))


@settings(max_examples=150, deadline=None)
@given(st.lists(observations | plausible_observations, max_size=12),
       st.sampled_from(LOSSES), st.booleans())
def test_any_input_gives_an_estimate_or_none_never_an_exception(obs, loss, moving):
    est = (estimate_moving if moving else estimate_stationary)(obs, loss=loss)
    window = WindowedEstimator(4, moving=moving, loss=loss)
    for i in range(0, len(obs), 3):
        window.add(obs[i:i + 3])
    windowed = window.estimate()
    for e in (est, windowed):
        if e is not None:
            assert math.isfinite(e.x_m)
            assert math.isfinite(e.y_m)
            assert math.isfinite(e.two_drms_m)
            assert e.used + e.dropped <= len(obs)
    if est is not None:
        assert est.used + est.dropped == len(obs)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"loss": "arctan"}, "loss="),
    ({"f_scale": 0.0}, "f_scale="),
    ({"f_scale": NAN}, "f_scale="),
    ({"gate_probability": 1.0}, "gate_probability="),
    ({"solver": "lm"}, "solver="),
])
def test_a_wrong_argument_is_the_callers_error(kwargs, match):
    for call in (estimate_stationary, estimate_moving,
                 lambda obs, **kw: WindowedEstimator(15, **kw)):
        with pytest.raises(ValueError, match=match):
            call([GOOD], **kwargs)
    with pytest.raises(ValueError, match="epoch_s="):
        estimate_moving([GOOD, replace(GOOD, time_s=2.0)], epoch_s=NAN)
