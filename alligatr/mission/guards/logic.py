"""The abstract form of a guard, for the validator's analysis of shadowed and overlapping guards.

Every compiled guard carries one (``Guard.logic``): a boolean formula whose atoms are its
elementary conditions. :mod:`alligatr.mission.check` enumerates the truth values of the atoms
of two guards, as the signal catalogue allows them, to find transitions that can never fire and
pairs of guards that can both be true. Only data lives here; the compiler builds it.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Atom:
    """An elementary condition, for the validator's analysis.

    ``key`` identifies it: a boolean signal's name, or the text of an opaque sub-expression.
    Comparisons of one signal with a constant carry ``signal``, ``op`` and ``bound`` so the
    analysis can reason about intervals.
    """

    key: str
    signal: str | None = None
    op: str | None = None
    bound: float | None = None
    # What the guard wrote, and where in it: for the validator's messages. ``implied_by`` names
    # the call an atom stands for when the guard did not write it (held's phase.elapsed).
    text: str = field(default="", compare=False)
    offset: int = field(default=0, compare=False)
    implied_by: str = field(default="", compare=False)


@dataclass(frozen=True)
class Logic:
    """A boolean formula over atoms: ``kind`` is and, or, not, atom or const."""

    kind: str
    args: tuple[Logic, ...] = ()
    atom: Atom | None = None
    value: bool | None = None
