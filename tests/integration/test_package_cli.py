"""``alligatr-fsm package`` as a user runs it: after a recorded run, on one cut short, on junk.

The run is flown once for the module, in-process through :func:`alligatr.cli.main`.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

from alligatr import cli
from alligatr.flightdata.format import CHANNELS
from alligatr.flightdata.package import FILES
from alligatr.flightdata.writer import FlightWriter

ROOT = Path(__file__).resolve().parents[2]
MISSION = str(ROOT / "missions" / "alligatr.yaml")
KINDS = ("coarse", "fine", "joint")


@dataclass(frozen=True)
class Recorded:
    """The module's run: its flight file and what it printed."""

    flight: Path
    stdout: str


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Recorded:
    flight = tmp_path_factory.mktemp("tmp") / "f.mcap"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(["run", MISSION, "--seed", "3", "--record", str(flight), "--quiet"])
    assert code == 0, out.getvalue() + err.getvalue()
    return Recorded(flight, out.getvalue())


def _package(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(["package", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def _printed_targets(stdout: str) -> dict[str, tuple[list[str], list[str]]]:
    """The run summary's rows: per target, its data seconds and its errors, as printed."""
    rows = {}
    for line in stdout.splitlines():
        m = re.match(r"(rgv_\w+)\s+(.*?)\s{3}\S+ / \S+ / \S+\s+(\S+ / \S+ / \S+)$", line)
        if m:
            data = [part.split("/")[0] for part in m.group(2).split()]
            rows[m.group(1)] = (data, m.group(3).split(" / "))
    return rows


def test_package_writes_the_files_with_the_estimates_the_run_summed_up(
        recorded: Recorded, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "pkg"
    code, out, err = _package(capsys, str(recorded.flight), "-o", str(folder))
    assert (code, err) == (0, "")
    assert sorted(p.name for p in folder.iterdir()) == sorted(FILES)
    lines = out.splitlines()
    # The run's own words, as its summary printed them.
    flown = re.search(r"SUCCESS: complete in (\d+\.\d) s, all data gathered", recorded.stdout)
    assert flown, recorded.stdout
    assert lines[0] == (f"flight {recorded.flight}: mission 'alligatr': SUCCESS: complete in "
                        f"{flown.group(1)} s, all data gathered")
    assert lines[-1] == f"data package: {folder}"
    summary = json.loads((folder / "summary.json").read_text())
    printed = _printed_targets(recorded.stdout)
    assert sorted(printed) == sorted(summary["targets"]) == ["rgv_a", "rgv_b"]
    for name, (data, errors) in printed.items():
        target = summary["targets"][name]
        assert data == [f"{target['data_s'][k]['gathered_s']:.1f}" for k in KINDS]
        assert errors == [f"{target['estimates'][k]['error_m']:.2f}" for k in KINDS]
        for kind in KINDS:
            est = target["estimates"][kind]
            row = next(line for line in lines if line.split()[:2] == [name, kind])
            assert row.split()[3:6] == [f"{est['x_m']:.2f}", f"{est['y_m']:.2f}",
                                        f"{est['two_drms_m']:.3f}"]
            assert est["meets"] is True
    # the run wrote the same package beside its flight
    beside = recorded.flight.with_suffix("")
    assert json.loads((beside / "summary.json").read_text()) == summary
    for name in ("estimates.csv", "observations.csv", "poses.csv", "track.csv"):
        with (folder / name).open(newline="") as f:
            rows = list(csv.DictReader(f))
        assert rows, name
        assert all(None not in r for r in rows), name  # no row longer than the header
        assert (folder / name).read_bytes() == (beside / name).read_bytes()
    with (folder / "estimates.csv").open(newline="") as f:
        estimates = list(csv.DictReader(f))
    for row in estimates:
        est = summary["targets"][row["target"]]["estimates"][row["kind"]]
        assert float(row["x_m"]) == est["x_m"]
        assert float(row["two_drms_m"]) == est["two_drms_m"]


@pytest.mark.parametrize("fraction", [0.4, 0.7])
def test_package_of_a_flight_cut_short_says_so_and_keeps_what_it_holds(
        recorded: Recorded, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        fraction: float) -> None:
    data = recorded.flight.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:int(len(data) * fraction)])
    code, out, err = _package(capsys, str(cut))
    assert code == 0, err
    assert "Traceback" not in err
    assert err.splitlines()
    assert all(line.startswith(f"{cut}: ") for line in err.splitlines())
    assert re.match(rf"flight {re.escape(str(cut))}: mission 'alligatr': cut short at "
                    r"\d+\.\d s: the file stops before the run's end$", out.splitlines()[0])
    summary = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert summary["flight"]["cut_short"] is True
    assert summary["flight"]["complete"] is False
    assert summary["end"] is None
    # Seed 3 localizes rgv_b first: by 40 % of the file its coarse data is in.
    coarse = summary["targets"]["rgv_b"]["estimates"]["coarse"]
    assert coarse is not None
    assert coarse["two_drms_m"] <= coarse["required_two_drms_m"]


def _future_flight(path: Path) -> None:
    with FlightWriter(path, CHANNELS) as writer:
        writer.put("/flight/start", 0.0, {"format": "alligatr-flight", "version": 2})


@pytest.mark.parametrize(("make", "message", "expected_code"), [
    (None, "{flight}: no such file (give the path of a flight file, the .mcap a run records)",
     1),
    (lambda p: p.write_text("mission: alligatr\n"),
     "{flight} is not a flight file: it is a text file (starting 'mission: alligatr'), and an "
     "MCAP file starts with its magic, \\x89MCAP0 (give the .mcap file a run records)", 1),
    (lambda p: p.mkdir(),
     "{flight} is a directory, not a flight file (give the path of the .mcap file in it)", 1),
    (_future_flight,
     "{flight} is a flight file of format version 2, and this alligatr reads version 1: "
     "package it with the alligatr that recorded it", 1),
], ids=["missing", "text", "directory", "unknown-version"])
def test_package_refuses_what_is_not_a_flight_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], make: object, message: str,
        expected_code: int) -> None:
    flight = tmp_path / "f.mcap"
    if callable(make):
        make(flight)
    code, out, err = _package(capsys, str(flight), "-o", str(tmp_path / "pkg"))
    assert (code, out) == (expected_code, "")
    assert err == f"alligatr-fsm package: {message.format(flight=flight)}\n"
    assert not (tmp_path / "pkg").exists()


def test_package_never_writes_over_a_file(recorded: Recorded, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    mine = tmp_path / "notes.txt"
    mine.write_text("mine")
    code, out, err = _package(capsys, str(recorded.flight), "-o", str(mine))
    assert (code, out) == (2, "")
    assert err == (f"alligatr-fsm package: -o: {mine} is a file, not a directory: not "
                   "overwriting it (name another directory)\n")
    assert mine.read_text() == "mine"
