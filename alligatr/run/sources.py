"""The run's frame sources: simulated detections, rendered frames, real cameras.

Each is a :class:`~alligatr.api.FrameSource` serving every sensor of the mission:

- :class:`SimulatedDetections` (``--camera detections``): each camera projects the simulated
  ground vehicles into pixels with noise, misses and false positives
  (:class:`~alligatr.sim.detections.DetectionsCamera`), so the real localizers, tracker and
  engine run at thousands of times real time;
- :class:`RenderedFrames` (``--camera render``): each frame drawn at 1280 x 720
  (:mod:`alligatr.sim.render`), for the mission's real detectors;
- :class:`CapturedFrames` (``--camera capture``): real cameras (:mod:`alligatr.perception.capture`)
  on a live vehicle, each frame paired with the reported pose nearest its capture.

The simulated ones see the world from where the drone truly is (a simulated vehicle's
``truth``; a live vehicle's reported pose, the only one there is), and hand the localizers
the pose the vehicle reports, which is all they would know in flight.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from alligatr.api import Detection, Frame, FrameSource, Sighting, VehicleAttitude, VehicleState

if TYPE_CHECKING:
    from alligatr.budgets import Fault
    from alligatr.perception.camera import CameraModel
    from alligatr.perception.pipeline import SensorPipeline
    from alligatr.run.faults import FaultLog
    from alligatr.sim.errors import CameraErrors
    from alligatr.sim.world import World

__all__ = ["POSE_GAP_S", "POSE_HISTORY", "RENDER_SIZE", "CapturedFrames", "RenderedFrames",
           "SimulatedDetections", "TruePose"]

#: Where the drone truly is when a frame is taken: (x_m, y_m, z_m, roll, pitch, yaw).
TruePose = Callable[[VehicleState], Sequence[float]]
#: The size the rendered frames are drawn at (the camera models are scaled to it).
RENDER_SIZE = (1280, 720)
#: Poses kept for real frames: 4 s at 30 Hz, far more than a detector lags.
POSE_HISTORY = 120
#: A real frame takes the reported pose nearest its capture if one is this close in time
#: (poses come at the autopilot's telemetry rate, 10 Hz by default, 4 Hz on a slow radio).
POSE_GAP_S = 0.3


class SimulatedDetections(FrameSource):
    """What each camera's detectors would report, computed without pixels.

    Args:
        cameras: Each sensor's simulated camera, by name.
        world: The ground vehicles they look at.
        truth: Where the drone truly is, given what it reports.
    """

    def __init__(self, cameras: Mapping[str, Any], world: World, truth: TruePose,
                 errors: CameraErrors | None = None) -> None:
        self.cameras = dict(cameras)
        self._world, self._truth, self._errors = world, truth, errors

    def capture(self, time_s: float, state: VehicleState,
                sensors: Sequence[str]) -> list[Sighting]:
        """Each due camera's detections, from the drone's true pose at ``time_s``.

        With camera errors, from the pose each camera's image was truly taken from: a
        frame's delay earlier, turned by its mount's error.
        """
        truth, pose = self._truth(state), state.attitude()
        vehicles = self._world.vehicles
        seen = _seen_from(self._errors, time_s, truth, sensors)
        return [Sighting(sensor, time_s, pose, self.cameras[sensor].frame(time_s, at, vehicles))
                for sensor, at in zip(sensors, seen, strict=True)]


def _seen_from(errors: CameraErrors | None, time_s: float, truth: Sequence[float],
               sensors: Sequence[str]) -> Sequence[Sequence[float]]:
    """The pose each camera's frame is taken from: the true one, or as the errors have it."""
    if errors is None:
        return [truth] * len(sensors)
    return errors.poses(time_s, truth, sensors)


class RenderedFrames(FrameSource):
    """Each camera's frame drawn from the drone's true pose, for the real detectors.

    Args:
        cameras: Each sensor's camera model, at :data:`RENDER_SIZE`.
        world: The ground vehicles, drawn with the looks of the reference scene.
        truth: Where the drone truly is, given what it reports.
        seed: The run's seed: the scene and the image noise draw from it.
    """

    def __init__(self, cameras: Mapping[str, CameraModel], world: World, truth: TruePose,
                 seed: int, errors: CameraErrors | None = None) -> None:
        self._cameras, self._world, self._truth, self._seed = dict(cameras), world, truth, seed
        self._errors = errors
        self._renderer: Any = None
        self._rng: Any = None

    def capture(self, time_s: float, state: VehicleState,
                sensors: Sequence[str]) -> list[Sighting]:
        """Each due camera's frame at ``time_s`` (with camera errors, as the detections')."""
        truth, pose = self._truth(state), state.attitude()
        seen = _seen_from(self._errors, time_s, truth, sensors)
        return [Sighting(sensor, time_s, pose,
                         frame=Frame(self._render(sensor, at), time_s, sensor))
                for sensor, at in zip(sensors, seen, strict=True)]

    def _render(self, sensor: str, truth: Sequence[float]) -> Any:
        import numpy as np

        from alligatr.sim.render import Renderer, camera_rotation
        from alligatr.sim.scene import alligatr_scene

        if self._renderer is None:  # built at the first frame: a costly scene
            self._renderer = Renderer(alligatr_scene(self._seed))
            self._rng = np.random.default_rng(self._seed)
        scene = self._renderer.scene
        looks = {v.marker_id: v for v in scene.vehicles}
        drawn = []
        for i, v in enumerate(self._world.vehicles):
            look = looks.get(v.marker_id) or scene.vehicles[i % len(scene.vehicles)]
            drawn.append(look.moved(v.x_m, v.y_m, v.heading_rad))
        model = self._cameras[sensor]
        x, y, z, roll, pitch, yaw = truth
        r_world_to_cam = model.mount_rotation.T @ camera_rotation(roll, pitch, yaw)
        return self._renderer.render(model.camera_matrix, model.dist_coeffs,
                                     (model.width_px, model.height_px), (x, y, max(z, 0.05)),
                                     r_world_to_cam, self._rng, vehicles=drawn).image


class CapturedFrames(FrameSource):
    """Real cameras on a live vehicle: each sensor's frames, detected in a worker thread.

    Frames are stamped with the vehicle's clock (the autopilot's) the moment they are
    grabbed; a detector runs in its own thread on the newest frame, so a slow one skips
    frames instead of stalling the planner. Each result is localized with the reported pose
    nearest its capture time, within :data:`POSE_GAP_S` (or two frames), or not at all.

    Args:
        sources: Each sensor's OpenCV source (:class:`~alligatr.perception.capture.CaptureSource`).
        cameras: Each sensor's camera model, as the mission declares it.
        pipelines: Each sensor's pipeline, whose detectors the workers run.
        rates_hz: Each sensor's frame rate.
        now_s: The vehicle's clock, which stamps each frame.
        faults: Where the cameras' and detectors' faults go.
    """

    def __init__(self, sources: Mapping[str, str], cameras: Mapping[str, CameraModel],
                 pipelines: Mapping[str, SensorPipeline], rates_hz: Mapping[str, float],
                 now_s: Callable[[], float], faults: FaultLog) -> None:
        self._specs, self._cameras, self._pipelines = dict(sources), cameras, pipelines
        self._rates_hz, self._now_s, self._faults = rates_hz, now_s, faults
        self._open: dict[str, tuple[Any, Any]] = {}
        # the reported pose at every frame time of the run's clock, to give each real frame
        # the pose nearest its capture
        self._poses: list[tuple[float, VehicleAttitude]] = []
        self._notes: list[str] = []
        self._failed: set[str] = set()

    @property
    def captures(self) -> dict[str, Any]:
        """Each sensor's open :class:`~alligatr.perception.capture.CaptureSource`."""
        return {sensor: source for sensor, (source, _) in self._open.items()}

    def open(self) -> None:
        """Start each sensor's camera and its detection worker.

        Raises:
            CaptureError: A camera that will not open.
        """
        from alligatr.perception.capture import CaptureSource, DetectionWorker

        for sensor, spec in self._specs.items():
            model = self._cameras[sensor]
            source = CaptureSource(spec, sensor=sensor, clock=self._now_s,
                                   size=(model.width_px, model.height_px))
            source.start()
            worker = DetectionWorker(source, self._detector_for(sensor))
            worker.start()
            self._open[sensor] = (source, worker)

    def _detector_for(self, sensor: str) -> Callable[[Frame], tuple[list[Detection],
                                                                     list[Fault]]]:
        """``sensor``'s detectors, fitting its camera model to the frames' real size first."""
        pipeline = self._pipelines[sensor]

        def detect(frame: Frame) -> tuple[list[Detection], list[Fault]]:
            height, width = frame.image.shape[:2]
            model = pipeline.camera
            if (model.width_px, model.height_px) != (width, height):
                pipeline.camera = self._cameras[sensor].scaled(width, height)
                self._notes.append(
                    f"{sensor}: frames are {width} x {height}, not the mission's "
                    f"{model.width_px} x {model.height_px}: the camera model is scaled to "
                    "them (calibrate at this size for the best estimates)")
            return pipeline.detect(frame)
        return detect

    def capture(self, time_s: float, state: VehicleState,
                sensors: Sequence[str]) -> list[Sighting]:
        """Keep the pose reported at this frame time, stamped when it was measured."""
        if not self._poses or state.time_s > self._poses[-1][0]:
            self._poses.append((state.time_s, state.attitude()))
        return []

    def drain(self) -> list[Sighting]:
        """What the workers detected since the last tick, each with its frame's pose."""
        for line in self._notes[:]:
            self._notes.remove(line)
            self._faults.line(f"capture.{line}")
        sightings: list[Sighting] = []
        times = [t for t, _ in self._poses]
        for sensor, (source, worker) in self._open.items():
            if source.error and sensor not in self._failed:
                self._failed.add(sensor)
                self._faults.line(f"capture.{sensor}: {source.error}")
            frame_s = 1.0 / self._rates_hz[sensor]
            for r in worker.drain():
                self._faults.add(r.faults)
                if not r.detections or not times:
                    continue
                i = bisect.bisect_left(times, r.time_s)
                near = min((k for k in (i - 1, i) if 0 <= k < len(times)),
                           key=lambda k: abs(times[k] - r.time_s))
                if abs(times[near] - r.time_s) > max(2.0 * frame_s, POSE_GAP_S):
                    continue  # no pose of that moment (before the flight, or long ago)
                sightings.append(Sighting(sensor, r.time_s, self._poses[near][1],
                                          list(r.detections)))
        del self._poses[:-POSE_HISTORY]
        return sightings

    def close(self) -> None:
        """Stop each worker, then its camera."""
        for source, worker in self._open.values():
            worker.close()
            source.close()
