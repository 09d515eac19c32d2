"""Following a scalar's characters through its source, as PyYAML's scanner reads them.

These mirror PyYAML's scanner (``yaml.scanner.Scanner.scan_plain``, ``scan_flow_scalar``
and ``scan_block_scalar``) step for step, but keep the source index of every character
they produce. ``SourceMap.char_span`` trusts the result only if it reproduces the value
PyYAML scanned, so a rule followed wrongly costs precision, never a wrong position.
"""

from __future__ import annotations

import yaml

BREAKS = "\r\n\x85\u2028\u2029"
_END = "\0"  # what PyYAML's reader returns past the end of the text
_LINE_END = _END + BREAKS
_ESCAPES = yaml.scanner.Scanner.ESCAPE_REPLACEMENTS
_ESCAPE_CODES = yaml.scanner.Scanner.ESCAPE_CODES
_HEX = frozenset("0123456789ABCDEFabcdef")

_Chars = list[tuple[str, int]]


class _Cursor:
    """A read position in the text, with the column as PyYAML's reader counts it."""

    def __init__(self, text: str, index: int) -> None:
        self.text = text
        self.i = index
        # (The rarer breaks are looked for only on the line: the text may be a mebibyte.)
        line_start = max(text.rfind("\n", 0, index), text.rfind("\r", 0, index)) + 1
        line_start = max(line_start, *(text.rfind(c, line_start, index) + 1
                                       for c in "\x85\u2028\u2029"))
        self.column = sum(1 for c in text[line_start:index] if c != "\ufeff")

    def peek(self, ahead: int = 0) -> str:
        j = self.i + ahead
        return self.text[j] if j < len(self.text) else _END

    def at_break(self) -> bool:
        return self.peek() in BREAKS

    def forward(self, count: int = 1) -> None:
        for _ in range(count):
            if self.i >= len(self.text):
                raise IndexError("past the end of the text")
            ch = self.text[self.i]
            self.i += 1
            if ch in "\n\x85\u2028\u2029" or (ch == "\r" and self.peek() != "\n"):
                self.column = 0
            elif ch != "\ufeff":
                self.column += 1

    def line_break(self) -> tuple[str, int]:
        """Consume one line break: what it reads as ("" if none) and where it stands."""
        at = self.i
        ch = self.peek()
        if ch in "\r\n\x85":
            self.forward(2 if self.text.startswith("\r\n", at) else 1)
            return "\n", at
        if ch in "\u2028\u2029":
            self.forward()
            return ch, at
        return "", at


def scalar_chars(text: str, start: int, end: int, style: str, parent: int
                  ) -> tuple[_Chars, int]:
    """Each character of the scalar node spanning [start, end) with its index in ``text``.

    Returns the characters and the index just after the value (where an error at its end
    stands). ``parent`` is the start index of the enclosing collection, -1 at the top.

    Raises:
        ValueError: The text is not a scalar of ``style`` as PyYAML reads one.
        IndexError: The scalar runs past the end of the text.
    """
    cur = _Cursor(text, _skip_properties(text, start))
    out: _Chars = []
    if style in ("'", '"'):
        return out, _flow_chars(cur, style == '"', out)
    if style in ("|", ">"):
        return out, _block_chars(cur, style == ">", _indent_of(text, parent), out)
    if style:
        raise ValueError(f"unknown scalar style {style!r}")
    while cur.i < end:
        if cur.peek() == " " or cur.at_break():
            _fold(cur, " ", out)
        else:
            out.append((cur.peek(), cur.i))
            cur.forward()
    return out, end


def _skip_properties(text: str, index: int) -> int:
    """The index of the node itself, past any anchor (&name) and tag (!tag) before it."""
    cur = _Cursor(text, index)
    while cur.peek() in "&!":
        while cur.peek() not in " \t" + _LINE_END:
            cur.forward()
        while True:
            if cur.peek() in " \t":
                cur.forward()
            elif cur.peek() == "#":
                while cur.peek() not in _LINE_END:
                    cur.forward()
            elif cur.at_break():
                cur.line_break()
            else:
                break
    return cur.i


def _indent_of(text: str, parent: int) -> int:
    """The scanner's indentation inside the block collection starting at ``parent``."""
    if parent < 0:
        return -1
    return _Cursor(text, _skip_properties(text, parent)).column


def _fold(cur: _Cursor, blanks: str, out: _Chars) -> None:
    """Blanks and line breaks between two runs of text.

    As ``scan_plain_spaces`` and ``scan_flow_scalar_spaces``: blanks inside a line stay; a line
    break and the next line's indentation fold to one space, or to the empty lines' breaks if
    there are any.
    """
    first = cur.i
    while cur.peek() in blanks:
        cur.forward()
    if not cur.at_break():
        out.extend((cur.text[k], k) for k in range(first, cur.i))
        return
    line_break = cur.line_break()
    breaks = _breaks(cur, blanks)
    if line_break[0] != "\n":
        out.append(line_break)
    elif not breaks:
        out.append((" ", line_break[1]))
    out.extend(breaks)


def _breaks(cur: _Cursor, blanks: str) -> _Chars:
    """Empty lines after a line break: each reads as its break, indentation dropped."""
    found: _Chars = []
    while True:
        while cur.peek() in blanks:
            cur.forward()
        if not cur.at_break():
            return found
        found.append(cur.line_break())


def _flow_chars(cur: _Cursor, double: bool, out: _Chars) -> int:
    quote = cur.peek()
    if quote != ('"' if double else "'"):
        raise ValueError("not a quoted scalar")
    cur.forward()
    while True:
        ch = cur.peek()
        if ch == _END:
            raise ValueError("unterminated quoted scalar")
        if not double and ch == "'" and cur.peek(1) == "'":
            out.append(("'", cur.i))
            cur.forward(2)
        elif ch == quote:
            return cur.i
        elif ch in " \t" or cur.at_break():
            _fold(cur, " \t", out)
        elif double and ch == "\\":
            _escape(cur, out)
        else:
            out.append((ch, cur.i))
            cur.forward()


def _escape(cur: _Cursor, out: _Chars) -> None:
    at = cur.i
    cur.forward()
    ch = cur.peek()
    if ch in _ESCAPES:
        out.append((_ESCAPES[ch], at))
        cur.forward()
    elif ch in _ESCAPE_CODES:
        cur.forward()
        digits = cur.text[cur.i:cur.i + _ESCAPE_CODES[ch]]
        if len(digits) != _ESCAPE_CODES[ch] or not set(digits) <= _HEX:
            raise ValueError("bad escape")
        out.append((chr(int(digits, 16)), at))
        cur.forward(len(digits))
    elif cur.at_break():  # an escaped line break joins the lines
        cur.line_break()
        out.extend(_breaks(cur, " \t"))
    else:
        raise ValueError("unknown escape")


def _block_chars(cur: _Cursor, folded: bool, parent_indent: int, out: _Chars) -> int:
    if cur.peek() not in "|>":
        raise ValueError("not a block scalar")
    cur.forward()
    chomping: bool | None = None
    increment: int | None = None
    for _ in range(2):
        ch = cur.peek()
        if ch in "+-" and chomping is None:
            chomping = ch == "+"
            cur.forward()
        elif ch in "123456789" and increment is None:
            increment = int(ch)
            cur.forward()
    while cur.peek() == " ":
        cur.forward()
    if cur.peek() == "#":
        while cur.peek() not in _LINE_END:
            cur.forward()
    cur.line_break()
    min_indent = max(parent_indent + 1, 1)
    if increment is None:
        breaks: _Chars = []
        widest = 0
        while cur.peek() == " " or cur.at_break():
            if cur.peek() == " ":
                cur.forward()
                widest = max(widest, cur.column)
            else:
                breaks.append(cur.line_break())
        indent = max(min_indent, widest)
    else:
        indent = min_indent + increment - 1
        breaks = _block_breaks(cur, indent)
    line_break = ("", cur.i)
    while cur.column == indent and cur.peek() != _END:
        out.extend(breaks)
        leading_non_space = cur.peek() not in " \t"
        while cur.peek() not in _LINE_END:
            out.append((cur.peek(), cur.i))
            cur.forward()
        line_break = cur.line_break()
        breaks = _block_breaks(cur, indent)
        if cur.column != indent or cur.peek() == _END:
            break
        if folded and line_break[0] == "\n" and leading_non_space and cur.peek() not in " \t":
            if not breaks:
                out.append((" ", line_break[1]))
        elif line_break[0]:
            out.append(line_break)
    after = out[-1][1] + 1 if out else cur.i
    if chomping is not False and line_break[0]:
        out.append(line_break)
    if chomping is True:
        out.extend(breaks)
    return after


def _block_breaks(cur: _Cursor, indent: int) -> _Chars:
    """Empty lines inside a block scalar (``scan_block_scalar_breaks``)."""
    found: _Chars = []
    while cur.column < indent and cur.peek() == " ":
        cur.forward()
    while cur.at_break():
        found.append(cur.line_break())
        while cur.column < indent and cur.peek() == " ":
            cur.forward()
    return found
