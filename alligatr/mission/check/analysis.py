"""The exact analysis of some guards over their abstract form.

It enumerates every assignment of true, false or unknown to the atoms the guards read
(:class:`~alligatr.mission.guards.Logic`), keeping only those the signal catalogue allows (a
moving target is not lost; an unknown signal makes all its comparisons unknown; comparisons of
one signal with constants must agree with some value), and evaluates the guards with Kleene's
logic. Guards too large to enumerate are left undecided rather than guessed at.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from alligatr.mission.guards import Atom, Logic
from alligatr.mission.signals import TARGET_ALIASES, Entry, SignalTable

# Enumeration grows as 3^atoms: guards whose atoms combine in more ways than this are not
# analysed (no warning rather than a slow validate).
MAX_COMBINATIONS = 4096

T, F, U = True, False, None


def atoms_of(logic: Logic) -> Iterator[Atom]:
    """Every atom of ``logic``, left to right, repeats included."""
    if logic.kind == "atom" and logic.atom is not None:
        yield logic.atom
    for a in logic.args:
        yield from atoms_of(a)


def _size(logic: Logic) -> int:
    return 1 + sum(_size(a) for a in logic.args)


_FLAGS = ("localized", "coarse_done", "fine_done")  # what all_localized says of every target


def classes_of(atom: Atom, table: SignalTable) -> tuple[str, ...]:
    """The coupling classes of an atom: atoms that :meth:`Analysis._consistent` relates share one.

    A target's signals are related through it (``lost``, ``implies``); ``all_localized`` to
    ``next_target`` and to every target's ``localized``, ``coarse_done`` and ``fine_done``;
    the comparisons of any other signal only to each other, and an opaque atom to itself.
    """
    signal = atom.signal
    entry = table.get(signal) if signal else None
    if signal is None or entry is None or entry.signal is None:
        return ("atom:" + atom.key,)
    if entry.target is None:
        return ("signal:" + signal,)
    if _is_flag(entry):
        return ("target:" + entry.target, "signal:all_localized")
    return ("target:" + entry.target,)


def _is_flag(entry: Entry) -> bool:
    """Whether ``all_localized`` says something of the signal.

    It does of a target's ``localized``, ``coarse_done`` and ``fine_done``, and of every signal
    of ``next_target``, which exists only while some target is not localized.
    """
    assert entry.signal is not None
    if entry.target == "next_target":
        return True
    return (entry.target is not None and entry.target not in TARGET_ALIASES
            and entry.name.rpartition(".")[2] in _FLAGS)


def evaluate(logic: Logic, values: dict[str, bool | None]) -> bool | None:
    """``logic``'s value under ``values``, in Kleene's logic (an atom left out is unknown)."""
    kind = logic.kind
    if kind == "const":
        return logic.value
    if kind == "atom":
        assert logic.atom is not None
        return values.get(logic.atom.key)
    if kind == "not":
        v = evaluate(logic.args[0], values)
        return None if v is None else not v
    results = [evaluate(a, values) for a in logic.args]
    if kind == "and":
        if any(r is False for r in results):
            return False
        return None if any(r is None for r in results) else True
    if any(r is True for r in results):
        return True
    return None if any(r is None for r in results) else False


@dataclass
class _Group:
    """Atoms that are decided together, with their consistent truth assignments.

    A group is one boolean signal, the comparisons of one numeric signal, or one opaque atom.
    """

    keys: tuple[str, ...]
    choices: list[tuple[bool | None, ...]]


class Analysis:
    """Every assignment of true, false or unknown to the atoms of some guards that holds.

    With ``within``, only the atoms of those classes (:func:`classes_of`) are assigned; the
    others stay unknown. ``charge`` is told of the work as it is done, in steps (see
    :class:`GuardAnalysis`), and may stop it by raising.
    """

    def __init__(self, table: SignalTable, *guards: Logic,
                 within: frozenset[str] | None = None,
                 charge: Callable[[int], None] = lambda steps: None) -> None:
        self.table = table
        self.guards = guards
        self.charge = charge
        self.sizes = [_size(g) for g in guards]
        charge(16 + sum(self.sizes))  # what setting up any analysis costs, and the guards' atoms
        atoms: dict[str, Atom] = {}
        for g in guards:
            for a in atoms_of(g):
                if a.key not in atoms and (within is None or not within.isdisjoint(
                        classes_of(a, table))):
                    atoms[a.key] = a
        self.atoms = atoms
        groups = self._groups()
        combinations = 1
        for group in groups or ():
            combinations *= len(group.choices)
            if combinations > MAX_COMBINATIONS:
                break
        self.groups = groups or []
        self.decided = groups is not None and combinations <= MAX_COMBINATIONS
        # What _consistent checks of each atom, looked up once: (key, owner, while tracked,
        # the siblings a true boolean implies, with the value it implies for each).
        self._rules: list[tuple[str, str | None, bool, tuple[tuple[str, bool], ...]]] = []
        for key, atom in atoms.items():
            entry = table.get(atom.signal) if atom.signal else None
            if entry is None or entry.signal is None:
                continue
            prefix = key.rsplit(".", 1)[0] + "."
            implies = (tuple((prefix + sibling, want)
                             for sibling, want in entry.signal.implies.items())
                       if atom.op is None else ())
            self._rules.append((key, entry.target, entry.signal.while_tracked, implies))
        self._flags = [key for key, atom in atoms.items()
                       if (entry := table.get(atom.signal or "")) is not None
                       and entry.signal is not None and entry.target != "next_target"
                       and _is_flag(entry)]

    def _groups(self) -> list[_Group] | None:
        """The atoms' groups; None if their choices combine in more than MAX_COMBINATIONS ways."""
        numeric: dict[str, list[Atom]] = {}
        groups: list[_Group] = []
        for a in self.atoms.values():
            if a.signal is not None and a.op is not None and a.bound is not None:
                numeric.setdefault(a.signal, []).append(a)
            else:
                groups.append(_Group((a.key,), [(T,), (F,), (U,)]))
        # Before building any numeric group, a lower bound of its choices: along increasing
        # values each order comparison changes once and never back, at its bound (two bounds
        # share the place only if no value lies between them), so k bounds make at least
        # k/2 + 1 choices, and unknown one more.
        combinations = 3 ** min(len(groups), 9)  # (3 ** 9 is past MAX_COMBINATIONS already)
        for atoms in numeric.values():
            ordered = {a.bound for a in atoms if a.op in ("<", "<=", ">", ">=")}
            combinations *= (len(ordered) + 1) // 2 + 2
            if combinations > MAX_COMBINATIONS:
                return None
        for atoms in numeric.values():
            groups.append(self._numeric(atoms))
        return groups

    def _numeric(self, atoms: list[Atom]) -> _Group:
        """The group of one numeric signal's comparisons.

        Its choices are their truths at each bound and in each interval the bounds make, within
        the signal's range (drone.battery is never 20), and all unknown.
        """
        bounds = sorted({a.bound for a in atoms if a.bound is not None})
        low, high = self.table.range(atoms[0].signal or "")  # the signal's own range
        values = sorted({math.nextafter(bounds[0], -math.inf), *bounds,
                         *(a + (b - a) / 2 for a, b in itertools.pairwise(bounds)),
                         math.nextafter(bounds[-1], math.inf),
                         *(v for v in (low, high) if v is not None)})
        n = len(values)
        self.charge(len(atoms) + n * len(atoms) // 16)
        at = {v: i for i, v in enumerate(values)}
        columns = []
        for a in atoms:
            assert a.bound is not None
            i = at[a.bound]
            if a.op == "<":
                column = [T] * i + [F] * (n - i)
            elif a.op == "<=":
                column = [T] * (i + 1) + [F] * (n - i - 1)
            elif a.op == ">":
                column = [F] * (i + 1) + [T] * (n - i - 1)
            elif a.op == ">=":
                column = [F] * i + [T] * (n - i)
            else:  # == and !=
                column = [a.op == "!="] * n
                column[i] = a.op == "=="
            columns.append(column)
        rows = [row for v, row in zip(values, zip(*columns, strict=True), strict=True)
                if (low is None or v >= low) and (high is None or v <= high)]
        choices: list[tuple[bool | None, ...]] = sorted(set(rows))
        return _Group(tuple(a.key for a in atoms), [*choices, tuple(U for _ in atoms)])

    def assignments(self, *, allow_unknown: bool = True) -> Iterator[dict[str, bool | None]]:
        """Each assignment that holds, atom key to value; none at all if undecided.

        With ``allow_unknown`` False, only those in which every atom is known.
        """
        if not self.decided:
            return
        steps = 1 + len(self._rules) + len(self.atoms) // 16
        for combo in itertools.product(*(g.choices for g in self.groups)):
            self.charge(steps)
            values: dict[str, bool | None] = {}
            for group, choice in zip(self.groups, combo, strict=True):
                values.update(zip(group.keys, choice, strict=True))
            if not allow_unknown and any(v is None for v in values.values()):
                continue
            if self._consistent(values):
                yield values

    def _consistent(self, values: dict[str, bool | None]) -> bool:
        known_owners: set[str] = set()
        for key, owner, tracked, implies in self._rules:
            value = values[key]
            if value is None:
                continue
            if owner is not None:
                known_owners.add(owner)
                if tracked and values.get(f"{owner}.lost", F) is True:
                    return False
            if value is True:
                for sibling, want in implies:
                    got = values.get(sibling, want)
                    if got is not None and got != want:
                        return False
        all_localized = values.get("all_localized")
        if "next_target" in known_owners and all_localized is True:
            return False  # a next target exists only while some target is unlocalized
        if values.get("next_target.localized") is True:
            return False
        return not (all_localized is True and any(values[key] is False for key in self._flags))

    def _true(self, i: int, values: dict[str, bool | None]) -> bool:
        self.charge(self.sizes[i])
        return evaluate(self.guards[i], values) is True

    def never_true(self) -> bool:
        """The first guard is true under no assignment (False if undecided)."""
        return self.decided and not any(self._true(0, v) for v in self.assignments())

    def always_true(self) -> bool:
        """The first guard is true whenever every signal is known (False if undecided)."""
        return self.decided and all(self._true(0, v)
                                    for v in self.assignments(allow_unknown=False))

    def both_true(self) -> bool:
        """Some assignment makes every guard true (False if undecided)."""
        return self.decided and any(all(self._true(i, v) for i in range(len(self.guards)))
                                    for v in self.assignments())

    def first_alone(self) -> bool:
        """Some assignment makes the first guard true and none of the others.

        True if undecided: only a proof of the contrary makes a transition dead.
        """
        if not self.decided:
            return True
        # The others from the last: where guards widen one after the other (x < 1 m, then
        # x < 2 m, ...), the nearest is the likeliest to be true.
        rest = range(len(self.guards) - 1, 0, -1)
        return any(self._true(0, v) and not any(self._true(i, v) for i in rest)
                   for v in self.assignments())
