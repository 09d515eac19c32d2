"""The robust linear least-squares problem the estimator solves, and its two solvers.

Observations become whitened arrays (:func:`_whiten`: each residual premultiplied by the inverse
of its covariance's Cholesky factor); the models of :mod:`alligatr.tracking.estimation` are
linear in their state, so each is a whitened linear system ``b ~ M theta``, solved under a
robust loss by :func:`_fit`: in numpy (``"irls"``: safeguarded Newton and IRLS steps) or with
``scipy.optimize.least_squares`` (``"scipy"``, imported on first use), then the covariance at
the solution and the chi-square gate. Everything here is pure: the same arrays give the same
solution, bit for bit.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from alligatr.api import Observation

__all__ = ["DEFAULT_F_SCALE"]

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
    # (n, 2, BIASES) whitened displacements for one sigma of each lasting attitude error, or
    # None when no observation has them
    bw: FloatArray | None = None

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


#: The lasting attitude errors an observation may say it moves by
#: (:attr:`~alligatr.api.Observation.attitude_bias_m`): tilt forward, tilt right, heading.
BIASES = 3


def _bias_rows(obs: list[Any]) -> FloatArray | None:
    """Each observation's ``attitude_bias_m`` as ``(n, BIASES, 2)`` (zeros for none), or None.

    A malformed one is NaN, so that the observation is dropped as bad input.
    """
    found = [getattr(o, "attitude_bias_m", ()) for o in obs]
    if all(isinstance(c, tuple) and not c for c in found):  # the usual case: none at all
        return None
    out = np.zeros((len(obs), BIASES, 2))
    for i, columns in enumerate(found):
        try:
            if len(columns) == 0:
                continue
            value = np.asarray(columns, dtype=np.float64)
            out[i] = value if value.shape == (BIASES, 2) else math.nan
        except (AttributeError, IndexError, KeyError, OverflowError, TypeError, ValueError):
            out[i] = math.nan
    return out


def _whiten(observations: Iterable[Observation]) -> _Batch:
    obs = list(observations)
    raw = _raw_rows(obs)
    bias = _bias_rows(obs)
    total = raw.shape[0]
    # Within bounds first (NaN compares false, so this also drops NaNs and infinities): no
    # arithmetic below can overflow or warn.
    bounded = (np.abs(raw) <= _BOUNDS).all(axis=1)
    if bias is not None:
        bounded &= (np.abs(bias) <= _MAX_SHARED_M).all(axis=(1, 2))
        bias = bias[bounded]
    raw = raw[bounded]
    x, y, a, b1, b2, c, t, sx, sy = raw.T
    b = 0.5 * (b1 + b2)
    ac = a * c
    keep = ((a >= 0.0) & (c >= 0.0) & (b * b <= (1.0 + _CORRELATION_SLACK) * ac)
            & (np.abs(b1 - b2) <= _SYMMETRY_SLACK * np.sqrt(np.abs(ac)) + 1e-300))
    # The shared parts (the altimeter's, the attitude's) must fit inside the covariance: what
    # is left, the independent part, must still be one (within rounding of the total's scale).
    slack = _CORRELATION_SLACK * (a + c) + 1e-300
    ia, ib, ic = a - sx * sx, b - sx * sy, c - sy * sy
    if bias is not None:
        bx, by = bias[:, :, 0], bias[:, :, 1]
        ia, ib, ic = (ia - (bx * bx).sum(axis=1), ib - (bx * by).sum(axis=1),
                      ic - (by * by).sum(axis=1))
    keep &= ((ia >= -slack) & (ic >= -slack)
             & (ib * ib <= np.maximum(ia, 0.0) * np.maximum(ic, 0.0) + slack * (a + c)))
    if not keep.all():
        x, y, a, b, c, t, sx, sy = (x[keep], y[keep], a[keep], b[keep], c[keep], t[keep],
                                    sx[keep], sy[keep])
        if bias is not None:
            bias = bias[keep]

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
    bw = None
    if bias is not None and bias.any():
        bw = linv @ bias.transpose(0, 2, 1)  # (n, 2, BIASES), whitened like the positions
    return _Batch(np.stack([x, y], axis=1), zw, linv, np.ascontiguousarray(t), total - n, sw,
                  bool((sx != 0.0).any() or (sy != 0.0).any()), bw)


def _concat(batches: Iterable[_Batch]) -> _Batch:
    parts = list(batches)
    if len(parts) == 1:
        return parts[0]
    bw = None
    if any(p.bw is not None for p in parts):
        bw = np.concatenate([p.bw if p.bw is not None else np.zeros((p.size, 2, BIASES))
                             for p in parts])
    return _Batch(np.concatenate([p.xy for p in parts]), np.concatenate([p.zw for p in parts]),
                  np.concatenate([p.linv for p in parts]), np.concatenate([p.t for p in parts]),
                  sum(p.dropped for p in parts), np.concatenate([p.sw for p in parts]),
                  any(p.shared for p in parts), bw)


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
    misfit: float = 1.0


def _fit(m: FloatArray, b: FloatArray, x0: FloatArray, loss: str, f_scale: float, solver: str,
         gate: float, shared: FloatArray | None = None, misfit: float | None = None
         ) -> _Fit | None:
    """Solve, then the covariance and the gate at the solution; None if the fit is singular.

    ``shared`` (``2n x k``) is the whitened displacement of every residual component for one
    sigma of each of ``k`` errors common to all the observations (the altimeter's, the
    attitude's); their effect on the solution, through the same weights, is added to the
    covariance.

    With ``misfit`` (not None), a fit whose residuals plainly disagree with the model has its
    covariance widened by how much (:func:`misfit_factor`). ``misfit`` is then the variance,
    per axis, of the drone's own position error, which is not in the observations'
    covariances (it shifts a stretch's observations alike) but wanders over a long one: the
    residuals are weighed against it too, so that its wander is not taken for a misfit. The
    first two columns of ``m`` are each observation's ``L_i^-1`` (both models' are).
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
    factor = 1.0
    if misfit is not None:
        factor = misfit_factor(d2 if not misfit > 0.0 else
                               _distances_with(m[:, :2].reshape(-1, 2, 2), f, misfit))
    return _Fit(theta, cov * factor, converged, int((~inside).sum()), chi2, factor)


def _distances_with(linv: FloatArray, f: FloatArray, variance: float) -> FloatArray:
    """Each observation's squared Mahalanobis distance with ``variance`` more on each axis.

    ``f`` are the residuals whitened by ``linv`` (``L_i^-1``, lower triangular): the residual is
    ``r_i = L_i f_i`` and the distance ``r_i^T (L_i L_i^T + variance I)^-1 r_i``.
    """
    with np.errstate(all="ignore"):
        a, c, e = linv[:, 0, 0], linv[:, 1, 1], linv[:, 1, 0]
        l11, l22 = 1.0 / a, 1.0 / c
        l21 = -e * l11 * l22
        f0, f1 = f[0::2], f[1::2]
        rx, ry = l11 * f0, l21 * f0 + l22 * f1
        cxx, cxy, cyy = l11 * l11 + variance, l11 * l21, l21 * l21 + l22 * l22 + variance
        det = cxx * cyy - cxy * cxy
        d2: FloatArray = (cyy * rx * rx - 2.0 * cxy * rx * ry + cxx * ry * ry) / det
    return d2


#: The median of a chi-square with 2 degrees of freedom, 2 ln 2: an observation's squared
#: Mahalanobis distance is below it half the time when the model and the covariances hold.
_MEDIAN_D2 = 2.0 * math.log(2.0)
#: A fit is a misfit when its median squared distance is this many times the expected one.
MISFIT_LIMIT = 2.0


def misfit_factor(d2: FloatArray) -> float:
    """How much wider a fit's covariance must be for its residuals, or 1 for a fit that holds.

    A model that does not describe the data (a constant velocity for a vehicle that turned, a
    standstill for one that crept) leaves residuals far larger than the observations'
    covariances: the gate then rejects a large share of them and the normal matrix, which
    trusts each observation as its covariance says, claims a precision the fit does not have.
    The median of the squared Mahalanobis distances over its expected value under the model
    (``2 ln 2``) says by how much, robustly: a minority of true outliers does not move it, and
    a fit that holds sits near 1 (below, with the localizers' conservative covariances). Over
    :data:`MISFIT_LIMIT` the covariance is scaled by it, so the estimate states the precision
    its residuals show; at or under the limit it is left as the covariances make it (scaling
    every fit, as curve fitting does with unknown sigmas, would add noise to small windows and
    hide a localizer that misstates its covariances: ``chi2_per_dof`` shows that instead).
    """
    if d2.size == 0:
        return 1.0
    ratio = float(np.median(d2)) / _MEDIAN_D2
    return ratio if ratio > MISFIT_LIMIT and math.isfinite(ratio) else 1.0


def _with_shared_error(m: FloatArray, w: FloatArray, shared: FloatArray, normal: FloatArray,
                       cov: FloatArray) -> FloatArray:
    """The covariance when parts of each observation's error are common to them all.

    Each observation is weighed by its whole covariance (so an orbit leans on the directions
    an altimeter bias does not move, as it should), but ``N^-1`` (``N = M^T W M``) treats all of
    that covariance as independent. Of observation i's whitened covariance ``I``, the part
    ``s_i s_i^T`` (``s_i`` its whitened displacement for one sigma of the altimeter's error)
    is in fact the same error everywhere: the weighted solution moves by
    ``d = N^-1 sum_i q_i`` for it, with ``q_i = M_i^T W_i s_i``, and the independent rest
    averages down as ``N - sum_i q_i q_i^T``. So the covariance is
    ``N^-1 (N - sum_i q_i q_i^T + (sum_i q_i)(sum_i q_i)^T) N^-1``: the same estimate, with the
    bias's effect counted once, fully, instead of averaged away over the frames.

    With several shared errors (``shared``'s columns: the altimeter's, and the attitude's
    tilt forward, tilt right and heading, each independent of the others) each is subtracted
    and counted so. An error that moves every observation alike (the altimeter's from a
    hover) keeps its whole effect; one that moves each its own way (the attitude's, circling
    the target facing it) sums to little: the estimate knows an orbit cancels it.
    """
    middle = normal
    for column in shared.reshape(shared.shape[0], -1).T:
        rows = m * (w * column)[:, None]
        q = rows[0::2] + rows[1::2]  # per observation, its two components summed
        total = q.sum(axis=0)
        # (in this order: with the altimeter's column alone, the arithmetic of one column)
        middle = middle - q.T @ q + np.outer(total, total)
    out: FloatArray = cov @ middle @ cov
    return out
