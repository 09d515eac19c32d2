"""What the simulated camera looks at: the field, the ground vehicles and the clutter.

Pure data (frozen dataclasses) in the field frame: ENU metres, x east, y north, origin at the
field's south-west corner, the ground is the plane z = 0. Colours are OpenCV's BGR, 0 to 255.
:mod:`alligatr.sim.render` turns a :class:`Scene` into pixels; this module needs no OpenCV.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    import numpy as np

FT_M = 0.3048
FIELD_SIDE_M = 150 * FT_M  # the ALLIGATR field, 150 ft square

BGR = tuple[int, int, int]
Shape = Literal["rectangle", "ellipse"]


def _check_bgr(what: str, color: BGR) -> None:
    if len(color) != 3 or not all(isinstance(c, int) and 0 <= c <= 255 for c in color):
        raise ValueError(f"{what}: colour {color!r} is not three integers from 0 to 255 (BGR)")


def _check_positive(what: str, **values: float) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{what}: {name}={value!r} must be a positive finite number")


@dataclass(frozen=True)
class VehicleLook:
    """A ground vehicle's look from above: a coloured body with an ArUco marker on its roof.

    What the camera sees of it, not how it moves: a simulated run moves
    :class:`alligatr.sim.world.GroundVehicle` and draws each with the look of the same marker
    (:meth:`moved`).

    The renderer draws it flat on the ground plane (its height is ignored). The marker lies
    flat and centred on the roof, its top edge (OpenCV corners 0 to 1) towards the front, with
    a white quiet zone one marker module wide around it.

    Attributes:
        x_m, y_m: The centre of the body, ENU.
        heading_rad: Direction of the vehicle's front, from east, counter-clockwise.
        length_m: Body size along the heading.
        width_m: Body size across the heading.
        color_bgr: The body's colour.
        marker_id: The ArUco id on the roof.
        marker_dictionary: The name of an OpenCV predefined dictionary (``DICT_4X4_50``).
        marker_side_m: The side of the marker's black square (the quiet zone is extra).
        name: A label for ground truth, such as ``rgv_a``.
    """

    x_m: float
    y_m: float
    heading_rad: float = 0.0
    length_m: float = 0.6
    width_m: float = 0.45
    color_bgr: BGR = (40, 40, 190)
    marker_id: int = 1
    marker_dictionary: str = "DICT_4X4_50"
    marker_side_m: float = 0.3
    name: str = ""

    def __post_init__(self) -> None:
        what = f"vehicle {self.name or self.marker_id}"
        for label, value in (("x_m", self.x_m), ("y_m", self.y_m),
                             ("heading_rad", self.heading_rad)):
            if not math.isfinite(value):
                raise ValueError(f"{what}: {label}={value!r} is not finite")
        _check_positive(what, length_m=self.length_m, width_m=self.width_m,
                        marker_side_m=self.marker_side_m)
        if self.marker_side_m >= min(self.length_m, self.width_m):
            raise ValueError(f"{what}: a {self.marker_side_m} m marker does not fit on a "
                             f"{self.length_m} m x {self.width_m} m roof")
        if self.marker_id < 0:
            raise ValueError(f"{what}: marker_id={self.marker_id} is negative")
        _check_bgr(what, self.color_bgr)

    def moved(self, x_m: float, y_m: float, heading_rad: float | None = None) -> VehicleLook:
        """The same vehicle at another place (and heading), for a moving target."""
        return dataclasses.replace(self, x_m=x_m, y_m=y_m, heading_rad=(
            self.heading_rad if heading_rad is None else heading_rad))


@dataclass(frozen=True)
class Clutter:
    """Something on the ground that is not a vehicle, drawn once into the ground texture.

    Attributes:
        x_m, y_m: Its centre, ENU.
        length_m, width_m: Its size along and across ``heading_rad`` (the axes of an ellipse).
        heading_rad: Direction of its length, from east, counter-clockwise.
        color_bgr: Its colour.
        shape: ``rectangle`` or ``ellipse``.
        softness_m: Width of a feathered edge (0 for a crisp one), as for shadows and grass.
        kind: A label for tests and reports: ``decoy``, ``shadow``, ``grass`` or free text.
    """

    x_m: float
    y_m: float
    length_m: float
    width_m: float
    heading_rad: float = 0.0
    color_bgr: BGR = (40, 40, 190)
    shape: Shape = "ellipse"
    softness_m: float = 0.0
    kind: str = ""

    def __post_init__(self) -> None:
        what = f"clutter at ({self.x_m}, {self.y_m})"
        _check_positive(what, length_m=self.length_m, width_m=self.width_m)
        if not (math.isfinite(self.softness_m) and self.softness_m >= 0):
            raise ValueError(f"{what}: softness_m={self.softness_m!r} must be >= 0")
        if self.shape not in ("rectangle", "ellipse"):
            raise ValueError(f"{what}: shape {self.shape!r} is not 'rectangle' or 'ellipse'")
        _check_bgr(what, self.color_bgr)


@dataclass(frozen=True)
class Scene:
    """A field with its ground texture, vehicles and clutter.

    The ground texture, the clutter and the raster they are drawn into depend only on
    ``size_m``, ``texture_seed``, ``clutter``, ``ground_res_m`` and ``margin_m``
    (:attr:`ground_key`); a renderer builds that raster once and reuses it for every frame
    and every vehicle position, so moving vehicles costs nothing but a new Scene.

    Attributes:
        size_m: The field's (east, north) size; the ground runs from (0, 0) to it.
        texture_seed: Seeds the grass and the paths.
        vehicles: The ground vehicles (lists are stored as tuples).
        clutter: Static clutter (lists are stored as tuples).
        ground_res_m: The ground raster's sample spacing.
        margin_m: Ground textured beyond the field on every side, so that a camera near the
            edge sees grass; further out the texture is mirrored.
    """

    size_m: tuple[float, float] = (FIELD_SIDE_M, FIELD_SIDE_M)
    texture_seed: int = 0
    vehicles: Sequence[VehicleLook] = ()
    clutter: Sequence[Clutter] = ()
    ground_res_m: float = 0.03
    margin_m: float = 25.0

    def __post_init__(self) -> None:
        # Stored as tuples so that a Scene is hashable and truly immutable.
        object.__setattr__(self, "vehicles", tuple(self.vehicles))
        object.__setattr__(self, "clutter", tuple(self.clutter))
        object.__setattr__(self, "size_m", (float(self.size_m[0]), float(self.size_m[1])))
        _check_positive("scene", width_m=self.size_m[0], length_m=self.size_m[1],
                        ground_res_m=self.ground_res_m)
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise ValueError(f"scene: margin_m={self.margin_m!r} must be >= 0")
        cells = ((self.size_m[0] + 2 * self.margin_m) * (self.size_m[1] + 2 * self.margin_m)
                 / self.ground_res_m**2)
        if cells > 64e6:
            raise ValueError(f"scene: a ground raster of {cells / 1e6:.0f} Mpx is too large; "
                             "raise ground_res_m or lower margin_m")

    @property
    def ground_key(self) -> tuple[object, ...]:
        """What the ground raster depends on: equal keys share one raster."""
        return (self.size_m, self.texture_seed, self.clutter, self.ground_res_m, self.margin_m)

    def with_vehicles(self, vehicles: Sequence[VehicleLook]) -> Scene:
        """The same ground with other vehicles (or the same ones moved)."""
        return Scene(self.size_m, self.texture_seed, vehicles, self.clutter,
                     self.ground_res_m, self.margin_m)


def scatter_clutter(rng: np.random.Generator, size_m: tuple[float, float],
                    vehicles: Sequence[VehicleLook], *, count: int = 24,
                    clear_m: float = 1.5) -> tuple[Clutter, ...]:
    """Clutter that fools a naive colour-blob detector, spread over the field.

    Half are decoys in a vehicle's body colour of the wrong size or shape (too small, too
    large, a long strip, a disc of about the right area); a quarter are dark shadows of about
    a vehicle's size (which fool a contrast detector); a quarter are grass patches of other
    greens and browns.

    Args:
        rng: The source of randomness (the same seed gives the same clutter).
        size_m: The field's (east, north) size; clutter is placed inside it.
        vehicles: The vehicles whose colours and size the decoys imitate; none is placed
            within ``clear_m`` of a vehicle's current position.
        count: How many items.
        clear_m: Least distance from a decoy's centre to a vehicle's centre.

    Raises:
        ValueError: No vehicles to imitate.
    """
    if not vehicles:
        raise ValueError("scatter_clutter: need at least one vehicle to imitate")
    items: list[Clutter] = []
    while len(items) < count:
        x = float(rng.uniform(1.0, size_m[0] - 1.0))
        y = float(rng.uniform(1.0, size_m[1] - 1.0))
        if any(math.hypot(x - v.x_m, y - v.y_m) < clear_m for v in vehicles):
            continue
        model = vehicles[int(rng.integers(len(vehicles)))]
        heading = float(rng.uniform(-math.pi, math.pi))
        length, width = model.length_m, model.width_m
        slot = len(items) % 4
        if slot in (0, 1):  # a decoy in the body colour, of the wrong size or shape
            b, g, r = (int(min(255, max(0, c + int(j))))
                       for c, j in zip(model.color_bgr, rng.integers(-8, 9, size=3), strict=True))
            color: BGR = (b, g, r)
            shape: Shape
            variant = (len(items) // 4 + slot) % 4
            if variant == 0:  # too small
                scale = float(rng.uniform(0.3, 0.5))
                dims, shape = (length * scale, width * scale), "rectangle"
            elif variant == 1:  # too large
                scale = float(rng.uniform(2.2, 3.5))
                dims, shape = (length * scale, width * scale), "rectangle"
            elif variant == 2:  # a long strip: a tarp, a painted line
                dims = (length * float(rng.uniform(3.0, 5.0)),
                        width * float(rng.uniform(0.2, 0.35)))
                shape = "rectangle"
            else:  # a disc of about a body's area: right size, wrong shape
                d = 2.0 * math.sqrt(length * width / math.pi) * float(rng.uniform(0.9, 1.1))
                dims, shape = (d, d), "ellipse"
            items.append(Clutter(x, y, dims[0], dims[1], heading, color, shape, 0.0, "decoy"))
        elif slot == 2:  # a dark shadow of about a vehicle's size
            dark = int(rng.integers(20, 45))
            scale = float(rng.uniform(0.8, 1.6))
            items.append(Clutter(x, y, length * scale, width * scale * float(rng.uniform(0.7, 1.3)),
                                 heading, (dark, dark + 8, dark + 4),
                                 "ellipse" if rng.random() < 0.5 else "rectangle",
                                 float(rng.uniform(0.03, 0.1)), "shadow"))
        else:  # a grass patch: lusher or drier than its surroundings
            green = ((30, 120, 60), (40, 140, 110), (50, 110, 120), (25, 90, 45))
            size = float(rng.uniform(1.0, 4.0))
            items.append(Clutter(x, y, size, size * float(rng.uniform(0.5, 1.0)), heading,
                                 green[int(rng.integers(len(green)))], "ellipse", size * 0.25,
                                 "grass"))
    return tuple(items)


def alligatr_scene(seed: int = 0, *, clutter_count: int = 24) -> Scene:
    """The reference mission's field with its two vehicles and clutter.

    150 ft square; RGV-A (marker 1, red) and RGV-B (marker 2, blue) at random places and
    headings; places, headings and clutter all from ``seed``.
    """
    import numpy as np

    rng = np.random.default_rng(seed)
    side = FIELD_SIDE_M
    vehicles = [
        VehicleLook(float(rng.uniform(5, side - 5)), float(rng.uniform(5, side - 5)),
                    float(rng.uniform(-math.pi, math.pi)), color_bgr=(40, 40, 190), marker_id=1,
                    name="rgv_a"),
        VehicleLook(float(rng.uniform(5, side - 5)), float(rng.uniform(5, side - 5)),
                    float(rng.uniform(-math.pi, math.pi)), color_bgr=(170, 90, 30), marker_id=2,
                    name="rgv_b"),
    ]
    clutter = scatter_clutter(rng, (side, side), vehicles, count=clutter_count)
    return Scene((side, side), seed, vehicles, clutter)
