"""Estimator benchmark: milliseconds per solve, against a bare scipy call measured in the same run.

    python benchmarks/bench_estimator.py            # best of 7
    python benchmarks/bench_estimator.py --quick    # best of 3

For 15, 300 and 1,800 observations (half a second, ten seconds and a minute of frames at
30 fps) of a stationary and of a moving target, with 5% false positives, it times:

- ``alligatr``: ``estimate_stationary`` / ``estimate_moving`` with the default Huber loss and
  the scipy solver, from ``Observation`` objects: validation, whitening, the robust start, the
  solve, the gate and the covariance;
- ``bare``: the baseline, one ``scipy.optimize.least_squares`` call on the same whitened
  residual function, Jacobian, start, loss and tolerances, with all of the above done
  beforehand; the ratio is the cost of alligatr's wrapping;
- ``irls``: the same estimate with ``solver="irls"`` (numpy), for the choice of solver.

Then the planner's smoother: a 15-frame ``WindowedEstimator`` (one observation per frame),
timed as one ``add`` of the next frame plus ``estimate()``, as it runs once per frame; the
issue wants the solve under 1 ms. Everything runs on one thread.
"""

from __future__ import annotations

import os

# One thread, set before numpy loads its BLAS: the target is one core of the flight computer.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402
from _timing import best_of  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

from alligatr.api import Observation  # noqa: E402
from alligatr.tracking import (  # noqa: E402
    DEFAULT_F_SCALE,
    WindowedEstimator,
    estimate_moving,
    estimate_stationary,
)

SIZES = (15, 300, 1800)
FPS = 30.0
LOSS = "huber"
TOLERANCE = 1e-12  # as alligatr.tracking.estimation passes to scipy


def observations(n: int, seed: int, *, moving: bool) -> list[Observation]:
    """``n`` frames' observations of one target (2 m/s when moving), 5% false positives."""
    rng = np.random.default_rng(seed)
    major = rng.uniform(0.3, 1.5, n)
    minor = major * rng.uniform(0.2, 1.0, n)
    angle = rng.uniform(0.0, math.pi, n)
    c, s = np.cos(angle), np.sin(angle)
    cxx, cyy = c * c * major**2 + s * s * minor**2, s * s * major**2 + c * c * minor**2
    cxy = c * s * (major**2 - minor**2)
    t = np.arange(n) / FPS
    velocity = (1.7, 1.0) if moving else (0.0, 0.0)
    e1, e2 = rng.standard_normal((2, n))
    x = 12.0 + velocity[0] * t + c * major * e1 - s * minor * e2
    y = 30.0 + velocity[1] * t + s * major * e1 + c * minor * e2
    false = rng.random(n) < 0.05
    x[false] = rng.uniform(0.0, 45.72, int(false.sum()))
    y[false] = rng.uniform(0.0, 45.72, int(false.sum()))
    return [Observation(float(x[i]), float(y[i]), ((float(cxx[i]), float(cxy[i])),
                                                   (float(cxy[i]), float(cyy[i]))),
                        float(t[i]), "primary") for i in range(n)]


def whitened_problem(obs: list[Observation], *, moving: bool
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The baseline's inputs, prepared outside the timing: ``M``, ``b`` and the start.

    The same linear system alligatr builds (``r = M theta - b``, whitened by each observation's
    Cholesky factor; the moving model parameterized at the mean time), written independently.
    """
    xy = np.array([(o.x_m, o.y_m) for o in obs])
    t = np.array([o.time_s for o in obs])
    linv = np.array([np.linalg.inv(np.linalg.cholesky(np.array(o.covariance_m2)))
                     for o in obs])
    b = np.einsum("nij,nj->ni", linv, xy).reshape(-1)
    x0 = np.median(xy, axis=0)
    if not moving:
        return linv.reshape(-1, 2), b, x0
    dt = t - t.mean()
    m = np.concatenate([linv, linv * dt[:, None, None]], axis=2).reshape(-1, 4)
    # alligatr's robust start: the velocity from the medians of the earlier and later halves.
    order = np.argsort(dt, kind="stable")
    half = len(obs) // 2
    early, late = order[:half], order[half:]
    velocity = ((np.median(xy[late], axis=0) - np.median(xy[early], axis=0))
                / (np.median(dt[late]) - np.median(dt[early])))
    place = np.median(xy - dt[:, None] * velocity, axis=0)
    return m, b, np.concatenate([place, velocity])


def bench_batch(repeats: int) -> list[tuple[str, int, float, float, float]]:
    rows = []
    for moving in (False, True):
        model = estimate_moving if moving else estimate_stationary
        for n in SIZES:
            obs = observations(n, seed=n, moving=moving)
            m, b, x0 = whitened_problem(obs, moving=moving)

            def bare(m: np.ndarray = m, b: np.ndarray = b, x0: np.ndarray = x0) -> object:
                return least_squares(lambda th: m @ th - b, x0, jac=lambda th: m, loss=LOSS,
                                     f_scale=DEFAULT_F_SCALE[LOSS], method="trf",
                                     ftol=TOLERANCE, xtol=TOLERANCE, gtol=TOLERANCE)

            def ours(obs: list[Observation] = obs, model: Callable[..., object] = model
                     ) -> object:
                return model(obs, loss=LOSS)

            def irls(obs: list[Observation] = obs, model: Callable[..., object] = model
                     ) -> object:
                return model(obs, loss=LOSS, solver="irls")

            rows.append(("moving" if moving else "stationary", n, best_of(ours, repeats),
                         best_of(bare, repeats), best_of(irls, repeats)))
    return rows


def bench_window(repeats: int, moving: bool) -> tuple[float, float, float]:
    """Seconds for ``add`` + ``estimate()``, for ``add`` alone, and for scipy on the same 15."""
    frames = [[o] for o in observations(45, seed=3, moving=moving)]
    window = WindowedEstimator(15, moving=moving, loss=LOSS)
    for frame in frames[:15]:
        window.add(frame)
    state = {"next": 15}

    def cycle() -> object:
        window.add(frames[state["next"] % len(frames)])
        state["next"] += 1
        return window.estimate()

    def add_only() -> None:
        window.add(frames[state["next"] % len(frames)])
        state["next"] += 1

    held = [o for frame in frames[:15] for o in frame]
    batch = estimate_moving if moving else estimate_stationary
    return (best_of(cycle, repeats), best_of(add_only, repeats),
            best_of(lambda: batch(held, loss=LOSS), repeats))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="best of 3 instead of 7")
    args = parser.parse_args()
    repeats = 3 if args.quick else 7

    print(f"estimator: ms per solve, {LOSS} loss, one thread, best of {repeats}")
    print(f"{'model':<11}{'obs':>6}{'alligatr':>10}{'bare':>9}{'ratio':>8}"
          f"{'irls':>9}{'irls/bare':>11}")
    for model, n, ours, bare, irls in bench_batch(repeats):
        print(f"{model:<11}{n:>6}{ours * 1e3:>10.3f}{bare * 1e3:>9.3f}{ours / bare:>8.2f}"
              f"{irls * 1e3:>9.3f}{irls / bare:>11.2f}")
    print()
    print("WindowedEstimator(15), one observation per frame: ms per add(frame) + estimate()")
    for moving in (False, True):
        cycle, add, scipy_batch = bench_window(repeats, moving)
        print(f"{'moving' if moving else 'stationary':<11} add+estimate {cycle * 1e3:.3f}"
              f"  (add {add * 1e3:.3f}, estimate {(cycle - add) * 1e3:.3f});"
              f" scipy batch on the same 15: {scipy_batch * 1e3:.3f}"
              f"  [target < 1 ms: {'met' if cycle < 1e-3 else 'MISSED'}]")


if __name__ == "__main__":
    main()
