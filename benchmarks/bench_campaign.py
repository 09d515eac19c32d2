"""Campaign throughput: missions per minute with 1 and 2 workers, and a mission against its physics.

    python benchmarks/bench_campaign.py [--quick] [--runs N]

1. **One mission on one core**: the reference mission (detections camera, two cameras at
   30 fps) flown in this process, seeds 0 to 2, against the same run's physics alone (the
   mock vehicle and the world stepped at 30 Hz for as long as the mission flew,
   ``bench_engine.physics_only``). Goal: at most 0.15 s for an eight-minute mission (2,000x
   real time).
2. **Throughput**: ``fly_campaign`` (``alligatr-fsm simulate``'s) of ``--runs`` missions
   (200 by default; ``--quick`` 40) with 1 worker, then with 2, seeds 0 to N-1 each time,
   the worker processes' start included. It reports missions per minute, the time 1,000
   would take, and the speed-up from 1 to 2 workers. Goals: 1,000 missions in under 2
   minutes with 2 workers, and a speed-up of at least 1.8.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_engine import physics_only  # noqa: E402

from alligatr.campaign.campaign import fly_campaign  # noqa: E402
from alligatr.run import Run, RunOptions  # noqa: E402
from alligatr.validation import load  # noqa: E402

MISSION_PATH = ROOT / "missions" / "alligatr.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="40 runs a campaign")
    parser.add_argument("--runs", type=int, default=None)
    args = parser.parse_args()
    runs = args.runs or (40 if args.quick else 200)

    mission = load(MISSION_PATH)
    print("one mission on one core (this process):")
    for seed in range(3):
        start = time.perf_counter()
        result = Run(mission, RunOptions(seed=seed)).run()
        wall = time.perf_counter() - start
        physics = physics_only(result.duration_s)
        eight = wall * 480.0 / result.duration_s
        print(f"  seed {seed}: {result.duration_s:6.1f} s flown in {wall:.3f} s "
              f"({result.duration_s / wall:,.0f}x real time; an eight-minute mission "
              f"{eight:.3f} s, goal 0.15 s); physics alone {physics:.3f} s, the mission "
              f"{wall / physics:.1f} times that")

    walls = {}
    for workers in (1, 2):
        start = time.perf_counter()
        campaign = fly_campaign(MISSION_PATH, runs, workers=workers)
        walls[workers] = time.perf_counter() - start
        flown = sum(o.duration_s for o in campaign.outcomes)
        per_min = 60.0 * runs / walls[workers]
        print(f"campaign of {runs} missions, {workers} worker{'s' * (workers > 1)}: "
              f"{walls[workers]:.1f} s ({per_min:,.0f} missions a minute; 1,000 in "
              f"{1000 / per_min:.1f} min, goal under 2 min with 2 workers); "
              f"{flown / walls[workers]:,.0f} simulated seconds a second")
    print(f"speed-up from 1 to 2 workers: {walls[1] / walls[2]:.2f} (goal at least 1.8)")


if __name__ == "__main__":
    main()
