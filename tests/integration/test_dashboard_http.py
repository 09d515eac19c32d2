"""The dashboard's server over real sockets: the page, the pushed frames, the controls.

``alligatr-fsm run ... --dashboard 127.0.0.1:0`` runs in a subprocess (port 0: the one it
prints), and the tests speak HTTP to it as a browser would: the page and its assets, the
frames pushed as server-sent events, the operator's commands through the same inbox as the
terminal's, the token when it listens beyond loopback, and every bad request answered with a
4xx and a reason while the run flies on. ``alligatr-fsm dashboard FLIGHT`` serves a recorded
flight's frames by index.
"""

from __future__ import annotations

import contextlib
import http.client
import json
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from alligatr.flightdata.reader import read_flight
from alligatr.flightdata.recorder import Recorder
from alligatr.run import Run, RunOptions
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "alligatr.yaml"
CLI = [sys.executable, "-m", "alligatr.cli"]


class Served:
    """A subprocess serving a dashboard, and what it printed."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen([*CLI, *args], cwd=ROOT, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
        self.lines: list[str] = []
        self.stderr = ""
        self._url = threading.Event()
        self.url = ""
        self.token: str | None = None
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if not self._url.wait(60):
            self.proc.kill()
            self.wait(10)
            pytest.fail(f"no dashboard address printed: {self.lines} {self.stderr}")

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)
            token = re.search(r"dashboard token \(the controls ask for it\): (\S+)", line)
            if token:
                self.token = token.group(1)
            found = re.search(r"(http://\S+/)", line)
            if found and not self.url:
                self.url = found.group(1)
                # the token, when there is one, is the next line
                if "0.0.0.0" not in line:
                    self._url.set()
            if self.token:
                self._url.set()

    def get(self, path: str) -> tuple[int, bytes, dict[str, str]]:
        try:
            with urllib.request.urlopen(self.url + path.lstrip("/"), timeout=20) as r:
                return r.status, r.read(), dict(r.headers)
        except urllib.error.HTTPError as exc:
            return exc.code, exc.read(), dict(exc.headers)

    def post(self, path: str, body: bytes, headers: dict[str, str] | None = None
             ) -> tuple[int, dict]:
        request = urllib.request.Request(self.url + path.lstrip("/"), data=body,
                                         headers=headers or {}, method="POST")
        try:
            with urllib.request.urlopen(request, timeout=30) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as exc:
            body = exc.read()
            try:
                return exc.code, json.loads(body)
            except ValueError:  # (aiohttp's own refusals are text)
                return exc.code, {"text": body.decode()}

    def command(self, name: str, token: str | None = None, **extra: object) -> tuple[int, dict]:
        headers = {"Content-Type": "application/json"}
        if token:
            headers["Authorization"] = f"Bearer {token}"
        return self.post("/api/command", json.dumps({"command": name, **extra}).encode(),
                         headers)

    def frame(self) -> dict:
        status, body, _ = self.get("/api/frame")
        assert status == 200
        return json.loads(body)

    def wait(self, timeout_s: float) -> int:
        """The exit code, once the process has ended; its pipes closed."""
        code = self.proc.wait(timeout_s)
        self._reader.join(10)
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None:
                pipe.close()
        if self.proc.stderr is not None and not self.proc.stderr.closed:
            self.stderr = self.proc.stderr.read()
            self.proc.stderr.close()
        return code

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.wait(10)


@contextlib.contextmanager
def serving(*extra: str) -> Iterator[Served]:
    """``alligatr-fsm run`` of the reference mission, unrecorded, with ``extra`` options."""
    served = Served(["run", str(MISSION), "--no-record", *extra])
    try:
        yield served
    finally:
        served.stop()


@pytest.fixture
def waiting() -> Iterator[Served]:
    """A run waiting for the operator's start, its dashboard on loopback."""
    # ten times real time: a mission started here lasts long enough for what follows
    with serving("--wait-start", "--speed", "10", "--dashboard", "127.0.0.1:0") as served:
        yield served


def _wait(condition, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"still not so after {timeout_s} s")
        time.sleep(0.05)


def test_the_page_and_its_assets_come_from_the_program_itself(waiting):
    status, page, headers = waiting.get("/")
    assert status == 200
    assert headers["Content-Type"].startswith("text/html")
    html = page.decode()
    for src in re.findall(r'(?:src|href)="([^"]+)"', html):
        assert src.startswith("/static/"), src  # nothing from the internet
        status, body, _ = waiting.get(src)
        assert status == 200
        assert body
    script = waiting.get("/static/app.js")[1].decode()
    assert "http://" not in script
    assert "https://" not in script


def test_the_layout_says_the_field_the_phases_and_the_diagram(waiting):
    status, body, _ = waiting.get("/api/layout")
    assert status == 200
    layout = json.loads(body)
    assert layout["mode"] == "live"
    assert layout["controls"] is True
    assert layout["token_required"] is False
    assert layout["field"]["width_m"] == pytest.approx(45.72)
    assert [p["name"] for p in layout["phases"]][:3] == ["takeoff", "boundary", "search"]
    assert layout["diagram_svg"].startswith("<svg")
    assert "<title>coarse</title>" in layout["diagram_svg"]


@pytest.mark.parametrize(("path", "status"), [
    ("/static/../pyproject.toml", 404), ("/static/secret.txt", 404), ("/nothing", 404),
    ("/api/timeline", 200), ("/api/frame?i=banana", 200),  # (live: the latest frame)
])
def test_paths_outside_the_page_are_not_found(waiting, path, status):
    assert waiting.get(path)[0] == status


def test_a_get_on_the_command_route_is_refused(waiting):
    assert waiting.get("/api/command")[0] == 405


@pytest.mark.parametrize(("body", "headers", "status", "words"), [
    (b"{", {"Content-Type": "application/json"}, 400, "not JSON"),
    (b"[1, 2]", {"Content-Type": "application/json"}, 400, '{"command": NAME}'),
    (b'{"command": 7}', {"Content-Type": "application/json"}, 400, '{"command": NAME}'),
    (b'{"command": "fly away"}', {"Content-Type": "application/json"}, 400,
     "unknown command 'fly away'"),
    (b'{"command": "abort"}', {"Content-Type": "application/json"}, 400, '"confirm": true'),
    (b'{"command": "hover"}', {"Content-Type": "text/plain"}, 415, "as JSON"),
    (b'{"command": "hover"}', {}, 415, "as JSON"),
])
def test_bad_commands_get_a_4xx_with_the_reason_and_the_run_flies_on(waiting, body, headers,
                                                                     status, words):
    got, reply = waiting.post("/api/command", body, headers)
    assert got == status
    assert reply["accepted"] is False
    assert words in reply["outcome"]
    assert waiting.proc.poll() is None
    assert waiting.get("/api/frame")[0] == 200


@pytest.mark.parametrize(("headers", "words"), [
    ({"Origin": "http://evil.example"}, "a page from http://evil.example may not command"),
    ({"Host": "evil.example:8080"}, "is not this machine"),  # a DNS rebinding
])
def test_a_command_from_another_sites_page_is_forbidden(waiting, headers, words):
    got, reply = waiting.post("/api/command", b'{"command": "start"}',
                              {"Content-Type": "application/json", **headers})
    assert got == 403
    assert words in reply["outcome"]
    time.sleep(0.5)
    assert waiting.frame()["status"]["kind"] == "waiting"  # nothing started


def test_the_dashboards_own_page_may_command(waiting):
    origin = waiting.url.rstrip("/")
    got, reply = waiting.post("/api/command", b'{"command": "hover"}',
                              {"Content-Type": "application/json", "Origin": origin})
    assert got == 200
    assert reply["outcome"] == "waiting for start: nothing is flying yet"


def test_a_body_too_big_is_refused(waiting):
    big = b'{"command": "hover", "pad": "' + b"x" * 200_000 + b'"}'
    got, reply = waiting.post("/api/command", big, {"Content-Type": "application/json"})
    assert got == 413
    assert "body size" in reply["text"]
    assert waiting.proc.poll() is None


def test_commands_go_through_the_runs_inbox_and_are_answered(waiting):
    got, reply = waiting.command("hover")
    assert got == 200
    assert reply == {"accepted": False, "outcome": "waiting for start: nothing is flying yet"}
    got, reply = waiting.command("start")
    assert (got, reply["accepted"]) == (200, True)
    _wait(lambda: waiting.frame()["phase"] != "takeoff" or waiting.frame()["time_s"] > 2)
    frame = waiting.frame()
    texts = [e["text"] for e in frame["events"] if e["kind"] == "operator"]
    assert any(t.startswith("start from dashboard 127.0.0.1: done") for t in texts)
    assert any(t.startswith("hover from dashboard 127.0.0.1: refused") for t in texts)
    got, reply = waiting.command("abort", confirm=True)
    assert (got, reply["accepted"]) == (200, True)
    assert waiting.wait(60) == 1  # an aborted mission is no success
    out = "".join(waiting.lines)
    assert "abort" in out


def test_the_pages_commands_are_recorded_in_the_flight_file(tmp_path):
    path = tmp_path / "flight.mcap"
    served = Served(["run", str(MISSION), "--record", str(path), "--wait-start", "--dashboard",
                     "127.0.0.1:0"])
    try:
        assert served.command("hover")[0] == 200
        assert served.command("abort", confirm=True)[1]["accepted"] is True
        assert served.wait(60) == 1
    finally:
        served.stop()
    operator = [r.data for r in read_flight(path).records if r.topic == "/operator"]
    assert [(o["command"], o["accepted"]) for o in operator] == [("hover", False),
                                                                 ("abort", True)]
    assert all(o["source"] == "dashboard 127.0.0.1" for o in operator)


def test_frames_are_pushed_as_server_sent_events_several_times_a_second():
    with serving("--speed", "4", "--dashboard", "127.0.0.1:0") as served:
        host, port = re.match(r"http://([^:]+):(\d+)/", served.url).groups()
        conn = http.client.HTTPConnection(host, int(port), timeout=20)
        conn.request("GET", "/api/events")
        response = conn.getresponse()
        assert response.status == 200
        assert response.getheader("Content-Type") == "text/event-stream"
        frames, start = [], time.monotonic()
        while time.monotonic() - start < 4.0:
            line = response.fp.readline()
            if line.startswith(b"data: "):
                frames.append(json.loads(line[6:]))
        conn.close()
        # ten a second from the server; a loaded machine's scheduler may delay some
        assert len(frames) >= 12
        times = [f["time_s"] for f in frames]
        assert times == sorted(times)
        assert times[-1] > times[0]  # the flight moves on between them
        assert {"drone", "guards", "targets", "events", "status"} <= set(frames[-1])


def test_a_client_that_never_reads_delays_nothing():
    with serving("--speed", "max", "--dashboard", "127.0.0.1:0") as served:
        host, port = re.match(r"http://([^:]+):(\d+)/", served.url).groups()
        stuck = socket.create_connection((host, int(port)))
        stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stuck.sendall(b"GET /api/events HTTP/1.1\r\nHost: x\r\n\r\n")  # and never reads
        try:
            assert served.wait(120) == 0  # the mission completes, as fast as ever
        finally:
            stuck.close()
        assert "SUCCESS" in "".join(served.lines)


def test_beyond_loopback_every_control_needs_the_token_the_view_does_not():
    with serving("--wait-start", "--dashboard", "0.0.0.0:0") as served:
        assert served.token
        served.url = served.url.replace("0.0.0.0", "127.0.0.1")
        layout = json.loads(served.get("/api/layout")[1])
        assert layout["token_required"] is True
        assert served.get("/api/frame")[0] == 200  # the read-only view stays open
        got, reply = served.command("hover")
        assert got == 401
        assert "token" in reply["outcome"]
        got, _ = served.command("hover", token="not-the-token")
        assert got == 401
        got, reply = served.command("hover", token=served.token)
        assert got == 200
        assert reply["outcome"] == "waiting for start: nothing is flying yet"


def test_a_bad_address_is_a_usage_error_and_nothing_flies():
    out = subprocess.run([*CLI, "run", str(MISSION), "--no-record", "--dashboard", "port"],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "--dashboard 'port' is not [HOST:]PORT" in out.stderr
    assert "Traceback" not in out.stderr


def test_a_port_in_use_is_refused_before_anything_flies():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        out = subprocess.run([*CLI, "run", str(MISSION), "--no-record", "--dashboard",
                              f"127.0.0.1:{port}"], cwd=ROOT, capture_output=True, text=True,
                             timeout=60)
    assert out.returncode == 2
    assert f"cannot listen on 127.0.0.1:{port}" in out.stderr
    assert "nothing flown" in out.stderr
    assert "takeoff" not in out.stdout


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("flight") / "flight.mcap"
    Run(load(MISSION), RunOptions(seed=1), observers=[Recorder(path)]).run()
    return path


def test_a_recorded_flight_is_served_frame_by_frame(flight):
    served = Served(["dashboard", str(flight), "--listen", "127.0.0.1:0"])
    try:
        layout = json.loads(served.get("/api/layout")[1])
        assert layout["mode"] == "recorded"
        assert layout["controls"] is False
        timeline = json.loads(served.get("/api/timeline")[1])
        ticks = [r for r in read_flight(flight).records if r.topic == "/tick"]
        assert len(timeline) == len(ticks) + 1
        assert layout["frames"] == len(timeline)
        first = json.loads(served.get("/api/frame?i=0")[1])
        last = json.loads(served.get(f"/api/frame?i={len(timeline) - 1}")[1])
        assert first["phase"] == "takeoff"
        assert last["ended"]["success"] is True
        assert served.get(f"/api/frame?i={len(timeline)}")[0] == 400
        assert served.get("/api/frame?i=x")[0] == 400
        assert served.get("/api/events")[0] == 404
        got, reply = served.command("hover")
        assert got == 409
        assert "recorded" in reply["outcome"]
    finally:
        assert served.stop() == 0


def test_a_missing_flight_is_one_line_and_exit_1(tmp_path):
    out = subprocess.run([*CLI, "dashboard", str(tmp_path / "none.mcap"), "--listen",
                          "127.0.0.1:0"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    assert out.stderr.startswith("alligatr-fsm dashboard: ")
    assert "none.mcap" in out.stderr
    assert "Traceback" not in out.stderr


def test_dashboard_rejects_a_bad_listen_address(flight):
    out = subprocess.run([*CLI, "dashboard", str(flight), "--listen", "host:99999"],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "the port must be from 0 to 65535" in out.stderr



def test_twenty_clients_all_get_frames_and_the_mission_flies_to_the_end():
    with serving("--speed", "40", "--dashboard", "127.0.0.1:0") as served:
        host, port = re.match(r"http://([^:]+):(\d+)/", served.url).groups()
        counts = [0] * 20
        most_clients = [0]
        stop = threading.Event()

        def read(i: int) -> None:
            conn = http.client.HTTPConnection(host, int(port), timeout=30)
            conn.request("GET", "/api/events")
            response = conn.getresponse()
            while not stop.is_set():
                line = response.fp.readline()
                if not line:
                    break  # the run ended and closed the stream
                if line.startswith(b"data: "):
                    counts[i] += 1
                    most_clients[0] = max(most_clients[0], json.loads(line[6:])["clients"])
            conn.close()

        threads = [threading.Thread(target=read, args=(i,), daemon=True) for i in range(20)]
        for t in threads:
            t.start()
        try:
            assert served.wait(180) == 0
        finally:
            stop.set()
            for t in threads:
                t.join(30)
        assert "SUCCESS" in "".join(served.lines)
        assert most_clients[0] == 20
        assert min(counts) >= 10  # each followed the flight to its end


def test_on_loopback_every_route_refuses_a_host_name_not_this_machines(waiting):
    host, port = re.match(r"http://([^:]+):(\d+)/", waiting.url).groups()
    for path in ("/", "/api/frame", "/api/layout", "/api/events"):
        conn = http.client.HTTPConnection(host, int(port), timeout=20)
        conn.request("GET", path, headers={"Host": "evil.example"})
        response = conn.getresponse()
        assert response.status == 403, path
        assert "is not this machine" in response.read().decode()
        conn.close()


def test_an_authorization_header_that_is_not_text_is_refused_not_a_crash():
    with serving("--wait-start", "--dashboard", "0.0.0.0:0") as served:
        port = int(re.search(r":(\d+)/", served.url).group(1))
        with socket.create_connection(("127.0.0.1", port), timeout=20) as s:
            body = b'{"command": "hover"}'
            s.sendall(b"POST /api/command HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: "
                      b"application/json\r\nAuthorization: Bearer \xff\xfe\r\nContent-Length: "
                      + str(len(body)).encode() + b"\r\nConnection: close\r\n\r\n" + body)
            reply = b""
            while chunk := s.recv(4096):
                reply += chunk
        assert reply.startswith(b"HTTP/1.1 401")
        assert served.proc.poll() is None
    assert "Traceback" not in served.stderr


def test_a_host_name_it_cannot_listen_on_is_an_error_not_a_hang():
    from alligatr.dashboard.board import Board, layout
    from alligatr.dashboard.feed import LiveFeed
    from alligatr.dashboard.server import DashboardError, DashboardServer

    mission = load(MISSION)
    server = DashboardServer(layout(mission), board=Board(mission), feed=LiveFeed(),
                             host="a" * 70, port=0)
    start = time.monotonic()
    with pytest.raises(DashboardError, match="cannot listen on"):
        server.start()
    assert time.monotonic() - start < 25


def test_stop_ends_the_server_even_when_its_last_frame_fails():
    from alligatr.dashboard.board import Board, layout
    from alligatr.dashboard.feed import LiveFeed
    from alligatr.dashboard.server import DashboardServer

    class Broken(Board):
        def frame(self) -> dict:
            raise KeyError("matrix")

    mission = load(MISSION)
    server = DashboardServer(layout(mission), board=Broken(mission), feed=LiveFeed(),
                             host="127.0.0.1", port=0)
    server.start()
    port = server.port
    server.stop()
    assert server._thread is not None
    assert not server._thread.is_alive()
    with pytest.raises(ConnectionRefusedError), socket.create_connection(("127.0.0.1", port),
                                                                        timeout=2):
        pass
