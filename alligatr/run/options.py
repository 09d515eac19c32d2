"""How to run a mission: the seed, the cameras, the pace, the vehicle and its parameters."""

from __future__ import annotations

import random
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from alligatr.budgets import Budgets
from alligatr.mission.model import Mission

__all__ = ["CameraMode", "RunOptions"]

CameraMode = Literal["detections", "render", "capture"]


@dataclass(frozen=True)
class RunOptions:
    """How to run.

    Attributes:
        seed: The run's seed: the world, the cameras and the vehicle derive theirs from it.
        camera: ``detections``, ``render``, or ``capture``: real cameras (``sources``) on a
            live vehicle, their frames stamped with the autopilot's clock at capture.
        speed: Simulated seconds per wall second; None as fast as possible.
        detection_failure: The probability a camera misses a vehicle in view, per frame.
        false_positive: The probability of a false detection, per frame.
        vehicle: The vehicle plugin: ``mock`` (simulated, stepped by the run) or a live one
            such as ``mavlink``, whose autopilot keeps its own clock: the run follows it, and
            the simulated cameras see the world from the pose the vehicle reports.
        vehicle_params: The vehicle's parameters, in SI units (a simulated vehicle whose
            parameters include ``seed`` gets the run's too).
        world: Options of the ground vehicles' model (``max_speed_mps``, ...), or a callable
            that builds the world (scenario tests script the vehicles).
        wait_start: Connect and check the vehicle, then wait for the operator's ``start``
            (terminal or ground station) before launching.
        sources: With ``camera="capture"``: each sensor's OpenCV source (a device index, a
            ``/dev/videoN``, a video file or a GStreamer pipeline,
            :mod:`alligatr.perception.capture`).
        budgets: How long each plugin call may take, wall seconds; None: one tick of the
            mission's planner (:meth:`alligatr.budgets.Budgets.per_tick`).
    """

    seed: int = 0
    camera: CameraMode = "detections"
    speed: float | None = None
    detection_failure: float = 0.0
    false_positive: float = 0.0
    vehicle: str = "mock"
    vehicle_params: Mapping[str, Any] = field(default_factory=dict)
    world: Mapping[str, Any] | Callable[[Mission, random.Random], Any] = field(
        default_factory=dict)
    wait_start: bool = False
    sources: Mapping[str, str] = field(default_factory=dict)
    budgets: Budgets | None = None
