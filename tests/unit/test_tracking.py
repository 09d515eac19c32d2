"""The tracker: association, the smoother, motion with hysteresis, lost, data gathered."""

from __future__ import annotations

import dataclasses
import math
import random
from pathlib import Path

import pytest
from support import with_tracking

from alligatr.api import Observation
from alligatr.mission.model import Mission
from alligatr.tracking import Tracker, TrackerSettings
from alligatr.validation import load, validate_text

ROOT = Path(__file__).resolve().parents[2]
MISSION = load(ROOT / "missions" / "alligatr.yaml")
COV = ((0.04, 0.0), (0.0, 0.04))  # 0.2 m one sigma
FPS = 30.0


def _obs(t: float, x: float, y: float, marker: int | None = None, sensor: str = "primary",
         cov: tuple[tuple[float, float], tuple[float, float]] = COV) -> Observation:
    return Observation(x, y, cov, t, sensor, marker, "test")


def _feed(tracker: Tracker, t0: float, t1: float, where, marker: int | None = None,
          rng: random.Random | None = None, sensor: str = "primary") -> float:
    """Frames at 30 fps from t0 to t1 of a target at where(t); ticks at 2 Hz. Returns t1."""
    rng = rng or random.Random(1)
    n = round((t1 - t0) * FPS)
    for i in range(n):
        t = t0 + (i + 1) / FPS  # frames in (t0, t1], as a tick at t1 sees them
        x, y = where(t)
        tracker.add([_obs(t, x + rng.gauss(0, 0.2), y + rng.gauss(0, 0.2), marker, sensor)])
        if i % 15 == 14:
            tracker.update(t)
    return t1


def test_markers_name_their_target_and_the_smoother_averages() -> None:
    tracker = Tracker(MISSION)
    _feed(tracker, 0.0, 2.0, lambda t: (10.0, 20.0), marker=2)
    tracker.update(2.0)
    b = tracker.tracks["rgv_b"]
    assert b.seen
    assert b.identified
    assert not tracker.tracks["rgv_a"].seen
    assert math.hypot(b.x_m - 10.0, b.y_m - 20.0) < 0.15  # 15 frames of 0.2 m: ~0.05 m
    assert b.accuracy_m == pytest.approx(2 * math.sqrt(2 * 0.04 / 15), rel=0.2)
    tracker.add([_obs(2.0, 1.0, 1.0, marker=7)])  # no target carries marker 7
    assert tracker.ignored == 1


def test_a_blob_that_persists_becomes_the_first_unseen_target_and_a_false_one_never() -> None:
    tracker = Tracker(MISSION)
    rng = random.Random(3)
    # false positives: a blob at a new random place every frame for 10 s
    for i in range(300):
        tracker.add([_obs(i / FPS, rng.uniform(0, 45), rng.uniform(0, 45))])
    assert not any(t.seen for t in tracker.tracks.values())
    # a real vehicle seen as a blob for half a second
    _feed(tracker, 10.0, 10.5, lambda t: (30.0, 5.0))
    a = tracker.tracks["rgv_a"]
    assert a.seen
    assert not a.identified
    # ... whose marker is read later: it was rgv_b all along
    _feed(tracker, 10.5, 11.0, lambda t: (30.0, 5.0), marker=2)
    tracker.update(11.0)
    assert tracker.tracks["rgv_b"].seen
    assert tracker.tracks["rgv_b"].identified
    assert not tracker.tracks["rgv_a"].seen


def test_blobs_near_a_localized_target_are_ignored() -> None:
    tracker = Tracker(MISSION)
    _feed(tracker, 0.0, 1.0, lambda t: (10.0, 10.0), marker=1)
    tracker.update(1.0)
    a = tracker.tracks["rgv_a"]
    a.data_s["coarse"], a.data_s["fine"] = 60.0, 30.0
    before = len(a._obs)
    ignored = tracker.ignored
    _feed(tracker, 1.0, 2.0, lambda t: (10.3, 10.0))
    assert len(a._obs) == before
    assert tracker.ignored - ignored == 30
    assert not tracker.tracks["rgv_b"].seen  # never a second target either


def test_stopped_and_moving_switch_with_hysteresis_and_lost_clears_both() -> None:
    tracker = Tracker(MISSION)
    s = tracker.settings
    t = _feed(tracker, 0.0, 4.0, lambda t: (5.0 + 1.5 * t, 10.0), marker=1)
    a = tracker.tracks["rgv_a"]
    assert a.moving
    assert not a.stopped
    assert a.speed_mps == pytest.approx(1.5, abs=0.2)
    # stops at t = 4 s: not stopped at once (a pause at a turn is not a stop) ...
    t = _feed(tracker, t, t + 1.0, lambda t: (11.0, 10.0), marker=1)
    assert not a.stopped
    assert a.moving
    # ... but once the speed fit has forgotten the drive and the hysteresis has passed
    t = _feed(tracker, t, t + s.speed_window_s + s.hysteresis_s, lambda t: (11.0, 10.0),
              marker=1)
    assert a.stopped
    assert not a.moving
    # nothing more: lost after the timeout, and neither stopped nor moving
    tracker.update(t + s.lost_after_s - 0.1)
    assert not a.lost(t + s.lost_after_s - 0.1, s)
    tracker.update(t + s.lost_after_s + 0.5)
    assert a.lost(t + s.lost_after_s + 0.5, s)
    assert not a.stopped
    assert not a.moving
    signals = tracker.signals("rgv_a", t + s.lost_after_s + 0.5, (0.0, 0.0))
    assert signals["lost"]
    assert "speed" not in signals


def test_a_stopped_target_seen_for_a_moment_is_not_made_moving_by_a_short_fit() -> None:
    # It drops out of view; three frames a tick apart come back. A line through three noisy
    # points a frame apart reads metres per second: no fit, the speed is unknown, and it
    # stays stopped.
    tracker = Tracker(MISSION)
    s = tracker.settings
    a = tracker.tracks["rgv_a"]
    t = _feed(tracker, 0.0, 8.0, lambda t: (11.0, 10.0), marker=1)
    assert a.stopped
    t += s.speed_window_s  # out of view for a while
    tracker.add([_obs(t, 11.0, 10.0, 1), _obs(t + 1 / FPS, 11.3, 10.0, 1),
                 _obs(t + 2 / FPS, 11.0, 10.2, 1)])
    for k in range(5):
        tracker.update(t + 0.1 + 0.5 * k)
        assert a.stopped
        assert not a.moving
        assert "speed" not in tracker.signals("rgv_a", t + 0.1 + 0.5 * k, (0.0, 0.0))


def test_a_stopped_target_seen_with_half_a_metre_of_noise_reads_stopped() -> None:
    # From 45 ft with the attitude's 2 degrees of noise each point is about 0.5 m off, and half
    # the frames are lost: the speed fit spans 4 s so that a stopped target reads under the
    # mission's 0.2 m/s on nearly every tick, and holding that for 3 s does not take minutes.
    tracker = Tracker(MISSION)
    rng = random.Random(5)
    speeds = []
    for i in range(int(60 * FPS)):
        t = (i + 1) / FPS
        if rng.random() < 0.5:
            tracker.add([_obs(t, 11.0 + rng.gauss(0, 0.5), 10.0 + rng.gauss(0, 0.5), 1,
                              cov=((0.25, 0.0), (0.0, 0.25)))])
        if i % 15 == 14:
            tracker.update(t)
            if t > 5.0:
                speeds.append(tracker.tracks["rgv_a"].speed_mps)
    assert sum(v < 0.2 for v in speeds) / len(speeds) > 0.97
    assert tracker.tracks["rgv_a"].stopped


def test_data_counts_only_the_collecting_sensor_and_joint_needs_everyone() -> None:
    tracker = Tracker(MISSION)
    coarse = MISSION.phases["coarse"].collect
    joint = MISSION.phases["joint"].collect
    assert coarse is not None
    assert joint is not None
    t = 0.0
    for _ in range(20):  # 10 s, ticks of 0.5 s; rgv_a by both cameras, rgv_b by secondary only
        _feed(tracker, t, t + 0.5, lambda t: (10.0, 10.0), marker=1)
        _feed(tracker, t, t + 0.5, lambda t: (30.0, 30.0), marker=2, sensor="secondary")
        tracker.collect(coarse, "rgv_a", t, t + 0.5)
        tracker.collect(joint, None, t, t + 0.5)
        t += 0.5
    a, b = tracker.tracks["rgv_a"], tracker.tracks["rgv_b"]
    assert a.data_s["coarse"] == pytest.approx(10.0)
    assert b.data_s["coarse"] == 0.0  # not the focus
    assert tracker.joint_s == 0.0  # rgv_b is never seen by the primary camera
    assert len(a.collected["coarse"]) == 300
    tracker.collect(coarse, None, t, t + 0.5)  # no focus: nothing
    assert a.data_s["coarse"] == pytest.approx(10.0)


def test_the_tracker_is_deterministic() -> None:
    def run() -> list[tuple[float | None, float | None]]:
        tracker = Tracker(MISSION)
        _feed(tracker, 0.0, 5.0, lambda t: (5.0 + t, 10.0 + 0.5 * t), marker=1,
              rng=random.Random(9))
        tracker.update(5.0)
        return [(t.x_m, t.y_m) for t in tracker.tracks.values()]

    assert run() == run()


def test_a_target_whose_marker_is_being_read_takes_no_blobs() -> None:
    # A false positive next to a vehicle whose marker is read is not that vehicle (a blob of it
    # was merged into the marker), whichever camera saw it: it must not move the track. Once
    # the marker has not been read for marker_memory_s, blobs feed the track again.
    for takes in (False, True):
        tracker = Tracker(MISSION, dataclasses.replace(TrackerSettings.for_mission(MISSION),
                                                       identified_takes_blobs=takes))
        _feed(tracker, 0.0, 1.0, lambda t: (10.0, 10.0), marker=1, sensor="primary")
        a = tracker.tracks["rgv_a"]
        before = len(a._obs)
        tracker.add([_obs(1.01, 10.8, 10.0, sensor="primary")])  # inside the gate
        tracker.add([_obs(1.02, 10.1, 10.0, sensor="secondary")])
        assert len(a._obs) == before
        later = 1.0 + tracker.settings.marker_memory_s + 0.1
        tracker.add([_obs(later, 10.1, 10.0, sensor="secondary")])
        assert len(a._obs) == before + takes


def test_blobs_beside_an_identified_target_never_become_another_target() -> None:
    # rgv_b's marker is read; then its blob alone, for a second (the marker unread): that is
    # rgv_b (or clutter beside it), not rgv_a, which is still somewhere unseen.
    tracker = Tracker(MISSION)
    _feed(tracker, 0.0, 1.0, lambda t: (20.0, 10.0), marker=2)
    _feed(tracker, 1.0, 3.0, lambda t: (20.1, 10.0))
    tracker.update(3.0)
    assert not tracker.tracks["rgv_a"].seen
    assert tracker.ignored == 60


# -- the mission's tracking: section --------------------------------------------------------

def _tracking(section: str) -> Mission:
    """The reference mission with ``section`` (YAML lines under ``tracking:``)."""
    result = validate_text(with_tracking(f"tracking:\n{section}\n"), "m.yaml")
    assert result.mission is not None, [d.format() for d in result.diagnostics]
    return result.mission


def _lost(tracker: Tracker, now: float) -> bool:
    tracker.update(now)
    return bool(tracker.signals("rgv_a", now, (0.0, 0.0))["lost"])


def test_a_shorter_lost_after_makes_a_target_lost_sooner() -> None:
    quick = Tracker(_tracking("  lost_after: 1 s"))
    usual = Tracker(MISSION)
    for tracker in (quick, usual):
        _feed(tracker, 0.0, 2.0, lambda t: (10.0, 10.0), marker=1)  # last seen at 2 s
    assert (quick.settings.lost_after_s, usual.settings.lost_after_s) == (1.0, 3.0)
    assert not _lost(quick, 2.9)
    assert not _lost(usual, 2.9)
    assert _lost(quick, 3.1)  # 1.1 s unseen
    assert not _lost(usual, 3.1)
    assert not _lost(usual, 4.9)
    assert _lost(usual, 5.1)  # 3.1 s unseen


def test_the_speed_thresholds_of_the_mission_decide_stopped_and_moving() -> None:
    # 0.35 m/s: between the reference mission's 0.2 and 0.5 m/s, so neither stopped nor moving
    # there; moving over 0.25 m/s, stopped under 0.45 m/s.
    states = {}
    slow = _tracking("  stopped_below: 0.1 m/s\n  moving_above: 0.25 m/s")
    fast = _tracking("  stopped_below: 0.45 m/s\n  moving_above: 0.6 m/s")
    for name, mission in (("usual", MISSION), ("slow", slow), ("fast", fast)):
        tracker = Tracker(mission)
        _feed(tracker, 0.0, 10.0, lambda t: (5.0 + 0.35 * t, 10.0), marker=1)
        a = tracker.tracks["rgv_a"]
        assert a.speed_mps == pytest.approx(0.35, abs=0.05)
        states[name] = (a.stopped, a.moving)
    assert states == {"usual": (False, False), "slow": (False, True), "fast": (True, False)}


def test_a_longer_hysteresis_makes_a_target_moving_later() -> None:
    def moving_at(mission: Mission, t: float) -> bool:
        tracker = Tracker(mission)
        _feed(tracker, 0.0, t, lambda t: (5.0 + 1.5 * t, 10.0), marker=1)
        return tracker.tracks["rgv_a"].moving

    slow = _tracking("  hysteresis: 3 s")
    assert moving_at(MISSION, 4.0)  # a fit from 2 s (half the speed window), then 1 s more
    assert not moving_at(slow, 4.0)
    assert moving_at(slow, 6.0)


def test_a_blob_becomes_a_target_after_as_many_hits_as_the_mission_asks() -> None:
    def seen_after(mission: Mission, t: float) -> bool:
        tracker = Tracker(mission)
        _feed(tracker, 0.0, t, lambda t: (30.0, 5.0))  # blobs, 30 frames a second
        return tracker.tracks["rgv_a"].seen

    patient = _tracking("  confirm: {hits: 12, within: 1 s}")
    assert seen_after(MISSION, 0.3)  # 9 frames: more than 6
    assert not seen_after(patient, 0.3)
    assert seen_after(patient, 0.5)  # 15 frames


def test_every_key_of_the_section_reaches_the_tracker_of_a_run() -> None:
    from alligatr.mission.model import Tracking
    from alligatr.run import Run, RunOptions

    mission = _tracking(
        "  lost_after: 4 s\n  stopped_below: 0.1 m/s\n  moving_above: 0.7 m/s\n"
        "  hysteresis: 2 s\n  speed_window: 5 s\n  confirm: {hits: 8, within: 2 s}\n"
        "  gate: 9.2\n  prediction_sigma: 1 m\n  max_target_speed: 4 m/s\n"
        "  ignore_radius: 3 m\n  marker_memory: 1.5 s\n  identified_takes_blobs: true")
    expected = Tracking(4.0, 0.1, 0.7, 2.0, 5.0, 8, 2.0, 9.2, 1.0, 4.0, 3.0, 1.5, True)
    assert all(getattr(expected, f.name) != getattr(Tracking(), f.name)
               for f in dataclasses.fields(Tracking))
    assert mission.tracking == expected
    settings = TrackerSettings.for_mission(mission)
    for f in dataclasses.fields(Tracking):
        assert getattr(settings, f.name) == getattr(expected, f.name), f.name
    assert (settings.window_s, settings.in_view_s) == (0.5, 0.5)  # 15 frames at 30 Hz
    # A run (and so a replay and a resume, which are runs) tracks with them.
    assert Run(mission, RunOptions(seed=0)).tracker.settings == settings


def test_the_reference_missions_settings_are_the_trackers_defaults() -> None:
    assert TrackerSettings.for_mission(MISSION) == TrackerSettings()
    without = validate_text(with_tracking(""), "m.yaml").mission
    assert without is not None
    assert TrackerSettings.for_mission(without) == TrackerSettings()


def test_the_guard_reference_gives_each_tracker_signal_its_settings_and_their_defaults() -> None:
    from alligatr.mission import reference
    from alligatr.mission.signals import TARGET_SIGNALS

    page = reference.guards_markdown()
    for sentence in ("not observed for longer than `tracking.lost_after` (default 3 s)",
                     "under `tracking.stopped_below` (default 0.2 m/s) for "
                     "`tracking.hysteresis` (default 1 s)",
                     "over `tracking.moving_above` (default 0.5 m/s)",
                     "`tracking.speed_window` (default 4 s)",
                     "`tracking.confirm.hits` (default 6) frames within "
                     "`tracking.confirm.within` (default 1 s)",
                     "`planner.estimate_window` (default 15)"):
        assert sentence in page
    [lost] = [s for s in TARGET_SIGNALS if s.name.endswith(".lost")]
    typo = dataclasses.replace(lost, doc="Unseen for `tracking.lost_aftr`.")
    with pytest.raises(ValueError, match=r"tracking\.lost_aftr"):
        reference.signal_doc(typo)
