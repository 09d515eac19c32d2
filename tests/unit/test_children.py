"""tests/children.py: the tests' children meet signals as from a terminal, and always end."""

from __future__ import annotations

import signal
import subprocess
import sys

from children import default_signals, stop

# A child that says which signals it ignores, then waits to be stopped.
REPORTS = ("import signal, sys, time\n"
           "print(signal.getsignal(signal.SIGINT) is signal.SIG_IGN,"
           " signal.getsignal(signal.SIGHUP) is signal.SIG_IGN, flush=True)\n"
           "time.sleep(60)\n")


def _ignoring() -> None:  # as nohup, or a shell's background job, starts a process
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)


def test_a_child_started_with_default_signals_does_not_inherit_ignored_ones() -> None:
    def nohup_then_defaults() -> None:
        _ignoring()
        default_signals()
    with subprocess.Popen([sys.executable, "-c", REPORTS], stdout=subprocess.PIPE, text=True,
                          preexec_fn=nohup_then_defaults) as child:
        assert child.stdout is not None
        assert child.stdout.readline().split() == ["False", "False"]
        assert stop(child, grace_s=5.0) == -signal.SIGINT  # the first signal was enough


def test_stop_escalates_to_sigkill_for_a_child_that_ignores_everything_else() -> None:
    stubborn = ("import signal, time\n"
                "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
                "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
                "print('ready', flush=True)\n"
                "time.sleep(60)\n")
    with subprocess.Popen([sys.executable, "-c", stubborn], stdout=subprocess.PIPE,
                          text=True) as child:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
        assert stop(child, grace_s=0.5) == -signal.SIGKILL
