"""The ``mock`` vehicle: a simulated quadcopter with an imperfect autopilot estimate.

It flies a :class:`~alligatr.sim.drone.SimDrone` and reports what an autopilot would: its
estimate, with an altimeter bias drawn once per run and fresh noise on the attitude at every
reading. The simulation-only methods (:meth:`MockVehicle.advance`, :meth:`MockVehicle.truth`,
:meth:`MockVehicle.set_mode`) let a simulated run drive the clock, render the cameras from the
true pose and play an operator's takeover. Randomness comes only from a
:class:`random.Random` seeded with the ``seed`` parameter, so a run is reproducible bit for
bit.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping
from typing import Any, ClassVar

from alligatr.api import Setpoint, VehicleState
from alligatr.geometry import wrap_angle
from alligatr.mission.model import Mission
from alligatr.mission.schema import quantity_property
from alligatr.sim.drone import GUIDED, DroneLimits, SimDrone
from alligatr.sim.errors import ERROR_MODELS, GaussMarkov, error_model

_FT = 0.3048
BATTERY_LIFE_S = 20.0 * 60.0
"""Flight time from a full battery to an empty one (a linear drain)."""

_DEFAULTS: dict[str, float] = {
    "max_speed": 5.0,
    "max_acceleration": 3.0,
    "max_climb_rate": 2.0,
    "max_descent_rate": 1.5,
    "max_yaw_rate": math.radians(90.0),
    "altitude_sigma": 8.2 * _FT,
    "attitude_sigma": math.radians(2.0),
    "rate": 50.0,
}
_STEP_SLACK_S = 1e-9  # a step due within this of the clock is taken (1/30 s sums round)


#: The error model's parameters a mission or the command line may set, with their kind.
_ERROR_PARAMS: dict[str, tuple[str, str]] = {
    "position_sigma": ("length", "The reported position's wandering error, one sigma per axis."),
    "position_time": ("time", "That error's correlation time."),
    "position_drift": ("number", "A GPS-denied frame's drift per metre flown (0.02: 2 %)."),
    "attitude_bias": ("angle", "The reported roll's and pitch's per-flight bias, one sigma."),
    "yaw_bias": ("angle", "The reported heading's per-flight bias, one sigma."),
    "mount_bias": ("angle", "Each camera's per-flight mounting error per axis, one sigma."),
    "frame_delay": ("time", "How much older a frame is than the telemetry paired with it."),
    "frame_jitter": ("time", "The delay's variation, one sigma."),
    "wind_speed": ("speed", "The mean wind, from a direction drawn per flight."),
    "wind_gust": ("speed", "The gusts around it, one sigma per axis."),
    "wind_time": ("time", "The gusts' correlation time."),
    "wind_tilt": ("angle", "The tilt a steady wind_speed wind needs (sets the drag)."),
}


def _positive(dimension: str, default: str, description: str) -> dict[str, Any]:
    return quantity_property(dimension, description, default=default, above=0.0)


class MockVehicle:
    """A simulated drone with an autopilot's estimate: altimeter bias and attitude noise.

    The drone flies on its estimate: setpoints are reached in the reported coordinates, and
    the true height is the reported height minus the altimeter bias (never below the ground).
    The bias is drawn once per run, at :meth:`start`, from a normal distribution with
    ``altitude_sigma``; the reported roll, pitch and yaw are the true ones plus fresh normal
    noise with ``attitude_sigma`` at every :meth:`state`. Position and velocity are reported
    as they are. The battery drains linearly over 20 minutes from :meth:`start`.

    The physics steps at ``rate`` on its own clock, whatever lengths :meth:`advance` is given:
    the trajectory depends on the total time advanced, never on how it was cut up.

    Args:
        params: ``seed``, ``max_speed``, ``max_acceleration``, ``max_climb_rate``,
            ``max_descent_rate``, ``max_yaw_rate``, ``altitude_sigma``, ``attitude_sigma``
            and ``rate``, in SI as the registry converts them; any left out take their
            defaults.
    """

    description: ClassVar[str] = (
        "A simulated quadcopter in guided mode, reporting its altitude with a per-run bias "
        "and its attitude with noise.")
    params_schema: ClassVar[Mapping[str, Any]] = {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "seed": {"type": "integer", "default": 0,
                     "description": "Seed of the run's random numbers (bias and noise)."},
            "max_speed": _positive("speed", "5 m/s", "Horizontal speed limit."),
            "max_acceleration": _positive("acceleration", "3 m/s^2",
                                          "Horizontal acceleration limit."),
            "max_climb_rate": _positive("speed", "2 m/s", "Vertical speed limit upwards."),
            "max_descent_rate": _positive("speed", "1.5 m/s",
                                          "Vertical speed limit downwards."),
            "max_yaw_rate": _positive("angular rate", "90 deg/s", "Turn rate limit."),
            "altitude_sigma": {"x-quantity": "length", "default": "8.2 ft", "x-min": 0.0,
                               "description": "One-sigma altimeter bias, drawn once per run."},
            "attitude_sigma": {"x-quantity": "angle", "default": "2 deg", "x-min": 0.0,
                               "description": "One-sigma noise on each reported attitude "
                                              "angle."},
            "rate": _positive("frequency", "50 Hz", "Rate of the physics step."),
            "errors": {"enum": list(ERROR_MODELS), "default": "seed",
                       "description": "The error model (alligatr.sim.errors): seed, the seed "
                                      "design's altimeter bias and attitude noise; field, with "
                                      "what a real flight adds. Its parameters below, each "
                                      "set on its own, override the model's."},
            **{name: quantity_property(dimension, description, minimum=0.0)
               for name, (dimension, description) in _ERROR_PARAMS.items()},
        },
    }
    name: ClassVar[str] = "mock"

    def __init__(self, params: Mapping[str, Any]) -> None:
        def number(key: str) -> float:
            value = params.get(key)
            return _DEFAULTS[key] if value is None else float(value)

        seed = params.get("seed")
        self.seed = 0 if seed is None else int(seed)
        self.limits = DroneLimits(
            max_speed_mps=number("max_speed"),
            max_acceleration_mps2=number("max_acceleration"),
            max_climb_rate_mps=number("max_climb_rate"),
            max_descent_rate_mps=number("max_descent_rate"),
            max_yaw_rate_radps=number("max_yaw_rate"))
        self.errors = error_model(str(params.get("errors") or "seed"), {
            "altitude_sigma": params.get("altitude_sigma"),
            "attitude_sigma": params.get("attitude_sigma"),
            **{k: params.get(k) for k in _ERROR_PARAMS}})
        self.altitude_sigma_m = self.errors.altitude_sigma
        self.attitude_sigma_rad = self.errors.attitude_sigma
        # What the vehicle says of its lasting attitude errors: the autopilot's bias with the
        # cameras' mounting error, which a real one learns from its calibration (docs/errors.md).
        self._tilt_bias = math.hypot(self.errors.attitude_bias, self.errors.mount_bias)
        self._heading_bias = math.hypot(self.errors.yaw_bias, self.errors.mount_bias)
        self.rate_hz = number("rate")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise ValueError(f"rate must be a positive number, not {self.rate_hz!r}")
        self._step_s = 1.0 / self.rate_hz
        self._rng = random.Random(self.seed)
        self._drone: SimDrone | None = None
        self._bias_m = 0.0
        self._flight_errors()
        self._clock_s = 0.0
        self._steps = 0
        self._events: list[str] = []
        self._refused = False
        self._closed = False
        self._auto = ""  # RTL or LAND while the simulated autopilot flies an abort
        self._home = (0.0, 0.0)
        self._abort_mode = "RTL"
        self._manual_mode = "LOITER"

    # -- the Vehicle protocol ---------------------------------------------------------------

    def start(self, mission: Mission) -> None:
        """Create the drone on the mission's pad, armed, in GUIDED; draw the altimeter bias.

        Each call starts a new run from the seed, so two runs with one seed are identical.
        """
        self._rng = random.Random(self.seed)
        self._bias_m = self._rng.gauss(0.0, self.altitude_sigma_m)
        self._flight_errors()
        self._drone = SimDrone(mission.field.home_m, limits=self.limits)
        self._drone.arm()
        self._last_xy = mission.field.home_m
        self._clock_s = 0.0
        self._steps = 0
        self._events = []
        self._refused = False
        self._closed = False
        self._auto = ""
        self._home = mission.field.home_m
        self._abort_mode = mission.operator.abort_mode
        self._manual_mode = mission.operator.manual_mode

    def rejoin(self, state: VehicleState) -> None:
        """Resume an interrupted flight: the drone as ``state`` (the last recorded) has it.

        After :meth:`start` (which draws the run's altimeter bias from the seed again): the
        drone is put at the recorded position, velocity and heading, armed, in GUIDED, and
        the clock at the recorded time, so the battery and the physics go on from there.
        """
        d = self._drone
        if d is None:
            raise RuntimeError("start() first")
        d.place((state.x_m, state.y_m, state.z_m), (state.vx_mps, state.vy_mps, state.vz_mps),
                state.yaw_rad, state.time_s)
        self._last_xy = (state.x_m, state.y_m)  # the drift counts distance flown from here
        if state.armed:
            d.arm()
        else:
            d.disarm()
        self._steps = max(0, round(state.time_s * self.rate_hz))
        self._clock_s = self._steps * self._step_s

    def state(self) -> VehicleState | None:
        """The autopilot's estimate at the latest physics step, or None before :meth:`start`.

        ``time_s`` is that step's time, at most one step (``1 / rate``) behind :attr:`time_s`.
        Each call draws fresh attitude noise.
        """
        d = self._drone
        if d is None:
            return None
        sigma = self.attitude_sigma_rad
        gauss = self._rng.gauss
        x, y, z = d.position
        vx, vy, vz = d.velocity
        t = self._steps * self._step_s
        br, bp, by = self._attitude_bias
        return VehicleState(
            time_s=t, x_m=x, y_m=y, z_m=z, vx_mps=vx, vy_mps=vy, vz_mps=vz,
            roll_rad=d.roll_rad + br + gauss(0.0, sigma),
            pitch_rad=d.pitch_rad + bp + gauss(0.0, sigma),
            yaw_rad=wrap_angle(d.yaw_rad + by + gauss(0.0, sigma)),
            armed=d.armed, mode=self._auto or d.mode, guided=not self._auto and d.mode == GUIDED,
            battery=max(0.0, 1.0 - t / BATTERY_LIFE_S),
            altitude_sigma_m=self.altitude_sigma_m, attitude_sigma_rad=sigma,
            position_sigma_m=self._position_sigma(), tilt_bias_sigma_rad=self._tilt_bias,
            heading_bias_sigma_rad=self._heading_bias)

    def command(self, setpoint: Setpoint) -> None:
        """Fly to ``setpoint``; outside GUIDED it is ignored, and the first refusal reported."""
        d = self._drone
        if d is None or self._closed:
            return
        if self._auto:
            if not self._refused:
                self._refused = True
                self._events.append(f"setpoint refused: in mode {self._auto}")
            return
        if d.command(setpoint):
            self._refused = False
        elif not self._refused:
            self._refused = True
            why = (f"in mode {d.mode}" if d.mode != GUIDED
                   else "a coordinate is not finite")
            self._events.append(f"setpoint refused: {why}")

    def hold(self) -> None:
        """Brake and hold where the drone comes to rest (see :meth:`SimDrone.hold`)."""
        if self._drone is not None and not self._closed:
            self._drone.hold()

    def abort(self) -> str:
        """The operator's abort: the mission's ``operator.abort`` mode, flown by the mock.

        RTL flies back over the pad at the altitude it had and lands there; LAND lands where
        it is; either disarms on the ground.

        Returns:
            "" (done), or why not.
        """
        d = self._drone
        if d is None or self._closed:
            return "the vehicle is not flying"
        if self._auto or d.mode != GUIDED:
            return f"the pilot has the copter ({self._auto or d.mode})"
        self._auto = self._abort_mode
        x, y, z = d.position
        target = (*self._home, z) if self._auto == "RTL" else (x, y, 0.0)
        d.command(Setpoint(*target))
        self._events.append(f"mode GUIDED -> {self._auto}")
        return ""

    def release(self) -> str:
        """The operator's manual: the mission's ``operator.manual`` mode (LOITER)."""
        d = self._drone
        if d is None or self._closed:
            return "the vehicle is not flying"
        if self._auto or d.mode != GUIDED:
            return f"the pilot has the copter ({self._auto or d.mode})"
        self.set_mode(self._manual_mode)
        return ""

    def resume(self) -> bool:
        """After ``manual`` or a takeover: the simulated pilot switches back to GUIDED."""
        d = self._drone
        if d is None or self._closed or self._auto:
            return False
        if d.mode != GUIDED:
            self.set_mode(GUIDED)
        return True

    def events(self) -> list[str]:
        """Mode changes and refusals since the last call, such as ``mode GUIDED -> LOITER``."""
        out, self._events = self._events, []
        return out

    def close(self) -> None:
        """End the run: later commands are ignored; the state stays readable."""
        self._closed = True

    # -- simulation only --------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """The simulated clock: the total time given to :meth:`advance` since :meth:`start`."""
        return self._clock_s

    @property
    def bias_m(self) -> float:
        """This run's altimeter bias: reported height minus true height, metres."""
        return self._bias_m

    @property
    def drone(self) -> SimDrone | None:
        """The simulated drone (its true state), or None before :meth:`start`."""
        return self._drone

    def advance(self, dt_s: float) -> None:
        """Move the clock on by ``dt_s`` and take every physics step now due, at ``rate``."""
        d = self._drone
        if d is None or not dt_s > 0.0 or not math.isfinite(dt_s):
            return
        self._clock_s += dt_s
        h = self._step_s
        due = math.floor((self._clock_s + _STEP_SLACK_S) * self.rate_hz)
        step = d.step
        if self._wind is not None:
            self._blow(d, dt_s)
        while self._steps < due:
            step(h)
            self._steps += 1
            if self._auto:
                self._fly_abort(d)
        if self._position is not None:
            self._wander(d, dt_s)

    # -- the field error model ----------------------------------------------------------------

    def _flight_errors(self) -> None:
        """Draw the flight's errors of the model.

        From generators of their own, so that the seed model's draws are the same whatever
        the model.
        """
        m = self.errors
        rng = random.Random(f"{self.seed}:flight errors")
        self._attitude_bias = (rng.gauss(0.0, m.attitude_bias), rng.gauss(0.0, m.attitude_bias),
                               rng.gauss(0.0, m.yaw_bias)) if (m.attitude_bias or m.yaw_bias) \
            else (0.0, 0.0, 0.0)
        self._position = (GaussMarkov(m.position_sigma, m.position_time,
                                      random.Random(f"{self.seed}:position"))
                          if m.position_sigma > 0.0 or m.position_drift > 0.0 else None)
        heading = rng.uniform(-math.pi, math.pi)
        self._drift_dir = (math.cos(heading), math.sin(heading))
        self._drift_m = 0.0  # the GPS-denied frame's drift so far, along _drift_dir
        self._offset = (self._position.x, self._position.y) if self._position else (0.0, 0.0)
        self._wind = None
        if m.wind_speed > 0.0 or m.wind_gust > 0.0:
            towards = rng.uniform(-math.pi, math.pi)
            self._wind = (m.wind_speed * math.cos(towards), m.wind_speed * math.sin(towards),
                          GaussMarkov(m.wind_gust, m.wind_time,
                                      random.Random(f"{self.seed}:gusts")))
        self._last_xy = (0.0, 0.0)

    def _wander(self, d: SimDrone, dt_s: float) -> None:
        """Move the reported position's error on: its wander, and the drift per metre flown."""
        wander = self._position
        assert wander is not None
        wander.step(dt_s)
        x, y, _ = d.position
        lx, ly = self._last_xy
        self._last_xy = (x, y)
        self._drift_m += self.errors.position_drift * math.hypot(x - lx, y - ly)
        ux, uy = self._drift_dir
        self._offset = (wander.x + self._drift_m * ux, wander.y + self._drift_m * uy)

    def _blow(self, d: SimDrone, dt_s: float) -> None:
        """The wind's drag on the drone: it tilts into it to hold its course."""
        assert self._wind is not None
        wx, wy, gusts = self._wind
        gusts.step(dt_s)
        ax, ay = wx + gusts.x, wy + gusts.y
        k = self.errors.drag_per_mps2 * math.hypot(ax, ay)
        d.wind_mps2 = (k * ax, k * ay)

    def _position_sigma(self) -> float:
        """The reported position's one-sigma error per axis, as the autopilot would say it.

        The wander's, and the drift's so far.
        """
        if self._position is None:
            return 0.0
        return math.hypot(self.errors.position_sigma, self._drift_m)

    @property
    def position_error_m(self) -> tuple[float, float]:
        """The reported horizontal position minus the true one, now (the field model's)."""
        return self._offset

    def _fly_abort(self, d: SimDrone) -> None:
        """RTL: over the pad at the altitude it had, then down; LAND: down; disarm on the ground."""
        x, y, z = d.position
        sp = d.setpoint
        if sp.z_m > 0.0 and math.hypot(sp.x_m - x, sp.y_m - y) < 0.3 and abs(sp.z_m - z) < 0.3:
            d.command(Setpoint(sp.x_m, sp.y_m, 0.0, speed_mps=1.0))
        elif sp.z_m == 0.0 and z <= 0.0 and d.armed:
            d.disarm()
            self._events.append("landed and disarmed")

    def truth(self) -> tuple[float, float, float, float, float, float]:
        """The true pose ``(x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad)``, for the cameras.

        The true height is the reported one minus the altimeter bias, never below 0. Before
        :meth:`start`, all zeros.
        """
        d = self._drone
        if d is None:
            return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        x, y, z = d.position
        ox, oy = self._offset
        return (x - ox, y - oy, max(0.0, z - self._bias_m), d.roll_rad, d.pitch_rad, d.yaw_rad)

    def set_mode(self, name: str) -> None:
        """Switch the autopilot's mode, as an operator's transmitter would; logged as an event.

        Leaving GUIDED makes the drone brake and hold; it ignores setpoints until GUIDED
        returns.
        """
        d = self._drone
        if d is None:
            return
        before = d.mode
        d.set_mode(name)
        if d.mode != before:
            self._events.append(f"mode {before} -> {d.mode}")
            self._refused = False
