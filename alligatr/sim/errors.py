"""Error models of the simulated vehicle and cameras: what makes a simulated estimate miss.

A simulated run is only as honest as its errors. Two models are named:

- ``seed``: the seed design's Monte Carlo (its equations 16 and 17): the altitude the
  autopilot flies by is off by a bias drawn once per flight (8.2 ft, one sigma), and each
  reported attitude angle by fresh noise (2 deg, one sigma). The horizontal position is
  reported exactly, the cameras are mounted exactly as declared, and a frame and the
  telemetry it is paired with share one instant. The default.
- ``field``: the seed's errors, and what a real flight adds (each figure below, with where it
  comes from; each can be set on its own as a mock vehicle parameter):

  ============================  =========  ================================================
  parameter                     ``field``  where the figure comes from
  ============================  =========  ================================================
  ``position_sigma``            1 m        a GNSS receiver's horizontal error wanders by
                                           about a metre (the Here2's datasheet: 2.5 m CEP
                                           standalone, better with SBAS), one sigma per axis
  ``position_time``             60 s       that error changes over a minute or so (the
                                           satellites' geometry and the ionosphere), a
                                           first-order Gauss-Markov process
  ``position_drift``            0          the drift per metre flown of a GPS-denied local
                                           frame (optical flow drifts 1 % to 3 % of the
                                           distance): 0 with a GPS
  ``attitude_bias``             0.5 deg    the EKF's roll and pitch are off by a fraction
                                           of a degree for a flight (accelerometer
                                           calibration, vibration), one sigma
  ``yaw_bias``                  2 deg      the compass heading is off by a few degrees
                                           after a calibration on the field, one sigma
  ``mount_bias``                1 deg      a camera is mounted within a degree or so of
                                           its declared orientation, per axis, per camera
  ``frame_delay``               30 ms      a frame's exposure is older than the telemetry
                                           it is paired with (the camera pipeline's
                                           latency)
  ``frame_jitter``              10 ms      ... by a varying amount, one sigma
  ``wind_speed``                4.5 m/s    the seed's UAS 9.5: flight in a 10 mph wind,
                                           from a direction drawn per flight
  ``wind_gust``                 1.5 m/s    gusts around it, one sigma per axis, changing
                                           over ``wind_time`` (2 s)
  ``wind_tilt``                 3 deg      the tilt into a steady ``wind_speed`` a copter
                                           needs to hold its place: drag 0.5 rho CdA v^2
                                           with CdA 0.1 m^2 at 4.5 m/s is 1.2 N, against
                                           2.5 kg of weight, atan(1.2 / 24.5) = 2.9 deg
  ============================  =========  ================================================

The vehicle flies on its estimate: the position and altitude errors move the true drone
away from where the autopilot believes it is, the cameras see from the true pose (tilted by
the wind, turned by their mount's error, a frame's delay earlier), and the localizers place
what they see with the reported pose, as on a real flight.

Randomness of the ``field`` model's errors comes from random generators of their own
(seeded from the run's seed), so that the ``seed`` model's runs are the same bit for bit
whatever the new parameters.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

__all__ = ["ERROR_MODELS", "CameraErrors", "ErrorModel", "GaussMarkov", "error_model"]

_FT = 0.3048


@dataclass(frozen=True)
class ErrorModel:
    """The errors of a simulated flight, in SI (see the module for each figure's source).

    Attributes:
        name: ``seed`` or ``field`` (with parameters set on their own: the model's name).
        altitude_sigma: The altimeter's per-flight bias, one sigma, metres.
        attitude_sigma: Fresh noise on each reported attitude angle, one sigma, radians.
        position_sigma: The reported horizontal position's wandering error, per axis, m.
        position_time: Its correlation time, seconds.
        position_drift: A GPS-denied frame's drift per metre flown (a fraction).
        attitude_bias: The reported roll's and pitch's per-flight bias, one sigma, radians.
        yaw_bias: The reported heading's per-flight bias, one sigma, radians.
        mount_bias: Each camera's per-flight mounting error, per axis, one sigma, radians.
        frame_delay: How much older a frame is than the telemetry it is paired with, s.
        frame_jitter: The delay's variation, one sigma, seconds.
        wind_speed: The mean wind, m/s, from a direction drawn per flight.
        wind_gust: The gusts around it, per axis, one sigma, m/s.
        wind_time: The gusts' correlation time, seconds.
        wind_tilt: The tilt a steady ``wind_speed`` wind needs, radians (sets the drag).
    """

    name: str = "seed"
    altitude_sigma: float = 8.2 * _FT
    attitude_sigma: float = math.radians(2.0)
    position_sigma: float = 0.0
    position_time: float = 60.0
    position_drift: float = 0.0
    attitude_bias: float = 0.0
    yaw_bias: float = 0.0
    mount_bias: float = 0.0
    frame_delay: float = 0.0
    frame_jitter: float = 0.0
    wind_speed: float = 0.0
    wind_gust: float = 0.0
    wind_time: float = 2.0
    wind_tilt: float = math.radians(3.0)

    @property
    def drag_per_mps2(self) -> float:
        """The drag acceleration per squared air speed, 1/m (from ``wind_tilt``)."""
        ref = self.wind_speed if self.wind_speed > 0.0 else 4.5
        return 9.80665 * math.tan(self.wind_tilt) / (ref * ref)

    @property
    def cameras_exact(self) -> bool:
        """No mounting error and no delay: the cameras see from the vehicle's true pose."""
        return self.mount_bias == 0.0 and self.frame_delay == 0.0 and self.frame_jitter == 0.0


#: The named models.
ERROR_MODELS: Mapping[str, ErrorModel] = {
    "seed": ErrorModel(),
    "field": ErrorModel(
        name="field", position_sigma=1.0, position_time=60.0, attitude_bias=math.radians(0.5),
        yaw_bias=math.radians(2.0), mount_bias=math.radians(1.0), frame_delay=0.030,
        frame_jitter=0.010, wind_speed=4.5, wind_gust=1.5, wind_time=2.0,
        wind_tilt=math.radians(3.0)),
}

#: The parameters of a model, each settable on its own.
PARAMETERS = tuple(f.name for f in fields(ErrorModel) if f.name != "name")


def error_model(name: str = "seed", overrides: Mapping[str, Any] | None = None) -> ErrorModel:
    """The model ``name`` with the parameters in ``overrides`` (SI; None ones ignored).

    Raises:
        ValueError: An unknown model, or a parameter that is negative or not finite (or a
            time that is not positive).
    """
    if name not in ERROR_MODELS:
        raise ValueError(f"errors={name!r}: the error models are {', '.join(ERROR_MODELS)}")
    values = {k: float(v) for k, v in (overrides or {}).items() if v is not None}
    for key, value in values.items():
        if key not in PARAMETERS:
            raise ValueError(f"{key}: not an error model's parameter ({', '.join(PARAMETERS)})")
        positive = key in ("position_time", "wind_time")
        if not (math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)):
            raise ValueError(f"{key}={value!r} must be a finite number "
                             f"{'> 0' if positive else '>= 0'}")
    if not values.get("wind_tilt", 0.0) < math.pi / 2:
        raise ValueError(f"wind_tilt={values['wind_tilt']!r} must be less than a right angle")
    return replace(ERROR_MODELS[name], **values)  # type: ignore[arg-type]


class GaussMarkov:
    """A first-order Gauss-Markov process in two axes: an error that wanders around 0.

    Stepped exactly over any interval (``x <- a x + sigma sqrt(1 - a^2) n``, ``a = exp(-dt /
    tau)``), so its statistics do not depend on how the time is cut up.

    Args:
        sigma: Its standard deviation per axis (its steady state's).
        tau: Its correlation time, seconds.
        rng: Its only source of randomness; the start is drawn from the steady state.
    """

    def __init__(self, sigma: float, tau: float, rng: random.Random) -> None:
        self._sigma, self._tau, self._rng = sigma, tau, rng
        self.x = rng.gauss(0.0, sigma) if sigma > 0.0 else 0.0
        self.y = rng.gauss(0.0, sigma) if sigma > 0.0 else 0.0

    def step(self, dt_s: float) -> None:
        """Move it on by ``dt_s`` seconds."""
        if not self._sigma > 0.0 or not dt_s > 0.0:
            return
        a = math.exp(-dt_s / self._tau)
        k = self._sigma * math.sqrt(1.0 - a * a)
        gauss = self._rng.gauss
        self.x = a * self.x + k * gauss(0.0, 1.0)
        self.y = a * self.y + k * gauss(0.0, 1.0)


Pose = Sequence[float]


class CameraErrors:
    """The cameras' errors of the ``field`` model: each one's mount, and a frame's delay.

    :meth:`pose` turns the vehicle's true pose at a frame's time into the pose its image was
    taken from: the true pose ``frame_delay`` (plus jitter) earlier, interpolated between
    the poses of earlier frames, turned by the camera's own mounting error (drawn per flight
    and per camera, added to its roll, pitch and yaw: a small rotation of a downward camera).

    Args:
        model: The error model.
        seed: The run's seed; the mounts and the delays draw from generators of their own.
    """

    HISTORY = 8  # frames kept to interpolate a delayed pose from (8 at 30 Hz: 0.27 s)

    def __init__(self, model: ErrorModel, seed: int) -> None:
        self.model = model
        self._seed = seed
        self._rng = random.Random(f"{seed}:frame delay")
        self._mounts: dict[str, tuple[float, float, float]] = {}
        self._history: list[tuple[float, tuple[float, ...]]] = []
        self._delay_at: tuple[float, float] | None = None

    def mount(self, sensor: str) -> tuple[float, float, float]:
        """The camera's mounting error (roll, pitch, yaw), radians, drawn once per flight."""
        found = self._mounts.get(sensor)
        if found is None:
            rng = random.Random(f"{self._seed}:mount:{sensor}")
            s = self.model.mount_bias
            found = (rng.gauss(0.0, s), rng.gauss(0.0, s), rng.gauss(0.0, s))
            self._mounts[sensor] = found
        return found

    def delayed(self, time_s: float, truth: Pose) -> tuple[float, ...]:
        """The true pose the frames of ``time_s`` were exposed at (one delay for all cameras)."""
        history = self._history
        history.append((time_s, tuple(truth)))
        if len(history) > self.HISTORY:
            del history[0]
        m = self.model
        if m.frame_delay == 0.0 and m.frame_jitter == 0.0:
            return tuple(truth)
        delay = m.frame_delay + (self._rng.gauss(0.0, m.frame_jitter) if m.frame_jitter else 0.0)
        at = time_s - max(0.0, delay)
        for (t0, p0), (t1, p1) in zip(reversed(history[:-1]), reversed(history[1:]),
                                      strict=True):
            if t0 <= at <= t1:
                f = (at - t0) / (t1 - t0) if t1 > t0 else 1.0
                return _between(p0, p1, f)
        return history[0][1]  # older than what is kept (or the first frames): the oldest

    def poses(self, time_s: float, truth: Pose, sensors: Sequence[str]
              ) -> list[tuple[float, ...]]:
        """The pose each of ``sensors`` took its frame of ``time_s`` from (one trigger)."""
        exposed = self.delayed(time_s, truth)
        return [self.pose(sensor, exposed) for sensor in sensors]

    def pose(self, sensor: str, exposed: Pose) -> tuple[float, ...]:
        """The pose ``sensor``'s image was taken from, given the vehicle's at its exposure."""
        dr, dp, dy = self.mount(sensor)
        x, y, z, roll, pitch, yaw = exposed
        return (x, y, z, roll + dr, pitch + dp, _wrap(yaw + dy))


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _between(p0: Pose, p1: Pose, f: float) -> tuple[float, ...]:
    """The pose a fraction ``f`` of the way from ``p0`` to ``p1`` (the yaw the short way)."""
    out = [a + (b - a) * f for a, b in zip(p0[:5], p1[:5], strict=True)]
    dyaw = _wrap(p1[5] - p0[5])
    out.append(_wrap(p0[5] + dyaw * f))
    return tuple(out)
