"""The live dashboard's feed: the run's records, handed from the run's thread to the server's.

:class:`LiveFeed` is a run observer that makes the flight file's records
(:class:`~alligatr.flightdata.recorder.Records`) and leaves them in a bounded mailbox; the
dashboard's thread takes them ten times a second into its :class:`~.board.Board`. The run's
thread only appends (a deque's append is atomic): it never waits for the dashboard, and when
the dashboard falls behind by more than the mailbox holds, records are dropped and counted,
never queued without end.

Between ticks the feed also passes on the drone's pose at most ten times a simulated second
(``/pose``, from the frames), so that the map moves more often than the planner ticks.
"""

from __future__ import annotations

import collections
from typing import Any

from alligatr.api import Sighting
from alligatr.flightdata.recorder import Records

__all__ = ["POSE_EVERY_S", "LiveFeed"]

#: Simulated seconds between two poses passed on from the frames.
POSE_EVERY_S = 0.1


class LiveFeed(Records):
    """The run's records for the dashboard, in a mailbox its thread empties.

    Args:
        size: Records the mailbox holds at most; more are dropped and counted.
    """

    def __init__(self, size: int = 20_000) -> None:
        super().__init__()
        self._box: collections.deque[tuple[str, float, dict[str, Any]]] = collections.deque()
        self._size = size
        self.dropped = 0
        self._next_pose_s = 0.0

    def put(self, topic: str, time_s: float, data: dict[str, Any], *,
            urgent: bool = False) -> bool:
        """Leave a record for the dashboard; False (and counted) when the mailbox is full."""
        if len(self._box) >= self._size:
            self.dropped += 1
            return False
        self._box.append((topic, time_s, data))
        return True

    def on_frame(self, sighting: Sighting) -> None:
        """The drone's pose at this frame, at most every :data:`POSE_EVERY_S` flight seconds."""
        if sighting.time_s + 1e-9 < self._next_pose_s:
            return
        self._next_pose_s = sighting.time_s + POSE_EVERY_S
        self.put("/pose", sighting.time_s, {"time_s": sighting.time_s, "pose": sighting.pose,
                                            "sensor": sighting.sensor})

    def take(self) -> list[tuple[str, float, dict[str, Any]]]:
        """Every record left since the last call, oldest first (the dashboard's thread)."""
        box, out = self._box, []
        while True:
            try:
                out.append(box.popleft())
            except IndexError:
                return out
