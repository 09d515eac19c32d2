"""Accuracy report: the seed's Monte Carlo error model through the real localizers and estimator.

    python benchmarks/accuracy.py                   # 100 runs, seed 0, every 3rd frame
    python benchmarks/accuracy.py --runs 200 --seed 7 --stride 1

Issue 4, item 7; the seed's section 3.2.2: altitude error 8.2 ft, attitude error 2 deg, 25%
detection failure, frames at 30 fps. Each run places a stationary target at a random point of
the 45.72 m (150 ft) field and flies three phases:

- **coarse**: an orbit of radius 15 ft at 40 ft for 60 s at ``--orbit-speed`` (2 m/s: a lap
  in 14 s, a bank of 5 deg) about a centre 1 m (one sigma per axis) off the target, as the
  coarse phase orbits a rough estimate; primary camera ``imx708-wide-binned`` (2304 x 1296),
  the ``pinhole`` localizer, a blob-like centroid with 1 px noise;
- **fine**: a hover over the target (0.5 m off, one sigma per axis) at 30 ft for 30 s;
  secondary camera ``imx708-binned``, the ``aruco_scale`` localizer with a 0.3 m marker whose
  four corners are projected with 0.5 px noise;
- **joint**: a hover over the midpoint of two targets 10 m apart for 20 s, at the altitude
  that keeps both within 80% of the wide camera's half-footprint along its short axis (so
  at any yaw: 9.4 m, 31 ft); the primary camera reads both markers (about 30 px there), 0.5
  px on each corner, ``aruco_scale`` as the reference mission's localizer list gives it;
  both targets are scored;
- **joint-blob**: the same hover placed by blob centroids (1 px) and ``pinhole``, as a mission
  without marker scale would: each target is 5 m off nadir, so the altitude bias moves it by
  5 m x bias / 9.4 m, 1.3 m for one sigma of bias, which no amount of data averages out.

The drone's TRUE attitude follows the manoeuvre: the orbit's bank from its centripetal
acceleration (``atan(v^2 / (r g))``, heading along the velocity), plus a smooth wobble
(two sinusoids of 0.5 deg per axis at random frequencies and phases). Ground-truth pixels
project the true target through the camera with the TRUE pose. The localizer gets the ERRED
pose: the altitude plus a bias drawn once per run from N(0, 8.2 ft) (persistent, as a GPS or
barometer bias is), roll, pitch and yaw each plus N(0, 2 deg) fresh every frame, and
``altitude_sigma_m`` = 8.2 ft, ``attitude_sigma_rad`` = 2 deg for its covariance. Each frame's
detection fails with probability 25%; targets out of the image are not detected. Detections
are associated with their target perfectly (no identity is simulated). Each run's
observations are estimated with ``estimate_stationary`` (Huber loss).

The empirical 2DRMS is ``2 * sqrt(mean squared horizontal error)`` over runs (and over both
targets for joint); the predicted one is the mean of the estimator's ``two_drms_m``. The
second table repeats every run with the same draws and the altitude bias set to 0, to show
how much of the error is the altimeter. The pinhole localizer tells the estimator which part
of each observation's error is the altimeter's (``altitude_error_m``), and the estimator counts
that part once for the whole run instead of averaging it over frames, so its prediction stays
honest with a bias that persists (joint-blob), and conservative without one.

By default only every 3rd frame of the 30 fps stream is localized (``--stride 3``: 10 fps,
600 + 300 + 200 frames a run before failures) so that the default finishes in under a minute
on one core; ``--stride 1`` uses every frame. One thread, as the flight computer has.
"""

from __future__ import annotations

import os

# One thread, set before numpy loads its BLAS: the target is one core of the flight computer.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402

from alligatr.api import Detection, Observation, VehicleAttitude  # noqa: E402
from alligatr.perception.camera import PRESETS, CameraModel  # noqa: E402
from alligatr.perception.localizers.aruco_scale import ArucoScaleLocalizer  # noqa: E402
from alligatr.perception.localizers.pinhole import PinholeLocalizer  # noqa: E402
from alligatr.tracking import estimate_stationary  # noqa: E402

FloatArray = npt.NDArray[np.float64]

FT = 0.3048
G = 9.80665
FPS = 30.0
FIELD_M = 45.72
ALT_SIGMA_M = 8.2 * FT
ATT_SIGMA_RAD = math.radians(2.0)
DETECTION_FAILURE = 0.25
WOBBLE_RAD = math.radians(0.5)

ORBIT_RADIUS_M = 15.0 * FT
ORBIT_ALT_M = 40.0 * FT
ORBIT_S = 60.0
ORBIT_CENTRE_SIGMA_M = 1.0
HOVER_ALT_M = 30.0 * FT
HOVER_S = 30.0
HOVER_OFFSET_SIGMA_M = 0.5
MARKER_M = 0.3
JOINT_SEPARATION_M = 10.0
JOINT_S = 20.0
JOINT_FILL = 0.8

COARSE_PIXEL_SIGMA = 1.0
FINE_PIXEL_SIGMA = 0.5

WIDE = PRESETS["imx708-wide-binned"]
NARROW = PRESETS["imx708-binned"]

# phase: (requirement, seed's measured (label, m), the goal or None)
TARGETS = {
    "coarse": (2.0, ("RGV-A", 0.32), 0.5),
    "fine": (1.0, ("RGV-B", 0.23), 0.25),
    "joint": (1.0, None, None),
    "joint-blob": (1.0, None, None),
}


@dataclass
class Path:
    """A manoeuvre sampled at the localized frames: true position, altitude and attitude."""

    t: FloatArray
    xy: FloatArray  # N x 2
    alt: FloatArray  # N
    rpy: FloatArray  # N x 3, true roll, pitch, yaw


def joint_altitude(camera: CameraModel) -> float:
    """The hover height keeping two targets ``JOINT_SEPARATION_M`` apart in view at any yaw."""
    half_short = min(camera.fov_rad) / 2.0
    return (JOINT_SEPARATION_M / 2.0) / (JOINT_FILL * math.tan(half_short))


def wobble(rng: np.random.Generator, t: FloatArray) -> FloatArray:
    """A smooth attitude wobble, N x 3: two sinusoids per axis, random frequency and phase."""
    out = np.zeros((t.size, 3))
    for axis in range(3):
        for _ in range(2):
            f = rng.uniform(0.2, 2.0)
            out[:, axis] += WOBBLE_RAD * np.sin(2.0 * math.pi * f * t + rng.uniform(0, 2 * math.pi))
    return out


def orbit(rng: np.random.Generator, centre: FloatArray, speed: float, t: FloatArray) -> Path:
    omega = speed / ORBIT_RADIUS_M
    phase0 = rng.uniform(0.0, 2.0 * math.pi)
    a = phase0 + omega * t
    xy = centre + ORBIT_RADIUS_M * np.stack([np.cos(a), np.sin(a)], axis=1)
    yaw = a + math.pi / 2.0  # counter-clockwise, nose along the velocity
    # A left turn: the centripetal acceleration points left, so the right wing comes up.
    bank = -math.atan(speed ** 2 / (ORBIT_RADIUS_M * G))
    rpy = np.stack([np.full(t.size, bank), np.zeros(t.size), yaw], axis=1) + wobble(rng, t)
    return Path(t, xy, np.full(t.size, ORBIT_ALT_M), rpy)


def hover(rng: np.random.Generator, at: FloatArray, alt: float, t: FloatArray) -> Path:
    yaw = rng.uniform(-math.pi, math.pi)
    rpy = np.stack([np.zeros(t.size), np.zeros(t.size), np.full(t.size, yaw)], axis=1)
    return Path(t, np.tile(at, (t.size, 1)), np.full(t.size, alt), rpy + wobble(rng, t))


def pixels(camera: CameraModel, path: Path, points_enu: FloatArray) -> FloatArray:
    """Pixels of ENU ground points (M x 3) from every frame of ``path`` (N x M x 2), TRUE pose.

    NaN where the point is behind the lens or outside the image.
    """
    r = camera.camera_to_enu(path.rpy[:, 0], path.rpy[:, 1], path.rpy[:, 2])  # N x 3 x 3
    c = np.concatenate([path.xy, path.alt[:, None]], axis=1)  # N x 3
    rel = points_enu[None, :, :] - c[:, None, :]  # N x M x 3
    cam = np.einsum("nji,nmj->nmi", r, rel)  # R^T (P - C)
    px = camera.project(cam.reshape(-1, 3)).reshape(t_len(path), points_enu.shape[0], 2)
    inside = ((px[..., 0] >= 0) & (px[..., 0] < camera.width_px)
              & (px[..., 1] >= 0) & (px[..., 1] < camera.height_px))
    px[~inside] = np.nan
    return px


def t_len(path: Path) -> int:
    return int(path.t.size)


@dataclass
class Errors:
    """The pose errors of one run, drawn once and reused with and without the altitude bias."""

    bias_m: float
    att: dict[str, FloatArray]  # phase -> N x 3 per-frame attitude error
    fail: dict[str, FloatArray]  # phase -> N x M detection failed


def erred_pose(path: Path, i: int, att_err: FloatArray, bias_m: float) -> VehicleAttitude:
    return VehicleAttitude(
        x_m=float(path.xy[i, 0]), y_m=float(path.xy[i, 1]),
        altitude_m=float(path.alt[i] + bias_m),
        roll_rad=float(path.rpy[i, 0] + att_err[i, 0]),
        pitch_rad=float(path.rpy[i, 1] + att_err[i, 1]),
        yaw_rad=float(path.rpy[i, 2] + att_err[i, 2]),
        altitude_sigma_m=ALT_SIGMA_M, attitude_sigma_rad=ATT_SIGMA_RAD)


def localize_centroids(localizer: PinholeLocalizer, camera: CameraModel, path: Path,
                       px: FloatArray, fail: FloatArray, att: FloatArray,
                       bias_m: float) -> list[list[Observation]]:
    """Per target, its observations over the path (centroid detections, pinhole)."""
    m = px.shape[1]
    out: list[list[Observation]] = [[] for _ in range(m)]
    for i in range(t_len(path)):
        seen = [j for j in range(m) if not fail[i, j] and np.isfinite(px[i, j]).all()]
        if not seen:
            continue
        t = float(path.t[i])
        dets = [Detection(float(px[i, j, 0]), float(px[i, j, 1]), 1.0, t, camera.name)
                for j in seen]
        pose = erred_pose(path, i, att, bias_m)
        obs = localizer.locate(dets, pose, camera)
        if len(obs) == len(dets):
            for j, o in zip(seen, obs, strict=True):
                out[j].append(o)
        else:  # some were dropped: place them one by one to keep the association
            for j, d in zip(seen, dets, strict=True):
                out[j].extend(localizer.locate([d], pose, camera))
    return out


def localize_markers(localizer: ArucoScaleLocalizer, camera: CameraModel, path: Path,
                     corners: FloatArray, fail: FloatArray, att: FloatArray,
                     bias_m: float) -> list[list[Observation]]:
    """Per target, its observations over the path (marker detections, aruco_scale).

    ``corners`` is N x M x 4 x 2: every frame's four corners of each of M markers.
    """
    m = corners.shape[1]
    out: list[list[Observation]] = [[] for _ in range(m)]
    for i in range(t_len(path)):
        seen = [j for j in range(m) if not fail[i, j] and np.isfinite(corners[i, j]).all()]
        if not seen:
            continue
        t = float(path.t[i])
        dets = []
        for j in seen:
            c = corners[i, j]
            centre = c.mean(axis=0)
            dets.append(Detection(float(centre[0]), float(centre[1]), 1.0, t, camera.name,
                                  marker_id=j, corners_px=tuple((float(u), float(v))
                                                                for u, v in c)))
        for o in localizer.locate(dets, erred_pose(path, i, att, bias_m), camera):
            assert o.marker_id is not None
            out[o.marker_id].append(o)
    return out


def marker_corners(rng: np.random.Generator, centres: FloatArray) -> FloatArray:
    """The ENU corners (M*4 x 3) of a marker of side ``MARKER_M`` on each centre, random heading."""
    out = []
    half_diag = MARKER_M / math.sqrt(2.0)
    for x, y in centres:
        heading = rng.uniform(0.0, math.pi / 2.0)
        k = np.arange(4) * (math.pi / 2.0) + heading + math.pi / 4.0
        out.append(np.stack([x + half_diag * np.cos(k), y + half_diag * np.sin(k),
                             np.zeros(4)], axis=1))
    return np.concatenate(out)


Score = tuple[float, float, float]


def score(observations: list[Observation], truth: FloatArray) -> Score | None:
    """One target's (squared horizontal error, predicted 2DRMS, squared error of the mean).

    The last is the unweighted mean of the observations, a diagnostic of the estimator's
    weighting; None when there is no estimate.
    """
    est = estimate_stationary(observations, loss="huber")
    if est is None:
        return None
    mean = np.array([[o.x_m, o.y_m] for o in observations]).mean(axis=0)
    return ((est.x_m - truth[0]) ** 2 + (est.y_m - truth[1]) ** 2, est.two_drms_m,
            float(((mean - truth) ** 2).sum()))


def random_point(rng: np.random.Generator) -> FloatArray:
    return rng.uniform(0.0, FIELD_M, size=2)


def one_run(rng: np.random.Generator, args: argparse.Namespace, pinhole_coarse: PinholeLocalizer,
            pinhole_joint: PinholeLocalizer, aruco: ArucoScaleLocalizer
            ) -> dict[bool, dict[str, list[Score | None]]]:
    """Scores of one run, with the bias (True) and with it set to 0 (False), by phase."""
    dt = args.stride / FPS
    target = random_point(rng)
    target3 = np.array([[target[0], target[1], 0.0]])
    bias = float(rng.normal(0.0, ALT_SIGMA_M))

    # coarse: orbit, wide camera, noisy centroid
    t = np.arange(0.0, ORBIT_S, dt)
    path_c = orbit(rng, target + rng.normal(0.0, ORBIT_CENTRE_SIGMA_M, 2), args.orbit_speed, t)
    px_c = pixels(WIDE, path_c, target3) + rng.normal(0.0, COARSE_PIXEL_SIGMA, (t.size, 1, 2))

    # fine: hover, narrow camera, marker corners
    t = np.arange(0.0, HOVER_S, dt)
    path_f = hover(rng, target + rng.normal(0.0, HOVER_OFFSET_SIGMA_M, 2), HOVER_ALT_M, t)
    px_f = (pixels(NARROW, path_f, marker_corners(rng, target[None, :]))
            + rng.normal(0.0, FINE_PIXEL_SIGMA, (t.size, 4, 2))).reshape(t.size, 1, 4, 2)

    # joint: a second target 10 m away, inside the field; hover over the midpoint
    while True:
        b = rng.uniform(0.0, 2.0 * math.pi)
        other = target + JOINT_SEPARATION_M * np.array([math.cos(b), math.sin(b)])
        if ((other >= 0.0) & (other <= FIELD_M)).all():
            break
    pair = np.stack([target, other])
    pair3 = np.concatenate([pair, np.zeros((2, 1))], axis=1)
    t = np.arange(0.0, JOINT_S, dt)
    path_j = hover(rng, pair.mean(axis=0), joint_altitude(WIDE), t)
    px_j = pixels(WIDE, path_j, pair3) + rng.normal(0.0, COARSE_PIXEL_SIGMA, (t.size, 2, 2))
    mk_j = (pixels(WIDE, path_j, marker_corners(rng, pair))
            + rng.normal(0.0, FINE_PIXEL_SIGMA, (t.size, 8, 2))).reshape(t.size, 2, 4, 2)

    def draws(path: Path, m: int) -> tuple[FloatArray, FloatArray]:
        n = t_len(path)
        return rng.normal(0.0, ATT_SIGMA_RAD, (n, 3)), rng.random((n, m)) < DETECTION_FAILURE

    att_c, fail_c = draws(path_c, 1)
    att_f, fail_f = draws(path_f, 1)
    att_j, fail_j = draws(path_j, 2)

    out: dict[bool, dict[str, list[Score | None]]] = {}
    for with_bias in (True, False):
        b_m = bias if with_bias else 0.0
        coarse = localize_centroids(pinhole_coarse, WIDE, path_c, px_c, fail_c, att_c, b_m)[0]
        [fine] = localize_markers(aruco, NARROW, path_f, px_f, fail_f, att_f, b_m)
        joint = localize_markers(aruco, WIDE, path_j, mk_j, fail_j, att_j, b_m)
        joint_blob = localize_centroids(pinhole_joint, WIDE, path_j, px_j, fail_j, att_j, b_m)
        out[with_bias] = {
            "coarse": [score(coarse, target)],
            "fine": [score(fine, target)],
            "joint": [score(joint[j], pair[j]) for j in range(2)],
            "joint-blob": [score(joint_blob[j], pair[j]) for j in range(2)],
        }
    return out


def table(title: str, results: dict[str, list[Score | None]]) -> str:
    head = (f"{'phase':<10} {'n':>4} {'2DRMS m':>8} {'pred m':>7} {'mean m':>7} {'req m':>6} "
            f"{'req':>4} "
            f"{'seed m':>12} {'goal m':>7} {'goal':>5}")
    lines = [title, head, "-" * len(head)]
    for phase, scores in results.items():
        ok = [s for s in scores if s is not None]
        req, seed, goal = TARGETS[phase]
        if not ok:
            lines.append(f"{phase:<10} {0:>4}  no estimate")
            continue
        emp = 2.0 * math.sqrt(float(np.mean([s[0] for s in ok])))
        pred = float(np.mean([s[1] for s in ok]))
        mean = 2.0 * math.sqrt(float(np.mean([s[2] for s in ok])))
        seed_s = f"{seed[1]:.2f} ({seed[0]})" if seed else "-"
        goal_s = f"<= {goal:.2f}" if goal is not None else "-"
        goal_ok = ("pass" if emp <= goal else "FAIL") if goal is not None else "-"
        lines.append(f"{phase:<10} {len(ok):>4} {emp:>8.3f} {pred:>7.3f} {mean:>7.3f} "
                     f"{req:>6.1f} "
                     f"{'pass' if emp <= req else 'FAIL':>4} {seed_s:>12} {goal_s:>7} "
                     f"{goal_ok:>5}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100, help="Monte Carlo runs (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="numpy Generator seed (default 0)")
    parser.add_argument("--stride", type=int, default=3,
                        help="localize every Nth frame of the 30 fps stream (default 3)")
    parser.add_argument("--orbit-speed", type=float, default=2.0,
                        help="orbit ground speed, m/s (default 2)")
    args = parser.parse_args()
    if args.runs < 1 or args.stride < 1 or args.orbit_speed <= 0.0:
        parser.error("--runs and --stride must be >= 1 and --orbit-speed > 0")

    rng = np.random.default_rng(args.seed)
    pinhole_coarse = PinholeLocalizer({"pixel_sigma": COARSE_PIXEL_SIGMA})
    pinhole_joint = PinholeLocalizer({"pixel_sigma": COARSE_PIXEL_SIGMA})
    aruco = ArucoScaleLocalizer({"marker_size": MARKER_M, "pixel_sigma": FINE_PIXEL_SIGMA})
    phases = tuple(TARGETS)
    results: dict[bool, dict[str, list[Score | None]]] = {
        True: {p: [] for p in phases}, False: {p: [] for p in phases}}
    start = time.perf_counter()
    for _ in range(args.runs):
        run = one_run(rng, args, pinhole_coarse, pinhole_joint, aruco)
        for with_bias in (True, False):
            for p in phases:
                results[with_bias][p].extend(run[with_bias][p])
    elapsed = time.perf_counter() - start

    bank = math.degrees(math.atan(args.orbit_speed ** 2 / (ORBIT_RADIUS_M * G)))
    print(f"accuracy: {args.runs} runs, seed {args.seed}, every {args.stride} of 30 fps "
          f"({FPS / args.stride:.0f} fps localized), 25% detection failure, "
          f"altitude bias N(0, 8.2 ft) per run, attitude N(0, 2 deg) per frame")
    print(f"coarse: orbit r 15 ft at 40 ft, {args.orbit_speed:g} m/s (bank {bank:.1f} deg), "
          f"60 s, {WIDE.name}, pinhole, 1 px | fine: hover 30 ft, 30 s, {NARROW.name}, "
          f"aruco_scale 0.3 m, 0.5 px | joint: hover {joint_altitude(WIDE):.2f} m "
          f"({joint_altitude(WIDE) / FT:.0f} ft), 20 s, two targets 10 m apart, {WIDE.name}, "
          f"aruco_scale, 0.5 px (joint-blob: pinhole on 1 px centroids)")
    print("2DRMS m: empirical, 2 * sqrt(mean squared horizontal error); pred m: mean of the "
          "estimator's two_drms_m; mean m: 2DRMS of the plain mean of the observations "
          "(a diagnostic of the estimator's weighting); joint: both targets")
    print()
    print(table("with the altitude bias (the seed's error model)", results[True]))
    print()
    print(table("altitude bias set to 0 (same draws otherwise)", results[False]))
    print()
    print(f"{elapsed:.1f} s for {args.runs} runs x 2")


if __name__ == "__main__":
    main()
