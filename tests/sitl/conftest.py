"""Fixtures of the SITL suite: ArduPilot's SITL, and alligatr's simulated autopilot beside it.

A test against SITL asks for ``run_in_sitl`` (or ``sitl_probe``). Those fixtures skip the test
unless ``ALLIGATR_SITL`` names an executable ``arducopter`` and a private network namespace
can be made (``unshare -n``, or ``unshare -rn`` when not root): SITL listens on TCP 5760, 5762
and 5763 on every address, so it only ever runs inside one, with its client beside it. The
simulated autopilot (``sim_probe``, ``run_in_sim``) needs neither and runs everywhere.

Each run is one subprocess, ``[unshare -n] python tests/sitl/runner.py ...``: the runner brings
the namespace's loopback up, starts the autopilot in a temporary directory, runs the client,
stops the autopilot and exits with the client's status. Every run has a wall-clock limit; past
it the whole process group is sent SIGTERM, then SIGKILL. Temporary directories are removed.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
RUNNER = HERE / "runner.py"
PROBES = HERE / "probes.py"
HOME = "40.0,-105.0,1600,0"  # lat, lon, alt (m), heading: the simulated autopilot's pad
SITL_PORT = 5760
SITL_SPEEDUP = 5
SIM_SPEED = 10  # the simulated autopilot keeps 10x; timings are its time_boot_ms anyway
#: Probes that meet the autopilot while it boots get SITL's boot times (its IMUs agree at about
#: 20 s, its position at about 41 s): the simulated autopilot runs from the moment it listens,
#: and SITL only once its first client connects, so at the simulation's 5 s the boot would be
#: over before the probe's first message.
_SITL_BOOT = ("--start-up", "2", "--imu-settle", "20", "--ekf-ready", "41")
SIM_BOOT: dict[str, tuple[str, ...]] = {"arm_early": _SITL_BOOT, "prearm": _SITL_BOOT}
_GRACE_S = 5.0  # between SIGTERM and SIGKILL
_SLACK_S = 20.0  # the runner's own limit comes first; this one is for a runner that hangs


@dataclass(frozen=True)
class Sitl:
    """Where SITL is, and how to make the network namespace it runs in."""

    binary: Path
    defaults: Path
    unshare: tuple[str, ...]


@dataclass
class ProbeRun:
    """One probe (tests/sitl/probes.py) run against one autopilot."""

    name: str
    target: str  # "sitl" or "sim"
    returncode: int
    stdout: str
    stderr: str
    server_output: str
    events: list[dict[str, Any]] = field(default_factory=list)

    @property
    def outcome(self) -> dict[str, Any]:
        """The probe's last line: what it observed (empty if it printed none)."""
        for event in reversed(self.events):
            if event.get("ev") == "outcome":
                return event
        return {}

    def checked(self) -> dict[str, Any]:
        """The outcome, once the probe is known to have run to its end."""
        assert self.returncode == 0, self.explain()
        assert self.outcome, self.explain()
        assert "error" not in self.outcome, self.explain()
        return self.outcome

    def explain(self) -> str:
        """Everything worth seeing when a test about this run fails."""
        tail = "\n".join(self.server_output.splitlines()[-30:])
        return (f"probe {self.name} against {self.target}: exit {self.returncode}\n"
                f"--- stdout\n{self.stdout[-6000:]}\n--- stderr\n{self.stderr[-3000:]}\n"
                f"--- autopilot (last lines)\n{tail}")


def _netns_prefix() -> tuple[str, ...] | None:
    """The ``unshare`` command that makes a network namespace here, or None."""
    unshare = shutil.which("unshare")
    if unshare is None or shutil.which("ip") is None:
        return None
    tries = [(unshare, "-n"), (unshare, "-rn")]
    if os.geteuid() != 0:
        tries.reverse()
    for prefix in tries:
        try:
            done = subprocess.run([*prefix, "true"], capture_output=True, timeout=10,
                                  check=False)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if done.returncode == 0:
            return prefix
    return None


def find_sitl() -> Sitl | str:
    """SITL as ALLIGATR_SITL (and ALLIGATR_SITL_DEFAULTS) say, or why it cannot run."""
    name = os.environ.get("ALLIGATR_SITL", "")
    if not name:
        return "ALLIGATR_SITL is not set (the path of a SITL arducopter; tests/sitl/README.md)"
    binary = Path(name).expanduser()
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        return f"ALLIGATR_SITL={name} is not an executable file"
    defaults_name = os.environ.get("ALLIGATR_SITL_DEFAULTS")
    defaults = (Path(defaults_name).expanduser() if defaults_name else
                binary.resolve().parents[3] / "Tools/autotest/default_params/copter.parm")
    if not defaults.is_file():
        return (f"no SITL defaults at {defaults} (set ALLIGATR_SITL_DEFAULTS to "
                "Tools/autotest/default_params/copter.parm)")
    prefix = _netns_prefix()
    if prefix is None:
        return "cannot make a network namespace (unshare -n / unshare -rn) for SITL"
    return Sitl(binary, defaults, prefix)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _killpg(process: subprocess.Popen[str]) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            return
        try:
            process.wait(timeout=_GRACE_S)
            return
        except subprocess.TimeoutExpired:
            continue


def _run_with_server(server_argv: Sequence[str], client_argv: Sequence[str], *, port: int,
                     timeout_s: float, prefix: Sequence[str] = (), lo_up: bool = False,
                     env: Mapping[str, str] | None = None) -> tuple[int, str, str, str]:
    """One runner subprocess: the server, then the client; (rc, stdout, stderr, server log)."""
    workdir = tempfile.mkdtemp(prefix="alligatr-sitl-")
    log = Path(workdir) / "autopilot.out"
    argv = [*prefix, sys.executable, str(RUNNER), "--cwd", workdir, "--log", str(log),
            "--port", str(port), "--timeout", f"{timeout_s:g}"]
    if lo_up:
        argv.append("--lo-up")
    argv += [f"--server={arg}" for arg in server_argv]
    argv += ["--", *client_argv]
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    try:
        process = subprocess.Popen(argv, cwd=ROOT, env=full_env, stdin=subprocess.DEVNULL,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                   errors="replace", start_new_session=True)
        try:
            stdout, stderr = process.communicate(timeout=timeout_s + _SLACK_S)
        except subprocess.TimeoutExpired:
            _killpg(process)
            stdout, stderr = process.communicate()
            stderr += f"\n(killed: the run took more than {timeout_s + _SLACK_S:g} s)"
        finally:
            if process.poll() is None:
                _killpg(process)
        server_output = log.read_text(errors="replace") if log.exists() else ""
        return process.returncode, stdout, stderr, server_output
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


def _run_in_sitl(sitl: Sitl, client_argv: Sequence[str], speedup: float, timeout_s: float,
                env: Mapping[str, str] | None = None) -> tuple[int, str, str, str]:
    """Run ``client_argv`` beside a fresh SITL (TCP 5760) in a private network namespace.

    Returns (returncode, stdout, stderr, sitl_output): the client's status (124 when it ran
    out of ``timeout_s``, 125 when SITL did not come up), its output, and SITL's.
    """
    server = [str(sitl.binary), "--model", "+", "--speedup", f"{speedup:g}", "-w", "-I0",
              "--defaults", str(sitl.defaults), "--home", HOME]
    return _run_with_server(server, client_argv, port=SITL_PORT, timeout_s=timeout_s,
                            prefix=sitl.unshare, lo_up=True, env=env)


def alligatr_fsm_argv() -> list[str]:
    """The command line of ``alligatr-fsm`` in this Python environment."""
    script = Path(sys.executable).parent / "alligatr-fsm"
    if script.is_file():
        return [str(script)]
    found = shutil.which("alligatr-fsm")
    if found:
        return [found]
    return [sys.executable, "-c", "import sys; from alligatr.cli import main; sys.exit(main())"]


def run_in_sim(client_argv: Callable[[int], Sequence[str]], speed: float, timeout_s: float,
               env: Mapping[str, str] | None = None,
               extra: Sequence[str] = ()) -> tuple[int, str, str, str]:
    """Run a client beside ``alligatr-fsm autopilot`` on a free port of 127.0.0.1.

    ``client_argv(port)`` gives the client's command line for that port. Returns as
    :func:`_run_in_sitl` does (the last item the simulated autopilot's output).
    """
    for _ in range(3):  # a free port may be taken before the autopilot binds it: again
        port = _free_port()
        server = [*alligatr_fsm_argv(), "autopilot", "--listen", f"tcpin:127.0.0.1:{port}",
                  "--speed", f"{speed:g}", *extra]
        result = _run_with_server(server, client_argv(port), port=port, timeout_s=timeout_s,
                                  env=env)
        if result[0] != 125:
            return result
    return result


def _probe_run(name: str, target: str, result: tuple[int, str, str, str]) -> ProbeRun:
    rc, stdout, stderr, server_output = result
    events = []
    for line in stdout.splitlines():
        if line.startswith("{"):
            try:
                events.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return ProbeRun(name, target, rc, stdout, stderr, server_output, events)


def probe_argv(name: str, url: str, wall_timeout_s: float) -> list[str]:
    return [sys.executable, str(PROBES), name, "--connect", url,
            "--wall-timeout", f"{wall_timeout_s:g}"]


# -- fixtures -------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def sitl() -> Sitl:
    """SITL, or a skip saying why not (ALLIGATR_SITL unset or wrong, no namespaces)."""
    found = find_sitl()
    if isinstance(found, str):
        pytest.skip(found)
    return found


@pytest.fixture(scope="session")
def run_in_sitl(sitl: Sitl) -> Callable[..., tuple[int, str, str, str]]:
    """``run_in_sitl(client_argv, speedup, timeout_s, env=None)`` -> (rc, out, err, sitl).

    Runs ``client_argv`` beside a fresh SITL listening on tcp:127.0.0.1:5760, both in one
    private network namespace; skips the test when SITL cannot run (see :func:`find_sitl`).
    """

    def run(client_argv: Sequence[str], speedup: float, timeout_s: float,
            env: Mapping[str, str] | None = None) -> tuple[int, str, str, str]:
        return _run_in_sitl(sitl, client_argv, speedup, timeout_s, env)

    return run


@pytest.fixture(scope="session")
def sitl_probe(sitl: Sitl) -> Callable[[str], ProbeRun]:
    """``sitl_probe(name)``: the probe's run against a fresh SITL, once a session."""
    cache: dict[str, ProbeRun] = {}

    def probe(name: str) -> ProbeRun:
        if name not in cache:
            result = _run_in_sitl(sitl, probe_argv(name, f"tcp:127.0.0.1:{SITL_PORT}", 100.0),
                                 SITL_SPEEDUP, 120.0)
            cache[name] = _probe_run(name, "sitl", result)
        return cache[name]

    return probe


@pytest.fixture(scope="session")
def sim_probe() -> Callable[[str], ProbeRun]:
    """``sim_probe(name)``: the probe's run against ``alligatr-fsm autopilot``, once a session."""
    cache: dict[str, ProbeRun] = {}

    def probe(name: str) -> ProbeRun:
        if name not in cache:
            result = run_in_sim(lambda port: probe_argv(name, f"tcp:127.0.0.1:{port}", 20.0),
                                SIM_SPEED, 30.0, extra=SIM_BOOT.get(name, ()))
            cache[name] = _probe_run(name, "sim", result)
        return cache[name]

    return probe


@pytest.fixture(scope="session")
def alligatr_fsm() -> list[str]:
    """The command line of this environment's ``alligatr-fsm`` (run from the repository)."""
    return alligatr_fsm_argv()
