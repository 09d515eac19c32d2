"""The vehicle as the run flies it: its capabilities looked up once, each with a default.

A vehicle plugin implements :class:`~alligatr.api.Vehicle` and, where it can, the small
capability protocols beside it (:class:`~alligatr.api.Launchable`,
:class:`~alligatr.api.Operated`, :class:`~alligatr.api.GroundLink`). :class:`FlownVehicle`
asks which once, when the run is assembled, and gives the loop one object whose every call
works: a vehicle that cannot launch is started, one with no ground link tells nobody, one
the operator cannot hand over says so.
"""

from __future__ import annotations

from collections.abc import Mapping

from alligatr.api import (
    GroundLink,
    Launchable,
    Operated,
    Resumable,
    Setpoint,
    Vehicle,
    VehicleState,
)
from alligatr.mission.model import Mission
from alligatr.operator import Request

__all__ = ["FlownVehicle"]


class FlownVehicle:
    """One vehicle plugin, with every capability the run may use.

    Args:
        vehicle: The plugin.

    Attributes:
        plugin: The plugin itself (tests and observers may read its own attributes).
    """

    def __init__(self, vehicle: Vehicle) -> None:
        self.use(vehicle)

    def use(self, vehicle: Vehicle) -> None:
        """Fly ``vehicle`` from now on, its capabilities looked up (a resume's recording first)."""
        self.plugin = vehicle
        self._launchable = vehicle if isinstance(vehicle, Launchable) else None
        self._operated = vehicle if isinstance(vehicle, Operated) else None
        self._ground = vehicle if isinstance(vehicle, GroundLink) else None
        self._resumable = vehicle if isinstance(vehicle, Resumable) else None

    # -- every tick

    def state(self) -> VehicleState | None:
        """The latest state, or None before the first."""
        return self.plugin.state()

    def command(self, setpoint: Setpoint) -> None:
        """Fly to ``setpoint`` (already clamped)."""
        self.plugin.command(setpoint)

    def events(self) -> list[str]:
        """What happened since the last call, one line each."""
        return self.plugin.events()

    def failure(self) -> str:
        """Why the flight cannot go on, or "" (a vehicle that cannot launch never fails so)."""
        return self._launchable.failure() if self._launchable is not None else ""

    # -- before and after the flight

    def prepare(self, mission: Mission) -> None:
        """Connect and check a launchable vehicle; start any other.

        Raises:
            VehicleError: Nothing answers, a refusal.
        """
        if self._launchable is not None:
            self._launchable.connect(mission)
        else:
            self.plugin.start(mission)

    def launch(self) -> None:
        """Take off, for a launchable vehicle (the others flew from :meth:`prepare`)."""
        if self._launchable is not None:
            self._launchable.launch()

    def rejoin(self, state: VehicleState) -> None:
        """Instead of :meth:`launch`, when resuming a flight whose last recorded state is ``state``.

        A simulated vehicle is put back there (:class:`~alligatr.api.Resumable`); a live one
        is launched, which takes a copter that is flying already as it is.
        """
        if self._resumable is not None:
            self._resumable.rejoin(state)
        else:
            self.launch()

    def finish(self) -> bool:
        """The run is over: a live vehicle still flying for it is left in its on-crash mode.

        Nobody will command it any more; the autopilot's own position hold (LOITER) keeps it
        where it is, over the pad at the mission's end, for the pilot's landing. Returns
        whether the vehicle was told (a launchable one), so that its events are read.
        """
        if self._launchable is None:
            return False
        self._launchable.finish()
        return True

    def emergency(self, why: str) -> bool:
        """A live vehicle's last act when the run ends badly (``why``); whether it was told."""
        if self._launchable is None:
            return False
        self._launchable.emergency(why)
        return True

    def cause(self) -> str:
        """What took the vehicle from the mission, or ""."""
        return self._launchable.cause() if self._launchable is not None else ""

    def close(self) -> None:
        """Release the vehicle (its stream and watchdog stop with it)."""
        self.plugin.close()

    # -- the operator

    def abort(self) -> str:
        """Hand the vehicle to the mission's abort mode: "" once done, else why not."""
        return self._operated.abort() if self._operated is not None else "this vehicle cannot"

    def release(self) -> str:
        """Hand the vehicle to the pilot: "" once done, else why not."""
        return (self._operated.release() if self._operated is not None
                else "this vehicle cannot")

    def resume(self) -> bool:
        """Take the vehicle back after a hand-over; whether it did."""
        return self._operated.resume() if self._operated is not None else False

    # -- the ground stations

    def requests(self) -> list[Request]:
        """The ground stations' commands since the last call."""
        return list(self._ground.operator_requests()) if self._ground is not None else []

    def status(self, text: str, severity: str = "info") -> None:
        """Tell the ground stations ``text``."""
        if self._ground is not None:
            self._ground.status(text, severity)

    def telemetry(self, values: Mapping[str, float]) -> None:
        """The mission's state as named values."""
        if self._ground is not None:
            self._ground.telemetry(values)

    @property
    def has_ground_link(self) -> bool:
        """Whether anyone hears :meth:`status` and :meth:`telemetry`."""
        return self._ground is not None

