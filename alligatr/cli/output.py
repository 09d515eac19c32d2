"""What the commands share: exit codes, a guarded stdout, diagnostics as a compiler prints them.

Exit codes: 0 success, 1 the input is invalid (or a command failed, such as a mission that did
not complete), 2 usage error, 3 an internal error (a bug in alligatr: please report it with the
``--debug`` output), 130 interrupted (Ctrl-C; ``run`` still prints its summary).
"""

from __future__ import annotations

import contextlib
import sys
from collections import Counter
from collections.abc import Callable, Sequence
from typing import TextIO, cast

from alligatr.errors import Diagnostic

EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # Ctrl-C, as shells report SIGINT
# Diagnostics printed of one code, or for W302 of one code and phase (and then of one code).
SHOWN_PER_KIND, SHOWN_PER_CODE = 5, 20


def usage(command: str, message: str, err: TextIO) -> int:
    """Say what is wrong with ``command``'s options, on ``err``; returns :data:`EXIT_USAGE`."""
    print(f"alligatr-fsm {command}: {message}", file=err)
    return EXIT_USAGE


def guarded(command: str, body: Callable[[TextIO], int]) -> int:
    """A command other than run, with its stdout guarded (see :class:`Output`).

    ``body`` is the command, given the guarded stdout (``print()`` without a file reaches the
    same guard); returns its exit code, or :data:`EXIT_INVALID` when its output was lost.
    """
    real = sys.stdout
    out = Output(real, sys.stderr, command)
    stream = cast(TextIO, out)
    sys.stdout = stream  # print() without a file: the same guard
    try:
        code = body(stream)
        out.flush()
        return out.lost(code)
    finally:
        sys.stdout = real


class Output:
    """A command's stdout: a closed pipe or a full disk drops the output, never the work.

    For ``run``, the first failure is said once on stderr, the rest of the output is counted
    and dropped, and the run's exit status stays its own: a broken log pipe must not end a
    flight. For the other commands, whose output is what they are for, a reader that stops
    reading (``validate ... | head -1``) is no failure and is not told: the exit status is
    still the command's own verdict; any other failure (a full disk) is told, and a command
    that would have succeeded exits :data:`EXIT_INVALID`, since its output was lost. Either
    way the file descriptor is then pointed at the null device, so nothing fails at exit.
    """

    def __init__(self, stream: TextIO, err: TextIO, command: str = "run") -> None:
        self._stream, self._err = stream, err
        self.command = command
        self.failed = ""
        self.reader_left = False  # the failure was a pipe whose reader closed it
        self.dropped = 0  # lines
        self.buffer = Bytes(self)

    def lost(self, code: int) -> int:
        """The exit code for a command that would exit with ``code``."""
        if self.failed and not self.reader_left and self.command != "run":
            return code or EXIT_INVALID
        return code

    def isatty(self) -> bool:
        """Whether the stream is a terminal (False once it cannot say)."""
        try:
            return self._stream.isatty()
        except (OSError, ValueError):
            return False

    def write(self, text: str) -> int:
        """Write ``text``; after a failure, count its lines as dropped instead."""
        if not self.failed:
            try:
                return self._stream.write(text)
            except (OSError, ValueError) as exc:
                self._fail(exc)
        self.dropped += text.count("\n")
        return len(text)

    def flush(self) -> None:
        """Flush the stream, unless it has failed."""
        if not self.failed:
            try:
                self._stream.flush()
            except (OSError, ValueError) as exc:
                self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        import os

        self.failed = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        self.reader_left = isinstance(exc, BrokenPipeError)
        with contextlib.suppress(OSError, ValueError):
            if self.command == "run":
                print(f"alligatr-fsm run: stdout failed ({self.failed}): the run goes on, its "
                      "output dropped", file=self._err, flush=True)
            elif not self.reader_left:
                print(f"alligatr-fsm {self.command}: stdout failed ({self.failed}): the output "
                      "is lost", file=self._err, flush=True)
        try:  # what is still buffered goes nowhere, instead of failing again at exit
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, self._stream.fileno())
            os.close(null)
        except (OSError, ValueError, AttributeError):
            pass

    def close(self) -> None:
        """Flush; say how much a run dropped, if anything."""
        self.flush()
        if self.failed and self.command == "run":
            with contextlib.suppress(OSError, ValueError):
                print(f"alligatr-fsm run: {self.dropped} lines of output dropped after stdout "
                      "failed", file=self._err, flush=True)


class Bytes:
    """The binary side of an :class:`Output` (``graph --format png`` writes bytes)."""

    def __init__(self, text: Output) -> None:
        self._text = text

    def write(self, data: bytes) -> int:
        """Write ``data`` after the text written so far; nothing once the stream has failed."""
        if not self._text.failed:
            try:
                self._text._stream.flush()
                return self._text._stream.buffer.write(data)
            except (OSError, ValueError) as exc:
                self._text._fail(exc)
        return len(data)


def print_diagnostics(file: str, diagnostics: Sequence[Diagnostic], out: TextIO, *,
                       debug: bool, strict: bool = False) -> None:
    """Print one file's diagnostics as a compiler does: a few of each code, the rest counted.

    A generated mission can hold thousands of one mistake. So :data:`SHOWN_PER_KIND` of each
    code are printed, or of each code and phase for the diagnostics counted per phase (W302,
    and then :data:`SHOWN_PER_CODE` in all); one line at the end counts the rest of each code.
    The file's summary, the exit code and ``--format json`` still count every one. With
    ``strict``, warnings are printed as the errors they count as.
    """
    per_kind: Counter[tuple[str, str | None]] = Counter()
    per_code: Counter[str] = Counter()
    hidden: dict[str, Counter[str | None]] = {}
    severity: dict[str, str] = {}
    for d in diagnostics:
        per_kind[d.code, d.phase] += 1
        if per_kind[d.code, d.phase] > SHOWN_PER_KIND or per_code[d.code] == SHOWN_PER_CODE:
            hidden.setdefault(d.code, Counter())[d.phase] += 1
            severity.setdefault(d.code, "error" if strict else d.severity)
            continue
        per_code[d.code] += 1
        text = d.format(debug=debug)
        if strict and d.severity == "warning":
            text = text.replace(f"warning[{d.code}]", f"error[{d.code}]", 1)
        print(text, file=out)
    for code, phases in hidden.items():
        named = [p for p in phases if p is not None]
        where = (f", in phase {named[0]!r}" if len(phases) == 1 and named
                 else f", in {len(named)} phases" if named else "")
        print(f"{file}: {sum(phases.values())} more {severity[code]}[{code}] not shown{where} "
              "(validate --format json lists every one)", file=out)


def shown(text: str) -> str:
    """``text`` with its control and format characters (but newlines) written as escapes.

    A mission's description or names reach a terminal as they are: an ESC sequence there would
    clear the screen or retitle the window, a U+202E reorder what follows.
    """
    import unicodedata

    return "".join(c if c == "\n" or unicodedata.category(c) not in ("Cc", "Cf")
                   else c.encode("unicode_escape").decode("ascii") for c in text)


class Shown:
    """A text stream that writes through :func:`shown`."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        """Write ``text`` with its control and format characters escaped."""
        self._stream.write(shown(text))
        return len(text)

    def flush(self) -> None:
        """Flush the stream."""
        self._stream.flush()
