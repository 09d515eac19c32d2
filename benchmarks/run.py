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


def large_mission(limit_bytes: int = (1 << 20) - 4096, limit_nodes: int = 19_900) -> str:
    """A mission as large as the file limits allow: about 1 MiB, near 20,000 YAML nodes.

    Its phases have eight transitions each, whose guards read the drone, the targets and the
    mission's time, some overlapping and some exclusive, and a comment that fills the file
    the way real commentary does (text that makes no nodes).
    """
    head = (MISSION.read_text(encoding="utf-8").split("\nsafety:")[0]
            + "\nsafety:\n  - {name: boundary, to: boundary, when: not drone.in_bounds, "
            "except: [takeoff, boundary]}\n\ninitial: takeoff\nfinal: [complete]\n\nphases:\n"
            "  takeoff:\n    motion: {use: climb, altitude: 30 ft}\n    transitions:\n"
            "      - {to: p0, when: drone.in_band}\n"
            "  boundary:\n    motion: {use: goto_center, altitude: 45 ft}\n    transitions:\n"
            "      - {to: p0, when: drone.in_bounds}\n")
    tail = "  complete:\n    motion: {use: return_home, altitude: 30 ft}\n"
    guards = ["drone.x < {k} m and rgv_a.in_view", "rgv_b.lost or drone.y > {k} m",
              "held(rgv_a.stopped, 3 s) and drone.altitude >= 10 m",
              "rgv_a.coarse_done and not rgv_b.coarse_done and mission.elapsed > {k} s",
              "drone.home_distance > {k} m and drone.home_distance < {j} m",
              "all_localized or recently(rgv_b.in_view, 5 s)",
              "drone.speed < 0.5 m/s and not drone.in_band", "mission.elapsed > {j} s"]

    def phases(count: int, comment: str) -> str:
        out = []
        for i in range(count):
            out += [f"  # Phase {i}. {comment}", f"  p{i}:",
                    f"    description: phase {i} of a mission as large as allowed",
                    "    motion: {use: hold, altitude: 30 ft}", "    transitions:"]
            for k, guard in enumerate(guards):
                dest = "complete" if k == 7 or i == count - 1 else f"p{(i + k + 1) % count}"
                out.append(f"      - {{to: {dest}, when: '{guard.format(k=i + k, j=i + k + 9)}'}}")
        return "\n".join(out) + "\n"

    per_phase = 6 + 3 * len(guards)  # its nodes: mapping, description, motion (3), list
    count = (limit_nodes - _nodes(head + tail)) // per_phase
    room = limit_bytes - len((head + phases(count, "") + tail).encode())
    return head + phases(count, "Commentary. " * (room // count // 12)) + tail


def _nodes(text: str) -> int:
    """The YAML nodes of ``text`` as the validator counts them (mapping keys are not nodes)."""
    stack, count = [yaml.compose(text, Loader=yaml.SafeLoader)], 0
    while stack:
        node = stack.pop()
        count += 1
        if isinstance(node, yaml.SequenceNode):
            stack += node.value
        elif isinstance(node, yaml.MappingNode):
            stack += [value for _, value in node.value]
    return count


def bench_validate_large(repeats: int) -> tuple[float, float]:
    import tempfile

    from alligatr.registry import Registry
    from alligatr.validation import validate_path

    path = Path(tempfile.mkdtemp()) / "large.yaml"
    path.write_text(large_mission(), encoding="utf-8")
    registry = Registry()
    result = validate_path(path, registry)  # and warm the registry's import cache
    assert result.mission is not None, [d.format() for d in result.errors]
    text = path.read_text(encoding="utf-8")
    repeats = max(2, repeats // 2)  # seconds each
    measured = best_of(lambda: validate_path(path, registry), repeats, 1)
    baseline = best_of(lambda: yaml.safe_load(text), repeats, 1)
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
              "validate_large": bench_validate_large, "validate_cli": bench_validate_cli,
              "graph_cli": bench_graph_cli}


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
