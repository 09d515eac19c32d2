"""Localizers: microseconds per detection, one batched call against a call per detection or frame.

    python benchmarks/bench_localizers.py            # best of 21 rounds
    python benchmarks/bench_localizers.py --quick    # best of 6 rounds

For each localizer, on one frame of N = 1, 2, 10 and 100 detections from 30 ft (roll 3 deg,
pitch -2 deg, some yaw; altitude sigma 2.5 m, attitude sigma 2 deg), it times:

- ``batched``: ``localizer.locate(detections, pose, camera)``, the whole frame in one call,
  vectorized with numpy over its detections;
- ``loop``: the baseline, ``[localizer.locate([d], pose, camera) for d in detections]``, one
  call per detection, as a localizer that is not vectorized would be run; the speed-up is
  ``loop / batched``.

Then, "frames batched": a planner tick's worth of frames, 15 frames of 2 detections each, each
frame with its own pose (the drone moving 0.4 m, turning 0.02 rad and rocking a degree or two
from one frame to the next), it times:

- ``frames``: ``localizer.locate_frames(frames, camera)``, every frame in one call, vectorized
  over all their detections with a pose per detection;
- ``per frame``: the baseline, ``[localizer.locate(d, pose, camera) for d, pose in frames]``,
  one call per frame as the run loop made them before ``locate_frames``; the speed-up is
  ``per frame / frames``.

The localizers are ``pinhole`` (``pixel_sigma`` 1 px) on the wide camera
(``imx708-wide-binned``), with centroids, and ``aruco_scale`` (0.3 m markers, ``pixel_sigma``
0.5 px) on the standard one (``imx708-binned``), with four corners per marker. The detections
are the pixels of random ground points (and of the corners of a 0.3 m square of random heading
around each) projected through the camera with the same pose, plus pixel noise of the
localizer's ``pixel_sigma``, all inside the image; so every detection is placed. Before timing,
the two ways are checked to give the same observations (x and y within 1e-9 m; frames batched:
the same observations, every field). Each is the
best of several rounds of about 50 ms, the two alternating round by round so that load from
elsewhere on the machine hits both alike. Everything runs on one thread.
"""

from __future__ import annotations

import os

# One thread, set before numpy loads its BLAS: the target is one core of the flight computer.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402
from _timing import best_of  # noqa: E402

from alligatr.api import Detection, Observation, VehicleAttitude  # noqa: E402
from alligatr.perception.camera import PRESETS, CameraModel  # noqa: E402
from alligatr.perception.localizers.aruco_scale import ArucoScaleLocalizer  # noqa: E402
from alligatr.perception.localizers.pinhole import PinholeLocalizer  # noqa: E402

FloatArray = npt.NDArray[np.float64]

SIZES = (1, 2, 10, 100)
FRAMES, PER_FRAME = 15, 2  # a planner tick's frames
FT = 0.3048
MARKER_M = 0.3
MARGIN_PX = 10.0  # detections stay this far inside the image, noise included
TOLERANCE_M = 1e-9
ROUND_S = 0.05  # each timing round of each way
POSE = VehicleAttitude(x_m=20.0, y_m=25.0, altitude_m=30 * FT, roll_rad=math.radians(3.0),
                       pitch_rad=math.radians(-2.0), yaw_rad=0.4, altitude_sigma_m=2.5,
                       attitude_sigma_rad=math.radians(2.0))


def project(camera: CameraModel, pose: VehicleAttitude, points_enu: FloatArray) -> FloatArray:
    """Pixels (M x 2) of ENU points (M x 3) seen with ``pose``; NaN behind the lens."""
    r = camera.camera_to_enu(pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
    rel = points_enu - np.array([pose.x_m, pose.y_m, pose.altitude_m])
    out: FloatArray = camera.project(rel @ r)  # each row R^T (P - C)
    return out


def inside(camera: CameraModel, px: FloatArray) -> bool:
    """Whether every pixel is finite and at least ``MARGIN_PX`` inside the image."""
    u, v = px[:, 0], px[:, 1]
    return bool(np.isfinite(px).all()
                and ((u >= MARGIN_PX) & (u <= camera.width_px - MARGIN_PX)).all()
                and ((v >= MARGIN_PX) & (v <= camera.height_px - MARGIN_PX)).all())


def square(rng: np.random.Generator, centre: FloatArray) -> FloatArray:
    """The ENU corners (4 x 3) of a ``MARKER_M`` square on ``centre``, random heading."""
    k = np.arange(4) * (math.pi / 2.0) + rng.uniform(0.0, math.pi / 2.0) + math.pi / 4.0
    half_diag = MARKER_M / math.sqrt(2.0)
    return np.stack([centre[0] + half_diag * np.cos(k), centre[1] + half_diag * np.sin(k),
                     np.zeros(4)], axis=1)


def detections(rng: np.random.Generator, camera: CameraModel, n: int, *, markers: bool,
               pixel_sigma: float, pose: VehicleAttitude = POSE) -> list[Detection]:
    """``n`` detections of ground points in view, centroids or marker corners, with noise."""
    out: list[Detection] = []
    reach = 2.5 * pose.altitude_m  # past every corner of the wide camera's footprint
    while len(out) < n:
        centre = np.array([pose.x_m, pose.y_m]) + rng.uniform(-reach, reach, 2)
        points = square(rng, centre) if markers else np.array([[*centre, 0.0]])
        px = project(camera, pose, points)
        px = px + rng.normal(0.0, pixel_sigma, px.shape)
        if not inside(camera, px):
            continue
        if markers:
            u, v = px.mean(axis=0)
            out.append(Detection(float(u), float(v), 1.0, 0.0, camera.name,
                                 marker_id=len(out),
                                 corners_px=tuple((float(a), float(b)) for a, b in px)))
        else:
            out.append(Detection(float(px[0, 0]), float(px[0, 1]), 1.0, 0.0, camera.name))
    return out


def check_same(batched: list[Observation], looped: list[list[Observation]], n: int) -> None:
    """Both ways placed every detection, at the same points, in the same order."""
    flat = [o for frame in looped for o in frame]
    assert len(batched) == len(flat) == n, (len(batched), len(flat), n)
    for a, b in zip(batched, flat, strict=True):
        assert a.marker_id == b.marker_id, (a.marker_id, b.marker_id)
        assert abs(a.x_m - b.x_m) <= TOLERANCE_M, (a, b)
        assert abs(a.y_m - b.y_m) <= TOLERANCE_M, (a, b)


def alternating(fns: tuple[Callable[[], object], ...], rounds: int) -> list[float]:
    """The best seconds per call of each of ``fns`` over ``rounds`` rounds that alternate.

    Each round times every function in turn, each for about ``ROUND_S`` (the number of calls
    set once, from the best of three single calls), so that load from elsewhere on the machine
    hits them alike.
    """
    numbers = [max(1, int(ROUND_S / best_of(fn, 3, 1))) for fn in fns]
    best = [math.inf] * len(fns)
    for _ in range(rounds):
        for i, fn in enumerate(fns):
            best[i] = min(best[i], best_of(fn, 1, numbers[i]))
    return best


def cases() -> list[tuple[Any, str, bool, float]]:
    """(localizer, camera preset, marker corners?, pixel sigma) for each localizer."""
    return [
        (PinholeLocalizer({"pixel_sigma": 1.0}), "imx708-wide-binned", False, 1.0),
        (ArucoScaleLocalizer({"marker_size": MARKER_M, "pixel_sigma": 0.5}), "imx708-binned",
         True, 0.5),
    ]


def bench(rounds: int) -> list[tuple[str, str, int, float, float]]:
    """Per (localizer, N): seconds per detection, batched and looped."""
    rows = []
    for localizer, preset, markers, sigma in cases():
        camera = PRESETS[preset]
        for n in SIZES:
            rng = np.random.default_rng(n)
            dets = detections(rng, camera, n, markers=markers, pixel_sigma=sigma)

            def batched(dets: list[Detection] = dets, localizer: Any = localizer,
                        camera: CameraModel = camera) -> list[Observation]:
                out: list[Observation] = localizer.locate(dets, POSE, camera)
                return out

            def loop(dets: list[Detection] = dets, localizer: Any = localizer,
                     camera: CameraModel = camera) -> list[list[Observation]]:
                return [localizer.locate([d], POSE, camera) for d in dets]

            check_same(batched(), loop(), n)
            batched_s, loop_s = alternating((batched, loop), rounds)
            rows.append((localizer.name, preset, n, batched_s / n, loop_s / n))
    return rows


Frames = list[tuple[list[Detection], VehicleAttitude]]


def tick_frames(rng: np.random.Generator, camera: CameraModel, *, markers: bool,
                pixel_sigma: float) -> Frames:
    """``FRAMES`` frames of ``PER_FRAME`` detections, each seen from its own pose."""
    out: Frames = []
    for k in range(FRAMES):
        pose = dataclasses.replace(
            POSE, x_m=POSE.x_m + 0.4 * k, yaw_rad=POSE.yaw_rad + 0.02 * k,
            roll_rad=POSE.roll_rad + math.radians(rng.uniform(-1.0, 1.0)),
            pitch_rad=POSE.pitch_rad + math.radians(rng.uniform(-1.0, 1.0)))
        out.append((detections(rng, camera, PER_FRAME, markers=markers,
                               pixel_sigma=pixel_sigma, pose=pose), pose))
    return out


def bench_frames(rounds: int) -> list[tuple[str, str, float, float]]:
    """Per localizer: seconds per detection, all frames in one call and one call per frame."""
    rows = []
    for localizer, preset, markers, sigma in cases():
        camera = PRESETS[preset]
        frames = tick_frames(np.random.default_rng(FRAMES), camera, markers=markers,
                             pixel_sigma=sigma)

        def batched(frames: Frames = frames, localizer: Any = localizer,
                    camera: CameraModel = camera) -> list[list[Observation]]:
            out: list[list[Observation]] = localizer.locate_frames(frames, camera)
            return out

        def per_frame(frames: Frames = frames, localizer: Any = localizer,
                      camera: CameraModel = camera) -> list[list[Observation]]:
            return [localizer.locate(d, pose, camera) for d, pose in frames]

        got, want = batched(), per_frame()
        assert sum(map(len, want)) == FRAMES * PER_FRAME, "every detection is placed"
        assert got == want, "locate_frames and locate disagree"
        batched_s, per_frame_s = alternating((batched, per_frame), rounds)
        n = FRAMES * PER_FRAME
        rows.append((localizer.name, preset, batched_s / n, per_frame_s / n))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="best of 6 rounds instead of 21")
    args = parser.parse_args()
    rounds = 6 if args.quick else 21

    print(f"localizers: us per detection on one frame of N detections, one thread, best of "
          f"{rounds} alternating rounds of {ROUND_S * 1e3:.0f} ms")
    print("batched: one locate() on the frame; loop (baseline): one locate([d]) per "
          "detection; speed-up: loop / batched")
    print(f"{'localizer':<12}{'camera':<20}{'N':>5}{'batched':>10}{'loop':>10}{'speed-up':>10}")
    for name, preset, n, batched_s, loop_s in bench(rounds):
        print(f"{name:<12}{preset:<20}{n:>5}{batched_s * 1e6:>10.1f}{loop_s * 1e6:>10.1f}"
              f"{loop_s / batched_s:>10.2f}")

    print()
    print(f"frames batched: us per detection on {FRAMES} frames x {PER_FRAME} detections, each "
          "frame with its own pose")
    print("frames: one locate_frames() on all of them; per frame (baseline): one locate() per "
          "frame; speed-up: per frame / frames")
    print(f"{'localizer':<12}{'camera':<20}{'frames':>10}{'per frame':>11}{'speed-up':>10}")
    for name, preset, frames_s, per_frame_s in bench_frames(rounds):
        print(f"{name:<12}{preset:<20}{frames_s * 1e6:>10.1f}{per_frame_s * 1e6:>11.1f}"
              f"{per_frame_s / frames_s:>10.2f}")


if __name__ == "__main__":
    main()
