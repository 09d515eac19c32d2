"""Where each part of a document stands in its file: the source map and line counting."""

from __future__ import annotations

import bisect
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import yaml

from alligatr.errors import Span
from alligatr.mission.yamlsrc.scalars import BREAKS, scalar_chars

Path_ = tuple[str | int, ...]


@dataclass
class SourceMap:
    """Where each part of a document stands in its file.

    ``values[path]`` is the span of the value at ``path`` (a tuple of mapping keys and sequence
    indices); ``keys[path]`` is the span of the mapping key that introduces it. A scalar's span
    also records its style, so the guard compiler can map a character of the text to a column:
    :meth:`char_span` does so exactly, from the document's ``text``, the value's index range
    in it (``ranges``) and what PyYAML read there (``scalars``).
    """

    file: str
    values: dict[Path_, Span] = field(default_factory=dict)
    keys: dict[Path_, Span] = field(default_factory=dict)
    styles: dict[Path_, str] = field(default_factory=dict)
    text: str = ""
    # The [start, end) character indices in ``text`` of the node at each path, as PyYAML
    # marks them (a node with an anchor or a tag starts at it).
    ranges: dict[Path_, tuple[int, int]] = field(default_factory=dict)
    # Per scalar: the value PyYAML scanned (before any conversion to a number or a boolean),
    # its style ("" for plain) and the start index of the collection holding it (-1 at the
    # top), which sets a block scalar's indentation.
    scalars: dict[Path_, tuple[str, str, int]] = field(default_factory=dict)
    _mapped: dict[Path_, tuple[list[int], int] | None] = field(
        default_factory=dict, init=False, repr=False, compare=False)
    _lines: Lines | None = field(default=None, init=False, repr=False, compare=False)

    def value(self, path: Path_) -> Span:
        """The span of the value at ``path``, or of its nearest enclosing value."""
        p = tuple(path)
        while p:
            if p in self.values:
                return self.values[p]
            p = p[:-1]
        return self.values.get((), Span(self.file, 1, 1))

    def key(self, path: Path_) -> Span:
        """The span of the key that introduces ``path``, falling back to its value's span."""
        p = tuple(path)
        if p in self.keys:
            return self.keys[p]
        return self.value(p)

    def char_span(self, path: Path_, offset: int) -> Span:
        """The file position of character ``offset`` of the scalar value at ``path``.

        ``offset`` counts characters of the value as PyYAML constructed it: after folding line
        breaks, stripping a block scalar's indentation and decoding escapes. A character that
        an escape produced stands at the escape's backslash; a space or line break that
        folding produced stands at the line break it replaced. An offset at or past the end
        is the place just after the value (a quoted scalar's closing quote). Where the
        scalar's text cannot be followed (no text, not a scalar), the answer is the value's
        start, as for a negative offset.
        """
        p = tuple(path)
        base = self.value(p)
        start = Span(base.file, base.line, base.col)
        mapped = self._map(p)
        if mapped is None or offset < 0:
            return start
        indices, after = mapped
        index = indices[offset] if offset < len(indices) else after
        if self._lines is None:
            self._lines = Lines(self.file, self.text)
        return self._lines.at(index)

    def char_indices(self, path: Path_) -> list[int] | None:
        """The index in ``text`` of each character of the scalar value at ``path``.

        None when the scalar's text cannot be followed exactly (see :meth:`char_span`).
        """
        mapped = self._map(tuple(path))
        return None if mapped is None else list(mapped[0])

    def _map(self, path: Path_) -> tuple[list[int], int] | None:
        if path not in self._mapped:
            self._mapped[path] = self._follow(path)
        return self._mapped[path]

    def _follow(self, path: Path_) -> tuple[list[int], int] | None:
        if path not in self.scalars or path not in self.ranges or not self.text:
            return None
        value, style, parent = self.scalars[path]
        start, end = self.ranges[path]
        # Most guards are written on one line as they read, with no escape or doubled quote:
        # then each character stands where it is read (the scanner's steps are followed only
        # where that is not so).
        quoted = 1 if style in ("'", '"') else 0
        if (style in ("", "'", '"') and end - start == len(value) + 2 * quoted
                and self.text.startswith(value, start + quoted)
                and (not quoted or self.text[start] == style == self.text[end - 1])
                and not any(b in value for b in BREAKS)):
            return list(range(start + quoted, end - quoted)), end - quoted
        try:
            chars, after = scalar_chars(self.text, start, end, style, parent)
        except (IndexError, ValueError):
            return None
        if "".join(c for c, _ in chars) != value:
            return None
        return [i for _, i in chars], after


class Lines:
    """Line and column of a character offset, counted as editors count them.

    PyYAML also breaks lines at U+0085, U+2028 and U+2029; editors and the Language Server
    Protocol break only at LF, CR LF and CR, so positions are recomputed from the offset.
    """

    _BREAK = re.compile(r"\r\n|\r|\n")

    def __init__(self, file: str, text: str) -> None:
        self.file = file
        self.starts = [0] + [m.end() for m in self._BREAK.finditer(text)]

    def position(self, index: int) -> tuple[int, int]:
        """1-based (line, column) of the character at ``index``."""
        line = bisect.bisect_right(self.starts, index) - 1
        return line + 1, index - self.starts[line] + 1

    def at(self, index: int) -> Span:
        """A span for the single place ``index``."""
        return Span(self.file, *self.position(index))

    def span(self, node: yaml.Node) -> Span:
        """The span of a composed node."""
        line, col = self.position(node.start_mark.index)
        end_line, end_col = self.position(node.end_mark.index)
        return Span(self.file, line, col, end_line, end_col)


def iter_paths(data: Any, path: Path_ = ()) -> Iterator[tuple[Path_, Any]]:
    """Every (path, value) pair of a plain-data tree, depth first."""
    yield path, data
    if isinstance(data, dict):
        for k, v in data.items():
            yield from iter_paths(v, (*path, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from iter_paths(v, (*path, i))
