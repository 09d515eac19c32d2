"""Who has the copter, what keeps the mission from commanding it, and what took it.

:class:`ControlState` is the MAVLink vehicle's control state: who has the copter
(:class:`Control`), whether the launch has begun, the link's loss, a hand-over under way, a
failure, and the incidents that took the copter from the mission. Every change is one of its
transitions, each under the vehicle's one state lock and documented with what causes it.

- **Never fight the pilot.** Once launched, a heartbeat in any other mode is a takeover: the
  state reports ``guided=False`` (the engine suspends itself and sends nothing), and no
  setpoint goes out, until the pilot has put the vehicle back in GUIDED *and*
  :meth:`~alligatr.vehicles.mavlink.MavlinkVehicle.resume` is called. The vehicle never
  requests GUIDED again itself. Its own mode request is confirmed by a heartbeat in that
  mode, and a heartbeat delivered after a newer one (by its sequence number) is dropped, so a
  stale heartbeat is never read as a switch.
- **Link loss and stale telemetry.** No heartbeat for ``link_timeout`` is a lost link:
  commands stop and the state goes stale (so the engine suspends). ArduCopter has no
  failsafe for a silent companion: it holds the last target, and its own failsafes (the
  ground station's link, the pilot's radio, the battery, the fence) act as configured. When
  heartbeats return, commanding waits for a position message newer than the return. A
  position older than ``telemetry_timeout`` sends nothing either. A link lost for
  ``link_lost_timeout`` ends the run.
- **Why a flight ended.** The autopilot disarming the copter, a failsafe or the fence
  taking it, the pilot taking it, the link lost: each is noted with the autopilot's own
  words (the STATUSTEXTs around it), and
  :meth:`~alligatr.vehicles.mavlink.MavlinkVehicle.cause` says it in a sentence for the
  run's summary.

The link loss, a failure and the vehicle's closing are not states of :class:`Control`: they
change nothing of who has the copter (a link that returns finds it as it left it, and a
takeover during a failure is still noted), so they are facts beside it, changed by their own
transitions. Pure Python (no pymavlink): the callers read the link and pass what it said.
"""

from __future__ import annotations

import enum
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["GUIDED", "Control", "ControlState", "Takeoff", "failsafe_texts", "quoted", "taker",
           "texts_near"]

GUIDED = "GUIDED"
"""The one mode the mission commands the copter in."""

_LINK_TELL_S = 10.0  # a lost link is said again this often while it lasts


@dataclass
class Takeoff:
    """A take-off under way: the height it climbs to, from where, and since when."""

    altitude_m: float  # above home (where it armed)
    base_m: float  # the height at home, LOCAL_NED's
    since: float  # the clock's time of the command
    deadline: float


class Control(enum.Enum):
    """Who has the copter, as this computer knows it (:attr:`ControlState.control`).

    ``MISSION`` and ``TAKING_OFF`` are this computer's; ``SUSPENDED`` and ``HANDED_OVER``
    are not (:attr:`ControlState.taken`): the state reports ``guided=False`` and nothing goes
    out until the copter is back in GUIDED and the run resumes.
    """

    MISSION = "mission"
    """This computer's: the mission's setpoints may go out (before the launch, the launch's)."""
    TAKING_OFF = "taking off"
    """This computer's, its take-off climbing: no setpoint until it is in the air there."""
    SUSPENDED = "suspended"
    """The pilot's or a failsafe's: a mode change not this computer's took it (or the copter
    was not in GUIDED when the launch ended)."""
    HANDED_OVER = "handed over"
    """Handed by this computer to a mode: the operator's abort or manual, the watchdog, a
    failed take-off, the run's end or crash."""


class ControlState:
    """The vehicle's control state: who has the copter and what keeps the mission off it.

    Every change is a transition below (the only writers of the attributes), each taking the
    vehicle's state lock: a re-entrant condition its callers mostly hold already, for they
    read the link's messages with it. No transition waits, on the link or on anything else.

    Who has the copter moves so (the transition, and what causes it)::

        MISSION -> TAKING_OFF        start_takeoff: the autopilot accepted the take-off
        TAKING_OFF -> MISSION        finish_takeoff: in the air at its height;
                                     note_disarm: the autopilot disarmed it; fail
        MISSION, TAKING_OFF          note_mode: a mode not ours after the launch;
          -> SUSPENDED               end_launch: not in GUIDED when the launch ended
        MISSION, TAKING_OFF          note_mode: the mode of this computer's hand-over;
          -> HANDED_OVER             hand_over: the autopilot acknowledged it (from
                                     SUSPENDED too, a pilot's switch meanwhile)
        SUSPENDED, HANDED_OVER       resume: back in GUIDED and the run resumed;
          -> MISSION                 begin_launch: the launch's own GUIDED

    Attributes:
        control: Who has the copter; ``TAKING_OFF`` while :attr:`takeoff` is set.
        launched: The launch has reached its GUIDED (or returned): from then on a mode change
            not ours is a takeover and a disarm an incident. Only a hand-over (a run that
            ends during connect, the copter flying in GUIDED) leaves ``MISSION`` before it.
        takeoff: The take-off climbing (``TAKING_OFF``'s), else None.
        handed_to: The mode this computer handed the copter to, until :meth:`resume`.
        handing_to: The mode of the latest hand-over: a heartbeat in it is ours ...
        handing_until: ... until then (the clock's time; infinite while it is under way).
        left_guided: A mode change not ours: the autopilot's time and the mode.
        watchdog: The planner's watchdog handed the copter over: why.
        disarmed: A disarm seen after the launch: the autopilot's time, the mode, whether
            during the take-off, the height.
        own_disarm: This computer disarmed the copter (a failed take-off).
        failure: Why the flight cannot go on, or "": the run ends when it is set.
        link_lost_since: When the last heartbeat came, the link being lost; None while up.
        fresh_after: Commanding waits for a position newer than this (the link's return).
        closed: The vehicle is closed: nothing goes out any more.

    Args:
        lock: The vehicle's state lock.
    """

    def __init__(self, lock: threading.Condition) -> None:
        self._lock = lock
        self.control = Control.MISSION
        self.launched = False
        self.takeoff: Takeoff | None = None
        self.handed_to = ""
        self.handing_to = ""
        self.handing_until = math.inf
        self.left_guided: tuple[float, str] | None = None
        self.watchdog = ""
        self.disarmed: tuple[float, str, bool, float] | None = None
        self.own_disarm = False
        self.failure = ""
        self.link_lost_since: float | None = None
        self._link_told = -math.inf  # when the lost link was last said
        self.fresh_after = -math.inf
        self.closed = False

    @property
    def taken(self) -> bool:
        """The mission does not have the copter: ``SUSPENDED`` or ``HANDED_OVER``."""
        return self.control in (Control.SUSPENDED, Control.HANDED_OVER)

    def __repr__(self) -> str:
        return f"<ControlState {self.control.value}{' launched' if self.launched else ''}>"

    # -- who has the copter -----------------------------------------------------------------

    def begin_launch(self) -> None:
        """The launch's GUIDED is confirmed: launched, and the mission's (``MISSION``).

        From here on a mode change is the pilot's (or a failsafe's).
        """
        with self._lock:
            self.launched = True
            if self.taken:
                self.control = Control.MISSION

    def start_takeoff(self, takeoff: Takeoff) -> None:
        """The autopilot accepted the launch's take-off: ``MISSION`` -> ``TAKING_OFF``."""
        with self._lock:
            self.control, self.takeoff = Control.TAKING_OFF, takeoff

    def finish_takeoff(self) -> None:
        """The take-off is in the air at its height: ``TAKING_OFF`` -> ``MISSION``."""
        with self._lock:
            self._end_takeoff()

    def end_launch(self, mode: str) -> None:
        """The launch returned with the copter in ``mode``: launched in any case.

        A copter that is not in GUIDED then (the pilot's, or ``takeoff: false`` and it never
        was) is ``SUSPENDED`` until GUIDED and :meth:`resume`.
        """
        with self._lock:
            self.launched = True
            if not self.taken and mode != GUIDED:
                self.control, self.takeoff = Control.SUSPENDED, None

    def note_mode(self, mode: str, now: float, at: float) -> bool:
        """A heartbeat shows a new ``mode`` at the clock's ``now`` (the autopilot's ``at``).

        Once launched, a mode other than GUIDED while the mission has the copter takes it.
        If it is the mode of this computer's hand-over, under way or given up on a moment ago
        (whether or not its acknowledgement came), the copter is that mode's:
        ``HANDED_OVER``. Else the pilot or a failsafe took it: ``SUSPENDED``, noted in
        :attr:`left_guided`. Either ends a take-off (ArduCopter's take-off ends with GUIDED).

        Returns:
            Whether it was a takeover not ours (the caller tells who took it).
        """
        with self._lock:
            if not self.launched or mode == GUIDED or self.taken:
                return False
            self.takeoff = None
            if self.handing_to and mode == self.handing_to and now <= self.handing_until:
                self.control, self.handed_to = Control.HANDED_OVER, mode
                return False
            self.control = Control.SUSPENDED
            self.left_guided = (at, mode)
            return True

    def note_disarm(self, at: float, mode: str, height_m: float) -> None:
        """A heartbeat shows the copter disarmed (at the autopilot's ``at``, in ``mode``).

        After the launch, the first such is an incident (:attr:`disarmed`); it ends a
        take-off (``TAKING_OFF`` -> ``MISSION``, where nothing goes out while disarmed).
        """
        with self._lock:
            if self.launched and self.disarmed is None:
                self.disarmed = (at, mode, self.control is Control.TAKING_OFF, height_m)
                self._end_takeoff()

    def note_armed(self) -> None:
        """The launch armed the copter: any disarm before it is forgotten."""
        with self._lock:
            self.own_disarm = False
            self.disarmed = None

    def note_own_disarm(self) -> None:
        """This computer disarms the copter (on the pad): the disarm is not an incident."""
        with self._lock:
            self.own_disarm = True

    def begin_hand_over(self, mode: str) -> None:
        """This computer asks for ``mode``: a heartbeat in it is ours from now on.

        A heartbeat in the new mode may come before the acknowledgement, or after its last
        try: it is this computer's change, not the pilot's.
        """
        with self._lock:
            self.handing_to, self.handing_until = mode, math.inf

    def hand_over(self, mode: str) -> None:
        """The autopilot acknowledged ``mode``: ``HANDED_OVER`` (ends a take-off).

        Nothing more goes out: the copter is in the mode's hands.
        """
        with self._lock:
            self.control, self.handed_to, self.takeoff = Control.HANDED_OVER, mode, None

    def end_hand_over(self, until: float) -> None:
        """The hand-over is done or given up: a heartbeat in its mode is ours until ``until``.

        A heartbeat of the change may still be on its way.
        """
        with self._lock:
            self.handing_until = until

    def note_watchdog(self, why: str) -> None:
        """The planner's watchdog handed the copter over (for the summary's cause)."""
        with self._lock:
            self.watchdog = why

    def resume(self) -> bool:
        """The run resumes with the copter in GUIDED: the mission has it again (``MISSION``).

        Returns:
            Whether it had been taken (``SUSPENDED`` or ``HANDED_OVER``); the incidents that
            took it are forgotten.
        """
        with self._lock:
            if not self.taken:
                return False
            self.control = Control.MISSION
            self.handed_to = ""
            self.left_guided = None  # the mission has the copter again
            self.watchdog = ""
            return True

    # -- what keeps the mission off it ------------------------------------------------------

    def check_link(self, now: float, heard: float, timeout_s: float,
                   lost_timeout_s: float) -> str:
        """The last heartbeat came at ``heard``: lost after ``timeout_s`` without one.

        The link is lost from that heartbeat on (:attr:`link_lost_since`), and said again
        every ``_LINK_TELL_S`` while it lasts: silence is not an answer.

        Returns:
            What to tell the run now, or "".
        """
        with self._lock:
            if (self.link_lost_since is None and heard > -math.inf
                    and now - heard > timeout_s):
                self.link_lost_since = heard
                self._link_told = now
                return (f"link lost: no heartbeat for {timeout_s:g} s; not commanding (the "
                        "copter holds its last target until the pilot or its failsafes act)")
            if (self.link_lost_since is not None
                    and now - self._link_told >= _LINK_TELL_S - 1e-6):
                self._link_told = now
                return (f"link still lost: no heartbeat for {now - self.link_lost_since:.0f} "
                        f"s (the run ends at {lost_timeout_s:g} s)")
            return ""

    def restore_link(self, now: float) -> float | None:
        """A heartbeat at ``now``: a lost link is back, and commanding waits for a position.

        Returns:
            How long it was lost, or None if it was not.
        """
        with self._lock:
            lost = self.link_lost_since
            if lost is None:
                return None
            self.link_lost_since = None
            self.fresh_after = now
            return now - lost

    def fail(self, why: str) -> None:
        """The flight cannot go on (:attr:`failure`): nothing goes out; ends a take-off."""
        with self._lock:
            self.failure = why
            self._end_takeoff()

    def close(self) -> None:
        """The vehicle is closed: nothing goes out any more."""
        with self._lock:
            self.closed = True

    def _end_takeoff(self) -> None:
        if self.control is Control.TAKING_OFF:
            self.control = Control.MISSION
        self.takeoff = None


# -- the autopilot's words around an incident ----------------------------------------------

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
