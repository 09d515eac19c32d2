"""Guards at run time: the snapshot they read, the compiled guard and its temporal state.

A guard reads an immutable :class:`Snapshot`. A signal that is missing, or older than its
catalogue's staleness bound, is unknown (see :func:`reader`). A compiled :class:`Guard` is
pure: what ``held`` and ``recently`` remember (their updates are here too) lives in a
:class:`GuardState`, which the engine owns, one per guard. Nothing here compiles: the compiler
(:mod:`alligatr.mission.guards.compiler`) builds the closures a guard runs and its
:class:`GuardCode`, which the generator (:mod:`alligatr.mission.guards.codegen`) joins into a
phase's :data:`PhaseDecider`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from alligatr.mission.guards.language import Value
from alligatr.mission.guards.logic import Logic
from alligatr.mission.signals import BoolType, GType

#: A part of a guard as a closure: its value on a snapshot.
Evaluator = Callable[["Snapshot"], Value]


@dataclass(frozen=True)
class Snapshot:
    """The world as the guards see it at one planner tick. Immutable by contract.

    Attributes:
        time_s: The clock's time of the tick, in seconds.
        values: Signal name to value (a float in SI units, or a bool). A value of the wrong
            kind (text, a number for a boolean signal, NaN or an infinity) reads as unknown.
        stamps: Signal name to the clock time its value was measured. A signal that can go
            stale (the catalogue gives it a bound) is unknown without a stamp, or with one
            older than its bound.
    """

    time_s: float
    values: Mapping[str, float | bool]
    stamps: Mapping[str, float] = field(default_factory=dict)

    @classmethod
    def at(cls, time_s: float, values: Mapping[str, float | bool]) -> Snapshot:
        """A snapshot whose every value was measured at ``time_s`` (fresh)."""
        return cls(time_s, values, dict.fromkeys(values, time_s))


class _Temporal:
    """History of one held()/recently() call in one run of one guard."""

    __slots__ = ("first", "last_true", "since", "value")

    def __init__(self) -> None:
        self.first: float | None = None  # the first tick since the phase was entered
        self.since: float | None = None  # held: when the condition became true
        self.last_true: float | None = None  # recently: the last tick it was true
        self.value: Value = None  # this tick's result

    def reset(self) -> None:
        self.first = self.since = self.last_true = self.value = None


class GuardState:
    """The temporal history of one guard for one run; the engine owns one per guard.

    Compiled guards are pure: everything ``held`` and ``recently`` remember lives here, so one
    loaded mission can be flown, simulated and replayed any number of times at once.
    """

    __slots__ = ("slots",)

    def __init__(self, size: int) -> None:
        self.slots = [_Temporal() for _ in range(size)]

    def reset(self) -> None:
        """Forget the history: the engine calls this when the guard's phase is entered."""
        for slot in self.slots:
            slot.reset()


class Cell:
    """Where a guard's closures find the state of the evaluation in progress."""

    __slots__ = ("slots",)

    def __init__(self) -> None:
        self.slots: list[_Temporal] = []


#: A temporal call's update, called on every tick before its guard is evaluated.
Updater = Callable[[Snapshot, "list[_Temporal]"], None]


class Guard:
    """A compiled guard.

    Call it with a :class:`Snapshot` (and the run's :class:`GuardState`) to get True, False or
    None (unknown); a transition fires only on True. The engine evaluates every guard of the
    current phase on every tick, in order, so temporal functions see every tick, and resets
    their state when the phase is entered. Without a state argument a guard uses a private
    one, which suits one-off evaluation and tests.

    Guards compare by identity: two compilations of one text are two guards.

    Attributes:
        source: The guard as the mission wrote it.
        reads: Every signal name it reads (mission constants are folded away).
        logic: The abstract form used by the validator's analysis.
        constant: The guard's value if it reads no signal at all, else None.
        temporal: How many held()/recently() calls it holds (the size of its state).
    """

    __slots__ = ("_cell", "_code", "_decisions", "_default", "_fn", "_updaters", "constant",
                 "logic", "reads", "source", "temporal")

    def __init__(self, source: str, reads: frozenset[str], logic: Logic, constant: bool | None,
                 fn: Evaluator, updaters: tuple[Updater, ...], cell: Cell) -> None:
        self.source = source
        self.reads = reads
        self.logic = logic
        self.constant = constant
        self.temporal = len(updaters)
        self._fn = fn
        self._updaters = updaters
        self._cell = cell
        self._default = GuardState(len(updaters))
        self._code: GuardCode | None = None
        # compile_decision's cache, kept on the first guard of each list it compiled: the
        # guards in the key stay alive with it, so their ids cannot be reused.
        self._decisions: dict[tuple[float, ...], tuple[tuple[Guard, ...], PhaseDecider]] = {}

    def __repr__(self) -> str:
        return f"Guard({self.source!r})"

    def new_state(self) -> GuardState:
        """A fresh history for one run of this guard."""
        return GuardState(self.temporal)

    def __call__(self, snapshot: Snapshot, state: GuardState | None = None) -> bool | None:
        """Evaluate on ``snapshot``: True, False, or None when it cannot be decided.

        Every temporal call is brought up to date first, whether or not ``and``/``or`` would
        reach it, so its history never skips a tick. Never raises.
        """
        if self._updaters:
            slots = (state or self._default).slots
            self._cell.slots = slots
            for update in self._updaters:
                update(snapshot, slots)
        result = self._fn(snapshot)
        return None if result is None else bool(result)

    def reset(self) -> None:
        """Forget the private state's history (see :meth:`GuardState.reset`)."""
        self._default.reset()

    def copy(self) -> Guard:
        """The same guard with a private history of its own, compiled no more.

        What a safety rule's guard is in each phase it covers: a guard of its own there, as if
        compiled anew, for the price of one object.
        """
        twin = Guard(self.source, self.reads, self.logic, self.constant, self._fn,
                     self._updaters, self._cell)
        twin._code = self._code
        return twin


@dataclass(frozen=True)
class GuardCode:
    """A guard as statements for the generated evaluator, which ``compile_decision`` joins.

    ``lines`` assign temporaries ``T<n>``; ``result`` is the guard's value (a temporary or a
    literal) and ``truth`` a test that it is True; ``reads`` maps each signal read to its local
    ``R<n>``, whether it is boolean, and its staleness bound. Lines that start with
    :data:`INLINE` update ``held()`` state in place of its closure; they are used only when
    ``inlined`` (every temporal function of the guard is a ``held``), dropped otherwise.
    Every name in the text is generated by the compiler: the only things taken from the
    mission are signal names (written as ``repr`` string literals, and only names the
    catalogue holds) and numbers (``repr`` of finite floats).
    """

    lines: tuple[str, ...]
    result: str
    reads: Mapping[str, tuple[str, bool, float | None]]
    truth: str = ""
    inlined: bool = False


#: The mark of a line of GuardCode that updates held() state in place of its closure.
INLINE = "@inline "

#: What compile_decision makes of a phase's guards: ``decide(snapshot, states)`` is the index
#: of the first guard that is true, or None.
PhaseDecider = Callable[[Snapshot, Sequence[GuardState]], "int | None"]


def stamp_is_fresh(stamp: object, now: float, bound: float) -> bool:
    """Whether ``stamp`` is at most ``bound`` before ``now`` (false for NaN, text, None)."""
    if isinstance(stamp, bool) or not isinstance(stamp, numbers.Real):
        return False
    try:
        return now - float(stamp) <= bound
    except OverflowError:  # an integer beyond any float: no time a clock could give
        return False


def as_number(v: object) -> Value:
    """The slow path of a numeric read: anything but a finite float."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return None
    try:
        f = float(v)
    except OverflowError:  # an integer beyond any float (10**400), as unknown as an infinity
        return None
    return f if math.isfinite(f) else None


def divide(a: float, b: float) -> float:
    """``a / b``, or NaN (unknown to every comparison) when ``b`` is zero."""
    return a / b if b != 0 else math.nan


def reader(name: str, gtype: GType, stale_after_s: float | None) -> Evaluator:
    """A closure reading one signal.

    A value of the wrong kind for the signal (text, an array, a number for a boolean, a
    boolean for a number, NaN, an infinity) is unknown; so is a value that can go stale and
    has no stamp, or a stamp older than ``stale_after_s``.
    """
    boolean = isinstance(gtype, BoolType)
    isfinite = math.isfinite
    number = as_number

    # Four specialised closures (boolean or number, staleness or not), each with the common
    # case inline: this runs for every read of every guard on every tick.
    if stale_after_s is None:
        if boolean:
            def read_bool(s: Snapshot) -> Value:
                v = s.values.get(name)
                return v if v is True or v is False else None
            return read_bool

        def read_number(s: Snapshot) -> Value:
            v = s.values.get(name)
            if type(v) is float:
                return v if isfinite(v) else None
            return number(v)
        return read_number
    bound = stale_after_s
    fresh = stamp_is_fresh  # the slow path, for a stamp that is not a float

    if boolean:
        def read_fresh_bool(s: Snapshot) -> Value:
            stamp = s.stamps.get(name)
            if not (s.time_s - stamp <= bound if type(stamp) is float
                    else fresh(stamp, s.time_s, bound)):
                return None
            v = s.values.get(name)
            return v if v is True or v is False else None
        return read_fresh_bool

    def read_fresh_number(s: Snapshot) -> Value:
        stamp = s.stamps.get(name)
        if not (s.time_s - stamp <= bound if type(stamp) is float
                else fresh(stamp, s.time_s, bound)):
            return None
        v = s.values.get(name)
        if type(v) is float:
            return v if isfinite(v) else None
        return number(v)
    return read_fresh_number


def temporal_value(cell: Cell, k: int) -> Evaluator:
    """The value of a guard's ``k``-th temporal call, as its update left it this tick."""
    def value(s: Snapshot) -> Value:
        return cell.slots[k].value
    return value


def held_update(k: int, condition: Evaluator, hold_s: float) -> Updater:
    """The update of a guard's ``k``-th temporal call, ``held(condition, hold_s)``.

    Called on every tick, before the guard is evaluated (see :meth:`Guard.__call__`): the call
    is true once ``condition`` has been true at every tick for ``hold_s``, counted from the
    later of the phase's entry (the state's reset) and the last tick it was not true.
    """
    def update_held(s: Snapshot, slots: list[_Temporal]) -> None:
        t = slots[k]
        v = condition(s)
        if not v:
            t.since = None
            t.value = None if v is None else False
            return
        if t.since is None:
            t.since = s.time_s
        t.value = s.time_s - t.since >= hold_s
    return update_held


def recently_update(k: int, condition: Evaluator, hold_s: float) -> Updater:
    """The update of a guard's ``k``-th temporal call, ``recently(condition, hold_s)``.

    Called on every tick, before the guard is evaluated: the call is true if ``condition`` was
    true at some tick within the last ``hold_s`` of the phase.
    """
    def update_recently(s: Snapshot, slots: list[_Temporal]) -> None:
        t = slots[k]
        if t.first is None:
            t.first = s.time_s
        v = condition(s)
        if v:
            t.last_true = s.time_s
            t.value = True
        elif t.last_true is not None and s.time_s - t.last_true <= hold_s:
            t.value = True
        elif v is None or s.time_s - t.first < hold_s:
            # Unknown now, or the phase is younger than the window: whether the condition
            # was true within it cannot be known.
            t.value = None
        else:
            t.value = False
    return update_recently
