"""The ground vehicles' world: where the targets drive while the drone looks for them.

The motion model is the seed's MATLAB simulation (section 3.3.1 of the fall report): point-mass
vehicles spawn uniformly in the field with a random heading and a speed uniform in
``[0, max_speed]``; a moving vehicle stops with probability ``stop_probability`` per second for
``stop_duration_s``, then drives off again with a new random heading and speed; at the field's
edge it turns back inside (its heading is mirrored), so that it never leaves the field.

The model runs in continuous time, so its statistics do not depend on the step: "stops with
probability ``p`` per second" is a Poisson process of rate ``-ln(1 - p)`` per second (the same
chance ``1 - (1 - p)^dt`` of stopping within any ``dt``), and each moving vehicle draws the
time of its next stop when it starts. A step advances every vehicle event by event (a stop, a
restart, straight lines reflected exactly at the edges), and each vehicle draws from a random
stream of its own, seeded from the world's generator at construction. A vehicle's path is
therefore the same (to rounding) whatever steps the world is advanced by, and a run is
reproducible bit for bit from the generator's seed.

Pure Python floats and :mod:`math`: a step costs about 0.3 us per moving vehicle.

Frames and units: the field frame, ENU metres (x east, y north, origin at the field's
south-west corner; the field is ``[0, width_m] x [0, length_m]``), seconds, radians; a heading
is measured from east, counter-clockwise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from random import Random

#: A scripted vehicle: its ``(x_m, y_m, heading_rad)`` at a time, seconds.
Script = Callable[[float], tuple[float, float, float]]



@dataclass
class GroundVehicle:
    """A ground vehicle (an RGV): where it is and how it moves, the truth the drone looks for.

    Mutable: a :class:`World` updates its vehicles in place at every step.

    Attributes:
        name: The target's name in the mission (``rgv_a``).
        marker_id: The ArUco id on its roof, or None for a vehicle without a marker (seen
            only as a blob).
        x_m, y_m: The centre of its body, field frame.
        heading_rad: Direction of its front, from east, counter-clockwise.
        speed_mps: Its speed along the heading (0 while stopped).
        stopped_until_s: While stopped, the time it drives off again; None while moving.
        length_m, width_m: The body's size along and across the heading.
        scripted_velocity_mps: For a scripted vehicle, its velocity over the world's last
            step (set by :class:`World`); None for a vehicle that drives by the random model.
    """

    name: str
    marker_id: int | None
    x_m: float
    y_m: float
    heading_rad: float = 0.0
    speed_mps: float = 0.0
    stopped_until_s: float | None = None
    length_m: float = 0.6
    width_m: float = 0.45
    scripted_velocity_mps: tuple[float, float] | None = None

    @property
    def moving(self) -> bool:
        """False while the vehicle is stopped."""
        return self.stopped_until_s is None

    @property
    def velocity_mps(self) -> tuple[float, float]:
        """``(vx, vy)`` in the field frame, m/s: zero while stopped.

        A scripted vehicle's is the finite difference of its positions over the last step.
        """
        if self.scripted_velocity_mps is not None:
            return self.scripted_velocity_mps
        if self.stopped_until_s is not None:
            return (0.0, 0.0)
        h = self.heading_rad
        return (self.speed_mps * math.cos(h), self.speed_mps * math.sin(h))


def _fold(s: float, span: float) -> tuple[float, bool]:
    """The unfolded coordinate ``s`` reflected into ``[0, span]``; True if it ends reversed."""
    m = s % (2.0 * span)
    if m <= span:
        return m, False
    return 2.0 * span - m, True


def _check(name: str, value: float, *, low: float = 0.0, positive: bool = False,
           high: float | None = None) -> float:
    value = float(value)
    if not math.isfinite(value) or value < low or (positive and value <= low) or (
            high is not None and value > high):
        band = (f"> {low}" if positive else f">= {low}") if high is None else (
            f"in [{low}, {high}]")
        raise ValueError(f"{name}={value!r} must be a finite number {band}")
    return value


class _Driver:
    """The random model's state for one vehicle: its own random stream and its next stop."""

    __slots__ = ("next_stop_s", "rng")

    def __init__(self, rng: Random) -> None:
        self.rng = rng
        self.next_stop_s = math.inf


class World:
    """The field and its ground vehicles, advanced in time by :meth:`step`.

    Args:
        width_m: The field's east-west size; the field is ``[0, width_m] x [0, length_m]``.
        length_m: Its north-south size.
        vehicles: The vehicles, at their initial state; the world updates them in place. A
            randomly driven vehicle must start inside the field with a speed of at most
            ``max_speed_mps``.
        rng: The only source of randomness; each vehicle's stream is seeded from it here.
        max_speed_mps: A restarting vehicle's speed is uniform in ``[0, max_speed_mps]``.
        stop_probability: The chance that a moving vehicle stops within one second.
        stop_duration_s: How long a stop lasts.
        scripted: Vehicles (by name) whose ``(x_m, y_m, heading_rad)`` at each time comes from
            a function instead of the random model, for scenario tests: a vehicle that drives
            and then stops, say. Their velocity is the finite difference over the last step.

    Attributes:
        width_m, length_m: The field's size.
        vehicles: The vehicles, in the order given.
        time_s: The world's time, seconds from 0 at construction.

    Raises:
        ValueError: A size that is not positive, a probability outside ``[0, 1]``, a negative
            speed or duration (or a certain stop of no duration, which would never end), two
            vehicles of one name, a script for no vehicle, or a randomly driven vehicle
            outside the field or faster than ``max_speed_mps``.
    """

    def __init__(self, width_m: float, length_m: float, vehicles: list[GroundVehicle],
                 rng: Random, *, max_speed_mps: float = 2.0,
                 stop_probability: float = 0.05, stop_duration_s: float = 60.0,
                 scripted: Mapping[str, Script] | None = None) -> None:
        self.width_m = _check("width_m", width_m, positive=True)
        self.length_m = _check("length_m", length_m, positive=True)
        self.max_speed_mps = _check("max_speed_mps", max_speed_mps)
        self.stop_probability = _check("stop_probability", stop_probability, high=1.0)
        self.stop_duration_s = _check("stop_duration_s", stop_duration_s)
        if self.stop_probability == 1.0 and self.stop_duration_s == 0.0:
            raise ValueError("stop_probability=1.0 with stop_duration_s=0.0 would stop a "
                             "vehicle forever at one instant; give the stops a duration")
        # Stops are a Poisson process: P(stop within dt) = 1 - (1 - p)^dt for any dt.
        self._stop_rate = -math.log1p(-self.stop_probability) if self.stop_probability < 1.0 \
            else math.inf
        self.vehicles = vehicles
        self.time_s = 0.0
        names = [v.name for v in vehicles]
        if len(set(names)) != len(names):
            raise ValueError(f"vehicles: names must be unique, not {names}")
        scripts = dict(scripted or {})
        unknown = sorted(set(scripts) - set(names))
        if unknown:
            raise ValueError(f"scripted: no vehicle named {', '.join(unknown)}; vehicles: "
                             f"{', '.join(names)}")
        self._scripted: list[tuple[GroundVehicle, Script]] = []
        self._driven: list[tuple[GroundVehicle, _Driver]] = []
        for vehicle in vehicles:
            # Every vehicle takes a stream, scripted or not, so that scripting one vehicle
            # leaves the others' paths as they were.
            stream = Random(rng.getrandbits(64))
            script = scripts.get(vehicle.name)
            if script is not None:
                self._scripted.append((vehicle, script))
                x, y, heading = script(0.0)
                vehicle.x_m, vehicle.y_m, vehicle.heading_rad = float(x), float(y), float(heading)
                vehicle.speed_mps, vehicle.stopped_until_s = 0.0, None
                vehicle.scripted_velocity_mps = (0.0, 0.0)
                continue
            self._check_vehicle(vehicle)
            driver = _Driver(stream)
            if vehicle.stopped_until_s is None:
                driver.next_stop_s = self._stop_delay(driver.rng)
            self._driven.append((vehicle, driver))
        self._by_name = {v.name: v for v in vehicles}

    def _check_vehicle(self, v: GroundVehicle) -> None:
        what = f"vehicle {v.name!r}"
        if not (0.0 <= v.x_m <= self.width_m and 0.0 <= v.y_m <= self.length_m):
            raise ValueError(f"{what}: ({v.x_m}, {v.y_m}) is outside the field "
                             f"[0, {self.width_m}] x [0, {self.length_m}]")
        if not math.isfinite(v.heading_rad):
            raise ValueError(f"{what}: heading_rad={v.heading_rad!r} is not finite")
        if not 0.0 <= v.speed_mps <= self.max_speed_mps:
            raise ValueError(f"{what}: speed_mps={v.speed_mps!r} must be in "
                             f"[0, max_speed_mps={self.max_speed_mps}]")
        if v.stopped_until_s is not None and not math.isfinite(v.stopped_until_s):
            raise ValueError(f"{what}: stopped_until_s={v.stopped_until_s!r} is not finite")
        v.scripted_velocity_mps = None

    @classmethod
    def random(cls, width_m: float, length_m: float,
               names_and_markers: Sequence[tuple[str, int | None]], rng: Random, *,
               margin_m: float = 2.0, max_speed_mps: float = 2.0,
               stop_probability: float = 0.05, stop_duration_s: float = 60.0,
               scripted: Mapping[str, Script] | None = None) -> World:
        """Vehicles spawned as the seed does: uniform in the field, moving, random headings.

        Each vehicle's position is uniform in the field less ``margin_m`` on every side, its
        heading uniform in ``[-pi, pi)`` and its speed uniform in ``[0, max_speed_mps]``; it
        starts moving. The draws come from ``rng`` in the order of ``names_and_markers``
        (x, y, heading, speed each), then the world seeds the vehicles' streams from it.

        Args:
            width_m: The field's east-west size.
            length_m: Its north-south size.
            names_and_markers: ``(name, marker_id)`` of each vehicle.
            rng: The only source of randomness.
            margin_m: No vehicle spawns closer than this to the field's edge.
            max_speed_mps: See :class:`World`.
            stop_probability: See :class:`World`.
            stop_duration_s: See :class:`World`.
            scripted: See :class:`World`; a scripted vehicle's spawn draws are made anyway
                (so that scripting one vehicle does not move the others) and then replaced.

        Raises:
            ValueError: A margin that leaves no room, or anything :class:`World` refuses.
        """
        margin = _check("margin_m", margin_m)
        width, length = (_check("width_m", width_m, positive=True),
                         _check("length_m", length_m, positive=True))
        if 2.0 * margin >= min(width, length):
            raise ValueError(f"margin_m={margin!r} leaves no room in a {width} m x {length} m "
                             "field")
        top = _check("max_speed_mps", max_speed_mps)
        vehicles = []
        for name, marker_id in names_and_markers:
            x = rng.uniform(margin, width - margin)
            y = rng.uniform(margin, length - margin)
            heading = rng.uniform(-math.pi, math.pi)
            speed = rng.uniform(0.0, top)
            vehicles.append(GroundVehicle(name, marker_id, x, y, heading, speed))
        return cls(width, length, vehicles, rng, max_speed_mps=top,
                   stop_probability=stop_probability, stop_duration_s=stop_duration_s,
                   scripted=scripted)

    def vehicle(self, name: str) -> GroundVehicle:
        """The vehicle called ``name``.

        Raises:
            KeyError: No such vehicle.
        """
        return self._by_name[name]

    def _stop_delay(self, rng: Random) -> float:
        """The time from now to a moving vehicle's next stop (exponential)."""
        rate = self._stop_rate
        if rate == 0.0:
            return math.inf
        if rate == math.inf:
            return 0.0
        return -math.log(1.0 - rng.random()) / rate

    def step(self, dt_s: float) -> None:
        """Advance the world by ``dt_s`` seconds.

        Raises:
            ValueError: ``dt_s`` negative or not finite.
        """
        if not (dt_s >= 0.0 and dt_s < math.inf):
            raise ValueError(f"dt_s={dt_s!r} must be a finite number >= 0")
        t0 = self.time_s
        t1 = t0 + dt_s
        width, length = self.width_m, self.length_m
        for v, driver in self._driven:
            t = t0
            while True:
                until = v.stopped_until_s
                if until is not None:
                    if until > t1:
                        break
                    # Drive off again, from the moment the stop ends.
                    t = until if until > t else t
                    rng = driver.rng
                    v.heading_rad = rng.uniform(-math.pi, math.pi)
                    v.speed_mps = rng.uniform(0.0, self.max_speed_mps)
                    v.stopped_until_s = None
                    driver.next_stop_s = t + self._stop_delay(rng)
                stop = driver.next_stop_s
                end = stop if stop < t1 else t1
                tau = end - t
                if tau > 0.0 and v.speed_mps > 0.0:
                    h = v.heading_rad
                    vx, vy = v.speed_mps * math.cos(h), v.speed_mps * math.sin(h)
                    x, y = v.x_m + vx * tau, v.y_m + vy * tau
                    if not (0.0 <= x <= width and 0.0 <= y <= length):
                        # Straight on through mirrored copies of the field: an exact bounce.
                        x, flip_x = _fold(x, width)
                        y, flip_y = _fold(y, length)
                        if flip_x or flip_y:
                            v.heading_rad = math.atan2(-vy if flip_y else vy,
                                                       -vx if flip_x else vx)
                    v.x_m, v.y_m = x, y
                t = end
                if stop > t1:
                    break
                v.stopped_until_s = stop + self.stop_duration_s
                v.speed_mps = 0.0
        for v, script in self._scripted:
            x, y, heading = script(t1)
            x, y = float(x), float(y)
            if dt_s > 0.0:
                vx, vy = (x - v.x_m) / dt_s, (y - v.y_m) / dt_s
                v.scripted_velocity_mps = (vx, vy)
                v.speed_mps = math.hypot(vx, vy)
            v.x_m, v.y_m, v.heading_rad = x, y, float(heading)
        self.time_s = t1


__all__ = ["GroundVehicle", "Script", "World"]
