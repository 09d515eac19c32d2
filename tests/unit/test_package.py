"""The data package: a flight's estimates are the run's own, read back from its flight file.

One flight of the reference mission is recorded once for the module; every test reads it.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import pytest

from alligatr.flightdata.format import CHANNELS
from alligatr.flightdata.package import (
    FILES,
    REQUIRED_TWO_DRMS_M,
    Package,
    build_package,
    default_output,
    heading_of,
    package_files,
    summary,
    write_files,
    write_package,
)
from alligatr.flightdata.reader import FlightFileError, read_flight
from alligatr.flightdata.recorder import Recorder
from alligatr.flightdata.writer import FlightWriter
from alligatr.run import Run, RunOptions, RunResult
from alligatr.sim.scoring import longest_episode, longest_stop, target_report
from alligatr.tracking import KINDS, estimate_moving, estimate_stationary
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
MISSION = load(ROOT / "missions" / "alligatr.yaml")


@dataclass(frozen=True)
class Flown:
    """The module's flight: the run, its result and its flight file."""

    run: Run
    result: RunResult
    path: Path


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Flown:
    path = tmp_path_factory.mktemp("flight") / "f.mcap"
    run = Run(MISSION, RunOptions(seed=3), observers=[Recorder(path)])
    result = run.run()
    assert result.success, result.reason
    return Flown(run, result, path)


@pytest.fixture(scope="module")
def package(flown: Flown) -> Package:
    return build_package(read_flight(flown.path))


def _cut(flown: Flown, tmp_path: Path, fraction: float) -> Path:
    data = flown.path.read_bytes()
    cut = tmp_path / f"cut-{fraction:g}.mcap"
    cut.write_bytes(data[:int(len(data) * fraction)])
    return cut


def test_the_package_estimates_exactly_what_the_run_reported(flown: Flown,
                                                             package: Package) -> None:
    assert package.reports() == flown.result.targets
    truth = flown.run.truth
    assert truth is not None
    for name, track in flown.run.tracker.tracks.items():
        target = package.target(name)
        assert target.truth == tuple(truth.paths[name])
        for kind in KINDS:
            data = target.kinds[kind]
            # what the file gave back is what the tracker collected, in its order
            assert list(data.collected) == track.collected[kind]
            assert data.data_s == track.data_s[kind]
            # ... and the estimate is the estimator's on that data
            _, stop = longest_stop(track.collected[kind], truth.paths[name])
            if stop:
                expected = estimate_stationary(stop, solver="irls", misfit=True)
                assert data.found is not None
                assert data.found.model == "stationary"
            else:
                # the latest stretch of the longest episode the straight line fits
                episode = longest_episode(track.collected[kind])
                assert data.found is not None
                used = list(data.found.observations)
                assert used == episode[len(episode) - len(used):]
                expected = estimate_moving(used, solver="irls", misfit=True)
                assert data.found.model == "moving"
            assert data.estimate == expected
            assert data.required_two_drms_m == REQUIRED_TWO_DRMS_M[kind]
            assert data.meets
            assert data.sensors == (("secondary",) if kind == "fine" else ("primary",))
    assert not package.cut_short
    assert package.end is not None
    assert package.end.success
    assert package.warnings == ()
    assert (package.mission, package.required_joint_s) == ("alligatr", 20.0)


def test_a_flight_without_truth_is_estimated_as_a_live_run_reports_it(flown: Flown) -> None:
    flight = read_flight(flown.path)
    flight.records = [r for r in flight.records if r.topic != "/truth"]
    live = build_package(flight)
    assert not live.has_truth
    expected = tuple(target_report(name, flown.run.tracker.tracks[name], [])
                     for name in flown.run.tracker.order)
    assert live.reports() == expected
    for t in live.targets:
        for data in t.kinds.values():
            assert data.found is not None
            assert (data.found.model, data.found.error_m) == ("moving", None)
    estimate = summary(live)["targets"]["rgv_a"]["estimates"]["coarse"]
    assert "error_m" not in estimate
    assert estimate["vx_mps"] is not None


def test_the_files_hold_the_estimates_and_the_raw_data_exactly(flown: Flown,
                                                               package: Package,
                                                               tmp_path: Path) -> None:
    folder = write_package(flown.path, tmp_path / "pkg")
    assert sorted(p.name for p in folder.iterdir()) == sorted(FILES)
    written = json.loads((folder / "summary.json").read_text())
    assert written["flight"]["complete"]
    assert not written["flight"]["cut_short"]
    assert written["mission"]["name"] == "alligatr"
    assert written["end"]["success"] is True
    with (folder / "estimates.csv").open() as f:
        rows = {(r["target"], r["kind"]): r for r in csv.DictReader(f)}
    assert len(rows) == len(package.targets) * len(KINDS)
    for t in package.targets:
        for kind, data in t.kinds.items():
            est, row = data.estimate, rows[t.name, kind]
            js = written["targets"][t.name]["estimates"][kind]
            assert est is not None
            assert data.found is not None
            assert (float(row["x_m"]), float(row["y_m"])) == (est.x_m, est.y_m)
            assert (js["x_m"], js["y_m"], js["two_drms_m"]) == (est.x_m, est.y_m,
                                                                est.two_drms_m)
            assert js["covariance_m2"] == [list(r) for r in est.covariance_m2]
            assert float(row["cov_xy"]) == est.covariance_m2[0][1]
            assert int(row["observations"]) == js["observations"] == est.used
            assert js["error_m"] == data.found.error_m
            assert row["meets"] == "true"
    with (folder / "observations.csv").open() as f:
        observations = list(csv.DictReader(f))
    assert len(observations) == len(package.observations)
    for name, track in flown.run.tracker.tracks.items():
        for kind in KINDS:
            mine = [r for r in observations if (r["target"], r["kind"]) == (name, kind)]
            assert [float(r["x_m"]) for r in mine] == [o.x_m for o in track.collected[kind]]
    with (folder / "track.csv").open() as f:
        track_rows = list(csv.DictReader(f))
    assert track_rows[0]["phase"] == MISSION.initial
    assert track_rows[-1]["phase"] == flown.result.final_phase
    with (folder / "poses.csv").open() as f:
        poses = list(csv.DictReader(f))
    assert len(poses) == len(package.sightings) > 0


@pytest.mark.parametrize("fraction", [0.4, 0.7])
def test_a_flight_cut_short_is_packaged_with_the_data_it_holds(flown: Flown, package: Package,
                                                               tmp_path: Path,
                                                               fraction: float) -> None:
    path = _cut(flown, tmp_path, fraction)
    cut = build_package(read_flight(path))
    assert cut.cut_short
    assert not cut.complete
    assert cut.end is None
    assert cut.flight == str(path)
    assert cut.warnings
    assert all(w.startswith(f"{path}: ") for w in cut.warnings)
    assert any("cut short" in w for w in cut.warnings)
    some = False
    for whole, part in zip(package.targets, cut.targets, strict=True):
        assert whole.name == part.name
        for kind in KINDS:
            held = part.kinds[kind].collected
            assert held == whole.kinds[kind].collected[:len(held)]  # a prefix: nothing made up
            assert (part.kinds[kind].estimate is not None) == bool(held)
            some = some or bool(held)
    assert some
    written = json.loads(package_files(cut)["summary.json"])
    assert written["flight"]["cut_short"] is True
    assert written["end"] is None


def test_each_target_and_each_estimate_has_the_heading_its_markers_showed(
        package: Package, tmp_path: Path) -> None:
    folder = write_files(package, tmp_path / "pkg")
    written = json.loads((folder / "summary.json").read_text())
    for t in package.targets:
        markers = {id(o): o for d in t.kinds.values() for o in d.collected
                   if o.heading_rad is not None}
        assert markers, "no marker observations: nothing to test"
        assert t.heading == heading_of(markers.values())
        assert t.heading is not None
        assert t.heading.observations == len(markers)  # each once, whatever its kinds
        assert written["targets"][t.name]["heading"] == {
            "heading_rad": t.heading.heading_rad, "spread_rad": t.heading.spread_rad,
            "observations": t.heading.observations}
        for kind, data in t.kinds.items():
            assert data.found is not None
            heading = data.heading
            assert heading == heading_of(data.found.observations)
            assert heading is not None
            if data.found.model == "stationary":  # its markers agree to a degree or two
                assert heading.spread_rad < 5 * math.pi / 180
            assert written["targets"][t.name]["estimates"][kind]["heading"]["heading_rad"] == (
                heading.heading_rad)
    with (folder / "observations.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(package.observations)
    for row, observed in zip(rows, package.observations, strict=True):
        o = observed.observation
        if o.source == "aruco_scale":
            assert float(row["heading_rad"]) == o.heading_rad
        else:
            assert (o.heading_rad, row["heading_rad"]) == (None, "")


def test_the_observations_schema_holds_the_heading_and_the_records_of_older_flights(
        flown: Flown) -> None:
    from jsonschema import Draft202012Validator

    name, schema = CHANNELS["/observations"]
    validator = Draft202012Validator(schema)
    records = [r.data for r in read_flight(flown.path).records if r.topic == "/observations"]
    headed = [o for r in records for o in r["observations"] if o["heading_rad"] is not None]
    assert headed
    assert all(o["source"] == "aruco_scale" for o in headed)
    for record in records[::20]:
        validator.validate(record)
        for observation in record["observations"]:
            del observation["heading_rad"]  # as alligatr recorded them before
        validator.validate(record)
    assert name == "alligatr.Observations"


def test_a_flight_recorded_before_observations_had_a_heading_still_packages(
        flown: Flown, package: Package) -> None:
    flight = read_flight(flown.path)
    for record in flight.records:  # as alligatr recorded them before it placed headings
        if record.topic == "/observations":
            for observation in record.data["observations"]:
                del observation["heading_rad"]

    old = build_package(flight)

    assert old.warnings == ()
    assert old.reports() == package.reports()  # the same estimates, bit for bit
    assert all(o.observation.heading_rad is None for o in old.observations)
    assert all(t.heading is None for t in old.targets)
    files = package_files(old)
    written = json.loads(files["summary.json"])
    assert [t["heading"] for t in written["targets"].values()] == [None, None]
    rows = list(csv.DictReader(files["observations.csv"].decode().splitlines()))
    assert {r["heading_rad"] for r in rows} == {""}


def test_a_flight_of_an_unknown_format_version_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "future.mcap"
    with FlightWriter(path, CHANNELS) as writer:
        writer.put("/flight/start", 0.0, {"format": "alligatr-flight", "version": 99})
    with pytest.raises(FlightFileError, match=r"format version 99, and this alligatr reads "
                                              r"version 1"):
        write_package(path)


def test_an_mcap_file_of_other_channels_is_not_a_flight_file(tmp_path: Path) -> None:
    path = tmp_path / "other.mcap"
    with FlightWriter(path, {"/chatter": ("std_msgs.String", {"type": "object"})}) as writer:
        writer.put("/chatter", 0.0, {"data": "hello"})
    with pytest.raises(FlightFileError, match=r"an MCAP file but not an alligatr flight file "
                                              r"\(its channels: /chatter\)"):
        write_package(path)


def test_the_package_goes_beside_the_flight_and_never_over_a_file(flown: Flown,
                                                                  tmp_path: Path) -> None:
    from alligatr.errors import OutputError

    assert default_output("flights/x.mcap") == Path("flights/x")
    assert default_output("flights/x.bin") == Path("flights/x.bin-package")
    in_the_way = tmp_path / "pkg"
    in_the_way.write_text("mine")
    with pytest.raises(OutputError, match="is a file, not a directory"):
        write_package(flown.path, in_the_way)
    assert in_the_way.read_text() == "mine"
