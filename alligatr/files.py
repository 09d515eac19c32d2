"""Writing a command's output file without destroying what is there.

Every command that writes a file (``graph -o``, and the recorder and reports to come) writes
through :func:`write_file`:

- a regular file is replaced whole or not at all (written beside it and renamed over it), and
  keeps its mode; one with other hard links is rewritten in place, so the links still share it;
- a device, a FIFO or a socket is opened and written as it is (``-o /dev/stdout``, ``-o
  /dev/null``), never replaced by a regular file;
- a symbolic link is followed: what it points to is written by these rules, and the link stays;
- a directory is refused, and so is any of the command's inputs (``graph m.yaml -o m.yaml``);
- nothing is left behind when it fails (no temporary file).
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path

from alligatr.errors import OutputError

__all__ = ["OutputError", "write_file"]


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def write_file(path: str | Path, data: bytes, *, inputs: Iterable[str | Path] = ()) -> None:
    """Write ``data`` to ``path`` by the rules of this module.

    Raises:
        OutputError: ``path`` is a directory or one of ``inputs``, or the system refused.
    """
    target = Path(path)
    for source in inputs:
        if _same_file(target, Path(source)):
            raise OutputError(f"{path} is {source}, the input: not overwriting it (name "
                              "another output file)")
    real = Path(os.path.realpath(target))  # a symbolic link: what it points to
    try:
        st: os.stat_result | None = real.stat()
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    try:
        if st is not None and stat.S_ISDIR(st.st_mode):
            raise OutputError(f"cannot write {path}: it is a directory")
        if st is not None and not stat.S_ISREG(st.st_mode):
            with open(real, "wb") as f:  # a device or a FIFO: as it is
                f.write(data)
            return
        if st is not None and st.st_nlink > 1:
            with open(real, "r+b") as f:  # its other names must still see it
                f.truncate(0)
                f.write(data)
            return
        _replace(real, data, None if st is None else stat.S_IMODE(st.st_mode))
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc


def _replace(real: Path, data: bytes, mode: int | None) -> None:
    """Write beside ``real`` and rename over it; the temporary file never outlives a failure."""
    fd, tmp = tempfile.mkstemp(dir=real.parent, prefix=f".{real.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        if mode is None:  # a new file: the usual mode, as open() would give it
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        os.replace(tmp, real)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
