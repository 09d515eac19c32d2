"""Run an autopilot (SITL or the simulated one) and one client against it, then stop both.

    python tests/sitl/runner.py [--lo-up] --cwd DIR --log FILE --port PORT --timeout S \
        --server ARG ... -- CLIENT ARG ...

Meant to be the program of ``unshare -n`` (a private network namespace: SITL listens on TCP
5760, 5762 and 5763 on all addresses), so it can bring the namespace's loopback up
(``--lo-up``) before it starts the server. The server (``--server``, its argv given one
``--server ARG`` at a time) runs in ``--cwd`` with its output in ``--log``; once it listens on
``--port`` the client runs, its output this program's own. When the client ends (or after
``--timeout`` seconds, when it is killed), the server is stopped: SIGTERM, then SIGKILL.

Exit status: the client's; 124 when the client ran out of time; 125 when the server did not
come up (its log says why). Both children die with this program (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import argparse
import ctypes
import signal
import subprocess
import sys
import time
from collections.abc import Sequence

EXIT_TIMEOUT = 124
EXIT_NO_SERVER = 125
_PR_SET_PDEATHSIG = 1
_TCP_LISTEN = "0A"


def _die_with_parent() -> None:
    """Run in the child before exec: SIGKILL it when this runner dies (Linux only)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def listening(port: int) -> bool:
    """Something in this network namespace listens on TCP ``port`` (from /proc/net/tcp*)."""
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            with open(table) as f:
                next(f, None)
                for line in f:
                    fields = line.split()
                    if (len(fields) > 3 and fields[3] == _TCP_LISTEN
                            and int(fields[1].rsplit(":", 1)[1], 16) == port):
                        return True
        except OSError:
            continue
    return False


def stop(process: subprocess.Popen[bytes], grace_s: float = 5.0) -> None:
    """SIGTERM, then SIGKILL after ``grace_s``; waits for the process."""
    if process.poll() is not None:
        return
    process.terminate()
    try:
        process.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if "--" not in args:
        print("runner: usage: runner.py OPTIONS -- CLIENT ARG ...", file=sys.stderr)
        return 2
    split = args.index("--")
    parser = argparse.ArgumentParser(prog="runner.py")
    parser.add_argument("--lo-up", action="store_true")
    parser.add_argument("--cwd", required=True)
    parser.add_argument("--log", required=True)
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--timeout", type=float, required=True)
    parser.add_argument("--ready-timeout", type=float, default=30.0)
    parser.add_argument("--server", action="append", required=True)
    options = parser.parse_args(args[:split])
    client_argv = args[split + 1:]
    if not client_argv:
        print("runner: no client after --", file=sys.stderr)
        return 2
    deadline = time.monotonic() + options.timeout

    if options.lo_up:
        done = subprocess.run(["ip", "link", "set", "lo", "up"], capture_output=True,
                              timeout=10, check=False)
        if done.returncode != 0:
            print(f"runner: ip link set lo up: {done.stderr.decode(errors='replace')}",
                  file=sys.stderr)
            return EXIT_NO_SERVER

    with open(options.log, "wb") as log:
        server = subprocess.Popen(options.server, cwd=options.cwd, stdin=subprocess.DEVNULL,
                                  stdout=log, stderr=subprocess.STDOUT,
                                  preexec_fn=_die_with_parent)
        try:
            ready_by = min(deadline, time.monotonic() + options.ready_timeout)
            while not listening(options.port):
                if server.poll() is not None or time.monotonic() > ready_by:
                    print(f"runner: the server is not listening on port {options.port} "
                          f"(exit status {server.poll()})", file=sys.stderr)
                    return EXIT_NO_SERVER
                time.sleep(0.05)
            client = subprocess.Popen(client_argv, stdin=subprocess.DEVNULL,
                                      preexec_fn=_die_with_parent)
            try:
                return client.wait(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                print(f"runner: the client ran out of time ({options.timeout:g} s)",
                      file=sys.stderr)
                return EXIT_TIMEOUT
            finally:
                stop(client)
        finally:
            stop(server)


if __name__ == "__main__":
    # SIGTERM (the test's timeout) unwinds through the finally clauses that stop the children.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(EXIT_TIMEOUT))
    sys.exit(main())
