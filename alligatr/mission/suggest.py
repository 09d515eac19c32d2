"""Did-you-mean suggestions for misspelt names, within a budget.

A suggestion compares the name with every option (:func:`difflib.get_close_matches`), which is
cheap for one mistake and not for thousands: a generated mission that misspells a signal in
each of 6,000 guards, against a catalogue of 16,000 names, would take minutes. So each
:class:`Suggestions` answers a name once, and compares at most :data:`MAX_COMPARISONS` options
in all; past that it suggests nothing, and the diagnostic keeps its general hint.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence

# Options compared, one comparison each, per Suggestions: about a fifth of a second.
MAX_COMPARISONS = 50_000


class Suggestions:
    """The close matches of one mission's misspelt names (one per loader or signal table)."""

    def __init__(self, comparisons: int = MAX_COMPARISONS) -> None:
        self.left = comparisons
        self._known: dict[tuple[str, float, tuple[str, ...]], str | None] = {}

    def closest(self, name: str, options: Sequence[str], cutoff: float = 0.6) -> str | None:
        """The option most like ``name``, None if none is close enough or the budget is spent."""
        key = (name, cutoff, options if isinstance(options, tuple) else tuple(options))
        if key not in self._known:
            if len(options) > self.left:
                self.left = 0
                return None
            self.left -= len(options)
            found = difflib.get_close_matches(name, options, n=1, cutoff=cutoff)
            self._known[key] = found[0] if found else None
        return self._known[key]
