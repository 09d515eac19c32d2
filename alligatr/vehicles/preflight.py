"""The pre-arm check of an ArduCopter's failsafe and fence parameters against the mission.

Why. The companion computer that flies the mission can crash, hang or lose its link to the
autopilot, and ArduCopter never times out a GUIDED target: a copter whose companion has died
hovers where it was, or flies on to its last target. What happens next is up to the pilot
and to the autopilot's own failsafes, the last line: the radio failsafe when the pilot's
transmitter is lost, the ground-station failsafe when the ground link is, the battery failsafe
when the pack runs down and the fence when the copter strays; each acts only if it is
configured. So before arming, the companion reads the parameters below back from the
autopilot (:func:`read_parameters`) and refuses to arm, saying why, when they contradict the
mission (:func:`check`, :func:`describe`). A *refuse* finding means: do not arm; a *warn*
finding is flown with, but should be read.

The rules (values as ArduCopter 4.5 documents them; lengths in the field frame, metres):

- ``FS_GCS_ENABLE`` 0 (no ground-station failsafe): refuse. It acts only once a ground
  station (``MAV_GCS_SYSID``; ``SYSID_MYGCS`` before ArduCopter 4.7) has been heard, then
  RTLs or lands when its heartbeats stop.
- ``FS_THR_ENABLE`` 0 (no radio failsafe): refuse; losing the pilot's transmitter must act.
- ``FS_OPTIONS`` with bit 2 (4, "continue if in Guided on RC failsafe"): refuse; the mission
  flies in GUIDED, so that bit turns the radio failsafe off for the whole mission.
- ``FS_EKF_THRESH`` 0 or less (the EKF failsafe disabled): warn. ``FS_EKF_ACTION`` 2
  (AltHold): warn; the copter then drifts with the wind, unbounded by the fence, which needs a
  position, until the pilot flies it.
- ``BATT_FS_LOW_ACT`` and ``BATT_FS_CRT_ACT`` both 0 (no battery failsafe): refuse. Either
  5 (Terminate: the motors stop in the air): warn. A level whose action is set but whose
  thresholds (``BATT_LOW_VOLT`` and ``BATT_LOW_MAH``, ``BATT_CRT_VOLT`` and ``BATT_CRT_MAH``)
  are both 0 never triggers: warn. ``BATT_MONITOR`` 0 (no battery monitor, so no battery
  failsafe can trigger): warn.
- ``FENCE_ENABLE`` 0: refuse. ``FENCE_ACTION`` 0 (report only): refuse.
- ``FENCE_TYPE`` with the circle (2): ``FENCE_RADIUS`` below the distance from the circle's
  centre to the farthest point the mission flies to (a corner of the field and pad's box,
  :attr:`~alligatr.mission.model.Field.transit`), plus ``FENCE_MARGIN`` and
  :data:`CLEARANCE_M`: refuse, a fence smaller than the field. ArduCopter centres the circle
  on home, which it sets where it arms: the pad unless ``origin`` says otherwise.
- ``FENCE_TYPE`` with the ceiling (1): ``FENCE_ALT_MAX`` below the top of the mission's
  altitude band plus ``FENCE_MARGIN`` and :data:`CLEARANCE_M`: refuse. ``RTL_ALT`` (cm) above
  ``FENCE_ALT_MAX`` less ``FENCE_MARGIN``: warn; ArduCopter then returns lower than
  ``RTL_ALT``, at the ceiling less the margin.
- ``FENCE_TYPE`` with the floor (8): ``FENCE_ALT_MIN`` above the bottom of the band less
  ``FENCE_MARGIN`` and :data:`CLEARANCE_M`: refuse.
- ``FENCE_TYPE`` without the circle: warn; with the polygon (4) only an uploaded polygon bounds
  the copter horizontally (its points are not read here), without it nothing does. Without
  the ceiling: warn, nothing bounds a climb.
- ``WPNAV_SPEED`` (cm/s) below the fastest ``speed`` a phase's motion asks for: warn;
  ArduCopter flies GUIDED position targets no faster than ``WPNAV_SPEED``.
- A parameter that could not be read: warn, what it decides is not checked; but refuse for
  ``FS_GCS_ENABLE``, ``FS_THR_ENABLE`` and ``FENCE_ENABLE``, the switches of the failsafes
  whose absence refuses, since they cannot be confirmed. A missing ``FENCE_MARGIN`` is taken
  as its default, 2 m.

Every rule is checked and every finding reported, not only the first. The module is pure
Python: :func:`read_parameters` sends and waits through callables, so the vehicle's reader
thread, the only consumer of the link's messages, feeds it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from alligatr.mission.model import Mission

__all__ = ["CLEARANCE_M", "PARAMETERS", "Finding", "check", "describe", "read_parameters"]

PARAMETERS: tuple[str, ...] = (
    "FS_GCS_ENABLE", "FS_THR_ENABLE", "FS_OPTIONS", "FS_EKF_ACTION", "FS_EKF_THRESH",
    "BATT_MONITOR", "BATT_FS_LOW_ACT", "BATT_FS_CRT_ACT", "BATT_LOW_VOLT", "BATT_LOW_MAH",
    "BATT_CRT_VOLT", "BATT_CRT_MAH",
    "FENCE_ENABLE", "FENCE_TYPE", "FENCE_ACTION", "FENCE_RADIUS", "FENCE_ALT_MAX",
    "FENCE_ALT_MIN", "FENCE_MARGIN",
    "RTL_ALT", "WPNAV_SPEED",
)
"""The parameters :func:`check` reads: the names to give :func:`read_parameters`."""

CLEARANCE_M = 3.0
"""How far past the field's edge or the band's limits the copter may stray (tracking error,
wind, overshoot) before the mission brings it back: the fence must clear the mission by this
and ``FENCE_MARGIN`` more. The setpoints and the fence are both in the EKF's frame, so the
estimate's own error does not count."""

Severity = Literal["refuse", "warn"]

# FENCE_TYPE bits (AC_Fence.h).
_ALT_MAX, _CIRCLE, _POLYGON, _ALT_MIN = 1, 2, 4, 8
_FS_OPTIONS_GUIDED_CONTINUE_ON_RC = 4  # FS_OPTIONS bit 2
_FENCE_MARGIN_DEFAULT_M = 2.0
_TERMINATE = 5  # BATT_FS_*_ACT
_EKF_ALTHOLD = 2  # FS_EKF_ACTION

# What is left unchecked when a parameter could not be read.
_UNREAD: Mapping[str, str] = {
    "FS_GCS_ENABLE": "whether the ground-station failsafe is on cannot be confirmed",
    "FS_THR_ENABLE": "whether the radio failsafe is on cannot be confirmed",
    "FS_OPTIONS": "whether the radio failsafe acts in GUIDED is not checked",
    "FS_EKF_ACTION": "the EKF failsafe's action is not checked",
    "FS_EKF_THRESH": "whether the EKF failsafe is on is not checked",
    "BATT_MONITOR": "whether a battery monitor is on is not checked",
    "BATT_FS_LOW_ACT": "the low-battery failsafe is not checked",
    "BATT_FS_CRT_ACT": "the critical-battery failsafe is not checked",
    "BATT_LOW_VOLT": "the low-battery threshold is not checked",
    "BATT_LOW_MAH": "the low-battery threshold is not checked",
    "BATT_CRT_VOLT": "the critical-battery threshold is not checked",
    "BATT_CRT_MAH": "the critical-battery threshold is not checked",
    "FENCE_ENABLE": "whether the fence is on cannot be confirmed",
    "FENCE_TYPE": "the fence's kinds, and so its size, are not checked",
    "FENCE_ACTION": "the fence's breach action is not checked",
    "FENCE_RADIUS": "the circle fence is not checked against the field",
    "FENCE_ALT_MAX": "the fence's ceiling is not checked against the altitude band",
    "FENCE_ALT_MIN": "the fence's floor is not checked against the altitude band",
    "FENCE_MARGIN": "the fence is checked with ArduCopter's default margin, 2 m",
    "RTL_ALT": "RTL's altitude is not checked against the fence's ceiling",
    "WPNAV_SPEED": "the GUIDED speed is not checked against the mission's speeds",
}
_MUST_READ = frozenset({"FS_GCS_ENABLE", "FS_THR_ENABLE", "FENCE_ENABLE"})


@dataclass(frozen=True)
class Finding:
    """One contradiction between the autopilot's parameters and the mission.

    Attributes:
        parameter: The parameter to change (the first, when a rule reads several).
        value: Its value as read, in ArduCopter's units; None when it could not be read.
        severity: ``refuse`` (do not arm) or ``warn`` (arm, but read it).
        message: One line: what is wrong and how to fix it.
    """

    parameter: str
    value: float | None
    severity: Severity
    message: str


def check(params: Mapping[str, float | None], mission: Mission, *,
          origin: tuple[float, float] | None = None) -> list[Finding]:
    """Check the autopilot's failsafe and fence parameters against ``mission``.

    A pure function: the rules are in the module's docstring.

    Args:
        params: The values read, in ArduCopter's units, by name; a name absent, None or not
            finite could not be read.
        mission: The mission about to be flown.
        origin: Where the circle fence is centred, (x, y) in the field frame: ArduCopter
            centres it on home, which it sets where the copter arms (and which is the EKF
            origin when the autopilot boots there); None for the mission's pad,
            ``mission.field.home_m``.

    Returns:
        Every finding: the parameters not read first, then the rules' in the module's order
        (:func:`describe` puts the refusals first).
    """
    values = {name: _value(params, name) for name in PARAMETERS}
    findings = [_unread(name, params.get(name)) for name in PARAMETERS if values[name] is None]
    for rule in (_failsafes, _battery, _fence, _speed):
        findings += rule(values, mission, origin)
    return findings


def describe(findings: Iterable[Finding]) -> str:
    """The findings as text: one line each, refusals first, otherwise in their order.

    Returns:
        Lines such as ``refuse: FENCE_ENABLE is 0: ...``; "" when there are none.
    """
    ordered = sorted(findings, key=lambda f: f.severity != "refuse")
    return "\n".join(f"{f.severity}: {f.message}" for f in ordered)


def read_parameters(send: Callable[[str], None], wait_value: Callable[[str, float], float | None],
                    names: Iterable[str], *, timeout_s: float, retries: int, batch: int = 10,
                    clock: Callable[[], float] = time.monotonic) -> dict[str, float | None]:
    """Read parameters from an autopilot, several requests in flight at once.

    The requests go out ``batch`` at a time, all of a batch before waiting for any of its
    answers; each try of a batch waits ``timeout_s`` in all, then only the names not answered
    are asked again, up to ``retries`` more times. ArduPilot queues at most 20 parameter
    requests (for all its links together) and drops the rest, hence the batches. The 21 names
    of :data:`PARAMETERS` make three batches of some 0.35 kB each way, about 0.07 s each on a
    57600-baud link: answered, the read takes well under a second even beside the telemetry.

    A pymavlink link is wired as::

        send = lambda name: conn.mav.param_request_read_send(
            target_system, target_component, name.encode("ascii"), -1)

    and ``wait_value`` is served by the thread that reads the link, from each PARAM_VALUE's
    ``param_id`` (a str) and ``param_value``, including answers that came before the wait.

    Args:
        send: Sends one PARAM_REQUEST_READ for a name (``param_index`` -1).
        wait_value: ``wait_value(name, timeout_s)``: the value once a PARAM_VALUE for ``name``
            has arrived, or None if none has within ``timeout_s`` seconds (0: do not wait).
        names: The parameters, each of 1 to 16 ASCII characters; repeats are read once.
        timeout_s: How long each try of a batch waits for its answers.
        retries: Tries after the first for the names not answered.
        batch: The most requests in flight at once.
        clock: Seconds, monotonic (for tests).

    Returns:
        Every name's value, None for a name never answered.

    Raises:
        ValueError: For a name that MAVLink cannot carry, a timeout that is not a positive
            number, a negative ``retries`` or a ``batch`` below 1.
    """
    wanted = list(dict.fromkeys(names))
    for name in wanted:
        if not (1 <= len(name) <= 16 and name.isascii()):
            raise ValueError(f"parameter name {name!r} must have 1 to 16 ASCII characters")
    if not (math.isfinite(timeout_s) and timeout_s > 0.0):
        raise ValueError(f"timeout_s must be a positive number, not {timeout_s!r}")
    if retries < 0:
        raise ValueError(f"retries must be at least 0, not {retries!r}")
    if batch < 1:
        raise ValueError(f"batch must be at least 1, not {batch!r}")
    values: dict[str, float | None] = dict.fromkeys(wanted)
    for start in range(0, len(wanted), batch):
        pending = wanted[start:start + batch]
        for _ in range(retries + 1):
            for name in pending:
                send(name)
            deadline = clock() + timeout_s
            for name in pending:
                values[name] = wait_value(name, max(deadline - clock(), 0.0))
            pending = [name for name in pending if values[name] is None]
            if not pending:
                break
    return values


# -- the rules ---------------------------------------------------------------------------------

_Values = Mapping[str, float | None]


def _failsafes(v: _Values, mission: Mission, origin: tuple[float, float] | None
               ) -> list[Finding]:
    out: list[Finding] = []
    gcs, thr, options = v["FS_GCS_ENABLE"], v["FS_THR_ENABLE"], v["FS_OPTIONS"]
    if gcs is not None and round(gcs) == 0:
        out.append(_refuse("FS_GCS_ENABLE", gcs, "FS_GCS_ENABLE is 0: no ground-station "
                           "failsafe; set it to 1 (RTL) or 5 (LAND) so a lost ground link "
                           "brings the copter home"))
    if thr is not None and round(thr) == 0:
        out.append(_refuse("FS_THR_ENABLE", thr, "FS_THR_ENABLE is 0: no radio failsafe, so "
                           "losing the pilot's transmitter does nothing; set it to 1 (RTL) or "
                           "3 (LAND)"))
    if options is not None and round(options) & _FS_OPTIONS_GUIDED_CONTINUE_ON_RC:
        out.append(_refuse("FS_OPTIONS", options, f"FS_OPTIONS is {_num(options)}: bit 2 "
                           "(continue if in Guided on RC failsafe) turns the radio failsafe "
                           "off in GUIDED, where the mission flies; clear it (subtract 4)"))
    thresh, action = v["FS_EKF_THRESH"], v["FS_EKF_ACTION"]
    if thresh is not None and thresh <= 0.0:
        out.append(_warn("FS_EKF_THRESH", thresh, f"FS_EKF_THRESH is {_num(thresh)}: the EKF "
                         "failsafe is off, so a failing position estimate does nothing; set "
                         "it to 0.8 (the default)"))
    if action is not None and round(action) == _EKF_ALTHOLD:
        out.append(_warn("FS_EKF_ACTION", action, "FS_EKF_ACTION is 2 (AltHold): on an EKF "
                         "failsafe the copter drifts with the wind, which the fence cannot "
                         "stop, until the pilot flies it; set it to 1 (Land)"))
    return out


def _battery(v: _Values, mission: Mission, origin: tuple[float, float] | None
             ) -> list[Finding]:
    out: list[Finding] = []
    monitor = v["BATT_MONITOR"]
    if monitor is not None and round(monitor) == 0:
        out.append(_warn("BATT_MONITOR", monitor, "BATT_MONITOR is 0: no battery monitor, so "
                         "no battery failsafe can trigger; set it to your monitor (4: analog "
                         "voltage and current)"))
    low, crit = v["BATT_FS_LOW_ACT"], v["BATT_FS_CRT_ACT"]
    if low is not None and crit is not None and round(low) == 0 and round(crit) == 0:
        out.append(_refuse("BATT_FS_LOW_ACT", low, "BATT_FS_LOW_ACT and BATT_FS_CRT_ACT are "
                           "0: no battery failsafe; set BATT_FS_LOW_ACT to 2 (RTL) and "
                           "BATT_FS_CRT_ACT to 1 (Land) so a flat battery brings the copter "
                           "down"))
    for action_name, level, volt_name, mah_name in (
            ("BATT_FS_LOW_ACT", "low", "BATT_LOW_VOLT", "BATT_LOW_MAH"),
            ("BATT_FS_CRT_ACT", "critical", "BATT_CRT_VOLT", "BATT_CRT_MAH")):
        action, volts, mah = v[action_name], v[volt_name], v[mah_name]
        if action is None or round(action) == 0:
            continue
        if round(action) == _TERMINATE:
            out.append(_warn(action_name, action, f"{action_name} is 5 (Terminate): the "
                             f"{level}-battery failsafe stops the motors in the air; set it "
                             "to 1 (Land) or 2 (RTL)"))
        if volts is not None and mah is not None and volts <= 0.0 and mah <= 0.0:
            out.append(_warn(volt_name, volts, f"{volt_name} and {mah_name} are 0: the "
                             f"{level}-battery failsafe ({action_name} {_num(action)}) never "
                             f"triggers; set {volt_name} to the pack's {level} voltage"))
    return out


def _fence(v: _Values, mission: Mission, origin: tuple[float, float] | None
           ) -> list[Finding]:
    out: list[Finding] = []
    enable, action, kinds = v["FENCE_ENABLE"], v["FENCE_ACTION"], v["FENCE_TYPE"]
    if enable is not None and round(enable) == 0:
        out.append(_refuse("FENCE_ENABLE", enable, "FENCE_ENABLE is 0: the fence is off, so "
                           "nothing on the autopilot keeps the copter near the field; set it "
                           "to 1"))
    if action is not None and round(action) == 0:
        out.append(_refuse("FENCE_ACTION", action, "FENCE_ACTION is 0 (report only): a breach "
                           "is reported and nothing else; set it to 1 (RTL or Land)"))
    if kinds is None:
        return out
    bits = round(kinds)
    margin = v["FENCE_MARGIN"]
    margin_m = max(_FENCE_MARGIN_DEFAULT_M if margin is None else margin, 0.0)
    spare_m = margin_m + CLEARANCE_M
    spare = f"FENCE_MARGIN {_num(margin_m)} m and {_num(CLEARANCE_M)} m to spare"
    field = mission.field

    radius = v["FENCE_RADIUS"]
    if bits & _CIRCLE and radius is not None:
        reach_m = _reach_m(mission, origin)
        if radius < reach_m + spare_m:
            out.append(_refuse("FENCE_RADIUS", radius, f"FENCE_RADIUS is {_num(radius)} m: a "
                               "fence smaller than the field, which the mission flies up to "
                               f"{reach_m:.1f} m from home; set it to at least "
                               f"{math.ceil(reach_m + spare_m)} m ({spare})"))
    if not bits & _CIRCLE:
        if bits & _POLYGON:
            text = ("only an uploaded polygon bounds the copter horizontally, and it is not "
                    "checked against the field")
        else:
            text = "nothing bounds the copter horizontally if the companion fails"
        out.append(_warn("FENCE_TYPE", kinds, f"FENCE_TYPE is {bits}, without the circle (2): "
                         f"{text}; add 2 and set FENCE_RADIUS"))

    ceiling, rtl = v["FENCE_ALT_MAX"], v["RTL_ALT"]
    if bits & _ALT_MAX and ceiling is not None:
        need_m = field.altitude_max_m + spare_m
        if ceiling < need_m:
            out.append(_refuse("FENCE_ALT_MAX", ceiling, f"FENCE_ALT_MAX is {_num(ceiling)} m: "
                               "a ceiling the mission flies into, its band reaching "
                               f"{field.altitude_max_m:.1f} m; set it to at least "
                               f"{math.ceil(need_m)} m ({spare})"))
        if rtl is not None and rtl / 100.0 > ceiling - margin_m:
            safe_m = ceiling - margin_m
            out.append(_warn("RTL_ALT", rtl, f"RTL_ALT is {_num(rtl)} cm: above FENCE_ALT_MAX "
                             f"less FENCE_MARGIN ({_num(safe_m)} m), where ArduCopter caps "
                             f"RTL's return; set it to at most {math.floor(safe_m * 100.0)} cm "
                             "or raise the ceiling"))
    if not bits & _ALT_MAX:
        out.append(_warn("FENCE_TYPE", kinds, f"FENCE_TYPE is {bits}, without the ceiling (1): "
                         "nothing bounds a climb if the companion fails; add 1 and set "
                         "FENCE_ALT_MAX"))

    floor = v["FENCE_ALT_MIN"]
    if bits & _ALT_MIN and floor is not None:
        room_m = field.altitude_min_m - spare_m
        if floor > room_m:
            out.append(_refuse("FENCE_ALT_MIN", floor, f"FENCE_ALT_MIN is {_num(floor)} m: a "
                               "floor the mission flies into, its band starting at "
                               f"{field.altitude_min_m:.1f} m; set it to at most "
                               f"{math.floor(room_m)} m ({spare}) or clear FENCE_TYPE's 8"))
    return out


def _speed(v: _Values, mission: Mission, origin: tuple[float, float] | None
           ) -> list[Finding]:
    speed = v["WPNAV_SPEED"]
    asked = [(float(p.motion.params["speed"]), p.name) for p in mission.phases.values()
             if isinstance(p.motion.params.get("speed"), (int, float))]
    if speed is None or not asked:
        return []
    fastest_mps, phase = max(asked)
    if speed / 100.0 >= fastest_mps:
        return []
    return [_warn("WPNAV_SPEED", speed, f"WPNAV_SPEED is {_num(speed)} cm/s: slower than the "
                  f"{_num(fastest_mps)} m/s that phase {phase}'s motion flies at, and "
                  "ArduCopter flies GUIDED no faster; set it to at least "
                  f"{math.ceil(fastest_mps * 100.0)} cm/s")]


# -- helpers -----------------------------------------------------------------------------------

def _reach_m(mission: Mission, origin: tuple[float, float] | None) -> float:
    """The farthest the mission flies from the circle's centre: a corner of its box.

    The box holds the field and the pad (every setpoint is clamped into it), and the farthest
    point of a rectangle from any point is one of its corners.
    """
    cx, cy = origin if origin is not None else mission.field.home_m
    box = mission.field.transit
    return max(math.hypot(x - cx, y - cy)
               for x in (box.x_min, box.x_max) for y in (box.y_min, box.y_max))


def _value(params: Mapping[str, float | None], name: str) -> float | None:
    value = params.get(name)
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _unread(name: str, raw: float | None) -> Finding:
    severity: Severity = "refuse" if name in _MUST_READ else "warn"
    return Finding(name, raw, severity, f"{name} could not be read: {_UNREAD[name]}; check the "
                   "link to the autopilot and read it again")


def _refuse(name: str, value: float, message: str) -> Finding:
    return Finding(name, value, "refuse", message)


def _warn(name: str, value: float, message: str) -> Finding:
    return Finding(name, value, "warn", message)


def _num(value: float) -> str:
    """A value as a person writes it (0, 7, 0.8), a REAL32's float noise dropped."""
    return str(round(value)) if value == round(value) else f"{value:g}"
