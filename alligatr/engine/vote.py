"""The phase vote: the seed's phase smoother (section 3.3.2).

Each planner tick the current phase's guards propose a transition, or none (stay). A transition
is taken only when it has won ``majority`` of the last ``window`` proposals, so a false
positive that makes a guard true for one or two ticks never changes the phase. Safety
transitions (the boundary, the time limit) are not voted on: the engine takes them at once.
The history is cleared whenever the phase changes, since proposals made in another phase
mean nothing in this one.
"""

from __future__ import annotations

from collections import deque

from alligatr.mission.model import Transition

__all__ = ["PhaseVote"]


class PhaseVote:
    """Majority of the last ``window`` proposals.

    Args:
        window: How many recent proposals count.
        majority: How many of them one transition needs.

    Raises:
        ValueError: ``majority`` is not more than half of ``window`` or exceeds it.
    """

    def __init__(self, window: int, majority: int) -> None:
        if not (window > 0 and window < 2 * majority and majority <= window):
            raise ValueError(f"a majority of {majority} out of {window} is not a majority")
        self.window = window
        self.majority = majority
        self._history: deque[Transition | None] = deque(maxlen=window)

    def abstain(self) -> None:
        """Record a tick with no proposal: ``propose(None)``, the common case, made cheap."""
        self._history.append(None)

    def propose(self, proposal: Transition | None) -> Transition | None:
        """Record this tick's proposal; the transition that now has a majority, if one does."""
        history = self._history
        history.append(proposal)
        if proposal is None:
            return None
        count = 0
        for p in history:
            if p is proposal:
                count += 1
        return proposal if count >= self.majority else None

    def clear(self) -> None:
        """Forget every proposal (the phase changed)."""
        self._history.clear()

    @property
    def history(self) -> tuple[Transition | None, ...]:
        """The proposals counted, oldest first."""
        return tuple(self._history)
