"""The dashboard under load: the planner's tick timing with 20 clients, against none.

    python benchmarks/bench_dashboard.py [--quick] [--clients N] [--window S]

The reference mission flies on the mock vehicle in real time (``--speed 1``) with its live
dashboard, in this process, as ``alligatr-fsm run ... --speed 1 --dashboard`` flies it. For
its first ``--window`` seconds (30 by default) no one watches. For the next ``--window``,
``--clients`` (20) clients read the server-sent events from another process, as browsers
on other machines would. Every planner tick's wall time is taken. A tick's lateness is how
far its wall time lags the schedule the run keeps: one tick every 0.5 s from the first. The
jitter is how far each interval between ticks strays from 0.5 s. Both are compared between
the two windows of the same run. The clients' side reports the frames each received per
second, and the server the frames dropped for clients that fell behind.

``--quick``: windows of 10 s.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import threading
import time
import urllib.parse
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
US = 1_000_000


def clients_main(url: str, clients: int, after_s: float, for_s: float) -> None:
    """The clients' process: wait ``after_s``, read ``clients`` streams for ``for_s``."""
    import http.client

    time.sleep(after_s)
    parts = urllib.parse.urlsplit(url)
    counts = [0] * clients
    errors: list[str] = []
    stop = time.monotonic() + for_s

    def read(i: int) -> None:
        try:
            conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=10)
            conn.request("GET", "/api/events")
            response = conn.getresponse()
            while time.monotonic() < stop:
                line = response.fp.readline()
                if not line:
                    break
                if line.startswith(b"data: "):
                    counts[i] += 1
            conn.close()
        except OSError as exc:
            errors.append(f"{type(exc).__name__}: {exc}")

    threads = [threading.Thread(target=read, args=(i,)) for i in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print(json.dumps({"counts": counts, "errors": errors, "seconds": for_s}))


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--window", type=float, default=30.0)
    parser.add_argument("--serve-clients", nargs=3, metavar=("URL", "AFTER", "FOR"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve_clients:
        url, after, length = args.serve_clients
        clients_main(url, args.clients, float(after), float(length))
        return
    window = 10.0 if args.quick else args.window

    from alligatr.dashboard import live
    from alligatr.run import Callbacks, Run, RunOptions
    from alligatr.validation import load

    mission = load(ROOT / "missions" / "alligatr.yaml")
    feed, server = live(mission, "127.0.0.1", 0)
    ticks: list[tuple[float, float]] = []  # (wall, flight) seconds

    class Windowed(Run):
        def fly_moments(self, first_us: int, *, until_us: int | None = None,
                        skip_first: bool = False) -> None:
            stop_us = first_us + round((2 * window + 1.0) * US)
            super().fly_moments(first_us, skip_first=skip_first,
                                until_us=stop_us if until_us is None else min(until_us, stop_us))

    seen = Callbacks(on_tick=lambda decision, run: ticks.append(
        (time.monotonic(), decision.time_s)))
    run = Windowed(mission, RunOptions(seed=0, speed=1.0), observers=[feed, seen])
    server.inbox = run.inbox
    start = time.monotonic()
    helper = subprocess.Popen(
        [sys.executable, __file__, "--clients", str(args.clients), "--serve-clients",
         server.url, str(window), str(window)], stdout=subprocess.PIPE, text=True)
    try:
        run.run()
    finally:
        clients_out, _ = helper.communicate(timeout=window + 60)
        server.stop()
    load_report: dict[str, Any] = json.loads(clients_out)
    split = start + window
    quiet, loaded = [], []
    (w0, f0) = ticks[0]
    previous: tuple[float, float] | None = None
    for wall, flight in ticks:
        late = (wall - w0) - (flight - f0)
        jitter = None if previous is None else abs((wall - previous[0]) - (flight - previous[1]))
        previous = (wall, flight)
        if jitter is None or wall < start + 1.0:
            continue
        (quiet if wall < split else loaded).append((late, jitter))

    def line(name: str, rows: list[tuple[float, float]]) -> str:
        jit = [j * 1e3 for _, j in rows]
        late = [lt * 1e3 for lt, _ in rows]
        return (f"  {name:<22} {len(rows):4d} ticks  jitter p50 {_percentile(jit, 0.5):6.2f} "
                f"p95 {_percentile(jit, 0.95):6.2f} max {max(jit, default=math.nan):6.2f} ms"
                f"   lateness p50 {_percentile(late, 0.5):6.2f} max "
                f"{max(late, default=math.nan):6.2f} ms")

    counts = load_report["counts"]
    print(f"dashboard under load: the reference mission at --speed 1, its dashboard live; "
          f"{window:.0f} s with no client, then {window:.0f} s with {args.clients} clients "
          "(another process)")
    print(line("no client", quiet))
    print(line(f"{args.clients} clients", loaded))
    q95 = _percentile([j for _, j in quiet], 0.95)
    l95 = _percentile([j for _, j in loaded], 0.95)
    print(f"  jitter p95, {args.clients} clients / none: {l95 / q95:5.2f}")
    rates = [c / load_report["seconds"] for c in counts]
    print(f"  frames per client per s  min {min(rates):.1f}  mean {statistics.mean(rates):.1f}"
          f"  (the server pushes 10); server: {server.pushed} frames made, "
          f"{server.dropped_frames} dropped for slow clients, "
          f"{len(load_report['errors'])} client errors")


if __name__ == "__main__":
    main()
