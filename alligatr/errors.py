"""Typed errors and the located diagnostics a person reads.

Every problem with a mission file is a :class:`Diagnostic`: a code, a severity, a message, a
source span and a hint. The loader and the checks collect them all rather than stopping at the
first; :class:`MissionError` carries the collection when a caller asks for a mission that has
errors. Only the CLI prints them.
"""

from __future__ import annotations

import signal
import threading
from dataclasses import dataclass, field
from typing import Literal

Severity = Literal["error", "warning"]


@dataclass(frozen=True, order=True)
class Span:
    """A place in a source file: 1-based line and column, as editors count them.

    ``end_line`` and ``end_col`` (exclusive) are set where the extent is known.
    """

    file: str
    line: int
    col: int
    end_line: int | None = None
    end_col: int | None = None

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"

    def shifted(self, chars: int) -> Span:
        """The span ``chars`` characters further right on the same line."""
        return Span(self.file, self.line, self.col + chars)


@dataclass(frozen=True)
class Related:
    """A second place that explains a diagnostic (the first of two duplicate keys, say)."""

    span: Span
    message: str


@dataclass(frozen=True)
class Diagnostic:
    """One problem found in a mission file.

    Attributes:
        code: A stable identifier such as ``E203``; ``docs/diagnostics.md`` lists them all.
        severity: ``error`` makes the mission invalid; ``warning`` does not, unless ``--strict``.
        message: What is wrong, in one sentence without a trailing full stop.
        span: Where it is, or None for problems with the file as a whole.
        hint: How to fix it, in one line.
        related: Other places worth showing.
        details: A traceback behind the problem (a plugin that failed), shown with --debug.
        phase: The phase it is about, where repeats of it are counted per phase (W302): the
            command line shows a few of each code, and of each code and phase, and counts the
            rest.
    """

    code: str
    severity: Severity
    message: str
    span: Span | None = None
    hint: str | None = None
    related: tuple[Related, ...] = field(default=())
    details: str | None = field(default=None, compare=False)
    phase: str | None = field(default=None, compare=False)

    def format(self, *, debug: bool = False) -> str:
        """The diagnostic as a compiler prints it: ``FILE:LINE:COL: error[CODE]: message``.

        With ``debug``, the underlying traceback (for plugin failures) follows.
        """
        where = f"{self.span}: " if self.span else ""
        lines = [f"{where}{self.severity}[{self.code}]: {self.message}"]
        for rel in self.related:
            lines.append(f"  note: {rel.span}: {rel.message}")
        if self.hint:
            lines.append(f"  hint: {self.hint}")
        if debug and self.details:
            lines.extend("  | " + line for line in self.details.rstrip().splitlines())
        return "\n".join(lines)

    def as_json(self) -> dict[str, object]:
        """A JSON-ready dictionary with file, line, column, code, severity, message and hint."""
        out: dict[str, object] = {
            "file": self.span.file if self.span else None,
            "line": self.span.line if self.span else None,
            "column": self.span.col if self.span else None,
            "code": self.code,
            "severity": self.severity,
            "message": self.message,
            "hint": self.hint,
        }
        if self.span and self.span.end_col is not None:
            out["end_line"] = self.span.end_line
            out["end_column"] = self.span.end_col
        if self.related:
            out["related"] = [
                {
                    "file": r.span.file,
                    "line": r.span.line,
                    "column": r.span.col,
                    "message": r.message,
                }
                for r in self.related
            ]
        return out


def sort_key(d: Diagnostic) -> tuple[str, int, int, str]:
    """Order diagnostics by file, line, column and code, as a reader scans a file."""
    if d.span is None:
        return ("", 0, 0, d.code)
    return (d.span.file, d.span.line, d.span.col, d.code)


class AlligatrError(Exception):
    """The base of every error alligatr raises on purpose."""


class MissionError(AlligatrError):
    """A mission file has errors; ``diagnostics`` holds every one found."""

    def __init__(self, diagnostics: list[Diagnostic]) -> None:
        self.diagnostics = diagnostics
        errors = [d for d in diagnostics if d.severity == "error"]
        first = errors[0].format().splitlines()[0] if errors else "mission is invalid"
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        super().__init__(first + more)


class GuardError(AlligatrError):
    """A guard failed to compile.

    Raised by :func:`alligatr.mission.guards.compile_guard`; the loader turns it into a
    diagnostic at the guard's place in the mission file.

    Attributes:
        code: The diagnostic code (``E300`` to ``E307``).
        message: What is wrong.
        hint: How to fix it.
        offset: 0-based character offset into the guard's text where the problem starts.
    """

    def __init__(self, code: str, message: str, hint: str, offset: int = 0) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.hint = hint
        self.offset = offset


class PluginError(AlligatrError):
    """A plugin could not be found, loaded, built or run.

    Attributes:
        kind: The entry-point group's short name (``motions``, ``detectors`` ...).
        name: The name the mission used.
        distribution: The distribution that offers it, when known.
        details: The traceback text of the underlying failure, shown with ``--debug``.
    """

    def __init__(
        self,
        message: str,
        *,
        kind: str,
        name: str,
        distribution: str | None = None,
        details: str | None = None,
    ) -> None:
        super().__init__(message)
        self.kind = kind
        self.name = name
        self.distribution = distribution
        self.details = details


class VehicleError(AlligatrError):
    """A vehicle refused or failed a request; the message says what was asked and the answer."""


class CalibrationError(AlligatrError, ValueError):
    """A calibration could not be read, written or computed; the message says which and why.

    Raised by :mod:`alligatr.perception.camera` (reading, writing and computing calibrations).
    A ``ValueError`` too, as it has always been: a calibration whose values make no camera is
    a bad value, and a caller may catch it as one.
    """


class CaptureError(AlligatrError):
    """A camera, video file, stream or pipeline would not open; the message says how to fix it."""


class OutputError(AlligatrError):
    """A command's output cannot be written there; the message says why, in one line.

    Raised by :func:`alligatr.files.write_file`, which re-exports it.
    """


# A ValueError too: callers that resolve quantities (the run's plugin parameters, the
# operator's prompt) catch ValueError, and a bad quantity is a bad value.
class UnitError(AlligatrError, ValueError):
    """A quantity could not be read; ``hint`` says how to write it.

    Raised by :func:`alligatr.units.parse_quantity`, which re-exports it.
    """

    def __init__(self, message: str, hint: str) -> None:
        super().__init__(message)
        self.message = message
        self.hint = hint


# -- diagrams (alligatr.graph)


class GraphvizMissing(AlligatrError, RuntimeError):
    """Graphviz's ``dot`` is not installed, so DOT cannot be turned into an image.

    Raised by :func:`alligatr.graph.render`. A ``RuntimeError`` too, as it was before it
    joined this hierarchy.
    """

    HINT = ("install it with apt-get install graphviz (Debian, Ubuntu, Jetson), "
            "brew install graphviz (macOS) or choco install graphviz (Windows); "
            ".dot and --format mermaid work without it")


#: How long a fault's one-line description may be in a run's log.
FAULT_TEXT_LIMIT = 160


def describe_exception(exc: BaseException, limit: int = 200) -> str:
    """``Type: message`` on one line, cut to ``limit`` characters (for a plugin's failure)."""
    text = " ".join(str(exc).split())
    name = type(exc).__name__
    # jsonschema wraps referencing's errors in a private class whose text names the real one.
    described = text if name.startswith("_") and text else f"{name}: {text}"
    described = described.rstrip(": ")
    return described if len(described) <= limit else described[:limit - 3] + "..."


class Interrupted(KeyboardInterrupt):
    """The operator's Ctrl-C, or a termination signal: the run's own interrupt.

    Raised by the signal handlers :func:`interrupt_on` installs. A plugin's code may raise
    ``KeyboardInterrupt`` or ``SystemExit`` itself; neither ends a run (see :func:`ours`).
    """


_HANDLING = threading.Event()  # alligatr's handlers are installed: every real one is ours


def _raise_interrupted(signum: int, frame: object) -> None:
    raise Interrupted(signal.Signals(signum).name)


def interrupt_on() -> dict[int, object]:
    """Raise :class:`Interrupted` on SIGINT (unless it is ignored); the handlers it replaced.

    Only from the main thread (elsewhere nothing is installed). Give the result to
    :func:`interrupt_off` to put them back.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    saved: dict[int, object] = {}
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        saved[signal.SIGINT] = signal.signal(signal.SIGINT, _raise_interrupted)
    _HANDLING.set()  # (with SIGINT ignored nothing interrupts: every KeyboardInterrupt is a fault)
    return saved


def interrupt_off(saved: dict[int, object]) -> None:
    """Put back the handlers :func:`interrupt_on` replaced."""
    for number, handler in saved.items():
        signal.signal(number, handler)  # type: ignore[arg-type]
    _HANDLING.clear()


def handling_interrupts(active: bool) -> None:
    """Say that alligatr's own handlers (raising :class:`Interrupted`) are, or are not, in place."""
    if active:
        _HANDLING.set()
    else:
        _HANDLING.clear()


def plugins_fault(exc: BaseException) -> bool:
    """Whether ``exc``, out of a plugin's code, is the plugin's fault, to contain.

    Everything is (``SystemExit`` and a ``KeyboardInterrupt`` the plugin raised included) but
    the run's own interrupt: an :class:`Interrupted`, or, where alligatr's handlers are not
    in place (a library caller's own program), any ``KeyboardInterrupt``, which may be the
    user's Ctrl-C.
    """
    if isinstance(exc, Interrupted):
        return False
    if isinstance(exc, KeyboardInterrupt):
        return _HANDLING.is_set()
    return not isinstance(exc, (MemoryError, GeneratorExit))
