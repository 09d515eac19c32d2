"""The cameras the design uses, by name, and a camera model from a name, a sensor or a model."""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING

from alligatr.perception.camera.model import CameraModel

if TYPE_CHECKING:
    from alligatr.mission.model import Sensor


def _imx708(hfov_deg: float, vfov_deg: float, name: str) -> CameraModel:
    return CameraModel.from_fov(4608, 2592, math.radians(hfov_deg), math.radians(vfov_deg),
                                name=name)


_IMX708 = _imx708(66.0, 41.0, "imx708")
_IMX708_WIDE = _imx708(102.0, 67.0, "imx708-wide")

#: The cameras the design uses, by name: Raspberry Pi Camera Module 3 (Sony IMX708), standard
#: (66 x 41 deg) and wide (102 x 67 deg), full 4608 x 2592 and the 2 x 2 binned 2304 x 1296
#: mode. Ideal pinholes from the nominal fields of view; calibrate a real unit for distortion.
#: Read-only: a preset is shared by every caller.
PRESETS: Mapping[str, CameraModel] = MappingProxyType({
    "imx708": _IMX708,
    "imx708-wide": _IMX708_WIDE,
    "imx708-binned": _IMX708.scaled(2304, 1296, name="imx708-binned"),
    "imx708-wide-binned": _IMX708_WIDE.scaled(2304, 1296, name="imx708-wide-binned"),
})


def preset(name: str) -> CameraModel:
    """The preset camera ``name`` (a key of :data:`PRESETS`).

    Raises:
        KeyError: No such preset; the message lists them.
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"no camera preset {name!r}; presets: {', '.join(PRESETS)}") from None


def as_camera(camera: CameraModel | Sensor | str) -> CameraModel:
    """A camera model from a model, a mission's sensor, or a preset's name.

    Raises:
        KeyError: An unknown preset name.
        TypeError: Anything else.
    """
    if isinstance(camera, CameraModel):
        return camera
    if isinstance(camera, str):
        return preset(camera)
    from alligatr.mission.model import Sensor

    if isinstance(camera, Sensor):
        return CameraModel.from_sensor(camera)
    raise TypeError(f"expected a CameraModel, a Sensor or a preset name, not "
                    f"{type(camera).__name__}")


__all__ = ["PRESETS", "as_camera", "preset"]
