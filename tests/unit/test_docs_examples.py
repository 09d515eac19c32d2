"""The Python examples in the docs run, and do what their text says."""

import ast
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).parents[2]


def _python_blocks(page: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "docs" / page).read_text(), re.S)


def test_the_observer_example_counts_what_each_camera_saw_in_each_phase() -> None:
    example = _python_blocks("plugins.md")[-1]  # the observers section, the last
    out = subprocess.run([sys.executable, "-c", example], cwd=ROOT, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    success, _, counts = out.stdout.strip().partition(" ")
    assert success == "True"
    seen = ast.literal_eval(counts)
    # fine data is the downward (secondary) camera's, over each target for 30 s at 30 Hz
    assert seen["fine/secondary"] >= 2 * 30 * 30
    assert "takeoff/primary" not in seen  # nothing in view from the pad


@pytest.fixture(scope="module")
def recorded_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A flight of the reference mission, recorded by ``alligatr-fsm run --record``."""
    from alligatr.cli import main

    path = tmp_path_factory.mktemp("flight") / "alligatr.mcap"
    mission = str(ROOT / "missions" / "alligatr.yaml")
    assert main(["run", mission, "--record", str(path), "--quiet"]) == 0
    return path


def _imports(code: str) -> set[str]:
    tree = ast.parse(code)
    return ({a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
            | {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)})


def _recorded(path: Path) -> tuple[list[str], list[dict[str, Any]]]:
    """The phases a flight flew and its phase changes, as alligatr reads them."""
    from alligatr.flightdata.reader import read_flight

    flight = read_flight(path)
    end = flight.first("/flight/end")
    assert end is not None
    return end.data["phases"], [r.data for r in flight.topic("/transition")]


def test_the_flight_format_example_reads_a_flight_with_the_mcap_package_alone(
        recorded_flight: Path) -> None:
    example = _python_blocks("flight-format.md")[0]
    assert _imports(example) == {"json", "sys", "mcap.reader"}  # no alligatr
    out = subprocess.run([sys.executable, "-c", example, str(recorded_flight)], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    phases, changes = _recorded(recorded_flight)
    assert lines[0].startswith("alligatr started 20")
    assert [line.split(" s ", 1)[1] for line in lines[1:-1]] == [
        f"{c['source']} -> {c['dest']}" for c in changes]
    assert lines[-1] == "phases: " + " -> ".join(phases)
    assert phases[0] == "takeoff"
    assert phases[-1] == "complete"


def test_the_flight_format_example_for_a_flight_cut_short_reads_up_to_the_cut(
        recorded_flight: Path, tmp_path: Path) -> None:
    example = _python_blocks("flight-format.md")[1]
    assert _imports(example) == {"json", "struct", "sys", "mcap.exceptions", "mcap.reader"}
    data = recorded_flight.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) // 2])  # a kill -9 mid-flight: no summary, a torn chunk
    out = subprocess.run([sys.executable, "-c", example, str(cut)], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    first, last = out.stdout.splitlines()
    assert first.startswith("cut short: ")
    reached = last.removeprefix("phases reached: ").split(" -> ")
    phases, _ = _recorded(recorded_flight)
    assert reached != [""]
    assert reached == phases[1:len(reached) + 1]  # the flight's own, up to the cut
    assert 0 < len(reached) < len(phases) - 1
