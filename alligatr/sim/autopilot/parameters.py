"""The simulated autopilot's parameters: the table it boots with and the parameter protocol.

PARAM_REQUEST_READ (by name or index), PARAM_REQUEST_LIST and PARAM_SET (echoed) answer
PARAM_VALUE, every value a MAV_PARAM_TYPE_REAL32, sorted by name. A set value takes effect at
once: :class:`~alligatr.sim.arducopter.ArduCopter` reads the same table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

# MAVLink 2's dialect module, directly (see alligatr.sim.autopilot.routing).
from pymavlink.dialects.v20 import (
    ardupilotmega as mavlink2,
)

from alligatr.sim import arducopter
from alligatr.sim.autopilot.routing import Routing

ARDUCOPTER_DEFAULTS: Mapping[str, float] = arducopter.DEFAULTS
"""ArduCopter's defaults for the parameters the simulation keeps (:data:`arducopter.DEFAULTS`)."""

FIELD_READY: Mapping[str, float] = {
    "BATT_CAPACITY": 5000.0,  # the simulated 4S pack
    "BATT_CRT_VOLT": 14.0,  # 3.5 V a cell
    "BATT_FS_CRT_ACT": 1.0,  # Land
    "BATT_FS_LOW_ACT": 2.0,  # RTL
    "BATT_LOW_VOLT": 14.4,  # 3.6 V a cell
    "BATT_MONITOR": 4.0,  # analog voltage and current
    "FENCE_ENABLE": 1.0,
    "FENCE_RADIUS": 100.0,  # m
    "FS_GCS_ENABLE": 1.0,  # RTL
    "WPNAV_SPEED": 500.0,  # cm/s
}
"""The values, over :data:`ARDUCOPTER_DEFAULTS`, that the simulated autopilot boots with: a
copter set up for the field, whose failsafes and fence pass the pre-arm check for the ALLIGATR
mission (``missions/alligatr.yaml``)."""


def parameter_table(params: Mapping[str, float] | None) -> dict[str, float]:
    """:data:`FIELD_READY` over :data:`ARDUCOPTER_DEFAULTS`, with ``params`` over both.

    Raises:
        ValueError: For a name longer than MAVLink's 16 characters or a non-finite value.
    """
    table = {**ARDUCOPTER_DEFAULTS, **FIELD_READY}
    for name, value in (params or {}).items():
        if not 0 < len(name) <= 16:
            raise ValueError(f"parameter name {name!r} must have 1 to 16 characters")
        if not math.isfinite(float(value)):
            raise ValueError(f"parameter {name} must be finite, not {value!r}")
        table[name] = float(value)
    return table


class Parameters(Routing):
    """The parameter protocol, answered from the table."""

    _params: dict[str, float]
    _param_names: list[str]  # sorted: a parameter's index is its place here

    def _handle_param_read(self, name: str, index: int) -> None:
        if index >= 0:
            if index < len(self._param_names):
                self._send_param(index)
        elif name in self._params:
            self._send_param(self._param_names.index(name))

    def _handle_param_set(self, name: str, value: float) -> None:
        # An unknown name or a non-finite value is ignored without a reply, as ArduPilot does.
        if name in self._params and math.isfinite(value):
            self._params[name] = float(value)
            self._send_param(self._param_names.index(name))

    def _handle_param_list(self) -> None:
        for index in range(len(self._param_names)):
            self._send_param(index)

    def _send_param(self, index: int) -> None:
        self._write_banner()
        name = self._param_names[index]
        self._mav.param_value_send(name.encode("ascii"), self._params[name],
                                   mavlink2.MAV_PARAM_TYPE_REAL32, len(self._param_names), index)
