"""Reading a mission file's text: bounded in size, never blocking, UTF-8 or a diagnostic."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from alligatr.errors import Diagnostic, Span

MAX_FILE_BYTES = 1 << 20


def _kind(mode: int) -> str:
    """What a file that is not a regular one is, for a message ("" for a regular file)."""
    for test, kind in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return ""


def _read_bounded(name: str, limit: int) -> bytes:
    """At most ``limit`` bytes of whatever ``name`` is; never blocks on a FIFO nobody writes."""
    fd = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)  # open did not wait for a writer; reads wait for data
        chunks, got = [], 0
        while got < limit:
            chunk = os.read(fd, min(1 << 16, limit - got))
            if not chunk:
                break
            chunks.append(chunk)
            got += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


def read_file(path: str | Path) -> tuple[str | None, list[Diagnostic]]:
    """Read a mission file's text, refusing what is too large, missing or not UTF-8.

    At most :data:`MAX_FILE_BYTES` and one more are read from anything (a symbolic link to
    ``/dev/zero``, a pipe), whatever its size says; a FIFO that nobody writes reads as empty.
    """
    name = str(path)
    if not name:
        return None, [Diagnostic("E001", "error", "the path is empty", Span("<empty path>", 1, 1),
                                 "name a mission file, such as missions/alligatr.yaml")]
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except OSError as exc:
        return None, [
            Diagnostic(
                "E001",
                "error",
                f"cannot read {name}: {exc.strerror or exc}",
                Span(name, 1, 1),
                "check the path; validate takes mission files such as missions/alligatr.yaml",
            )
        ]
    if stat.S_ISDIR(mode):
        return None, [
            Diagnostic("E001", "error", f"{name} is a directory", Span(name, 1, 1),
                       f"name the mission files inside it, such as {name.rstrip('/')}/*.yaml")
        ]
    kind = _kind(mode)
    try:
        raw = _read_bounded(name, MAX_FILE_BYTES + 1)
    except OSError as exc:
        return None, [
            Diagnostic("E001", "error", f"cannot read {name}: {exc.strerror or exc}",
                       Span(name, 1, 1), "check the file's permissions")
        ]
    if kind and not raw:
        return None, [Diagnostic("E001", "error", f"{name} is {kind} and nothing was written to "
                                 "it", Span(name, 1, 1), "give the mission file itself")]
    if len(raw) > MAX_FILE_BYTES:
        what = f"{name} is {kind} and gave" if kind else "file is"
        return None, [
            Diagnostic(
                "E002",
                "error",
                f"{what} more than {MAX_FILE_BYTES} bytes; mission files are limited to "
                f"{MAX_FILE_BYTES} bytes",
                Span(name, 1, 1),
                "a mission this large is almost certainly not a mission file",
            )
        ]
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        line_start = raw.rfind(b"\n", 0, exc.start) + 1
        col = len(raw[line_start:exc.start].decode("utf-8", errors="replace")) + 1
        return None, [
            Diagnostic("E003", "error", f"byte 0x{raw[exc.start]:02x} is not valid UTF-8",
                       Span(name, line, col), "save the file as UTF-8")
        ]
    return text, []
