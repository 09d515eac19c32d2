"""A simulated quadcopter: point-mass kinematics flown in guided mode.

:class:`SimDrone` flies to the latest position setpoint as ArduCopter's GUIDED mode does, within
its speed, acceleration, climb and yaw-rate limits, and tilts as a multirotor must to produce
its acceleration. It is pure Python floats and :mod:`math` (no numpy): one physics step costs
about a microsecond, so a whole simulated mission takes a fraction of a second.

Frames are those of :mod:`alligatr.api`: the field's ENU frame in metres (x east, y north, z up
from the pad's ground), yaw from east, counter-clockwise; roll and pitch are aerospace (body x
forward, y right, z down; positive roll puts the right wing down, positive pitch the nose up).

The controller, per axis group (the horizontal vector, the vertical axis), is modelled on
ArduPilot's. A position loop commands a velocity towards the setpoint by the square-root law:
``k * d`` within ``b / k**2`` of it and ``sqrt(2 b (d - b / (2 k**2)))`` beyond, the speed from
which the drone can stop in ``d`` braking at ``b``, a little below the acceleration limit;
capped by the speed limit. A velocity loop (gain ``4 k``: critically damped near the setpoint)
turns the velocity error into an acceleration, limited to the acceleration limit. So the drone
brakes into the setpoint without overshoot and converges to it exactly: within 1 mm and slower
than 1 mm/s it snaps onto it, so a guard such as ``altitude >= 30 ft`` becomes true when the
setpoint is 30 ft. The velocity loop's finite gain also keeps the acceleration (and so the
attitude) smooth when setpoints arrive at a lower rate than the physics steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from alligatr.api import Setpoint
from alligatr.geometry import wrap_angle

GRAVITY_MPS2 = 9.80665
"""Standard gravity, m/s^2."""

MAX_STEP_S = 0.05
"""The longest single integration step; :meth:`SimDrone.step` sub-steps longer ones."""

GUIDED = "GUIDED"
"""The mode that takes setpoints; in any other the drone holds its position."""

_SNAP_M = 1e-3
_SNAP_MPS = 1e-3
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class DroneLimits:
    """The drone's performance limits and its controller's tuning, SI units.

    Attributes:
        max_speed_mps: Horizontal speed.
        max_acceleration_mps2: Horizontal acceleration.
        max_climb_rate_mps: Vertical speed upwards.
        max_descent_rate_mps: Vertical speed downwards (positive).
        max_vertical_acceleration_mps2: Vertical acceleration (ArduCopter's 250 cm/s^2).
        max_yaw_rate_radps: Turn rate.
        horizontal_gain: The position loop's proportional gain near the setpoint, 1/s.
        vertical_gain: The same for the height, 1/s.
        velocity_gain: The velocity loop's gain, 1/s; four times the position gains makes the
            approach critically damped. At ``1 / dt`` or more the loop is deadbeat.
        braking_fraction: The share of the acceleration limit the square-root law brakes
            with; the rest lets the velocity loop keep up, so the drone does not overshoot.
    """

    max_speed_mps: float = 5.0
    max_acceleration_mps2: float = 3.0
    max_climb_rate_mps: float = 2.0
    max_descent_rate_mps: float = 1.5
    max_vertical_acceleration_mps2: float = 2.5
    max_yaw_rate_radps: float = math.radians(90.0)
    horizontal_gain: float = 3.0
    vertical_gain: float = 3.0
    velocity_gain: float = 12.0
    braking_fraction: float = 0.9

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive number, not {value!r}")
        if self.braking_fraction > 1.0:
            raise ValueError(f"braking_fraction must be at most 1, not {self.braking_fraction}")


class SimDrone:
    """A point-mass quadcopter that flies to position setpoints (guided-mode semantics).

    It starts on the ground at the pad, disarmed, in GUIDED mode. Once armed, a setpoint above
    the ground makes it take off; it never goes below ``z = 0``. It moves horizontally only
    while airborne, and turns (at the yaw rate, the shortest way) only while airborne. In any
    mode other than GUIDED it ignores setpoints and holds its position, as ArduCopter's LOITER
    would.

    Attitude follows the acceleration: the thrust vector is ``a - g``, so the drone pitches
    nose down to accelerate forward and rolls right wing down to accelerate right, with
    ``pitch = atan2(-a_forward, g + a_up)`` and
    ``roll = atan2(a_right, hypot(a_forward, g + a_up))`` in the body axes at the current yaw
    (exact for the yaw-pitch-roll sequence; ``-atan(a_forward / g)`` and ``atan(a_right / g)``
    when only one component is present). An orbit's centripetal acceleration therefore gives
    the bank a camera sees.

    Args:
        home_m: The pad's (x, y) in the field frame (:attr:`alligatr.mission.model.Field.home_m`).
        yaw_rad: The heading on the pad.
        limits: Performance limits; the defaults are a small quadcopter's.
    """

    def __init__(self, home_m: tuple[float, float], yaw_rad: float = 0.0,
                 limits: DroneLimits | None = None) -> None:
        self.limits = limits if limits is not None else DroneLimits()
        lim = self.limits
        self._a_h = lim.max_acceleration_mps2
        self._p_h = lim.braking_fraction * self._a_h
        self._k_h = lim.horizontal_gain
        self._lin_h = self._p_h / (self._k_h * self._k_h)
        self._a_v = lim.max_vertical_acceleration_mps2
        self._p_v = lim.braking_fraction * self._a_v
        self._k_v = lim.vertical_gain
        self._lin_v = self._p_v / (self._k_v * self._k_v)
        self._yaw_rate = lim.max_yaw_rate_radps
        self._kvel = lim.velocity_gain
        self._vmax = lim.max_speed_mps
        self._up = lim.max_climb_rate_mps
        self._down = lim.max_descent_rate_mps
        self._time_s = 0.0
        self._x, self._y, self._z = float(home_m[0]), float(home_m[1]), 0.0
        self._vx = self._vy = self._vz = 0.0
        self._ax = self._ay = self._az = 0.0
        self._roll = self._pitch = 0.0
        # The wind's drag, m/s^2, in the field frame: the thrust tilts against it (the
        # autopilot holds its course), set by whoever simulates the wind.
        self.wind_mps2 = (0.0, 0.0)
        self._yaw = wrap_angle(float(yaw_rad))
        self._armed = False
        self._mode = GUIDED
        # The setpoint being flown to; the speed limit is infinite when the setpoint sets none.
        self._sx, self._sy, self._sz, self._syaw = self._x, self._y, 0.0, self._yaw
        self._sspeed = math.inf
        # At the setpoint, at rest and at its yaw: a step has nothing to integrate.
        self._settled = True

    # -- state ------------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Simulated time since the drone was created, seconds."""
        return self._time_s

    @property
    def position(self) -> tuple[float, float, float]:
        """(x, y, z) in the field frame, metres."""
        return (self._x, self._y, self._z)

    @property
    def velocity(self) -> tuple[float, float, float]:
        """(vx, vy, vz) in the field frame, m/s."""
        return (self._vx, self._vy, self._vz)

    @property
    def acceleration(self) -> tuple[float, float, float]:
        """(ax, ay, az) over the last step, in the field frame, m/s^2."""
        return (self._ax, self._ay, self._az)

    @property
    def roll_rad(self) -> float:
        """True roll (aerospace: positive right wing down)."""
        return self._roll

    @property
    def pitch_rad(self) -> float:
        """True pitch (aerospace: positive nose up)."""
        return self._pitch

    @property
    def yaw_rad(self) -> float:
        """True heading, from east, counter-clockwise, in [-pi, pi)."""
        return self._yaw

    @property
    def armed(self) -> bool:
        """The motors are armed."""
        return self._armed

    @property
    def airborne(self) -> bool:
        """Above the ground."""
        return self._z > 0.0

    @property
    def mode(self) -> str:
        """The flight mode's name: ``GUIDED`` unless :meth:`set_mode` changed it."""
        return self._mode

    @property
    def setpoint(self) -> Setpoint:
        """What the drone is flying to (yaw always set; speed None when unlimited)."""
        speed = None if math.isinf(self._sspeed) else self._sspeed
        return Setpoint(self._sx, self._sy, self._sz, self._syaw, speed)

    # -- commands ---------------------------------------------------------------------------

    def place(self, position: tuple[float, float, float],
              velocity: tuple[float, float, float], yaw_rad: float, time_s: float) -> None:
        """Put the drone where a recorded flight left it, holding there (a resumed flight).

        Its attitude is level; the setpoint is where it is, so it brakes and holds until the
        next command.
        """
        self._x, self._y, self._z = (float(v) for v in position)
        self._vx, self._vy, self._vz = (float(v) for v in velocity)
        self._ax = self._ay = self._az = 0.0
        self._roll = self._pitch = 0.0
        self._yaw = wrap_angle(float(yaw_rad))
        self._time_s = float(time_s)
        self._sx, self._sy, self._sz, self._syaw = self._x, self._y, self._z, self._yaw
        self._sspeed = math.inf
        self._settled = False

    def arm(self) -> bool:
        """Arm the motors; True once armed."""
        self._armed = True
        return True

    def disarm(self) -> bool:
        """Disarm the motors; refused (False) while airborne, as an autopilot refuses."""
        if self._z > 0.0:
            return False
        self._armed = False
        self._vx = self._vy = self._vz = 0.0
        self._ax = self._ay = self._az = 0.0
        self._roll = self._pitch = 0.0
        self.hold()
        return True

    def set_mode(self, name: str) -> None:
        """Switch the flight mode; leaving GUIDED holds the position (see :meth:`hold`)."""
        name = name.strip().upper()
        if name != GUIDED and self._mode == GUIDED:
            self.hold()
        self._mode = name

    def command(self, setpoint: Setpoint) -> bool:
        """Fly to ``setpoint``; False if it is ignored.

        It is ignored outside GUIDED mode, and when a coordinate is not finite. A setpoint
        below the ground is flown to at ground level. A yaw of None keeps the heading the
        drone has now; a speed limit caps the horizontal speed and the climb and descent
        rates (above the drone's own limits it has no effect).
        """
        if self._mode != GUIDED:
            return False
        x, y, z = setpoint.x_m, setpoint.y_m, setpoint.z_m
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return False
        yaw = setpoint.yaw_rad
        speed = setpoint.speed_mps
        self._sx, self._sy, self._sz = float(x), float(y), max(float(z), 0.0)
        self._syaw = self._yaw if yaw is None or not math.isfinite(yaw) else wrap_angle(float(yaw))
        self._sspeed = (float(speed) if speed is not None and math.isfinite(speed)
                        and speed > 0.0 else math.inf)
        self._settled = False
        return True

    def hold(self) -> None:
        """Stop and hold: the setpoint becomes where the drone can stop, at its heading.

        At rest that is the current position. When moving it is the point on the drone's
        path where the controller's deceleration brings it to rest, so it brakes smoothly
        instead of overshooting the point it was at and coming back. Any speed limit is
        dropped.
        """
        vh = math.hypot(self._vx, self._vy)
        dh = _stopping_distance(vh, self._p_h, self._k_h, self._lin_h)
        sx, sy = self._x, self._y
        if vh > 0.0:
            sx += self._vx / vh * dh
            sy += self._vy / vh * dh
        dz = _stopping_distance(abs(self._vz), self._p_v, self._k_v, self._lin_v)
        sz = max(self._z + math.copysign(dz, self._vz), 0.0)
        self._sx, self._sy, self._sz, self._syaw = sx, sy, sz, self._yaw
        self._sspeed = math.inf
        self._settled = False

    # -- physics ----------------------------------------------------------------------------

    def _tilt(self, ax: float, ay: float, az: float, yaw: float) -> None:
        """Roll and pitch for the acceleration ``(ax, ay, az)``, against the wind's drag."""
        wx, wy = self.wind_mps2
        ax, ay = ax - wx, ay - wy
        if ax != 0.0 or ay != 0.0 or az != 0.0:
            self._roll, self._pitch = _tilted(ax, ay, az, yaw)
        else:
            self._roll = self._pitch = 0.0

    def step(self, dt_s: float) -> None:
        """Advance the simulation by ``dt_s`` seconds.

        Steps longer than :data:`MAX_STEP_S` are split into equal sub-steps, so the result
        is stable for any ``dt_s``. A non-positive or non-finite ``dt_s`` does nothing.
        """
        if not dt_s > 0.0 or not math.isfinite(dt_s):
            return
        if dt_s <= MAX_STEP_S:
            self._integrate(dt_s)
            return
        n = math.ceil(dt_s / MAX_STEP_S)
        h = dt_s / n
        for _ in range(n):
            self._integrate(h)

    def _integrate(self, h: float) -> None:
        self._time_s += h
        if self._settled or not self._armed:
            if self._settled and self._armed and self.wind_mps2 != (0.0, 0.0) and self._z > 0.0:
                self._tilt(0.0, 0.0, 0.0, self._yaw)  # holding still in the wind
            return
        x, y, z = self._x, self._y, self._z
        vx, vy, vz = self._vx, self._vy, self._vz
        sx, sy, sz = self._sx, self._sy, self._sz
        gain = self._kvel * h
        if gain > 1.0:
            gain = 1.0
        at_h = at_v = False

        # Vertical first: whether the drone is airborne decides whether it moves sideways.
        ez = sz - z
        if -_SNAP_M < ez < _SNAP_M and -_SNAP_MPS < vz < _SNAP_MPS:
            z, vz, az = sz, 0.0, 0.0
            at_v = True
        else:
            a = self._p_v
            dist = ez if ez >= 0.0 else -ez
            lin = self._lin_v
            speed = (math.sqrt(2.0 * a * (dist - 0.5 * lin)) if dist > lin
                     else self._k_v * dist)
            cap = self._up if ez >= 0.0 else self._down
            if self._sspeed < cap:
                cap = self._sspeed
            if speed > cap:
                speed = cap
            if ez < 0.0:
                speed = -speed
            dv = (speed - vz) * gain
            step = self._a_v * h
            if dv > step:
                dv = step
            elif dv < -step:
                dv = -step
            az = dv / h
            vz += dv
            z += vz * h
            if z <= 0.0:  # on the ground: it stops
                z = 0.0
                if vz < 0.0:
                    vz = az = 0.0
                    at_v = sz <= 0.0

        if z > 0.0:
            ex, ey = sx - x, sy - y
            dist = math.sqrt(ex * ex + ey * ey)
            if dist < _SNAP_M and vx * vx + vy * vy < _SNAP_MPS * _SNAP_MPS:
                x, y, vx, vy, ax, ay = sx, sy, 0.0, 0.0, 0.0, 0.0
                at_h = True
            else:
                a = self._p_h
                lin = self._lin_h
                speed = (math.sqrt(2.0 * a * (dist - 0.5 * lin)) if dist > lin
                         else self._k_h * dist)
                cap = self._vmax
                if self._sspeed < cap:
                    cap = self._sspeed
                if speed > cap:
                    speed = cap
                if dist > 0.0:
                    dvx = ex / dist * speed - vx
                    dvy = ey / dist * speed - vy
                else:
                    dvx, dvy = -vx, -vy
                dvx *= gain
                dvy *= gain
                dv2 = dvx * dvx + dvy * dvy
                step = self._a_h * h
                if dv2 > step * step:
                    f = step / math.sqrt(dv2)
                    dvx *= f
                    dvy *= f
                ax, ay = dvx / h, dvy / h
                vx += dvx
                vy += dvy
                x += vx * h
                y += vy * h
        else:  # landed: no sideways motion, no turning
            vx = vy = ax = ay = 0.0
            at_h = True

        yaw = self._yaw
        syaw = self._syaw
        if z > 0.0 and yaw != syaw:
            err = syaw - yaw
            if err >= math.pi:
                err -= _TWO_PI
            elif err < -math.pi:
                err += _TWO_PI
            turn = self._yaw_rate * h
            if -turn <= err <= turn:
                yaw = syaw
            else:
                yaw += turn if err > 0.0 else -turn
                if yaw >= math.pi:
                    yaw -= _TWO_PI
                elif yaw < -math.pi:
                    yaw += _TWO_PI
            self._yaw = yaw

        self._tilt(ax, ay, az, yaw)

        self._x, self._y, self._z = x, y, z
        self._vx, self._vy, self._vz = vx, vy, vz
        self._ax, self._ay, self._az = ax, ay, az
        if at_h and at_v and yaw == syaw:
            self._settled = True


def _tilted(ax: float, ay: float, az: float, yaw: float) -> tuple[float, float]:
    """The (roll, pitch) whose thrust gives the acceleration ``(ax, ay, az)`` at ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    a_forward = ax * c + ay * s
    a_right = ax * s - ay * c
    up = GRAVITY_MPS2 + az
    return (math.atan2(a_right, math.sqrt(a_forward * a_forward + up * up)),
            math.atan2(-a_forward, up))


def _stopping_distance(speed: float, accel: float, gain: float, linear: float) -> float:
    """Where the square-root law asks for ``speed``: the distance it takes to stop from it."""
    if speed <= gain * linear:
        return speed / gain
    return speed * speed / (2.0 * accel) + 0.5 * linear

