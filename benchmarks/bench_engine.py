"""The engine: one phase decision per tick against a hand-written planner, and whole missions.

    python benchmarks/bench_engine.py [--quick] [--seed N]

1. **Engine tick.** A whole mission is flown once on the mock vehicle and every planner
   tick's snapshot is recorded, with the focus at that tick. Then, on the same snapshots in
   the same order: the engine's phase decision (``Engine.decide``: every guard of the current
   phase as compiled closures, the phase vote, and the ``transitions`` machine carrying out
   the transitions that fire, with their callbacks), against a hand-written ``if``/``elif``
   planner of the same eight phases with the same vote (the baseline: what a team writes
   without a mission file). Both must take the same phase on every tick, which the benchmark
   checks before it times anything; each replay starts from a planner built before the clock
   starts (building the engine's ``transitions`` machine is not a tick). Goal: at most 2 times
   the hand-written planner.
2. **Simulation speed.** Whole 8-minute missions with the ``detections`` camera (30 fps, two
   cameras) and the planner at 2 Hz, in simulated seconds per wall second, on one core. Goal:
   2,000 times real time; 1,000 is the floor. The baseline is the same run's pure physics
   (the mock vehicle and the world stepped at the cameras' rate, nothing else), which shows
   how much of the time the sensing, tracking and engine take.

One thread, as the flight computer has.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import itertools  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from collections import deque  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

from alligatr.engine.core import Decision, Engine  # noqa: E402
from alligatr.mission.guards import Snapshot  # noqa: E402
from alligatr.run import Callbacks, Run, RunOptions  # noqa: E402
from alligatr.validation import load  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MISSION = load(ROOT / "missions" / "alligatr.yaml")


def record(seed: int) -> tuple[list[Snapshot], list[str]]:
    """Every tick's snapshot of one simulated mission, and the engine's phase after it."""
    snapshots: list[Snapshot] = []
    phases: list[str] = []

    def phase_after(decision: Decision, _: object) -> None:
        if not decision.suspended:
            phases.append(decision.phase)

    run = Run(MISSION, RunOptions(seed=seed), observers=[Callbacks(on_tick=phase_after)])
    original = run.engine.snapshot

    def keep(now: float, state: object) -> Snapshot:
        snap = original(now, state)  # type: ignore[arg-type]
        snapshots.append(snap)
        return snap

    run.engine.snapshot = keep  # type: ignore[method-assign]
    run.run()
    assert len(phases) == len(snapshots)
    return snapshots, phases


class HandWritten:
    """The reference mission's eight phases as one ``if``/``elif`` per phase, with the vote.

    What the engine does, written out by hand for this one mission: the time limit and the
    boundary rule first and without a vote, then each phase's conditions in the mission's
    order; ``held(focus.speed < 0.2 m/s, 3 s)`` as a timestamp; the 3-of-5 vote.
    """

    def __init__(self) -> None:
        self.phase = "takeoff"
        self.history: deque[str | None] = deque(maxlen=5)
        self.slow_since: float | None = None
        self.entered = 0.0

    def go(self, phase: str, now: float) -> None:
        self.phase = phase
        self.history.clear()
        self.slow_since = None
        self.entered = now

    def decide(self, s: Snapshot) -> None:
        v = s.values
        now = s.time_s
        phase = self.phase
        if phase == "complete":
            return
        if v["mission.elapsed"] >= 480.0:
            self.go("complete", now)
            return
        if phase not in ("takeoff", "boundary") and v.get("drone.in_bounds") is False:
            self.go("boundary", now)
            return
        want: str | None = None
        if phase == "takeoff":
            if v.get("drone.in_band") is True:
                want = "search"
        elif phase == "boundary":
            if v.get("drone.in_bounds") is True:
                want = "search"
        elif phase == "search":
            if v.get("all_localized") is True:
                want = "joint"
            elif v.get("next_target.coarse_done") is True:
                want = "fine"
            elif v.get("next_target.in_view") is True and \
                    v.get("next_target.coarse_done") is False:
                want = "trail"
        elif phase == "trail":
            speed = v.get("focus.speed")
            if speed is not None and speed < 0.2:
                if self.slow_since is None:
                    self.slow_since = now
            else:
                self.slow_since = None
            if self.slow_since is not None and now - self.slow_since >= 3.0:
                want = "coarse"
            elif v.get("focus.lost") is True:
                want = "search"
        elif phase == "coarse":
            done = v.get("focus.coarse_done")
            if done is True:
                want = "fine"
            elif v.get("focus.moving") is True and done is False:
                want = "trail"
            elif v.get("focus.lost") is True and done is False:
                want = "search"
        elif phase == "fine":
            done = v.get("focus.fine_done")
            everyone = v.get("all_localized")
            if done is True and everyone is True:
                want = "joint"
            elif done is True and everyone is False:
                want = "search"
            elif v.get("focus.moving") is True and done is False:
                want = "trail"
            elif v.get("focus.lost") is True and done is False:
                want = "search"
        elif phase == "joint" and v.get("joint_done") is True:
            want = "complete"
        self.history.append(want)
        if want is not None and sum(1 for h in self.history if h == want) >= 3:
            self.go(want, now)


def engine_for_replay() -> Engine:
    from alligatr.tracking import Tracker

    return Engine(MISSION, {}, Tracker(MISSION))


def replay_engine(snapshots: list[Snapshot], engine: Engine | None = None) -> list[str]:
    engine = engine or engine_for_replay()
    out = []
    for s in snapshots:
        engine.decide(s, fresh=True)  # as the tick decides on the snapshots it builds
        out.append(engine.phase)
    return out


def replay_hand(snapshots: list[Snapshot], planner: HandWritten | None = None) -> list[str]:
    planner = planner or HandWritten()
    out = []
    for s in snapshots:
        planner.decide(s)
        out.append(planner.phase)
    return out


def best_replay(replay: Callable[..., list[str]], make: Callable[[], object],
                snapshots: list[Snapshot], repeats: int) -> float:
    """The best time of ``repeats`` replays, each on a planner built before the clock starts."""
    best = math.inf
    for _ in range(repeats):
        planner = make()
        start = time.perf_counter()
        replay(snapshots, planner)
        best = min(best, time.perf_counter() - start)
    return best


def physics_only(seconds: float) -> float:
    """Wall seconds to step the mock vehicle and the world at 30 Hz for ``seconds``."""
    run = Run(MISSION, RunOptions(seed=0))
    run.vehicle.start(MISSION)
    dt = 1.0 / 30.0
    start = time.perf_counter()
    for _ in range(round(seconds * 30)):
        run.vehicle.advance(dt)
        run.world.step(dt)
        run.vehicle.truth()
        run.vehicle.state()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--seed", type=int, default=0, help="the recorded mission's seed")
    args = parser.parse_args()
    repeats = 3 if args.quick else 7

    snapshots, phases = record(args.seed)
    by_engine, by_hand = replay_engine(snapshots), replay_hand(snapshots)
    assert by_engine == phases, "the replayed engine disagrees with the recorded run"
    disagree = [i for i, (a, b) in enumerate(zip(by_engine, by_hand, strict=True)) if a != b]
    assert not disagree, f"the planners disagree first at tick {disagree[0]}"
    changes = sum(1 for a, b in itertools.pairwise(by_engine) if a != b)
    n = len(snapshots)
    # Alternating rounds, the best of each kind: load on the machine hits both alike.
    engine_s = hand_s = math.inf
    for _ in range(3 * repeats):
        engine_s = min(engine_s, best_replay(replay_engine, engine_for_replay, snapshots, 1))
        hand_s = min(hand_s, best_replay(replay_hand, HandWritten, snapshots, 1))
    engine_s, hand_s = engine_s / n, hand_s / n
    print(f"engine tick: {n} recorded ticks of seed {args.seed}, {changes} phase changes; "
          f"both planners take the same phase on every tick")
    print(f"  engine (guards, vote, machine)  {engine_s * 1e6:7.2f} us/tick")
    print(f"  hand-written if/elif planner    {hand_s * 1e6:7.2f} us/tick")
    print(f"  ratio {engine_s / hand_s:.2f} (goal <= 2)")

    seeds = [args.seed] if args.quick else [args.seed, args.seed + 1, args.seed + 2]
    for seed in seeds:
        run = Run(MISSION, RunOptions(seed=seed))
        start = time.perf_counter()
        result = run.run()
        wall = time.perf_counter() - start
        physics = physics_only(result.duration_s)
        print(f"mission, seed {seed}: {result.duration_s:.1f} s simulated in {wall:.3f} s = "
              f"{result.duration_s / wall:,.0f}x real time (goal 2,000x, floor 1,000x); "
              f"physics alone {result.duration_s / physics:,.0f}x "
              f"({wall / physics:.1f} times as long); {result.reason}")


if __name__ == "__main__":
    main()
