"""A vehicle's sprite: its roof at 2 mm a pixel, body colour, quiet zone and ArUco marker."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from alligatr.sim.render.rasters import F64, MAX_LEVELS, Mip
from alligatr.sim.scene import VehicleLook

# Sprites are drawn at about this spacing: fine enough for 4608 x 2592 at 30 ft (2.6 mm/px).
SPRITE_RES_M = 0.002


@dataclass(frozen=True)
class Sprite:
    """A vehicle's roof, premultiplied BGRA, in vehicle-local metres (right, forward)."""

    mip: Mip
    marker_half_m: float
    body_half_m: tuple[float, float]  # (right, forward)


def _marker_dictionary(name: str) -> cv2.aruco.Dictionary:
    code = getattr(cv2.aruco, name, None)
    if not name.startswith("DICT_") or not isinstance(code, int):
        known = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
        raise ValueError(f"unknown ArUco dictionary {name!r}; OpenCV has {', '.join(known)}")
    return cv2.aruco.getPredefinedDictionary(code)


def build_sprite(vehicle: VehicleLook) -> Sprite:
    """The sprite of ``vehicle``'s roof.

    Raises:
        ValueError: An unknown marker dictionary or id, or a marker that does not fit.
    """
    dictionary = _marker_dictionary(vehicle.marker_dictionary)
    count = int(dictionary.bytesList.shape[0])
    if vehicle.marker_id >= count:
        raise ValueError(f"marker id {vehicle.marker_id} is not in {vehicle.marker_dictionary} "
                         f"(ids 0 to {count - 1})")
    modules = int(dictionary.markerSize) + 2  # the data bits and the black border
    module_m = vehicle.marker_side_m / modules
    module_px = max(1, math.ceil(module_m / SPRITE_RES_M))
    res = module_m / module_px  # so that marker and quiet zone edges fall on pixel edges
    marker_px = modules * module_px
    if vehicle.marker_side_m + 2 * module_m > min(vehicle.length_m, vehicle.width_m) + 1e-9:
        raise ValueError(f"vehicle {vehicle.name or vehicle.marker_id}: a "
                         f"{vehicle.marker_side_m} m marker with its {module_m:.3f} m quiet zone"
                         f" does not fit on a {vehicle.length_m} m x {vehicle.width_m} m roof")
    # Body sizes are rounded to the sprite's spacing (under 1.5 mm), centred on the marker.
    nw = marker_px + 2 * round((vehicle.width_m - vehicle.marker_side_m) / (2 * res))
    nl = marker_px + 2 * round((vehicle.length_m - vehicle.marker_side_m) / (2 * res))
    marker = cv2.aruco.generateImageMarker(dictionary, vehicle.marker_id, marker_px, None, 1)
    # Pad to a multiple of 2^MAX_LEVELS with transparent pixels, so each halving is exact.
    step = 2**MAX_LEVELS
    sprite = np.zeros((-(-nl // step) * step, -(-nw // step) * step, 4), dtype=np.uint8)
    sprite[:nl, :nw, :3] = vehicle.color_bgr
    sprite[:nl, :nw, 3] = 255
    m0r, m0c = (nl - marker_px) // 2, (nw - marker_px) // 2
    sprite[m0r - module_px:m0r + marker_px + module_px,
           m0c - module_px:m0c + marker_px + module_px, :3] = 255
    sprite[m0r:m0r + marker_px, m0c:m0c + marker_px, :3] = marker[:, :, None]
    # Sprite pixel (c, r) has its centre at right = (c + 0.5) res - nw res / 2 and
    # forward = nl res / 2 - (r + 0.5) res: columns run to the right, rows to the rear.
    local_from_px = np.array([[res, 0, res / 2 - nw * res / 2],
                              [0, -res, nl * res / 2 - res / 2], [0, 0, 1]])
    return Sprite(Mip(sprite, local_from_px), vehicle.marker_side_m / 2,
                  (nw * res / 2, nl * res / 2))


def vehicle_to_world(vehicle: VehicleLook) -> F64:
    """Vehicle-local (right, forward, 1) to world (x, y, 1)."""
    c, s = math.cos(vehicle.heading_rad), math.sin(vehicle.heading_rad)
    # forward = (c, s); right = forward turned 90 degrees clockwise = (s, -c)
    return np.array([[s, c, vehicle.x_m], [-c, s, vehicle.y_m], [0, 0, 1]])


def vehicle_points(vehicle: VehicleLook) -> F64:
    """World points (z = 0): the centre, four marker corners, four body corners."""
    half = vehicle.marker_side_m / 2
    bw, bl = vehicle.width_m / 2, vehicle.length_m / 2
    local = np.array([[0, 0],
                      [-half, half], [half, half], [half, -half], [-half, -half],
                      [-bw, bl], [bw, bl], [bw, -bl], [-bw, -bl]], dtype=np.float64)
    world = np.c_[local, np.ones(len(local))] @ vehicle_to_world(vehicle).T
    world[:, 2] = 0.0
    result: F64 = world
    return result
