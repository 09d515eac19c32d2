"""Fault containment: a broken motion primitive never breaks the tick nor leaves the fence.

A primitive that raises, returns NaN or returns something that is not a Setpoint is a fault:
the engine holds the last safe setpoint (before there is one, the drone's position), counts
the fault under the plugin's name and goes on. Whatever the vehicle reports and whatever the
tracker holds, every setpoint the engine sends lies inside the geofence, or inside the transit
box when it is marked ``transit``.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scenario.harness import MARKERS, Drive, inside_fence, only_change

from alligatr.api import MotionContext, Observation, Setpoint, VehicleState
from alligatr.mission.model import Mission
from alligatr.registry import Registry
from alligatr.safety import clamp
from alligatr.tracking import Tracker

A_XY = (20.0, 20.0)


class Broken:
    """A motion primitive that fails in one way, and counts its calls."""

    def __init__(self, how: str) -> None:
        self.how = how
        self.calls = {"start": 0, "step": 0, "stop": 0}

    def start(self, ctx: MotionContext) -> None:
        self.calls["start"] += 1
        if self.how == "start raises":
            raise RuntimeError("cannot start")

    def step(self, ctx: MotionContext) -> Any:
        self.calls["step"] += 1
        return {
            "raises": lambda: 1 / 0,
            "start raises": lambda: Setpoint(1.0, 2.0, 12.0),
            "stop raises": lambda: Setpoint(1.0, 2.0, 12.0),
            "nan": lambda: Setpoint(math.nan, 10.0, 12.0),
            "inf": lambda: Setpoint(10.0, 10.0, math.inf),
            "nan yaw": lambda: Setpoint(10.0, 10.0, 12.0, yaw_rad=math.nan),
            "inf speed": lambda: Setpoint(10.0, 10.0, 12.0, speed_mps=math.inf),
            "a tuple": lambda: (10.0, 10.0, 12.0),
            "None": lambda: None,
            "text coordinates": lambda: Setpoint("10", 10.0, 12.0),  # type: ignore[arg-type]
            "far away": lambda: Setpoint(1e9, -1e9, 1e9),
            "far away in transit": lambda: Setpoint(-1e9, 1e9, -1e9, transit=True),
            "huge int": lambda: Setpoint(10**400, 10.0, 12.0),
        }[self.how]()

    def stop(self) -> None:
        self.calls["stop"] += 1
        if self.how == "stop raises":
            raise RuntimeError("cannot stop")


#: Ways of failing that are faults: the setpoint is not used.
FAULTS = ["raises", "nan", "inf", "nan yaw", "inf speed", "a tuple", "None",
          "text coordinates"]


@pytest.mark.parametrize("how", FAULTS)
def test_a_faulty_step_holds_the_last_safe_setpoint(drive: Drive, how: str) -> None:
    drive.force("search")
    good = drive.tick().setpoint
    assert good is not None
    drive.engine.motions["search"] = Broken(how)
    for n in range(1, 5):
        d = drive.tick()
        assert d.setpoint == good
        assert d.phase == "search"
        assert drive.engine.faults["lawnmower"] == n
        assert len(d.faults) == 1
        assert d.faults[0].startswith("lawnmower")


@pytest.mark.parametrize("how", FAULTS)
def test_a_fault_before_any_setpoint_holds_the_drone_where_it_is(drive: Drive,
                                                                 mission: Mission,
                                                                 how: str) -> None:
    hx, hy = mission.field.home_m
    drive.drone = (hx, hy, 0.0)  # on the pad, outside the field: a transit position
    drive.engine.motions["takeoff"] = Broken(how)
    d = drive.tick()
    assert d.setpoint is not None
    assert d.setpoint.transit
    assert (d.setpoint.x_m, d.setpoint.y_m, d.setpoint.z_m) == (hx, hy, 0.0)
    assert drive.engine.faults["climb"] == 1


def test_a_fault_in_the_field_holds_the_drone_inside_the_fence_margin(drive: Drive,
                                                                      mission: Mission
                                                                      ) -> None:
    drive.force("search")
    drive.drone = (0.2, 30.0, mission.field.altitude_max_m)  # on the fence's edges
    drive.engine.motions["search"] = Broken("raises")
    d = drive.tick()
    assert d.setpoint is not None
    assert not d.setpoint.transit
    expected = clamp(Setpoint(*drive.drone), mission.field, margin_m=1.0,
                     vertical_margin_m=0.3)
    assert d.setpoint == expected
    assert (d.setpoint.x_m, d.setpoint.y_m) == pytest.approx((1.0, 30.0))
    assert d.setpoint.z_m == pytest.approx(mission.field.altitude_max_m - 0.3)


@pytest.mark.parametrize("how", ["far away", "far away in transit"])
def test_a_setpoint_out_of_the_fence_is_clamped_not_a_fault(drive: Drive, mission: Mission,
                                                            how: str) -> None:
    drive.force("search")
    drive.engine.motions["search"] = Broken(how)
    d = drive.tick()
    assert d.setpoint is not None
    assert inside_fence(mission, d.setpoint)
    assert not d.faults
    assert drive.engine.faults["lawnmower"] == 0


@pytest.mark.parametrize("how", ["raises", "nan", "a tuple", "start raises"])
def test_the_engine_goes_on_through_a_faulty_phase(drive: Drive, how: str) -> None:
    """Search's primitive is broken; the drone still finds rgv_a and trails it."""
    drive.force("search")
    broken = Broken(how)
    drive.engine.motions["search"] = broken
    drive.ticks(3)
    drive.visible["rgv_a"] = A_XY
    d = drive.until(lambda d: bool(d.changes))
    assert d.phase == "trail"
    assert drive.engine.faults["lawnmower"] >= 1
    # Trail's own primitive flies over the target from the next tick.
    d = drive.tick()
    assert not d.faults
    assert d.setpoint is not None
    assert (d.setpoint.x_m, d.setpoint.y_m) == pytest.approx(A_XY, abs=0.1)
    assert broken.calls["stop"] == 1  # stopped on the way out


def test_start_raising_is_a_fault_and_is_not_retried_every_tick(drive: Drive) -> None:
    drive.force("search")
    broken = Broken("start raises")
    drive.engine.motions["search"] = broken
    d = drive.tick()
    assert d.faults[0].startswith("lawnmower.")
    assert "cannot start" in d.faults[0]
    drive.ticks(3)
    assert broken.calls["start"] == 1
    assert broken.calls["step"] == 3  # it runs on, started once
    assert drive.engine.faults["lawnmower"] == 1


def test_stop_raising_does_not_stop_the_transition(drive: Drive, mission: Mission) -> None:
    drive.drone = (*mission.field.home_m, 10.0)
    broken = Broken("stop raises")
    drive.engine.motions["takeoff"] = broken
    d = drive.until(lambda d: bool(d.changes))
    assert only_change(d) == ("takeoff", "search", "drone.in_band")
    assert broken.calls["stop"] == 1
    assert any(line.startswith("climb.stop") for line in d.faults)
    assert drive.engine.faults["climb"] == 1


def test_a_setpoint_with_an_int_too_large_for_a_float_is_a_fault(drive: Drive) -> None:
    drive.force("search")
    good = drive.tick().setpoint
    drive.engine.motions["search"] = Broken("huge int")
    d = drive.tick()
    assert d.setpoint == good
    assert drive.engine.faults["lawnmower"] == 1


def test_the_tracker_takes_finite_absurd_blobs_without_raising(mission: Mission) -> None:
    tracker = Tracker(mission)
    for t, y in ((0.0, 0.0), (0.1, 1e300)):
        blob = Observation(10.0, y, ((0.01, 0.0), (0.0, 0.01)), t, "primary")
        tracker.add([blob])
    tracker.update(0.5)
    assert not any(track.seen for track in tracker.tracks.values())


# -- the fence holds whatever happens -----------------------------------------------------

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
NEAR = st.floats(-60.0, 110.0, allow_nan=False)
COORD = st.one_of(NEAR, NEAR, ANY_FLOAT, st.sampled_from([math.nan, math.inf, -math.inf,
                                                            1e300, -1e300]))
ALTITUDE = st.one_of(st.floats(-5.0, 30.0, allow_nan=False), ANY_FLOAT)
#: What observations and the tracker's estimates may hold: anything at all.
TRACKED = st.one_of(NEAR, NEAR, ANY_FLOAT,
                    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300]))
#: Every way a primitive can fail.
HOW = st.sampled_from([*FAULTS, "start raises", "stop raises", "far away",
                       "far away in transit"])


@st.composite
def vehicle_states(draw: st.DrawFn, now: float) -> VehicleState | None:
    """Anything a vehicle might report at ``now``: far out, NaN, infinite, stale, manual."""
    if draw(st.integers(0, 19)) == 0:
        return None
    age = draw(st.sampled_from([0.0, 0.0, 0.0, 0.3, 1.0, 1.5, 30.0, -2.0]))
    return VehicleState(
        time_s=now - age, x_m=draw(COORD), y_m=draw(COORD), z_m=draw(ALTITUDE),
        vx_mps=draw(COORD), vy_mps=draw(COORD), vz_mps=draw(COORD), yaw_rad=draw(COORD),
        armed=draw(st.booleans()), guided=draw(st.sampled_from([True, True, True, False])),
        battery=draw(st.one_of(st.none(), ANY_FLOAT)))


@st.composite
def observations(draw: st.DrawFn, now: float) -> list[Observation]:
    """A frame's worth of observations, sane or not, of the targets or of nothing."""
    out = []
    for _ in range(draw(st.integers(0, 4))):
        sigma2 = draw(st.sampled_from([1e-4, 0.0025, 1.0, 0.0, -1.0, math.nan]))
        marker = draw(st.sampled_from([*MARKERS.values(), None, 7]))
        t = now - draw(st.sampled_from([0.05, 0.25, 0.45, 3.0, -1.0]))
        out.append(Observation(draw(TRACKED), draw(TRACKED), ((sigma2, 0.0), (0.0, sigma2)), t,
                               draw(st.sampled_from(["primary", "secondary"])),
                               marker_id=marker, source="fuzz"))
    return out


def _meddle(drive: Drive, draw: st.DrawFn) -> None:
    """Arbitrary contents of the tracker: estimates, velocities, data, flags."""
    for name in drive.mission.targets:
        if draw(st.booleans()):
            continue
        track = drive.track(name)
        track.x_m, track.y_m = draw(st.one_of(st.none(), st.tuples(TRACKED, TRACKED))) or (
            None, None)
        track.vx_mps, track.vy_mps = draw(TRACKED), draw(TRACKED)
        track.stopped, track.moving = draw(st.booleans()), draw(st.booleans())
        for kind in ("coarse", "fine", "joint"):
            track.data_s[kind] = draw(st.sampled_from([0.0, 59.5, 60.0, 30.0, 1e9]))
    if draw(st.booleans()):
        drive.tracker.joint_s = draw(st.sampled_from([0.0, 19.5, 20.0]))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_every_setpoint_stays_inside_the_fence(mission: Mission, registry: Registry,
                                               data: st.DataObject) -> None:
    drive = Drive(mission, registry)
    draw = data.draw
    start = draw(st.sampled_from(list(mission.phases)))
    drive.force(start, draw(st.sampled_from([None, *mission.targets])))
    if draw(st.booleans()):
        phase = draw(st.sampled_from(list(mission.phases)))
        drive.engine.motions[phase] = Broken(draw(HOW))
    for _ in range(draw(st.integers(1, 12))):
        now = drive.next_time
        drive.tracker.add(draw(observations(now)))
        if draw(st.integers(0, 3)) == 0:
            _meddle(drive, draw)
        d = drive.tick(draw(vehicle_states(now)), at=now)
        assert d.phase in mission.phases
        if d.setpoint is not None:
            assert inside_fence(mission, d.setpoint), (d.phase, d.setpoint)
            if d.setpoint.yaw_rad is not None:
                assert -math.pi <= d.setpoint.yaw_rad < math.pi
            if d.setpoint.speed_mps is not None:
                assert 0.0 < d.setpoint.speed_mps < math.inf


@settings(max_examples=60, deadline=None)
@given(steps=st.lists(st.tuples(COORD, COORD, ALTITUDE, st.booleans()), min_size=1,
                      max_size=40))
def test_the_reference_primitives_stay_inside_the_fence(mission: Mission, registry: Registry,
                                                        steps: list[tuple[float, float,
                                                                          float, bool]]
                                                        ) -> None:
    """The real primitives, the phases reached by their own guards, arbitrary flying."""
    drive = Drive(mission, registry)
    nonsense = False
    for x, y, z, seen in steps:
        drive.drone = (x, y, z)
        if seen:
            drive.visible["rgv_a"] = (min(max(x, 0.0), 45.0) if math.isfinite(x) else 20.0,
                                      min(max(y, 0.0), 45.0) if math.isfinite(y) else 20.0)
        else:
            drive.visible.clear()
        nonsense = nonsense or not all(abs(v) < 1e6 for v in drive.drone)
        d = drive.tick()
        assert d.setpoint is not None
        assert inside_fence(mission, d.setpoint), (d.phase, d.setpoint)
        # The real primitives fault only on a drone reported at a NaN, an infinite or an
        # absurd position (the lawnmower squares distances, which overflow past 1e154 m).
        assert nonsense or not d.faults, d.faults
