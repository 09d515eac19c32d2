"""Run the benchmarks and print each as a ratio against its baseline (see README.md)."""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import yaml
from _timing import best_of

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "missions" / "alligatr.yaml"


def bench_guard_eval(repeats: int) -> tuple[float, float]:
    from alligatr.mission.guards import Snapshot
    from alligatr.validation import load

    mission = load(MISSION)
    guards = [t.guard for p in mission.phases for t in mission.transitions_from(p)]
    values = {
        "drone.in_bounds": True, "drone.in_band": True, "mission.elapsed": 100.0,
        "all_localized": False, "next_target.coarse_done": False, "next_target.in_view": True,
        "focus.speed": 0.1, "focus.lost": False, "focus.coarse_done": False,
        "focus.moving": False, "focus.fine_done": False, "joint_done": False,
    }
    snap = Snapshot(100.0, values, {"drone.in_bounds": 99.8, "drone.in_band": 99.8})

    def compiled() -> None:
        for g in guards:
            g(snap)

    limit = mission.mission_time_s

    # The same decisions written by hand (no unknowns, no staleness, no temporal state).
    def by_hand(v: dict[str, float | bool] = values) -> list[object]:
        return [
            v["mission.elapsed"] >= limit, not v["drone.in_bounds"],  # safety, in each phase
            v["mission.elapsed"] >= limit, not v["drone.in_bounds"],
            v["drone.in_band"], v["drone.in_bounds"], v["all_localized"],
            v["next_target.coarse_done"],
            v["next_target.in_view"] and not v["next_target.coarse_done"],
            v["focus.speed"] < 0.2, v["focus.lost"], v["focus.coarse_done"],
            v["focus.moving"] and not v["focus.coarse_done"],
            v["focus.lost"] and not v["focus.coarse_done"],
            v["focus.fine_done"] and v["all_localized"],
            v["focus.fine_done"] and not v["all_localized"],
            v["focus.moving"] and not v["focus.fine_done"],
            v["focus.lost"] and not v["focus.fine_done"],
            v["joint_done"],
        ]

    # Per guard: the hand-written list holds one value per distinct guard of the mission.
    n = 2000
    measured = best_of(compiled, repeats, n) / len(guards)
    baseline = best_of(by_hand, repeats, n) / 19
    return measured, baseline


def bench_validate(repeats: int) -> tuple[float, float]:
    from alligatr.registry import Registry
    from alligatr.validation import validate_path

    registry = Registry()
    validate_path(MISSION, registry)  # warm the registry's import cache, as a CLI run has it
    text = MISSION.read_text()
    measured = best_of(lambda: validate_path(MISSION, registry), repeats, 20)
    baseline = best_of(lambda: yaml.safe_load(text), repeats, 20)
    return measured, baseline


def _process(*args: str) -> Callable[[], object]:
    return lambda: subprocess.run([sys.executable, *args], check=True, cwd=ROOT,
                                  stdout=subprocess.DEVNULL)


def bench_validate_cli(repeats: int) -> tuple[float, float]:
    measured = best_of(_process("-m", "alligatr.cli", "validate", str(MISSION)), repeats, 3)
    baseline = best_of(_process("-c", "pass"), repeats, 3)
    return measured, baseline


def bench_graph_cli(repeats: int) -> tuple[float, float]:
    import tempfile

    out = Path(tempfile.mkdtemp()) / "mission.svg"
    measured = best_of(_process("-m", "alligatr.cli", "graph", str(MISSION), "-o", str(out)),
                       repeats, 3)
    baseline = best_of(_process("-c", "pass"), repeats, 3)
    return measured, baseline


BENCHMARKS = {"guard_eval": bench_guard_eval, "validate": bench_validate,
              "validate_cli": bench_validate_cli, "graph_cli": bench_graph_cli}


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("names", nargs="*", help="benchmarks to run: " + ", ".join(BENCHMARKS))
    args = parser.parse_args()
    repeats = 3 if args.quick else 7
    print(f"{'benchmark':<14} {'measured':>12} {'baseline':>12} {'ratio':>8}")
    for name in args.names or BENCHMARKS:
        measured, baseline = BENCHMARKS[name](repeats)
        print(f"{name:<14} {_fmt(measured):>12} {_fmt(baseline):>12} "
              f"{measured / baseline:>8.2f}")
    return 0


def _fmt(seconds: float) -> str:
    if seconds < 1e-6:
        return f"{seconds * 1e9:.0f} ns"
    if seconds < 1e-3:
        return f"{seconds * 1e6:.2f} us"
    return f"{seconds * 1e3:.2f} ms"


if __name__ == "__main__":
    sys.exit(main())
