"""Who has the copter, and what took it from the mission.

- **Why a flight ended.** The autopilot disarming the copter, a failsafe or the fence
  taking it, the pilot taking it, the link lost: each is noted with the autopilot's own
  words (the STATUSTEXTs around it), and
  :meth:`~alligatr.vehicles.mavlink.MavlinkVehicle.cause` says it in a sentence for the
  run's summary.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["Takeoff", "failsafe_texts", "quoted", "taker", "texts_near"]

#: Texts this close to an incident, in the autopilot's time, are its words: from this long
#: before it (a failsafe speaks, then its mode change comes with the next heartbeat) ...
_NEAR_BEFORE_S = 2.5
_NEAR_AFTER_S = 1.0  # ... to this long after (texts queued behind the heartbeat)
#: Texts that are never an incident's words: pre-arm and EKF chatter, and the arming itself.
_NOT_WORDS = ("PreArm:", "EKF3", "AHRS", "Arming motors")
#: Texts that name a failsafe or the fence: a mode change they come with was not the pilot's.
_FAILSAFE_WORDS = ("failsafe", "breach", "fence")
#: ... but not these, which follow a failsafe's end or a pilot's switch.
_NOT_FAILSAFE_WORDS = ("cleared", "enabled", "disabled", "resolved")

#: The autopilot's STATUSTEXTs as the reader keeps them: its time, the severity, the text.
Texts = Sequence[tuple[float, int, str]]


@dataclass
class Takeoff:
    """A take-off under way: the height it climbs to, from where, and since when."""

    altitude_m: float  # above home (where it armed)
    base_m: float  # the height at home, LOCAL_NED's
    since: float  # the clock's time of the command
    deadline: float


def quoted(texts: list[str]) -> str:
    """`` ('a'; 'b')`` for a sentence, or ""."""
    return f" ({'; '.join(repr(t) for t in texts)})" if texts else ""


def _near(t: float, at: float) -> bool:
    return at - _NEAR_BEFORE_S <= t <= at + _NEAR_AFTER_S


def taker(texts: Texts, at: float) -> str:
    """Who took the copter at ``at``: a failsafe its texts name, else the pilot."""
    words = failsafe_texts(texts, at)
    return f"the autopilot's failsafe{quoted(words)}" if words else "the pilot"


def failsafe_texts(texts: Texts, at: float) -> list[str]:
    """The failsafe and fence texts near ``at``."""
    return list(dict.fromkeys(
        text for t, _, text in texts
        if _near(t, at) and any(w in text.lower() for w in _FAILSAFE_WORDS)
        and not any(w in text.lower() for w in _NOT_FAILSAFE_WORDS)))


def texts_near(texts: Texts, at: float) -> list[str]:
    """What the autopilot said near ``at``, but for its pre-arm chatter."""
    return list(dict.fromkeys(
        text for t, _, text in texts
        if _near(t, at) and not text.startswith(_NOT_WORDS)))
