"""The post-flight report and the diagram of a flight as flown.

A mock flight is recorded in-process; ``alligatr-fsm report`` (``alligatr.cli.main``) writes its
page and figures, each a PNG of the size it is drawn at; ``alligatr-fsm graph --flight``
draws the diagram alone, its phases filled by their time and its arrows counted. A flight cut
short is reported too; bad inputs are one line and a non-zero exit code.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

import pytest

from alligatr.cli import main
from alligatr.flightdata.reader import read_flight
from alligatr.flightdata.recorder import Recorder
from alligatr.graph import HEAT, flight_diagram, to_dot
from alligatr.postflight import DPI, FIGURES, phase_times
from alligatr.run import Run, RunOptions
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
MISSION_PATH = ROOT / "missions" / "alligatr.yaml"
MISSION = load(MISSION_PATH)


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("report") / "flight.mcap"
    Run(MISSION, RunOptions(seed=1), observers=[Recorder(path)]).run()
    return path


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def test_the_report_renders_every_figure_at_its_size(flight, tmp_path, capsys):
    out = tmp_path / "report.html"
    assert main(["report", str(flight), "-o", str(out)]) == 0
    assert "report: " in capsys.readouterr().out
    page = out.read_text()
    folder = tmp_path / "report_files"
    for name, (w, h) in FIGURES.items():
        png = folder / name
        assert f'src="report_files/{name}"' in page
        assert png.stat().st_size > 10_000
        assert _png_size(png) == (round(w * DPI), round(h * DPI))
    diagram = folder / "diagram.png"
    assert f'src="report_files/{diagram.name}"' in page
    width, height = _png_size(diagram)
    assert width > 1000
    assert height > 200
    assert "SUCCESS" in page
    for target in MISSION.targets:
        assert page.count(f"<td>{target}</td>") == 3  # a row per kind


def test_the_report_tables_the_phases_time_and_changes(flight, tmp_path):
    out = tmp_path / "r.html"
    assert main(["report", str(flight), "-o", str(out)]) == 0
    page = out.read_text()
    times = phase_times(read_flight(flight))
    for phase, seconds in times.time_s.items():
        assert f"<td>{phase}</td><td>{seconds:.1f} s</td>" in page
    assert page.count("<li>") == len(times.changes)


def test_a_flight_cut_short_is_reported_as_such(flight, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = flight.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    out = tmp_path / "cut.html"
    assert main(["report", str(cut), "-o", str(out)]) == 0
    page = out.read_text()
    assert "cut short" in page
    assert (tmp_path / "cut_files" / "flight-path.png").stat().st_size > 10_000


def test_phase_times_add_up_to_the_flight(flight):
    f = read_flight(flight)
    times = phase_times(f)
    ticks = [r.data["time_s"] for r in f.records if r.topic == "/tick"]
    assert sum(times.time_s.values()) == pytest.approx(ticks[-1] - ticks[0])
    transitions = [r for r in f.records if r.topic == "/transition"]
    assert sum(times.taken.values()) == len(transitions)
    assert times.spans[0][0] == "takeoff"
    for (a, _, end), (b, start, _) in zip(times.spans, times.spans[1:], strict=False):
        assert a != b
        assert start >= end


def test_the_flight_diagram_counts_each_arrow_and_fills_by_time():
    time_s = {"takeoff": 8.0, "search": 100.0, "trail": 10.0}
    taken = {("takeoff", "search"): 1, ("search", "trail"): 3, ("boundary", "boundary"): 0,
             ("boundary", "search"): 0}
    diagram = flight_diagram(MISSION, time_s, taken)
    assert diagram.fills["search"] == HEAT[-1]  # the most time, the darkest
    assert diagram.fills["coarse"] == HEAT[0]  # no time, no colour
    edges = {(e.source, e.dest): e for e in diagram.edges}
    assert edges[("search", "trail")].taken == 3
    assert edges[("search", "trail")].label[0] == "taken 3x"
    assert edges[("trail", "coarse")].taken == 0
    dot = to_dot(diagram)
    assert "100.0 s, 85% of the flight" in dot
    assert re.search(r'search -> trail \[[^]]*style=dotted', dot) is None
    assert re.search(r'trail -> coarse \[[^]]*style=dotted', dot)


def test_graph_draws_the_flight_alone(flight, tmp_path, capsys):
    assert main(["graph", str(MISSION_PATH), "--flight", str(flight)]) == 0
    dot = capsys.readouterr().out
    times = phase_times(read_flight(flight))
    assert f"taken {times.taken[('takeoff', 'search')]}x" in dot
    svg = tmp_path / "flown.svg"
    assert main(["graph", str(MISSION_PATH), "--flight", str(flight), "-o", str(svg)]) == 0
    assert svg.read_text().count("<svg") == 1


def test_graph_flight_refuses_phase_options(flight, capsys):
    assert main(["graph", str(MISSION_PATH), "--flight", str(flight), "--phase", "search"]) == 2
    assert "--flight draws the whole mission" in capsys.readouterr().err


def test_graph_flight_refuses_another_missions_flight(flight, tmp_path, capsys):
    other = tmp_path / "other.yaml"
    text = MISSION_PATH.read_text()
    other.write_text(text.replace("\n  trail:\n", "\n  follow:\n").replace("to: trail",
                                                                             "to: follow"))
    assert main(["graph", str(other), "--flight", str(flight)]) == 1
    err = capsys.readouterr().err
    assert "phases this mission does not have (trail)" in err


def test_a_missing_flight_is_exit_1(tmp_path, capsys):
    assert main(["report", str(tmp_path / "none.mcap"), "-o", str(tmp_path / "r.html")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("alligatr-fsm report: ")
    assert "Traceback" not in err


def test_an_output_that_is_a_directory_is_exit_2(flight, tmp_path, capsys):
    assert main(["report", str(flight), "-o", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_a_report_says_when_an_estimate_is_off_the_truth(tmp_path):
    path = tmp_path / "seed8.mcap"
    Run(MISSION, RunOptions(seed=8, vehicle_params={"errors": "field"}),
        observers=[Recorder(path)]).run()
    out = tmp_path / "r.html"
    assert main(["report", str(path), "-o", str(out)]) == 0
    page = out.read_text()
    assert "OFF THE TRUTH: rgv_a fine: 1.22 m from the truth, required 1 m" in page
    assert "rgv_b joint: 2.70 m from the truth, required 1 m" in page
    assert page.count('<tr class="over">') >= 1
