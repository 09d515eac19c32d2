"""Every transition of every phase of the reference mission, at engine level.

Each test drives ``Engine.tick`` at the mission's 2 Hz with hand-made vehicle states and
synthetic marker observations (see ``harness.py``), and asserts the phase after each tick and
the reason of the change. Ordinary transitions win the phase vote on the third tick their guard
is true (3 of the last 5), so a guard that turns true on tick ``k`` changes the phase on
``k + 2``.
"""

from __future__ import annotations

import pytest
from scenario.harness import Drive, moving, no_changes, only_change

from alligatr.mission.model import Mission

IN_VIEW = "next_target.in_view and not next_target.coarse_done"
HELD = "held(focus.speed < 0.2 m/s, 3 s)"
A_XY = (20.0, 20.0)
B_XY = (30.0, 26.0)


def vote_ticks(drive: Drive) -> None:
    """The two ticks a true guard needs before the vote gives it the phase."""
    before = drive.phase
    first, second = drive.ticks(2)
    assert (first.phase, second.phase) == (before, before)
    assert no_changes([first, second])


# -- takeoff ------------------------------------------------------------------------------


def test_takeoff_climbs_at_the_pad_until_in_band(drive: Drive, mission: Mission) -> None:
    # The climb aims at 45 ft, inside the band by the altimeter's error; the band is reached
    # (drone.in_band) at its 30 ft floor.
    assert mission.phases["takeoff"].motion.params["altitude"] > mission.field.altitude_min_m
    hx, hy = mission.field.home_m
    drive.drone = (hx, hy, 0.0)
    for d in drive.ticks(6):
        assert d.phase == "takeoff"
        assert not d.changes
        # Climb: straight up over the pad, a transit leg (the pad is outside the field).
        assert d.setpoint is not None
        assert d.setpoint.transit
        assert (d.setpoint.x_m, d.setpoint.y_m) == pytest.approx((hx, hy))
        assert d.setpoint.z_m == pytest.approx(mission.phases["takeoff"].motion.params["altitude"])
    # Outside the field the whole time, but takeoff is exempt from the boundary rule.
    drive.drone = (hx, hy, mission.field.altitude_min_m + 0.1)
    vote_ticks(drive)
    d = drive.tick()
    assert only_change(d) == ("takeoff", "search", "drone.in_band")
    assert d.phase == "search"
    assert not d.changes[0].safety
    assert d.changes[0].focus is None


def test_takeoff_below_the_band_never_leaves(drive: Drive, mission: Mission) -> None:
    drive.drone = (*mission.field.home_m, mission.field.altitude_min_m - 0.5)
    assert all(d.phase == "takeoff" for d in drive.ticks(20))


# -- search -------------------------------------------------------------------------------


def test_search_trails_rgv_a_when_it_comes_into_view(drive: Drive) -> None:
    drive.force("search")
    assert no_changes(drive.ticks(4))  # nothing in view: keep searching
    drive.visible["rgv_a"] = A_XY
    vote_ticks(drive)
    d = drive.tick()
    assert only_change(d) == ("search", "trail", IN_VIEW)
    assert d.changes[0].focus == "rgv_a"
    assert drive.engine.focus == "rgv_a"


def test_search_takes_the_targets_in_declared_order(drive: Drive) -> None:
    drive.force("search")
    drive.visible.update(rgv_b=B_XY, rgv_a=A_XY)
    d = drive.until(lambda d: bool(d.changes))
    assert only_change(d) == ("search", "trail", IN_VIEW)
    assert d.changes[0].focus == "rgv_a"


def test_search_picks_rgv_b_when_rgv_a_is_localized(drive: Drive) -> None:
    drive.force("search")
    drive.localize("rgv_a")
    drive.visible.update(rgv_a=A_XY, rgv_b=B_XY)
    vote_ticks(drive)
    d = drive.tick()
    assert only_change(d) == ("search", "trail", IN_VIEW)
    assert d.changes[0].focus == "rgv_b"


def test_search_ignores_a_localized_target_alone_in_view(drive: Drive) -> None:
    drive.force("search")
    drive.localize("rgv_a")
    drive.visible["rgv_a"] = A_XY
    decisions = drive.ticks(12)
    assert no_changes(decisions)
    assert drive.phase == "search"


def test_search_goes_to_fine_when_the_next_targets_coarse_data_is_done(drive: Drive) -> None:
    drive.force("search")
    drive.localize("rgv_a", fine=False)  # coarse done, fine not: e.g. lost during fine
    drive.visible["rgv_a"] = A_XY
    vote_ticks(drive)
    d = drive.tick()
    assert only_change(d) == ("search", "fine", "next_target.coarse_done")
    assert d.changes[0].focus == "rgv_a"


def test_search_goes_to_joint_when_all_are_localized(drive: Drive) -> None:
    drive.force("search")
    drive.localize("rgv_a")
    drive.localize("rgv_b")
    vote_ticks(drive)  # nothing needs to be in view
    d = drive.tick()
    assert only_change(d) == ("search", "joint", "all_localized")


# -- trail --------------------------------------------------------------------------------


def test_trail_goes_to_coarse_once_the_target_stayed_slow_for_3_s(drive: Drive) -> None:
    drive.force("trail", "rgv_a")
    stop_at = 6.0
    drive_then_stop = moving(5.0, 20.0, 1.0, 0.0)
    drive.visible["rgv_a"] = lambda t: drive_then_stop(min(t, stop_at))
    speeds: list[tuple[float, float]] = []
    while True:
        d = drive.tick()
        speeds.append((d.time_s, drive.track("rgv_a").speed_mps))
        if d.changes:
            break
        assert d.phase == "trail"
        assert d.time_s < 30.0
    assert only_change(d) == ("trail", "coarse", HELD)
    assert d.changes[0].focus == "rgv_a"
    # The first tick of the last unbroken run of speeds under 0.2 m/s: the held() starts
    # there, is true 3 s later, and wins the vote on its third true tick.
    slow_from = d.time_s
    for t, speed in reversed(speeds):
        if speed >= 0.2:
            break
        slow_from = t
    assert slow_from > stop_at  # it was driving before
    assert d.time_s == pytest.approx(slow_from + 3.0 + 2 * drive.dt)


def test_trail_a_pause_shorter_than_3_s_does_not_count(drive: Drive) -> None:
    drive.force("trail", "rgv_a")
    # Drive east for 6 s, stand 3 s, drive on: the 2 s speed fit is under 0.2 m/s for
    # less than 3 s of it.
    def where(t: float) -> tuple[float, float]:
        driven = min(t, 6.0) + max(0.0, t - 9.0)
        return (5.0 + 1.0 * driven, 20.0)

    drive.visible["rgv_a"] = where
    slow_run = longest = 0.0
    for _ in range(40):
        d = drive.tick()
        assert d.phase == "trail"
        assert not d.changes
        if drive.track("rgv_a").speed_mps < 0.2:
            slow_run += drive.dt
            longest = max(longest, slow_run)
        else:
            slow_run = 0.0
    assert 0.0 < longest < 3.0  # the condition was true, but not for long enough


def test_trail_goes_back_to_search_when_the_focus_is_lost(drive: Drive) -> None:
    drive.force("trail", "rgv_a")
    drive.visible["rgv_a"] = moving(5.0, 20.0, 1.0, 0.0)
    assert no_changes(drive.ticks(8))
    last_seen = drive.track("rgv_a").last_seen_s
    del drive.visible["rgv_a"]
    d = drive.until(lambda d: bool(d.changes))
    assert only_change(d) == ("trail", "search", "focus.lost")
    # Lost after 3 s unseen; the vote takes two more ticks.
    lost_at = next(d.time_s for d in drive.decisions if d.time_s - last_seen > 3.0)
    assert d.time_s == pytest.approx(lost_at + 2 * drive.dt)


# -- coarse -------------------------------------------------------------------------------


def test_coarse_gathers_60_s_then_goes_to_fine(drive: Drive, mission: Mission) -> None:
    drive.force("coarse", "rgv_a")
    drive.visible["rgv_a"] = A_XY
    coarse = []
    while True:
        d = drive.tick()
        coarse.append(drive.track("rgv_a").data_s["coarse"])
        if d.changes:
            break
        assert d.phase == "coarse"
        assert d.time_s < 100.0
    assert only_change(d) == ("coarse", "fine", "focus.coarse_done")
    assert d.changes[0].focus == "rgv_a"
    # Half a second per tick while the primary camera sees the focus (none on the first
    # tick, which has no interval behind it); done at 60 s, then the vote.
    assert coarse[:3] == [0.0, 0.5, 1.0]
    done = next(i for i, c in enumerate(coarse) if c >= mission.collection.coarse_s)
    assert coarse[done] == pytest.approx(mission.collection.coarse_s)
    assert len(coarse) - 1 == done + 2
    assert drive.track("rgv_a").data_s["fine"] == 0.0  # fine is the secondary camera's


def test_coarse_counts_only_the_primary_camera(drive: Drive) -> None:
    drive.force("coarse", "rgv_a")
    drive.sensors = ("secondary",)
    drive.visible["rgv_a"] = A_XY
    drive.ticks(10)
    assert drive.track("rgv_a").data_s["coarse"] == 0.0


def test_coarse_to_trail_when_the_target_moves_keeps_the_coarse_data(drive: Drive) -> None:
    drive.force("coarse", "rgv_a")
    drive.visible["rgv_a"] = A_XY
    drive.ticks(21)
    gathered = drive.track("rgv_a").data_s["coarse"]
    assert gathered == pytest.approx(10.0)
    # It drives off east at 1 m/s.
    drive.visible["rgv_a"] = moving(*A_XY, 1.0, 0.0, t0=drive.now)
    d = drive.until(lambda d: bool(d.changes))
    assert only_change(d) == ("coarse", "trail", "focus.moving and not focus.coarse_done")
    kept = drive.track("rgv_a").data_s["coarse"]
    assert kept > gathered  # it was still seen, in coarse, until the change
    # Trailing gathers nothing, and forgets nothing.
    for _ in range(4):
        drive.tick()
        assert drive.track("rgv_a").data_s["coarse"] == kept
    # It stops: back to coarse, and the data grows from where it was.
    here = drive.visible["rgv_a"](drive.now)  # type: ignore[operator]
    drive.visible["rgv_a"] = here
    d = drive.until(lambda d: bool(d.changes))
    assert only_change(d) == ("trail", "coarse", HELD)
    assert drive.track("rgv_a").data_s["coarse"] == kept
    drive.tick()
    assert drive.track("rgv_a").data_s["coarse"] == pytest.approx(kept + drive.dt)


def test_coarse_goes_to_search_when_the_focus_is_lost(drive: Drive) -> None:
    drive.force("coarse", "rgv_a")
    drive.visible["rgv_a"] = A_XY
    drive.ticks(5)
    gathered = drive.track("rgv_a").data_s["coarse"]
    del drive.visible["rgv_a"]
    d = drive.until(lambda d: bool(d.changes))
    assert only_change(d) == ("coarse", "search", "focus.lost and not focus.coarse_done")
    assert drive.track("rgv_a").data_s["coarse"] == gathered


def test_coarse_with_the_data_done_goes_to_fine_even_when_lost(drive: Drive) -> None:
    drive.force("coarse", "rgv_a")
    drive.visible["rgv_a"] = A_XY
    drive.ticks(3)
    drive.localize("rgv_a", fine=False)
    del drive.visible["rgv_a"]
    d = drive.until(lambda d: bool(d.changes))
    assert only_change(d) == ("coarse", "fine", "focus.coarse_done")


# -- fine ---------------------------------------------------------------------------------


def _into_fine(drive: Drive) -> None:
    drive.force("fine", "rgv_a")
    drive.localize("rgv_a", fine=False)
    drive.visible["rgv_a"] = A_XY


def test_fine_goes_to_joint_only_when_both_are_localized(drive: Drive,
                                                         mission: Mission) -> None:
    _into_fine(drive)
    drive.localize("rgv_b")
    fine = []
    while True:
        d = drive.tick()
        fine.append(drive.track("rgv_a").data_s["fine"])
        if d.changes:
            break
        assert d.phase == "fine"
        assert d.time_s < 60.0
    assert only_change(d) == ("fine", "joint", "focus.fine_done and all_localized")
    done = next(i for i, f in enumerate(fine) if f >= mission.collection.fine_s)
    assert len(fine) - 1 == done + 2


def test_fine_goes_to_search_when_only_the_focus_is_localized(drive: Drive) -> None:
    _into_fine(drive)
    d = drive.until(lambda d: bool(d.changes), limit=200)
    assert only_change(d) == ("fine", "search", "focus.fine_done and not all_localized")
    assert drive.track("rgv_a").localized(drive.mission)
    # On to the next target: rgv_a, still in view, is never acquired again.
    drive.visible["rgv_b"] = B_XY
    d = drive.until(lambda d: bool(d.changes))
    assert only_change(d) == ("search", "trail", IN_VIEW)
    assert d.changes[0].focus == "rgv_b"


def test_fine_counts_only_the_secondary_camera(drive: Drive) -> None:
    _into_fine(drive)
    drive.sensors = ("primary",)
    drive.ticks(10)
    assert drive.track("rgv_a").data_s["fine"] == 0.0
    drive.sensors = ("secondary",)
    drive.ticks(3)
    assert drive.track("rgv_a").data_s["fine"] == pytest.approx(1.5)


def test_fine_goes_to_trail_when_the_target_moves(drive: Drive) -> None:
    _into_fine(drive)
    drive.ticks(6)
    drive.visible["rgv_a"] = moving(*A_XY, 0.0, 1.0, t0=drive.now)
    d = drive.until(lambda d: bool(d.changes))
    assert only_change(d) == ("fine", "trail", "focus.moving and not focus.fine_done")
    kept = drive.track("rgv_a").data_s["fine"]
    assert 0.0 < kept < drive.mission.collection.fine_s
    drive.ticks(3)
    assert drive.track("rgv_a").data_s["fine"] == kept


def test_fine_goes_to_search_when_the_focus_is_lost(drive: Drive) -> None:
    _into_fine(drive)
    drive.ticks(4)
    del drive.visible["rgv_a"]
    d = drive.until(lambda d: bool(d.changes))
    assert only_change(d) == ("fine", "search", "focus.lost and not focus.fine_done")


# -- joint and complete -------------------------------------------------------------------


def test_joint_gathers_20_s_of_both_in_view_then_completes(drive: Drive,
                                                           mission: Mission) -> None:
    drive.force("joint", "rgv_b")
    drive.localize("rgv_a")
    drive.localize("rgv_b")
    drive.visible["rgv_a"] = A_XY
    drive.ticks(4)
    assert drive.tracker.joint_s == 0.0  # one target in view counts for nothing
    drive.visible["rgv_b"] = B_XY
    joint = []
    while True:
        d = drive.tick()
        joint.append(drive.tracker.joint_s)
        if d.changes:
            break
        assert d.phase == "joint"
        assert d.time_s < 60.0
    assert only_change(d) == ("joint", "complete", "joint_done")
    done = next(i for i, j in enumerate(joint) if j >= mission.collection.joint_s)
    assert joint[done] == pytest.approx(mission.collection.joint_s)
    assert len(joint) - 1 == done + 2
    assert drive.track("rgv_a").data_s["joint"] == drive.track("rgv_b").data_s["joint"]
    assert drive.engine.finished


def test_complete_flies_home_and_is_never_left(drive: Drive, mission: Mission) -> None:
    drive.force("complete")
    hx, hy = mission.field.home_m
    outside: list[dict[str, float] | None] = [{"x_m": -40.0}, {"z_m": 40.0}, {}, None]
    for _ in range(5):
        for changes in outside:
            d = drive.tick(None if changes is None else drive.state(**changes))
            assert d.phase == "complete"
            assert not d.changes
            if d.setpoint is not None:
                assert d.setpoint.transit
                assert (d.setpoint.x_m, d.setpoint.y_m) == pytest.approx((hx, hy))
    d = drive.tick(at=drive.now + 1000.0)  # the time limit does not apply to a final phase
    assert d.phase == "complete"
    assert not d.changes
