"""Simulation: the world the drone flies over, its cameras, a simulated ArduCopter, the scoring.

:mod:`alligatr.sim.scene` is pure data (no OpenCV); :mod:`alligatr.sim.render` draws it.
Names are imported on first use, so reading a scene never loads OpenCV. The one-call
``render`` function is not re-exported here, where its name would clash with its package's:
``from alligatr.sim.render import render``.

The package:

- ``scene``: what the camera looks at: the field, the vehicles' looks, the clutter.
- ``render``: the renderer of camera frames of a scene (a package, one stage a module).
- ``world``: the ground vehicles' motion in a simulated run.
- ``detections``: the mock camera's detections without pixels.
- ``drone``: the simulated quadcopter's kinematics (GUIDED's position controller).
- ``arducopter``: ArduCopter's flight logic, as its source has it (a package, no sockets).
- ``autopilot``: the simulated ArduCopter on MAVLink 2 sockets (a package, the message layer).
- ``link``: a bad radio link for MAVLink over UDP.
- ``scoring``: a simulated run's ground truth, and each target's estimates scored against it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from alligatr._lazy import lazy_getattr

if TYPE_CHECKING:
    from alligatr.sim.render import (
        Renderer,
        Rendering,
        VehicleTruth,
        camera_rotation,
        ground_truth,
        renderer_for,
    )
    from alligatr.sim.scene import Clutter, Scene, VehicleLook, alligatr_scene, scatter_clutter

_EXPORTS = {
    "Renderer": "alligatr.sim.render",
    "Rendering": "alligatr.sim.render",
    "VehicleTruth": "alligatr.sim.render",
    "camera_rotation": "alligatr.sim.render",
    "ground_truth": "alligatr.sim.render",
    "renderer_for": "alligatr.sim.render",
    "Clutter": "alligatr.sim.scene",
    "Scene": "alligatr.sim.scene",
    "VehicleLook": "alligatr.sim.scene",
    "alligatr_scene": "alligatr.sim.scene",
    "scatter_clutter": "alligatr.sim.scene",
}

__all__ = [
    "Clutter",
    "Renderer",
    "Rendering",
    "Scene",
    "VehicleLook",
    "VehicleTruth",
    "alligatr_scene",
    "camera_rotation",
    "ground_truth",
    "renderer_for",
    "scatter_clutter",
]


__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())
