"""Resume: a mission picked up where an interrupted flight's recording ends.

When the companion computer reboots mid-flight, the copter flies on (ArduCopter holds its
last position target in GUIDED), and ``alligatr-fsm run --resume FLIGHT`` starts the
mission again from where its flight file ends, instead of from the pad. The run it starts is
an ordinary one, whose first act is to catch up with the recording
(:meth:`alligatr.run.Run.catch_up_with`): every recorded tick goes again through the same
tracker, engine and motion primitives, with the flight's observations, telemetry and
operator commands (the replay's parts, :mod:`alligatr.flightdata.replay`). They end as the
flight left them: the phase, every target's data (37 of 60 s of coarse data stays 37), every
timer, every guard's history and the vote. A simulated world is stepped through the same
moments, so its ground vehicles are where they were.

Then the run takes its own parts back. A simulated vehicle is put where the last recorded
state has it (:class:`~alligatr.api.Resumable`); a live one is launched, which takes a
copter that is flying already as it is. The run goes on from the flight's last tick (the
mock's clock) or from the autopilot's time now, and after a gap the engine starts its next
tick as after a suspension, so the reboot counts as no data.

The new run records a new flight file of its own, with the recording's ticks again at its
start, so it holds the whole flight; its first record names the flight it resumes.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from alligatr.api import RunObserver
from alligatr.flightdata.replay import (
    FlightFormatError,
    RecordedSightings,
    Recording,
    ReplayClock,
    ReplayVehicle,
)

if TYPE_CHECKING:
    from alligatr.run import Run

__all__ = ["Resumption", "mission_changed"]

_US = 1_000_000


def mission_changed(recording: Recording, mission_path: str | Path) -> str:
    """Why ``mission_path`` is not the mission the flight flew (its hash differs), or ""."""
    recorded = recording.start["mission"]["sha256"]
    now = hashlib.sha256(Path(mission_path).read_bytes()).hexdigest()
    if now == recorded:
        return ""
    return (f"{mission_path} has changed since the flight flew it (sha256 {now[:12]}, the "
            f"flight's {recorded[:12]})")


class Resumption:
    """A flight's recording, for a run to catch up with before it flies on.

    Args:
        recording: The interrupted flight.
        quiet: Observers not told of the catching up (the terminal's printer).
        tell: Told, in one line, where the flight resumes.

    Raises:
        FlightFormatError: The recording has no complete tick to resume from.
    """

    def __init__(self, recording: Recording, quiet: Sequence[RunObserver] = (),
                 tell: Any = None) -> None:
        if recording.last_tick_s is None or not recording.states:
            raise FlightFormatError(f"{recording.file.path}: no planner tick was recorded: "
                                    "nothing to resume; start the mission again")
        self.recording = recording
        self._quiet = tuple(quiet)
        self._tell = tell

    @property
    def last_us(self) -> int:
        """The recording's last complete tick, microseconds."""
        assert self.recording.last_tick_s is not None
        return round(self.recording.last_tick_s * _US)

    def catch_up(self, run: Run) -> tuple[int, int]:
        """Fly the recording on ``run``, rejoin the vehicle, resume the clock.

        Returns the flight's start and the moment the run goes on from (microseconds).
        """
        from alligatr.run.loop import RunParts

        r = self.recording
        start_us, last_us = r.first_tick_us, self.last_us
        clock = ReplayClock(start_us, steppers=(run.world.step,))
        vehicle = ReplayVehicle(r, clock)
        run.catch_up_with(RunParts(vehicle=vehicle, clock=clock,
                                   source=lambda run: RecordedSightings(r, run.pipelines, clock)),
                          start_us, last_us, quiet=self._quiet)
        state, _ = r.states[max(r.states)]
        run.rejoin(state)
        first_us = run.clock.resume_us(last_us)
        tick_us = round(_US / run.mission.planner.rate_hz)
        if first_us - last_us > tick_us:
            run.engine.interrupted()  # the reboot's gap: no data, the guards start again
        if self._tell is not None:
            self._tell(self._summary(run, last_us - start_us, first_us - last_us))
        return start_us, first_us

    def _summary(self, run: Run, flown_us: int, gap_us: int) -> str:
        engine, tracker = run.engine, run.tracker
        data = "; ".join(
            f"{name} " + ", ".join(f"{kind} {tracker.tracks[name].data_s[kind]:.1f} s"
                                   for kind in ("coarse", "fine"))
            for name in tracker.order)
        gap = f" after a gap of {gap_us / _US:.1f} s" if gap_us > 0 else ""
        return (f"resumed {self.recording.file.path} at {flown_us / _US:.1f} s{gap}, in "
                f"{engine.phase}: {data}; joint {tracker.joint_s:.1f} s")
