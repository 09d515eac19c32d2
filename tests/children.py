"""Child processes the tests start and stop: with known signal dispositions, never for ever.

A process inherits the signals its parent ignores (``nohup``, a shell's background job, some
CI runners start with SIGINT or SIGHUP ignored). A test that signals its child starts the child
with :func:`default_signals`, so the child meets the signal as it would from a terminal, and
stops it with :func:`stop`, which escalates (the test's signal, then SIGTERM, then SIGKILL),
each step bounded, so no test waits for a child that does not die.
"""

from __future__ import annotations

import signal
import subprocess

_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGHUP", "SIGTERM")
                 if hasattr(signal, name))


def default_signals() -> None:
    """``preexec_fn``: the child starts with SIGINT, SIGHUP and SIGTERM at their defaults."""
    for number in _SIGNALS:
        signal.signal(number, signal.SIG_DFL)


def stop(process: subprocess.Popen[str] | subprocess.Popen[bytes],
         first: int = signal.SIGINT, grace_s: float = 10.0) -> int | None:
    """Signal ``process`` with ``first``, then SIGTERM, then SIGKILL, until it ends.

    Each step waits at most ``grace_s`` (SIGKILL 5 s). Returns its exit status (the first
    signal's outcome when that was enough), or None if even SIGKILL did not end it.
    """
    for number, wait_s in ((first, grace_s), (signal.SIGTERM, grace_s), (signal.SIGKILL, 5.0)):
        if process.poll() is not None:
            break
        try:
            process.send_signal(number)
            process.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            continue
        except ProcessLookupError:
            break
    return process.poll()
