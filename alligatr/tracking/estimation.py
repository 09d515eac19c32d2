"""Target estimation: robust least squares of a target's ground observations.

This is the seed's batch non-linear least squares (section 3.2.2, equations 18 to 23) made
statistically honest and robust:

- **Whitened residuals.** Each observation's residual is premultiplied by the inverse of the
  Cholesky factor of its 2 x 2 covariance, so every residual component is in standard
  deviations and the cost weighs a precise observation above a vague one. The seed's cost (19)
  is the special case of equal, isotropic covariances.
- **A robust loss** (Huber by default) applied to the whitened components, so a false positive
  (a rock taken for a vehicle, which the seed's error model leaves out) pulls with a bounded
  force instead of quadratically.
- **Two motion models**, both linear in their state: stationary (x, y), the seed's (18), and
  constant velocity (x, y, vx, vy at an epoch), because the seed's stationary model "will need
  to change" when the vehicles drive. Linear models make Gauss-Newton (22, 23) exact in one step
  for the linear loss, and make iteratively reweighted least squares (IRLS) a majorize-minimize
  method for the robust losses (their rho is concave in the squared residual), so it decreases
  the cost at every iteration.
- **Covariance and 2DRMS** from the normal matrix at the solution, and a chi-square gate that
  counts the observations that do not fit.
- **An altimeter's bias is not averaged away.** An observation's ``altitude_error_m`` says how
  far one sigma of the altimeter's error moves it; that error is the same in every frame (a
  barometer's or rangefinder's bias persists over a run), so the covariance counts it once,
  fully, where treating frames as independent would shrink it with their number (over a 20 s
  hover 5 m off a target's nadir: 0.23 m predicted, 2.6 m real; now 2.5 m predicted). The
  weights still use each observation's whole covariance, so an orbit leans on the directions
  the bias does not move.

Two solvers reach the same minimum: ``"scipy"`` (``scipy.optimize.least_squares``, the default
of the batch functions) and ``"irls"`` (safeguarded Newton and IRLS steps in numpy, three
iterations typically; the default of :class:`WindowedEstimator`, whose 15-frame solve must stay
well under a millisecond). On 15 observations a bare ``least_squares`` call alone takes 0.3 to
0.6 ms here (set-up, an SVD per iteration, bookkeeping), the whole numpy estimate 0.15 to
0.3 ms; see ``benchmarks/bench_estimator.py``. The whitening, the losses and both solvers are
:mod:`alligatr.tracking.least_squares`; this module holds the models and their public API.

The estimator does not associate: every observation given is taken to be of one target (the
tracker sorts them by marker id or gating). Bad observations (non-finite or implausible values,
a negative variance, a covariance that is not one) are dropped and counted, never raised.
Everything here is pure: the same observations give the same estimate, bit for bit.

Frames and units: ENU metres in the field frame, seconds, metres per second.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal, cast

import numpy as np
import numpy.typing as npt

from alligatr.api import Observation
from alligatr.tracking.least_squares import (
    DEFAULT_F_SCALE,
    _Batch,
    _check_loss,
    _check_solver,
    _concat,
    _Fit,
    _fit,
    _gate_threshold,
    _whiten,
)

__all__ = [
    "DEFAULT_F_SCALE",
    "Estimate",
    "Loss",
    "Solver",
    "WindowedEstimator",
    "estimate_moving",
    "estimate_stationary",
]

Loss = Literal["huber", "soft_l1", "cauchy", "linear"]
Solver = Literal["scipy", "irls"]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Estimate:
    """A target's estimated state, in the field frame.

    Attributes:
        x_m, y_m: East and north position at ``epoch_s``, metres.
        epoch_s: The time the state refers to: the latest observation's time unless asked
            otherwise. A stationary target is there at all times; this says as of when.
        covariance_m2: The 2 x 2 covariance of (x, y), row by row, m^2.
        state_covariance: The covariance of the whole state, (x, y) or (x, y, vx, vy), row by
            row (m^2, m^2/s, m^2/s^2).
        two_drms_m: The predicted 2DRMS, ``2 * sqrt(trace(covariance_m2))``, metres: the radius
            that holds the true position about 95% to 98% of the time.
        used: Observations that entered the solve (bad ones excluded, outliers included: a
            robust loss weighs them down rather than cutting them out).
        rejected: Of those, how many lie outside the chi-square gate (99% by default, 2 degrees
            of freedom) at the solution: the estimator's count of outliers.
        converged: True when the solver met its tolerance.
        vx_mps, vy_mps: Velocity for the constant-velocity model; None for the stationary one
            (or when the moving model had no time span to see a velocity in).
        dropped: Observations left out as bad input (non-finite, implausible, not a covariance).
        chi2_per_dof: The squared whitened residuals of the observations inside the gate, per
            degree of freedom: about 0.95 when the observations' covariances are right (the
            gate trims the tail), well above 1 when they are optimistic or the model is wrong
            (a stationary fit of a moving target); None without degrees of freedom.
        misfit: The factor the covariance was widened by because the residuals disagree with
            the model (:func:`~alligatr.tracking.least_squares.misfit_factor`); 1 when the
            fit holds, or when the widening was not asked for.
    """

    x_m: float
    y_m: float
    epoch_s: float
    covariance_m2: tuple[tuple[float, float], tuple[float, float]]
    state_covariance: tuple[tuple[float, ...], ...]
    two_drms_m: float
    used: int
    rejected: int
    converged: bool
    vx_mps: float | None = None
    vy_mps: float | None = None
    dropped: int = 0
    chi2_per_dof: float | None = None
    misfit: float = 1.0

    @property
    def is_moving_model(self) -> bool:
        """True when the estimate carries a velocity (the constant-velocity model)."""
        return self.vx_mps is not None and self.vy_mps is not None

    def position_at(self, time_s: float) -> tuple[float, float]:
        """The estimated position at ``time_s``: extrapolated with the velocity, if any."""
        if self.vx_mps is None or self.vy_mps is None:
            return (self.x_m, self.y_m)
        dt = time_s - self.epoch_s
        return (self.x_m + self.vx_mps * dt, self.y_m + self.vy_mps * dt)

    def covariance_at(self, time_s: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """The 2 x 2 position covariance at ``time_s`` (grows with the velocity's uncertainty)."""
        if not self.is_moving_model:
            return self.covariance_m2
        dt = time_s - self.epoch_s
        transition = np.array([[1.0, 0.0, dt, 0.0], [0.0, 1.0, 0.0, dt]])
        cov = transition @ np.array(self.state_covariance) @ transition.T
        return _pair(cov)


# ---------------------------------------------------------------------------------------------
# The two models


def _pair(cov: FloatArray) -> tuple[tuple[float, float], tuple[float, float]]:
    return ((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1])))


def _estimate(fit: _Fit, batch: _Batch, epoch_s: float) -> Estimate:
    theta, cov = fit.theta, fit.cov
    moving = theta.shape[0] == 4
    return Estimate(
        x_m=float(theta[0]), y_m=float(theta[1]), epoch_s=epoch_s,
        covariance_m2=_pair(cov),
        state_covariance=tuple(tuple(float(v) for v in row) for row in cov),
        two_drms_m=2.0 * math.sqrt(max(float(cov[0, 0] + cov[1, 1]), 0.0)),
        used=batch.size, rejected=fit.rejected, converged=fit.converged,
        vx_mps=float(theta[2]) if moving else None, vy_mps=float(theta[3]) if moving else None,
        dropped=batch.dropped, chi2_per_dof=fit.chi2_per_dof, misfit=fit.misfit)


def _stationary(batch: _Batch, loss: str, f_scale: float, solver: str,
                gate: float, misfit: float | None = None) -> Estimate | None:
    if batch.size == 0:
        return None
    m = batch.linv.reshape(-1, 2)
    b = batch.zw.reshape(-1)
    # The coordinate-wise median: a start no minority of outliers can drag, which matters for
    # the non-convex Cauchy loss (Huber and soft-l1 are convex and converge from anywhere).
    x0 = cast(FloatArray, np.median(batch.xy, axis=0))
    fit = _fit(m, b, x0, loss, f_scale, solver, gate, _shared(batch), misfit)
    return None if fit is None else _estimate(fit, batch, float(batch.t.max()))


def _shared(batch: _Batch) -> FloatArray | None:
    """The shared errors' whitened columns (``2n x k``): the altimeter's, the attitude's."""
    columns = [batch.sw.reshape(-1, 1)] if batch.shared else []
    if batch.bw is not None:
        columns.append(batch.bw.reshape(-1, batch.bw.shape[2]))
    return np.concatenate(columns, axis=1) if columns else None


def _moving(batch: _Batch, loss: str, f_scale: float, solver: str, gate: float,
            epoch_s: float | None, misfit: float | None = None) -> Estimate | None:
    if batch.size == 0:
        return None
    t = batch.t
    epoch = float(t.max()) if epoch_s is None else float(epoch_s)
    if not math.isfinite(epoch):
        raise ValueError(f"epoch_s={epoch_s!r}: expected a finite time")
    if float(t.max() - t.min()) <= 0.0:
        # One instant shows no velocity: the best is where the target is.
        stationary = _stationary(batch, loss, f_scale, solver, gate, misfit)
        return None if stationary is None else _at_epoch(stationary, epoch)
    # Solve at the mean time, where position and velocity are nearly uncorrelated (a well
    # conditioned normal matrix), then carry the state to the epoch.
    t_mid = float(t.mean())
    dt = t - t_mid
    linv = batch.linv
    m = np.concatenate([linv, linv * dt[:, None, None]], axis=2).reshape(-1, 4)
    b = batch.zw.reshape(-1)
    fit = _fit(m, b, _moving_start(batch, dt), loss, f_scale, solver, gate, _shared(batch),
               misfit)
    if fit is None:
        stationary = _stationary(batch, loss, f_scale, solver, gate, misfit)
        return None if stationary is None else _at_epoch(stationary, epoch)
    tau = epoch - t_mid
    carry = np.eye(4)
    carry[0, 2] = carry[1, 3] = tau
    moved = _Fit(carry @ fit.theta, carry @ fit.cov @ carry.T, fit.converged, fit.rejected,
                 fit.chi2_per_dof, fit.misfit)
    return _estimate(moved, batch, epoch)


def _moving_start(batch: _Batch, dt: FloatArray) -> FloatArray:
    """A robust start for (x, y, vx, vy) at the mean time.

    The medians of the earlier and the later half give the velocity; the median of the
    positions carried to the mean time with it, the place.
    """
    xy = batch.xy
    order = np.argsort(dt, kind="stable")
    half = order.shape[0] // 2
    early, late = order[:half], order[half:]
    velocity = np.zeros(2)
    if half > 0:
        span = float(np.median(dt[late]) - np.median(dt[early]))
        if span > 0.0:
            with np.errstate(over="ignore", invalid="ignore"):
                # a span of a denormal second overflows: no velocity to start from
                velocity = (np.median(xy[late], axis=0) - np.median(xy[early], axis=0)) / span
            if not np.all(np.isfinite(velocity)):
                velocity = np.zeros(2)
    place = np.median(xy - dt[:, None] * velocity, axis=0)
    return np.concatenate([place, velocity])


def _at_epoch(estimate: Estimate, epoch_s: float) -> Estimate:
    return Estimate(estimate.x_m, estimate.y_m, epoch_s, estimate.covariance_m2,
                    estimate.state_covariance, estimate.two_drms_m, estimate.used,
                    estimate.rejected, estimate.converged, dropped=estimate.dropped,
                    chi2_per_dof=estimate.chi2_per_dof, misfit=estimate.misfit)


# ---------------------------------------------------------------------------------------------
# Public API


def estimate_stationary(observations: Iterable[Observation], *, loss: Loss = "huber",
                        f_scale: float | None = None, gate_probability: float = 0.99,
                        solver: Solver = "scipy", misfit: bool = False) -> Estimate | None:
    """The position of a stationary target from all its observations.

    Minimizes ``sum f_scale^2 rho((r_j / f_scale)^2)`` over the whitened residual components
    ``r = L_i^-1 (z_i - p)`` (``L_i`` the Cholesky factor of observation i's covariance), from
    the coordinate-wise median. The seed's equations 18 to 23 are the linear loss with equal
    covariances.

    Args:
        observations: The target's observations (field frame, metres); bad ones are dropped.
        loss: ``"huber"`` (convex, the default), ``"soft_l1"`` (convex, smooth),
            ``"cauchy"`` (redescending: outliers far out lose almost all pull, but the cost is
            not convex) or ``"linear"`` (plain weighted least squares, no robustness).
        f_scale: Where the loss turns robust, in standard deviations of a whitened residual
            component; None for the loss's 95%-efficient default (:data:`DEFAULT_F_SCALE`).
        gate_probability: The chi-square gate (2 degrees of freedom) that counts outliers.
        solver: ``"scipy"`` (``scipy.optimize.least_squares``) or ``"irls"`` (numpy,
            faster for small batches); both reach the same minimum.
        misfit: Widen the covariance of a fit whose residuals plainly disagree with the model
            (:func:`~alligatr.tracking.least_squares.misfit_factor`), so that it claims no
            more precision than they show; :attr:`Estimate.misfit` says by how much.

    Returns:
        The estimate at the latest observation's time, or None when no observation is usable.

    Raises:
        ValueError: For an unknown loss or solver, or a bad ``f_scale`` or ``gate_probability``
            (mistakes of the caller, unlike bad observations).
    """
    scale = _check_loss(loss, f_scale)
    gate = _gate_threshold(gate_probability)
    _check_solver(solver)
    obs = list(observations)
    allow = _position_variance(obs) if misfit else None
    return _with_position_error(_stationary(_whiten(obs), loss, scale, solver, gate, allow),
                                obs)


def estimate_moving(observations: Iterable[Observation], *, loss: Loss = "huber",
                    f_scale: float | None = None, gate_probability: float = 0.99,
                    solver: Solver = "scipy", epoch_s: float | None = None,
                    misfit: bool = False) -> Estimate | None:
    """Position and velocity of a target driving at constant velocity.

    The model is ``h_i = p + v (t_i - epoch)``; otherwise as :func:`estimate_stationary`, with
    a robust start from the medians of the earlier and the later half of the observations.
    Observations that all share one time show no velocity: the estimate is then the stationary
    one (``vx_mps`` and ``vy_mps`` None).

    Args:
        observations: The target's observations; bad ones are dropped.
        loss: As for :func:`estimate_stationary`.
        f_scale: As for :func:`estimate_stationary`.
        gate_probability: As for :func:`estimate_stationary`.
        solver: As for :func:`estimate_stationary`.
        epoch_s: The time the state refers to; None for the latest observation's.
        misfit: As for :func:`estimate_stationary`.

    Returns:
        The estimate, or None when no observation is usable.

    Raises:
        ValueError: As for :func:`estimate_stationary`, or for a non-finite ``epoch_s``.
    """
    scale = _check_loss(loss, f_scale)
    gate = _gate_threshold(gate_probability)
    _check_solver(solver)
    obs = list(observations)
    allow = _position_variance(obs) if misfit else None
    return _with_position_error(
        _moving(_whiten(obs), loss, scale, solver, gate, epoch_s, allow), obs)


def _position_variance(observations: list[Observation]) -> float:
    """The largest of the observations' position errors, squared (0 without one)."""
    sigma = max((float(getattr(o, "position_error_m", 0.0)) for o in observations),
                default=0.0)
    return sigma * sigma if sigma > 0.0 and math.isfinite(sigma) else 0.0


def _with_position_error(estimate: Estimate | None,
                         observations: list[Observation]) -> Estimate | None:
    """The estimate with the drone's own position error counted once, fully.

    The error moves every observation of the stretch alike (a GPS's wander changes over a
    minute, a GPS-denied frame drifts), and a common shift of all the observations shifts any
    weighted fit of them by itself: the position's covariance gains ``sigma^2 I``, with
    ``sigma`` the largest of the observations'
    :attr:`~alligatr.api.Observation.position_error_m` (their velocity none).
    """
    if estimate is None:
        return None
    var = _position_variance(observations)
    if not var > 0.0:
        return estimate
    (cxx, cxy), (cyx, cyy) = estimate.covariance_m2
    state = [list(row) for row in estimate.state_covariance]
    state[0][0] += var
    state[1][1] += var
    return dataclasses.replace(
        estimate, covariance_m2=((cxx + var, cxy), (cyx, cyy + var)),
        state_covariance=tuple(tuple(row) for row in state),
        two_drms_m=2.0 * math.sqrt(max(cxx + cyy + 2.0 * var, 0.0)))


class WindowedEstimator:
    """The planner's "computer vision smoother": an estimate over the last ``window`` frames.

    Each camera frame adds its observations of the target (possibly none: a detection failure
    still takes its place in the window, so the window is a span of time, not a count of
    hits). :meth:`estimate` solves over what the window holds, exactly as the batch functions
    would over the same observations.

    It whitens each frame once, when it is added, and by default solves in numpy
    (``solver="irls"``), not scipy: on a 15-frame window that is about 0.2 ms (stationary) to
    0.35 ms (moving) for add and estimate together, against 0.5 to 0.8 ms for the scipy batch
    estimate (``benchmarks/bench_estimator.py``). Every solve starts from the window's median,
    not from the previous solution: a warm start saves under one iteration of three (measured:
    3.0 to 2.3 stationary, 3.1 to 2.8 moving) and would make the estimate depend on the
    window's history rather than on its contents alone. The estimate is cached until the next
    :meth:`add` or :meth:`clear`.

    Args:
        window: How many frames to keep (the seed's 15 at 30 fps with a 2 Hz planner).
        moving: Use the constant-velocity model instead of the stationary one.
        loss: As for :func:`estimate_stationary`.
        f_scale: As for :func:`estimate_stationary`.
        gate_probability: As for :func:`estimate_stationary`.
        solver: As for :func:`estimate_stationary`, but ``"irls"`` by default.

    Raises:
        ValueError: For a window under 1 or a bad loss, scale, gate or solver.
    """

    def __init__(self, window: int, *, moving: bool = False, loss: Loss = "huber",
                 f_scale: float | None = None, gate_probability: float = 0.99,
                 solver: Solver = "irls") -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f"window={window!r}: expected a whole number of frames, at least 1")
        self._window = window
        self._moving = bool(moving)
        self._loss = loss
        self._f_scale = _check_loss(loss, f_scale)
        self._gate = _gate_threshold(gate_probability)
        _check_solver(solver)
        self._solver = solver
        self._frames: deque[tuple[tuple[Observation, ...], _Batch]] = deque(maxlen=window)
        self._cached: Estimate | None = None
        self._stale = False

    @property
    def window(self) -> int:
        """How many frames the estimator keeps."""
        return self._window

    @property
    def moving(self) -> bool:
        """True for the constant-velocity model."""
        return self._moving

    @property
    def frames(self) -> tuple[tuple[Observation, ...], ...]:
        """The frames held, oldest first, each as the observations it was added with."""
        return tuple(observations for observations, _ in self._frames)

    def __len__(self) -> int:
        return len(self._frames)

    def add(self, observations: Iterable[Observation]) -> None:
        """Add one frame's observations of the target (empty for a frame without a detection).

        Called once per camera frame; the oldest frame leaves when the window is full.
        """
        kept = tuple(observations)
        self._frames.append((kept, _whiten(kept)))
        self._stale = True

    def clear(self) -> None:
        """Forget every frame (a lost track starts over)."""
        self._frames.clear()
        self._cached = None
        self._stale = False

    def estimate(self) -> Estimate | None:
        """The estimate over the frames held, or None when they hold no usable observation."""
        if self._stale:
            self._cached = self._solve()
            self._stale = False
        return self._cached

    def _solve(self) -> Estimate | None:
        batches = [batch for _, batch in self._frames if batch.size or batch.dropped]
        if not batches:
            return None
        batch = _concat(batches)
        if self._moving:
            return _moving(batch, self._loss, self._f_scale, self._solver, self._gate, None)
        return _stationary(batch, self._loss, self._f_scale, self._solver, self._gate)
