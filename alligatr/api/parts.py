"""The run loop's parts: its clock, its frame sources and its observers."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from alligatr.api.motion import Setpoint
from alligatr.api.sensing import Detection, Frame, Observation, VehicleAttitude
from alligatr.api.vehicle import VehicleState

if TYPE_CHECKING:
    # The run loop's events, named here for the observers' signatures only: the engine and
    # the run are layers above this one and are never imported at run time.
    from alligatr.engine.core import Change, Decision
    from alligatr.operator import Record
    from alligatr.run.result import RunResult

__all__ = ["FrameSource", "RunClock", "RunObserver", "Sighting"]


@dataclass(frozen=True)
class Sighting:
    """What one camera saw at one moment, with the pose the vehicle reported for it.

    A frame source yields either the detections (a simulated camera's, or a detector
    worker's) or the frame itself, which the run then gives the sensor's detectors.

    Attributes:
        sensor: The sensor under ``sensors:`` that saw it.
        time_s: The moment, on the run's clock.
        pose: The pose the localizers place the detections with.
        detections: What was found in it.
        frame: The image still to be searched, or None when ``detections`` say it all.
    """

    sensor: str
    time_s: float
    pose: VehicleAttitude
    detections: Sequence[Detection] = ()
    frame: Frame | None = None


class RunClock:
    """The run's time, integer microseconds, and how it moves on.

    A simulated run steps its simulation from one event to the next as fast as the CPU
    allows (or paced to a multiple of real time); a live run follows the autopilot's clock,
    waiting for it. The loop is the same either way: it asks its clock, never the wall
    (Sismic's injected clock).

    Attributes:
        pace: How the run keeps time, for a person ("as fast as possible").
    """

    pace = ""

    def start_us(self) -> int:
        """Called once, after the launch: the time of the run's first tick."""
        raise NotImplementedError

    def advance_to(self, time_us: int) -> None:
        """Called before each event (a frame time or a tick): return once it is ``time_us``."""
        raise NotImplementedError

    def resume_us(self, last_us: int) -> int:
        """Instead of :meth:`start_us`, for a resumed flight: the moment the run goes on from.

        ``last_us`` is the flight's last recorded tick; the moment returned counts as flown
        already. By default the later of the clock's start and ``last_us``.
        """
        return max(self.start_us(), last_us)


class FrameSource:
    """Where a run's camera frames come from: simulated, rendered, captured, recorded.

    One source serves every sensor of the mission. Each hook does nothing by default.
    """

    def open(self) -> None:
        """After the vehicle's checks and before the launch: open the cameras.

        Raises:
            CaptureError: A camera will not open (the copter has not armed yet).
        """

    def capture(self, time_s: float, state: VehicleState,
                sensors: Sequence[str]) -> list[Sighting]:
        """At each frame time: what the ``sensors`` due then see, the vehicle in ``state``.

        Called once per frame time for all the sensors due together: the cameras are
        triggered together and share one pose.
        """
        return []

    def drain(self) -> list[Sighting]:
        """At each planner tick, before localizing: the sightings that came on their own."""
        return []

    def close(self) -> None:
        """When the run ends, whatever the reason."""


class RunObserver:
    """Told of everything a run does; the terminal's printer is one, a recorder another.

    Each hook does nothing by default: override the ones you need. Hooks are called on the
    run's thread, in the order things happen, and should return quickly.
    """

    def on_start(self, run: Any) -> None:
        """Once, before the vehicle is connected: ``run`` is the run about to fly."""

    def on_frame(self, sighting: Sighting) -> None:
        """At each frame time, for each sighting the frame source gives then.

        A frame is told before its detection. Real cameras' sightings come at the tick
        instead (:meth:`FrameSource.drain`), and are told only as observations.
        """

    def on_sightings(self, sightings: Sequence[Sighting], run: Any) -> None:
        """At each tick, before localizing: the sightings of the tick, as the localizers get them.

        Every sighting since the last tick, whatever its source (real cameras' too), with its
        detections (a frame's already searched) and the pose it is placed with, in the order
        the run places them: what a replay feeds the localizers again.
        """

    def on_observations(self, observations: Sequence[Observation], run: Any) -> None:
        """At each tick: the observations placed from the tick's frames, in time order."""

    def on_tick(self, decision: Decision, run: Any) -> None:
        """After every planner tick, with the engine's decision."""

    def on_change(self, change: Change, run: Any) -> None:
        """At each phase change, as it happens (during its tick)."""

    def on_setpoint(self, setpoint: Setpoint) -> None:
        """Each setpoint sent to the vehicle (already clamped to the geofence)."""

    def on_vehicle_event(self, line: str) -> None:
        """Each line the vehicle reports: mode changes, refusals, the link."""

    def on_operator(self, record: Record) -> None:
        """Each operator command, once it is carried out or refused."""

    def on_fault(self, line: str) -> None:
        """Each plugin fault as it is told, one line (repeats are counted, not told)."""

    def on_end(self, result: RunResult, run: Any) -> None:
        """Once, with the run's result, when the run returns one (not when it raises)."""
