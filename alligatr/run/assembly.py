"""Putting a run together: every part built from the mission, the options and the plugins.

This is the one place that chooses between the kinds of each part, so that the loop never
has to: the vehicle plugin named by the options (any installed one), the world of simulated
ground vehicles, each sensor's camera model and pipeline, the frame source of the camera mode,
and the clock that the vehicle's kind calls for (a simulated vehicle is stepped; any other
keeps its own time, which the run follows).

Randomness comes from the run's seed only: the world, each camera and the vehicle draw from
their own generators seeded from it (:func:`seeded`), so a run is reproducible bit for bit,
and changing the cameras' error rates does not change how the ground vehicles drive.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from alligatr.api import FrameSource, RunClock, SimulatedVehicle, Vehicle, VehicleState
from alligatr.errors import PluginError
from alligatr.mission.model import Mission, PluginRef
from alligatr.registry import Registry
from alligatr.run.clocks import AutopilotClock, SteppedClock
from alligatr.run.options import RunOptions
from alligatr.run.sources import (
    RENDER_SIZE,
    CapturedFrames,
    RenderedFrames,
    SimulatedDetections,
    TruePose,
)

if TYPE_CHECKING:
    from alligatr.budgets import Budgets
    from alligatr.perception.camera import CameraModel
    from alligatr.perception.pipeline import SensorPipeline
    from alligatr.run.faults import FaultLog
    from alligatr.sim.scoring import GroundTruth

__all__ = ["build", "build_clock", "build_pipelines", "build_source", "build_truth",
           "build_vehicle", "build_world", "seeded"]


def seeded(seed: int, what: str) -> random.Random:
    """An independent generator per part: str seeds are hashed with SHA-512, not hash()."""
    return random.Random(f"alligatr:{seed}:{what}")


def build(registry: Registry, ref: PluginRef) -> Any:
    """The plugin a mission's reference names, built from its parameters."""
    return registry.build(registry.find(ref.kind, ref.name, ref.distribution), ref.params)


def build_vehicle(registry: Registry, options: RunOptions) -> Vehicle:
    """The vehicle plugin the options name, from parameters in SI units (the command line's).

    A vehicle whose parameters include ``seed`` (a simulated one) is given the run's.

    Raises:
        PluginError: No such plugin, or parameters it refuses.
    """
    from alligatr.mission.schema import resolve_params

    info = registry.find("vehicles", options.vehicle)
    cls = registry.load(info)
    params = dict(options.vehicle_params)
    if "seed" in cls.params_schema.get("properties", {}):
        params = {"seed": options.seed, **params}
    try:
        vehicle: Vehicle = registry.build(info, resolve_params(cls.params_schema, params))
    except ValueError as exc:
        raise PluginError(f"{options.vehicle}: {exc}", kind="vehicles", name=options.vehicle,
                          distribution=info.distribution) from exc
    return vehicle


def build_world(mission: Mission, options: RunOptions) -> Any:
    """The simulated ground vehicles: the options' model of them, or their own builder."""
    from alligatr.sim.world import World

    rng = seeded(options.seed, "world")
    spec = options.world
    if callable(spec):
        return spec(mission, rng)
    f = mission.field
    targets = sorted(mission.targets.values(), key=lambda t: t.index)
    return World.random(f.width_m, f.length_m, [(t.name, t.marker) for t in targets], rng,
                        **dict(spec))


def build_pipelines(mission: Mission, options: RunOptions, registry: Registry,
                    budgets: Budgets, plugin_clock: Callable[[], float]
                    ) -> tuple[dict[str, CameraModel], dict[str, SensorPipeline]]:
    """Each sensor's camera model (at the rendered size, for rendered frames) and pipeline.

    Raises:
        PluginError: A detector or localizer the mission names cannot be built.
    """
    from alligatr.perception.camera import CameraModel
    from alligatr.perception.pipeline import SensorPipeline

    cameras: dict[str, CameraModel] = {}
    pipelines: dict[str, SensorPipeline] = {}
    for name, sensor in mission.sensors.items():
        model = CameraModel.from_sensor(sensor)
        if options.camera == "render":
            model = model.scaled(*RENDER_SIZE)
        cameras[name] = model
        detectors = [(r.name, build(registry, r)) for r in sensor.detectors]
        localizers = [(r.name, build(registry, r)) for r in mission.localizers_for(name)]
        pipelines[name] = SensorPipeline(name, model, detectors, localizers, budgets=budgets,
                                         clock=plugin_clock)
    return cameras, pipelines


def _true_pose(vehicle: Vehicle) -> TruePose:
    """Where a simulated vehicle truly is; for a live one, what it reports (all there is)."""
    if isinstance(vehicle, SimulatedVehicle):
        truth = vehicle.truth
        return lambda state: truth()

    def reported(state: VehicleState) -> Sequence[float]:
        return (state.x_m, state.y_m, max(state.z_m, 0.0), state.roll_rad, state.pitch_rad,
                state.yaw_rad)
    return reported


def build_source(mission: Mission, options: RunOptions, vehicle: Vehicle, world: Any,
                 cameras: Mapping[str, CameraModel], pipelines: Mapping[str, SensorPipeline],
                 faults: FaultLog) -> FrameSource:
    """The frame source of the options' camera mode.

    Raises:
        ValueError: Real cameras without a source for each sensor, or on a simulated vehicle
            (real frames come at the wall clock's pace, which a simulated one does not keep).
    """
    if options.camera == "capture":
        unknown = sorted(set(options.sources) - set(mission.sensors))
        if unknown or not options.sources:
            raise ValueError(f"capture needs a source for a sensor of the mission "
                             f"({', '.join(mission.sensors)}), not {unknown or 'none'}")
        if isinstance(vehicle, SimulatedVehicle):
            raise ValueError("capture flies with a live vehicle: real frames come at the "
                             "wall clock's pace, which a simulated one does not keep")
        return CapturedFrames(options.sources, cameras, pipelines,
                              {n: s.rate_hz for n, s in mission.sensors.items()},
                              lambda: vehicle.time_s, faults)
    truth = _true_pose(vehicle)
    errors = _camera_errors(vehicle, options.seed)
    if options.camera == "render":
        return RenderedFrames(cameras, world, truth, options.seed, errors)
    from alligatr.sim.detections import cameras_for

    return SimulatedDetections(
        cameras_for(mission, cameras, lambda what: seeded(options.seed, what),
                    detection_failure=options.detection_failure,
                    false_positive=options.false_positive), world, truth, errors)


def _camera_errors(vehicle: Vehicle, seed: int) -> Any:
    """The simulated cameras' errors of a simulated vehicle's error model, or None."""
    model = getattr(vehicle, "errors", None) if isinstance(vehicle, SimulatedVehicle) else None
    if model is None or model.cameras_exact:
        return None
    from alligatr.sim.errors import CameraErrors

    return CameraErrors(model, seed)


def build_truth(options: RunOptions, world: Any) -> GroundTruth | None:
    """Who keeps the ground truth: the simulated world, unless the cameras are real.

    Real cameras see real vehicles, which have no truth to score the estimates against.
    """
    from alligatr.sim.scoring import GroundTruth

    return None if options.camera == "capture" else GroundTruth(world)


def build_clock(options: RunOptions, vehicle: Vehicle, world: Any) -> RunClock:
    """A simulated vehicle's run is stepped, with its world; any other follows its clock."""
    if isinstance(vehicle, SimulatedVehicle):
        return SteppedClock((vehicle.advance, world.step), options.speed)
    return AutopilotClock(lambda: vehicle.time_s, (world.step,))
