"""Campaigns: many mock missions in worker processes, judged against the truth, summed up.

A campaign's run ``i`` is ``run --seed S+i``, alike in any process; a run that raises and a
worker that dies are recorded and the campaign goes on; Ctrl-C stops it with the partial
summary; the summary's statistics are checked on outcomes made by hand.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from alligatr.campaign.campaign import fly_campaign, run_options
from alligatr.campaign.outcome import MISSED, Outcome, fly, outcome_of, reason_kind
from alligatr.campaign.summary import runs_csv, summarize, wilson
from alligatr.cli import main
from alligatr.flightdata.package import REQUIRED_TWO_DRMS_M
from alligatr.run import Run
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
MISSION_PATH = ROOT / "missions" / "alligatr.yaml"
MISSION = load(MISSION_PATH)
CLI = [sys.executable, "-m", "alligatr.cli"]


def test_each_run_is_the_run_of_its_seed_in_any_process():
    result = fly_campaign(MISSION_PATH, 3, seed=7, workers=2)
    assert [o.seed for o in result.outcomes] == [7, 8, 9]
    assert [o.index for o in result.outcomes] == [0, 1, 2]
    assert result.interrupted is False
    for o in result.outcomes:
        alone = outcome_of(o.index, o.seed, Run(MISSION, run_options(o.seed, {})).run(),
                           MISSION)
        assert (o.success, o.completed, o.reason, o.mission_time_s, o.error_m,
                o.predicted_m, o.phase_s) == (alone.success, alone.completed, alone.reason,
                                              alone.mission_time_s, alone.error_m,
                                              alone.predicted_m, alone.phase_s)


def test_a_run_that_completes_with_an_estimate_off_the_truth_is_a_failure():
    # seed 8 under the field errors: a standalone GPS's metre moves every estimate, and
    # rgv_b's joint one is 2.70 m off (predicting 3.09 m: it knows)
    o = fly(MISSION, 0, 8, {"field-errors": 1.0})
    assert o.completed is True
    assert o.success is False
    assert o.reason == MISSED
    assert "rgv_b joint: 2.70 m from the truth, required 1 m, predicted 2DRMS 3.09 m" in o.detail
    # the seed's errors alone: every estimate of that flight within its requirement
    assert fly(MISSION, 0, 8, {}).success is True


def test_run_says_so_too(tmp_path):
    out = subprocess.run([*CLI, "run", str(MISSION_PATH), "--seed", "8", "--errors", "field",
                          "--no-record"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert "OFF THE TRUTH: rgv_b joint: 2.70 m from the truth" in out.stdout


def test_a_run_that_raises_is_recorded_with_its_seed_and_reason():
    o = fly(MISSION, 3, 42, {"detection-failure": 5.0})
    assert (o.index, o.seed, o.success, o.reason) == (3, 42, False, "crashed")
    assert "detection_failure=5.0" in o.detail


def test_a_worker_that_dies_is_replaced_and_its_run_recorded(tmp_path):
    # a mission its workers cannot load: every worker dies starting, every run is a crash,
    # and the campaign still comes back with each run accounted for
    result = fly_campaign(tmp_path / "missing.yaml", 2, seed=5, workers=2)
    assert [(o.seed, o.reason) for o in result.outcomes] == [(5, "crashed"), (6, "crashed")]
    assert all("died" in o.detail for o in result.outcomes)


def test_ctrl_c_stops_the_campaign_with_its_partial_summary(tmp_path):
    proc = subprocess.Popen([*CLI, "simulate", str(MISSION_PATH), "--runs", "400",
                             "--workers", "2", "--out", str(tmp_path / "out")], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    first = proc.stderr.readline()  # the log's line at the first run back
    assert first.startswith("simulate: 1 of 400 runs flown"), first
    proc.send_signal(signal.SIGINT)
    out, rest = proc.communicate(timeout=120)
    err = first + rest
    assert proc.returncode == 130, err
    assert "INTERRUPTED after" in out
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert summary["planned"] == 400
    assert 0 < summary["runs"] < 400
    rows = (tmp_path / "out" / "runs.csv").read_text().splitlines()
    assert len(rows) == summary["runs"] + 1
    assert "Traceback" not in err


def test_the_command_prints_the_summary_and_writes_the_results(tmp_path, capsys):
    code = main(["simulate", str(MISSION_PATH), "--runs", "4", "--seed", "6", "--workers", "2",
                 "--errors", "field", "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "4 runs (seeds 6 to 9)" in out
    assert "95% interval" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["runs"] == 4
    assert summary["params"]["field-errors"] == 1.0
    assert summary["failures"][MISSED]["seeds"] == [6, 7, 8, 9]  # a standalone GPS's metre
    header, *rows = (tmp_path / "runs.csv").read_text().splitlines()
    assert header.startswith("index,seed,success,completed,reason,mission_time_s")
    assert "rgv_a_joint_error_m" in header
    assert [r.split(",")[1] for r in rows] == ["6", "7", "8", "9"]


@pytest.mark.parametrize(("args", "words"), [
    (["--runs", "0"], "--runs 0: expected 1 to"),
    (["--runs", "3", "--workers", "0"], "--workers 0: expected 1 to 512"),
    (["--runs", "3", "--detection-failure", "1.5"], "--detection-failure 1.5: expected a"),
    (["--runs", "3", "--false-positive", "nan"], "--false-positive nan: expected a"),
    (["--runs", "3", "--position-sigma", "-1"], "--position-sigma -1.0: expected 0 to 100"),
    (["--runs", "3", "--sweep", "position-sigma=0,101"], "position-sigma=101.0: expected 0"),
])
def test_bad_options_are_usage_errors(args, words, capsys):
    assert main(["simulate", str(MISSION_PATH), *args]) == 2
    assert words in capsys.readouterr().err


def test_an_invalid_mission_flies_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("mission: x\nformat: 1\n")
    assert main(["simulate", str(bad), "--runs", "2"]) == 1
    assert "nothing flown" in capsys.readouterr().err


def test_an_out_that_is_a_file_is_refused(tmp_path, capsys):
    taken = tmp_path / "file"
    taken.write_text("")
    assert main(["simulate", str(MISSION_PATH), "--runs", "2", "--out", str(taken)]) == 2
    assert "is a file" in capsys.readouterr().err


@pytest.mark.parametrize(("k", "n", "low", "high"), [
    (0, 10, 0.0, 0.2775), (10, 10, 0.7225, 1.0), (5, 10, 0.2366, 0.7634),
    (950, 1000, 0.9346, 0.9621),
])
def test_the_wilson_interval(k, n, low, high):
    got = wilson(k, n)
    assert got[0] == pytest.approx(low, abs=5e-4)
    assert got[1] == pytest.approx(high, abs=5e-4)


def test_reasons_count_together_whatever_their_phase_and_numbers():
    phases = MISSION.phases
    assert reason_kind("complete in 300.5 s, all data gathered", phases) == "success"
    assert reason_kind("reached complete without all the data", phases) == \
        "reached a final phase without all the data"
    a = reason_kind("the autopilot refused GUIDED after 3 tries, in search", phases)
    b = reason_kind("the autopilot refused GUIDED after 5 tries, in trail", phases)
    assert a == b


def _outcome(seed: int, success: bool, errors: dict, predicted: dict, reason: str = "success",
             time_s: float | None = 300.0) -> Outcome:
    return Outcome(seed, seed, success, success or reason == MISSED, reason, "", time_s, 310.0,
                   {"search": 100.0, "coarse": 200.0}, errors, predicted)


def test_the_summary_computes_2drms_over_the_campaign_and_counts_failures():
    from alligatr.campaign.campaign import CampaignResult

    outcomes = (
        _outcome(0, True, {"a": {"coarse": 0.3, "fine": None, "joint": None}},
                 {"a": {"coarse": 0.5, "fine": None, "joint": None}}),
        _outcome(1, False, {"a": {"coarse": 0.4, "fine": None, "joint": None}},
                 {"a": {"coarse": 0.2, "fine": None, "joint": None}}, MISSED),
        _outcome(2, False, {}, {}, "crashed", None),
    )
    s = summarize(CampaignResult(outcomes, 3, False, 1.0, 2, 0), REQUIRED_TWO_DRMS_M)
    assert s["success"]["count"] == 1
    assert s["success"]["ci95"] == list(wilson(1, 3))
    coarse = s["accuracy"]["coarse"]
    assert coarse["estimates"] == 2
    assert coarse["two_drms_m"] == pytest.approx(2 * math.sqrt((0.09 + 0.16) / 2))
    assert coarse["truth_within_predicted"] == pytest.approx(0.5)
    assert coarse["meets"] is True
    assert s["accuracy"]["fine"]["estimates"] == 0
    assert s["failures"] == {MISSED: {"count": 1, "seeds": [1]},
                             "crashed": {"count": 1, "seeds": [2]}}
    assert s["mission_time_s"]["runs"] == 2
    assert s["phase_s"] == {"search": 100.0, "coarse": 200.0}
    csv_text = runs_csv(CampaignResult(outcomes, 3, False, 1.0, 2, 0), ["a"], ["search"])
    assert csv_text.splitlines()[1].startswith("0,0,1,1,success,300.0,310.0")


@pytest.mark.parametrize(("text", "name", "values"), [
    ("detection-failure=0:0.9:0.1", "detection-failure",
     [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]),
    ("fps=5,10,30", "fps", [5.0, 10.0, 30.0]),
    ("vote=0,1", "vote", [0.0, 1.0]),
    ("false-positive=0.05:0.05:1", "false-positive", [0.05]),
])
def test_a_sweep_is_read_as_a_person_writes_it(text, name, values):
    from alligatr.campaign.sweep import parse_sweep

    assert parse_sweep(text) == (name, values)


@pytest.mark.parametrize(("text", "words"), [
    ("detection-failure", "expected NAME=START:STOP:STEP"),
    ("speed=1:2:1", "unknown parameter 'speed'"),
    ("detection-failure=0:2:0.5", "expected 0 to 1"),
    ("detection-failure=0.5:0:0.1", "STOP >= START"),
    ("detection-failure=0:1:0", "STEP > 0"),
    ("vote=0,0.5", "expected 0 (off) or 1 (on)"),
    ("fps=a,b", "NAME=V1,V2"),
    ("detection-failure=0:1:0.0001", "a sweep has 400 at most"),
    ("detection-failure=-inf:0:0.1", "STOP >= START"),
    ("detection-failure=0:1:1e-320", "a sweep has 400 at most"),
])
def test_a_bad_sweep_says_what_is_wrong(text, words, capsys):
    assert main(["simulate", str(MISSION_PATH), "--runs", "2", "--sweep", text]) == 2
    assert words in capsys.readouterr().err


def test_three_sweeps_are_refused(capsys):
    assert main(["simulate", str(MISSION_PATH), "--runs", "2", "--sweep", "vote=0,1",
                 "--sweep", "smoother=0,1", "--sweep", "fps=5,10"]) == 2
    assert "one or two parameters" in capsys.readouterr().err


def test_the_parameters_change_the_mission_as_a_mission_file_would():
    from alligatr.campaign.campaign import mission_for

    assert mission_for(MISSION, {}) is MISSION
    off = mission_for(MISSION, {"smoothers": 0.0, "fps": 10.0})
    assert (off.planner.vote_window, off.planner.vote_majority) == (1, 1)
    assert off.planner.estimate_window == 1
    assert {s.rate_hz for s in off.sensors.values()} == {10.0}
    vote_only = mission_for(MISSION, {"vote": 0.0})
    assert vote_only.planner.estimate_window == MISSION.planner.estimate_window
    assert vote_only.planner.vote_window == 1


def test_a_sweep_flies_every_point_on_the_same_seeds_and_plots_it(tmp_path, capsys):
    code = main(["simulate", str(MISSION_PATH), "--runs", "2", "--seed", "3", "--workers", "2",
                 "--sweep", "detection-failure=0,0.6", "--sweep", "smoothers=0,1",
                 "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "detection-failure x smoothers, 4 points of 2 runs" in out
    header, *rows = (tmp_path / "sweep.csv").read_text().splitlines()
    assert header.startswith("detection-failure,smoothers,runs,success,ci95_low")
    assert [r.split(",")[:2] for r in rows] == [["0.0", "0.0"], ["0.0", "1.0"],
                                                ["0.6", "0.0"], ["0.6", "1.0"]]
    runs = (tmp_path / "runs.csv").read_text().splitlines()
    assert len(runs) == 1 + 4 * 2
    assert [r.split(",")[1] for r in runs[1:]] == ["3", "4"] * 4
    png = (tmp_path / "sweep.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(png) > 20_000
    points = json.loads((tmp_path / "sweep.json").read_text())
    assert [p["params"]["smoothers"] for p in points] == [0.0, 1.0, 0.0, 1.0]


@pytest.fixture(scope="module")
def dask_scheduler():
    distributed = pytest.importorskip("distributed")
    # The scheduler's HTTP server listens even without a dashboard, on 8787 unless told
    # otherwise, and warns (an error here) when another cluster of the run holds that port:
    # a port of its own, on loopback.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                  silence_logs=40) as cluster:
        yield cluster.scheduler_address


def test_the_dask_executor_flies_the_same_runs_as_local_processes(dask_scheduler):
    address = dask_scheduler.removeprefix("tcp://")
    on_dask = fly_campaign(MISSION_PATH, 3, seed=7, executor=f"dask://{address}",
                           params={"detection-failure": 0.3})
    here = fly_campaign(MISSION_PATH, 3, seed=7, workers=2, params={"detection-failure": 0.3})
    assert on_dask.workers == 2

    def same(o: Outcome) -> tuple:
        return (o.index, o.seed, o.success, o.completed, o.reason, o.detail, o.mission_time_s,
                o.duration_s, o.phase_s, o.error_m, o.predicted_m)

    assert [same(o) for o in on_dask.outcomes] == [same(o) for o in here.outcomes]


def test_simulate_on_dask_from_the_command_line(dask_scheduler, capsys):
    assert main(["simulate", str(MISSION_PATH), "--runs", "2", "--executor",
                 f"dask://{dask_scheduler.removeprefix('tcp://')}"]) == 0
    assert "2 runs (seeds 0 to 1), 2 workers" in capsys.readouterr().out


def test_an_unreachable_scheduler_is_one_line(capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert main(["simulate", str(MISSION_PATH), "--runs", "2", "--executor",
                 f"dask://127.0.0.1:{port}"]) == 2
    err = capsys.readouterr().err
    assert f"no Dask scheduler answers at 127.0.0.1:{port}" in err
    assert "Traceback" not in err


def test_a_bad_executor_is_a_usage_error(capsys):
    assert main(["simulate", str(MISSION_PATH), "--runs", "2", "--executor", "spark"]) == 2
    assert "expected processes or dask://HOST:PORT" in capsys.readouterr().err


def test_the_wilson_interval_always_holds_the_rate_itself():
    assert wilson(0, 3)[0] == 0.0
    assert wilson(10, 10)[1] == 1.0
    for n in range(1, 60):
        for k in range(n + 1):
            low, high = wilson(k, n)
            assert low <= k / n <= high


def test_a_sweep_whose_points_all_fail_or_all_succeed_is_plotted(tmp_path):
    from alligatr.campaign.sweep import plot_sweep

    rows = [{"detection-failure": x, "runs": 3, "success": p, "ci95_low": wilson(k, 3)[0],
             "ci95_high": wilson(k, 3)[1], "coarse_2drms_m": math.nan,
             "fine_2drms_m": math.nan, "joint_2drms_m": math.nan, "top_failure": ""}
            for x, p, k in ((0.0, 1.0, 3), (1.0, 0.0, 0))]
    plot_sweep(["detection-failure"], rows, tmp_path / "s.png", "t", REQUIRED_TWO_DRMS_M)
    assert (tmp_path / "s.png").stat().st_size > 10_000


def test_campaigns_sharing_a_dask_cluster_get_their_own_runs(dask_scheduler):
    address = f"dask://{dask_scheduler.removeprefix('tcp://')}"
    clear = fly_campaign(MISSION_PATH, 2, seed=0, executor=address)
    blind = fly_campaign(MISSION_PATH, 2, seed=0, executor=address,
                         params={"detection-failure": 0.9})
    assert [o.params for o in blind.outcomes] == [{"detection-failure": 0.9}] * 2
    assert [o.mission_time_s for o in clear.outcomes] != \
        [o.mission_time_s for o in blind.outcomes]
