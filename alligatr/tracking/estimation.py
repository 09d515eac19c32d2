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
0.3 ms; see ``benchmarks/bench_estimator.py``.

The estimator does not associate: every observation given is taken to be of one target (the
tracker sorts them by marker id or gating). Bad observations (non-finite or implausible values,
a negative variance, a covariance that is not one) are dropped and counted, never raised.
Everything here is pure: the same observations give the same estimate, bit for bit.

Frames and units: ENU metres in the field frame, seconds, metres per second.
"""

from __future__ import annotations

import importlib
import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np
import numpy.typing as npt

from alligatr.api import Observation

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

# Where each robust loss turns from quadratic to robust, in standard deviations of a whitened
# residual component: the classical tunings for 95% efficiency on Gaussian data (Huber 1.345,
# Cauchy 2.385; 1.287 gives soft_l1 the same, computed numerically). So on clean data the robust
# estimate is almost as precise as least squares, and a residual beyond ~2 sigma starts to lose
# its pull. "linear" ignores it.
DEFAULT_F_SCALE: dict[str, float] = {"huber": 1.345, "soft_l1": 1.287, "cauchy": 2.385,
                                     "linear": 1.0}
_LOSSES = frozenset(DEFAULT_F_SCALE)

# A covariance's smallest eigenvalue is raised to at least the larger of these, so a localizer
# that claims a perfect or a perfectly correlated measurement cannot make the whitening blow up:
# (1 mm)^2 is beyond any drone camera, and 1e-8 of the largest eigenvalue keeps the condition
# number of each 2 x 2 under 1e8.
_VARIANCE_FLOOR_M2 = 1e-6
_RELATIVE_FLOOR = 1e-8
# Values no real observation has; beyond them the arithmetic below could overflow, so they are
# bad input: 1000 km from the field's origin, a standard deviation of 100 km, 300 years.
_MAX_ABS_POSITION_M = 1e6
_MAX_VARIANCE_M2 = 1e10
_MAX_ABS_TIME_S = 1e10
# Rounding may leave a valid covariance a hair asymmetric or with |correlation| a hair over 1.
_SYMMETRY_SLACK = 1e-6
_CORRELATION_SLACK = 1e-6
# IRLS stops when a step moves the state by less than this many of its own standard deviations
# (measured with the normal matrix), and gives up (converged=False) after _MAX_ITERATIONS.
_STEP_TOLERANCE_SIGMA = 1e-10
_MAX_ITERATIONS = 200
# scipy's tolerances, tight enough that both solvers agree far below any physical scale.
_SCIPY_TOLERANCE = 1e-12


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
# Observations to whitened arrays


@dataclass(frozen=True)
class _Batch:
    """Valid observations as arrays, whitened once.

    ``linv[i] @ cov[i] @ linv[i].T == I``, and ``zw[i] == linv[i] @ (x_i, y_i)``.
    """

    xy: FloatArray  # (n, 2) positions, m
    zw: FloatArray  # (n, 2) whitened positions
    linv: FloatArray  # (n, 2, 2) inverse lower Cholesky factors, 1/m
    t: FloatArray  # (n,) times, s
    dropped: int
    sw: FloatArray  # (n, 2) whitened displacement for one sigma of the shared altimeter error
    shared: bool  # some observation has a shared altimeter error

    @property
    def size(self) -> int:
        return int(self.t.shape[0])


_COLUMNS = 9  # x, y, cxx, cxy, cyx, cyy, t, sx, sy
_BAD_ROW = (math.nan,) * _COLUMNS
_NO_SHARED = (0.0, 0.0)


def _row(o: Any) -> tuple[float, ...]:
    """One observation as (x, y, cxx, cxy, cyx, cyy, t, sx, sy); NaNs when it is malformed."""
    try:
        c = o.covariance_m2
        s = getattr(o, "altitude_error_m", _NO_SHARED)
        if len(c) != 2 or len(c[0]) != 2 or len(c[1]) != 2 or len(s) != 2:
            return _BAD_ROW
        return (float(o.x_m), float(o.y_m), float(c[0][0]), float(c[0][1]), float(c[1][0]),
                float(c[1][1]), float(o.time_s), float(s[0]), float(s[1]))
    except (AttributeError, IndexError, KeyError, OverflowError, TypeError, ValueError):
        return _BAD_ROW


def _raw_rows(observations: Iterable[Observation]) -> FloatArray:
    obs = list(observations)
    try:  # the fast path, for well-formed observations
        raw = np.array([(o.x_m, o.y_m, *o.covariance_m2[0], *o.covariance_m2[1], o.time_s,
                         *o.altitude_error_m) for o in obs], dtype=np.float64)
        if raw.shape == (len(obs), _COLUMNS):
            return raw
    except (AttributeError, IndexError, KeyError, OverflowError, TypeError, ValueError):
        pass
    return np.array([_row(o) for o in obs], dtype=np.float64).reshape(len(obs), _COLUMNS)


_MAX_SHARED_M = math.sqrt(_MAX_VARIANCE_M2)
_BOUNDS = np.array([_MAX_ABS_POSITION_M, _MAX_ABS_POSITION_M, _MAX_VARIANCE_M2,
                    _MAX_VARIANCE_M2, _MAX_VARIANCE_M2, _MAX_VARIANCE_M2, _MAX_ABS_TIME_S,
                    _MAX_SHARED_M, _MAX_SHARED_M])


def _whiten(observations: Iterable[Observation]) -> _Batch:
    raw = _raw_rows(observations)
    total = raw.shape[0]
    # Within bounds first (NaN compares false, so this also drops NaNs and infinities): no
    # arithmetic below can overflow or warn.
    raw = raw[(np.abs(raw) <= _BOUNDS).all(axis=1)]
    x, y, a, b1, b2, c, t, sx, sy = raw.T
    b = 0.5 * (b1 + b2)
    ac = a * c
    keep = ((a >= 0.0) & (c >= 0.0) & (b * b <= (1.0 + _CORRELATION_SLACK) * ac)
            & (np.abs(b1 - b2) <= _SYMMETRY_SLACK * np.sqrt(np.abs(ac)) + 1e-300))
    # The shared altimeter part must fit inside the covariance: what is left, the independent
    # part, must still be one (within rounding of the total's scale).
    slack = _CORRELATION_SLACK * (a + c) + 1e-300
    ia, ib, ic = a - sx * sx, b - sx * sy, c - sy * sy
    keep &= ((ia >= -slack) & (ic >= -slack)
             & (ib * ib <= np.maximum(ia, 0.0) * np.maximum(ic, 0.0) + slack * (a + c)))
    if not keep.all():
        x, y, a, b, c, t, sx, sy = (x[keep], y[keep], a[keep], b[keep], c[keep], t[keep],
                                    sx[keep], sy[keep])

    # Raise the smallest eigenvalue to the floor by adding to the diagonal (which adds the same
    # to both eigenvalues and keeps the eigenvectors).
    half_sum = 0.5 * (a + c)
    radius = np.hypot(0.5 * (a - c), b)
    floor = np.maximum(_VARIANCE_FLOOR_M2, _RELATIVE_FLOOR * (half_sum + radius))
    lift = np.maximum(0.0, floor - (half_sum - radius))
    a = a + lift
    c = c + lift
    # Cholesky of [[a, b], [b, c]] = L L^T, and its inverse, in closed form.
    l11 = np.sqrt(a)
    l21 = b / l11
    l22 = np.sqrt(np.maximum(c - l21 * l21, floor))
    n = x.shape[0]
    linv = np.zeros((n, 2, 2))
    linv[:, 0, 0] = 1.0 / l11
    linv[:, 1, 0] = -l21 / (l11 * l22)
    linv[:, 1, 1] = 1.0 / l22
    zw = np.empty((n, 2))
    zw[:, 0] = x * linv[:, 0, 0]
    zw[:, 1] = x * linv[:, 1, 0] + y * linv[:, 1, 1]
    sw = np.empty((n, 2))
    sw[:, 0] = sx * linv[:, 0, 0]
    sw[:, 1] = sx * linv[:, 1, 0] + sy * linv[:, 1, 1]
    return _Batch(np.stack([x, y], axis=1), zw, linv, np.ascontiguousarray(t), total - n, sw,
                  bool((sx != 0.0).any() or (sy != 0.0).any()))


def _concat(batches: Iterable[_Batch]) -> _Batch:
    parts = list(batches)
    if len(parts) == 1:
        return parts[0]
    return _Batch(np.concatenate([p.xy for p in parts]), np.concatenate([p.zw for p in parts]),
                  np.concatenate([p.linv for p in parts]), np.concatenate([p.t for p in parts]),
                  sum(p.dropped for p in parts), np.concatenate([p.sw for p in parts]),
                  any(p.shared for p in parts))


# ---------------------------------------------------------------------------------------------
# Loss functions and solvers on the whitened linear system  b ~ M theta


def _check_loss(loss: str, f_scale: float | None) -> float:
    if loss not in _LOSSES:
        raise ValueError(f"loss={loss!r}: expected one of {sorted(_LOSSES)}")
    scale = DEFAULT_F_SCALE[loss] if f_scale is None else float(f_scale)
    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"f_scale={f_scale!r}: expected a positive number of standard deviations")
    return scale


def _weights(loss: str, f: FloatArray, f_scale: float) -> FloatArray:
    """IRLS weights ``rho'(f^2 / f_scale^2)``, rho as scipy.optimize.least_squares defines it."""
    z = (f / f_scale) ** 2
    if loss == "huber":
        return 1.0 / np.sqrt(np.maximum(z, 1.0))
    if loss == "soft_l1":
        return 1.0 / np.sqrt(1.0 + z)
    if loss == "cauchy":
        return 1.0 / (1.0 + z)
    return np.ones_like(f)


def _curvatures(loss: str, f: FloatArray, f_scale: float) -> FloatArray:
    """``psi'(f)``, the second derivative of each component's cost (``psi = f rho'``)."""
    z = (f / f_scale) ** 2
    if loss == "huber":
        return (z <= 1.0).astype(np.float64)
    if loss == "soft_l1":
        return (1.0 + z) ** -1.5
    if loss == "cauchy":
        return (1.0 - z) / (1.0 + z) ** 2
    return np.ones_like(f)


def _cost(loss: str, f: FloatArray, f_scale: float) -> float:
    """``sum(rho(z))`` with ``z = (f / f_scale)^2``: the cost up to the factor f_scale^2 / 2."""
    z = (f / f_scale) ** 2
    if loss == "huber":
        return float(np.where(z <= 1.0, z, 2.0 * np.sqrt(z) - 1.0).sum())
    if loss == "soft_l1":
        return float(2.0 * (np.sqrt(1.0 + z) - 1.0).sum())
    if loss == "cauchy":
        return float(np.log1p(z).sum())
    return float(z.sum())


def _solve_small(a: FloatArray, g: FloatArray) -> FloatArray:
    """``a^-1 g`` for the 2 x 2 or 4 x 4 normal matrices here; LinAlgError if ``a`` is singular.

    The 2 x 2 in closed form: several times cheaper than the overhead of a LAPACK call.
    """
    if a.shape[0] != 2:
        return np.asarray(np.linalg.solve(a, g), dtype=np.float64)
    a00, a01, a10, a11 = float(a[0, 0]), float(a[0, 1]), float(a[1, 0]), float(a[1, 1])
    det = a00 * a11 - a01 * a10
    if not abs(det) > 1e-300 or not math.isfinite(det):
        raise np.linalg.LinAlgError("singular matrix")
    g0, g1 = float(g[0]), float(g[1])
    return np.array([(a11 * g0 - a01 * g1) / det, (a00 * g1 - a10 * g0) / det])


def _solve_irls(m: FloatArray, b: FloatArray, x0: FloatArray, loss: str,
                f_scale: float) -> tuple[FloatArray, bool]:
    """Minimize ``sum(f_scale^2 rho(((b - m theta) / f_scale)^2))`` from ``x0`` in numpy.

    Each iteration tries a Newton step (the loss's exact curvature ``psi'``; for Huber, whose
    cost is piecewise quadratic, it lands on the minimum as soon as it knows which residuals
    are inside ``f_scale``) and keeps it if it lowers the cost; otherwise it takes the IRLS
    step, which always does (majorize-minimize). The two share the gradient and differ only in
    the curvature. Newton typically needs 2 to 4 iterations where plain IRLS needs 10 to 20.
    """
    if loss == "linear":  # the closed form: Gauss-Newton's first step is exact
        return _solve_small(m.T @ m, m.T @ b), True
    theta = x0
    f = b - m @ theta
    cost = _cost(loss, f, f_scale)
    for _ in range(_MAX_ITERATIONS):
        w = _weights(loss, f, f_scale)
        gradient = m.T @ (w * f)
        step: FloatArray | None = None
        try:
            curvature = (m * _curvatures(loss, f, f_scale)[:, None]).T @ m
            newton = _solve_small(curvature, gradient)
            f_newton = b - m @ (theta + newton)
            cost_newton = _cost(loss, f_newton, f_scale)
            if cost_newton <= cost:
                step, f, cost = newton, f_newton, cost_newton
        except np.linalg.LinAlgError:  # every residual beyond the kink: no curvature there
            pass
        normal = (m * w[:, None]).T @ m
        if step is None:
            step = _solve_small(normal, gradient)
            f = f - m @ step
            cost = _cost(loss, f, f_scale)
        theta = theta + step
        if float(step @ normal @ step) <= _STEP_TOLERANCE_SIGMA**2:
            return theta, True
    return theta, False


def _least_squares() -> Callable[..., Any]:
    # Imported on first use: the windowed estimator never needs scipy, and scipy.optimize takes
    # a noticeable time to import. scipy ships no type information, hence the cast.
    module = importlib.import_module("scipy.optimize")
    return cast(Callable[..., Any], module.least_squares)


def _solve_scipy(m: FloatArray, b: FloatArray, x0: FloatArray, loss: str,
                 f_scale: float) -> tuple[FloatArray, bool]:
    """The same minimization with ``scipy.optimize.least_squares`` (trust-region reflective)."""
    def residuals(theta: FloatArray) -> FloatArray:
        return m @ theta - b

    def jacobian(theta: FloatArray) -> FloatArray:
        return m  # the models are linear: the Jacobian (21) is the same everywhere

    result = _least_squares()(residuals, x0, jac=jacobian, loss=loss, f_scale=f_scale,
                              method="trf", ftol=_SCIPY_TOLERANCE, xtol=_SCIPY_TOLERANCE,
                              gtol=_SCIPY_TOLERANCE)
    return np.asarray(result.x, dtype=np.float64), bool(result.success)


_SolveFunction = Callable[[FloatArray, FloatArray, FloatArray, str, float],
                          tuple[FloatArray, bool]]
_SOLVERS: dict[str, _SolveFunction] = {"scipy": _solve_scipy, "irls": _solve_irls}


def _check_solver(solver: str) -> _SolveFunction:
    if solver not in _SOLVERS:
        raise ValueError(f"solver={solver!r}: expected one of {sorted(_SOLVERS)}")
    return _SOLVERS[solver]


def _gate_threshold(gate_probability: float) -> float:
    """The chi-square quantile for 2 degrees of freedom: its CDF is ``1 - exp(-x / 2)``."""
    p = float(gate_probability)
    if not 0.0 < p < 1.0:
        raise ValueError(f"gate_probability={gate_probability!r}: expected a probability in (0, 1)")
    return -2.0 * math.log1p(-p)


@dataclass(frozen=True)
class _Fit:
    theta: FloatArray
    cov: FloatArray
    converged: bool
    rejected: int
    chi2_per_dof: float | None


def _fit(m: FloatArray, b: FloatArray, x0: FloatArray, loss: str, f_scale: float, solver: str,
         gate: float, shared: FloatArray | None = None) -> _Fit | None:
    """Solve, then the covariance and the gate at the solution; None if the fit is singular.

    ``shared`` is the whitened displacement of every residual component for one sigma of an
    error common to all the observations (the altimeter's); its effect on the solution,
    through the same weights, is added to the covariance.
    """
    solve = _check_solver(solver)
    # An ill-conditioned moving fit (observations a nanosecond apart) may overflow on the way:
    # the results are checked for finiteness instead of letting numpy warn.
    with np.errstate(all="ignore"):
        try:
            theta, converged = solve(m, b, x0, loss, f_scale)
            f = b - m @ theta
            # The covariance is the inverse of the normal matrix at the solution, with no
            # scaling by the residuals' spread: the residuals are whitened by covariances the
            # localizer propagated, so the normal matrix is the information in those units.
            # (Scaling by the reduced chi-square, as curve fitting does when the sigmas are
            # unknown, would add noise to small windows and hide a localizer that misstates its
            # covariances; chi2_per_dof shows that instead.) For a robust loss each residual
            # component is weighted as Huber weights it, min(1, k / |f|): inside k sigma it
            # counts fully, an outlier at |f| sigma as k / |f| of one. That is the information
            # the M-estimate actually uses: with the 95%-efficient k = 1.345 it matches the
            # estimator's true variance on Gaussian data within 1% (1.042 against 1.053 times
            # the least-squares variance). Soft-l1 and Cauchy get the same Huber weights at
            # k = 1.345: their own IRLS weights dip below 1 for inliers too and would overstate
            # the variance by 13% and 8% (both are 95% efficient at their default scales).
            k = f_scale if loss == "huber" else DEFAULT_F_SCALE["huber"]
            w = np.ones_like(f) if loss == "linear" else _weights("huber", f, k)
            normal = (m * w[:, None]).T @ m
            cov = np.linalg.inv(normal)
            if shared is not None:
                cov = _with_shared_error(m, w, shared, normal, cov)
        except np.linalg.LinAlgError:
            return None
        cov = 0.5 * (cov + cov.T)
        if not (np.isfinite(theta).all() and np.isfinite(cov).all() and np.isfinite(f).all()):
            return None
        d2 = f[0::2] ** 2 + f[1::2] ** 2  # each observation's squared Mahalanobis distance
    inside = d2 <= gate
    dof = 2 * int(inside.sum()) - m.shape[1]
    chi2 = float(d2[inside].sum()) / dof if dof > 0 else None
    return _Fit(theta, cov, converged, int((~inside).sum()), chi2)


def _with_shared_error(m: FloatArray, w: FloatArray, shared: FloatArray, normal: FloatArray,
                       cov: FloatArray) -> FloatArray:
    """The covariance when part of each observation's error is common to them all.

    Each observation is weighed by its whole covariance (so an orbit leans on the directions
    an altimeter bias does not move, as it should), but ``N^-1`` (``N = M^T W M``) treats all of
    that covariance as independent. Of observation i's whitened covariance ``I``, the part
    ``s_i s_i^T`` (``s_i`` its whitened displacement for one sigma of the altimeter's error)
    is in fact the same error everywhere: the weighted solution moves by
    ``d = N^-1 sum_i q_i`` for it, with ``q_i = M_i^T W_i s_i``, and the independent rest
    averages down as ``N - sum_i q_i q_i^T``. So the covariance is
    ``N^-1 (N - sum_i q_i q_i^T + (sum_i q_i)(sum_i q_i)^T) N^-1``: the same estimate, with the
    bias's effect counted once, fully, instead of averaged away over the frames.
    """
    rows = m * (w * shared)[:, None]
    q = rows[0::2] + rows[1::2]  # per observation, its two components summed
    total = q.sum(axis=0)
    middle = normal - q.T @ q + np.outer(total, total)
    out: FloatArray = cov @ middle @ cov
    return out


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
        dropped=batch.dropped, chi2_per_dof=fit.chi2_per_dof)


def _stationary(batch: _Batch, loss: str, f_scale: float, solver: str,
                gate: float) -> Estimate | None:
    if batch.size == 0:
        return None
    m = batch.linv.reshape(-1, 2)
    b = batch.zw.reshape(-1)
    # The coordinate-wise median: a start no minority of outliers can drag, which matters for
    # the non-convex Cauchy loss (Huber and soft-l1 are convex and converge from anywhere).
    x0 = cast(FloatArray, np.median(batch.xy, axis=0))
    fit = _fit(m, b, x0, loss, f_scale, solver, gate, _shared(batch))
    return None if fit is None else _estimate(fit, batch, float(batch.t.max()))


def _shared(batch: _Batch) -> FloatArray | None:
    return batch.sw.reshape(-1) if batch.shared else None


def _moving(batch: _Batch, loss: str, f_scale: float, solver: str, gate: float,
            epoch_s: float | None) -> Estimate | None:
    if batch.size == 0:
        return None
    t = batch.t
    epoch = float(t.max()) if epoch_s is None else float(epoch_s)
    if not math.isfinite(epoch):
        raise ValueError(f"epoch_s={epoch_s!r}: expected a finite time")
    if float(t.max() - t.min()) <= 0.0:
        # One instant shows no velocity: the best is where the target is.
        stationary = _stationary(batch, loss, f_scale, solver, gate)
        return None if stationary is None else _at_epoch(stationary, epoch)
    # Solve at the mean time, where position and velocity are nearly uncorrelated (a well
    # conditioned normal matrix), then carry the state to the epoch.
    t_mid = float(t.mean())
    dt = t - t_mid
    linv = batch.linv
    m = np.concatenate([linv, linv * dt[:, None, None]], axis=2).reshape(-1, 4)
    b = batch.zw.reshape(-1)
    fit = _fit(m, b, _moving_start(batch, dt), loss, f_scale, solver, gate, _shared(batch))
    if fit is None:
        stationary = _stationary(batch, loss, f_scale, solver, gate)
        return None if stationary is None else _at_epoch(stationary, epoch)
    tau = epoch - t_mid
    carry = np.eye(4)
    carry[0, 2] = carry[1, 3] = tau
    moved = _Fit(carry @ fit.theta, carry @ fit.cov @ carry.T, fit.converged, fit.rejected,
                 fit.chi2_per_dof)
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
            velocity = (np.median(xy[late], axis=0) - np.median(xy[early], axis=0)) / span
    place = np.median(xy - dt[:, None] * velocity, axis=0)
    return np.concatenate([place, velocity])


def _at_epoch(estimate: Estimate, epoch_s: float) -> Estimate:
    return Estimate(estimate.x_m, estimate.y_m, epoch_s, estimate.covariance_m2,
                    estimate.state_covariance, estimate.two_drms_m, estimate.used,
                    estimate.rejected, estimate.converged, dropped=estimate.dropped,
                    chi2_per_dof=estimate.chi2_per_dof)


# ---------------------------------------------------------------------------------------------
# Public API


def estimate_stationary(observations: Iterable[Observation], *, loss: Loss = "huber",
                        f_scale: float | None = None, gate_probability: float = 0.99,
                        solver: Solver = "scipy") -> Estimate | None:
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

    Returns:
        The estimate at the latest observation's time, or None when no observation is usable.

    Raises:
        ValueError: For an unknown loss or solver, or a bad ``f_scale`` or ``gate_probability``
            (mistakes of the caller, unlike bad observations).
    """
    scale = _check_loss(loss, f_scale)
    gate = _gate_threshold(gate_probability)
    _check_solver(solver)
    return _stationary(_whiten(observations), loss, scale, solver, gate)


def estimate_moving(observations: Iterable[Observation], *, loss: Loss = "huber",
                    f_scale: float | None = None, gate_probability: float = 0.99,
                    solver: Solver = "scipy", epoch_s: float | None = None) -> Estimate | None:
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

    Returns:
        The estimate, or None when no observation is usable.

    Raises:
        ValueError: As for :func:`estimate_stationary`, or for a non-finite ``epoch_s``.
    """
    scale = _check_loss(loss, f_scale)
    gate = _gate_threshold(gate_probability)
    _check_solver(solver)
    return _moving(_whiten(observations), loss, scale, solver, gate, epoch_s)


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
