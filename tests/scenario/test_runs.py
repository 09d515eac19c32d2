"""Whole runs of the reference mission in the simulated world: few, and slow (seconds each).

Each run is made once per session (``_run`` caches it) and read by several tests. Seed 2 does
not succeed: the time limit ends it in joint with 12.5 of the 20 s of joint data. Its targets
end up 32 m apart and the mock's altimeter reads 5.9 m high (2.4 sigma), so the camera is at
12 m when the drone believes it is at the top of the band, 18 m: the targets fit only along
the footprint's diagonal, at its corners, and are rarely both in the frame. The seeds here are
ones that succeed.
"""

from __future__ import annotations

import functools
import math
import random
from dataclasses import dataclass, field

import pytest
from scenario.harness import MISSION_PATH, inside_fence

from alligatr.budgets import Budgets
from alligatr.engine.core import Change, Decision
from alligatr.mission.model import Mission
from alligatr.run import Callbacks, Run, RunOptions, RunResult
from alligatr.sim.world import GroundVehicle, World
from alligatr.validation import load

SEEDS = (0, 3, 5)


@dataclass
class Recorded:
    """A run's result and what its callbacks saw."""

    result: RunResult
    changes: list[Change] = field(default_factory=list)
    decisions: list[Decision] = field(default_factory=list)


def _record(mission: Mission, options: RunOptions) -> Recorded:
    changes: list[Change] = []
    decisions: list[Decision] = []
    run = Run(mission, options, observers=[Callbacks(on_change=lambda c, _: changes.append(c),
                                                     on_tick=lambda d, _: decisions.append(d))])
    return Recorded(run.run(), changes, decisions)


@functools.cache
def _mission() -> Mission:
    return load(MISSION_PATH)


# These runs assert that no plugin faulted. A wall-clock overrun is a fault, and on a loaded
# machine a descheduled process can stall any call past its budget (0.75 s once, against the
# 0.5 s tick), so the budgets are off here: they are tested with a clock the tests control
# (tests/integration/test_sim_runs.py).
UNTIMED = Budgets(math.inf, math.inf, math.inf)


@functools.cache
def _run(seed: int, copy: int = 0) -> Recorded:
    """The run of ``seed`` (``copy`` makes another, independent one)."""
    return _record(_mission(), RunOptions(seed=seed, budgets=UNTIMED))


def _still_world(mission: Mission, rng: random.Random) -> World:
    """rgv_a stands still near the field's centre, rgv_b in the north-east quarter."""
    f = mission.field
    a = (f.width_m / 2.0 + 1.0, f.length_m / 2.0 - 1.0, 0.3)
    b = (0.75 * f.width_m, 0.7 * f.length_m, 1.0)
    vehicles = [GroundVehicle("rgv_a", 1, a[0], a[1]), GroundVehicle("rgv_b", 2, b[0], b[1])]
    return World(f.width_m, f.length_m, vehicles, rng,
                 scripted={"rgv_a": lambda t: a, "rgv_b": lambda t: b})


@functools.cache
def _scripted() -> Recorded:
    return _record(_mission(), RunOptions(seed=11, world=_still_world, budgets=UNTIMED))


def _assert_complete(rec: Recorded) -> None:
    r, mission = rec.result, _mission()
    assert r.success, r.reason
    assert r.final_phase == "complete"
    assert r.mission_time_s is not None
    assert r.mission_time_s < mission.mission_time_s
    assert not any(c.reason == "time_limit" for c in r.changes)
    assert r.changes[-1].reason == "joint_done"
    assert (r.changes[-1].source, r.changes[-1].dest) == ("joint", "complete")
    need = mission.collection
    for t in r.targets:
        assert t.data_s["coarse"] >= need.coarse_s
        assert t.data_s["fine"] >= need.fine_s
        assert t.data_s["joint"] >= need.joint_s
        for kind, error in t.errors_m.items():
            assert error is not None, (t.name, kind)
            assert error < 1.0, (t.name, kind, error)


def _assert_consistent(rec: Recorded) -> None:
    r, mission = rec.result, _mission()
    # The changes chain from the initial phase, each along a declared transition.
    phase = mission.initial
    for c in r.changes:
        assert c.source == phase
        declared = {(t.dest, t.name if t.safety else t.when)
                    for t in mission.transitions_from(phase)}
        assert (c.dest, c.reason) in declared, c
        phase = c.dest
    assert phase == r.final_phase
    assert rec.changes == list(r.changes)  # on_change saw each, in order
    assert [p for p, _, _ in r.phases] == [mission.initial, *(c.dest for c in r.changes)]
    # Every setpoint sent, the whole way, was inside the fence (or the transit box).
    sent = [d.setpoint for d in rec.decisions if d.setpoint is not None]
    assert len(sent) == len(rec.decisions)  # the mock is always guided and fresh
    assert all(inside_fence(mission, sp) for sp in sent)
    assert not r.faults
    assert all(not d.faults for d in rec.decisions)


@pytest.mark.parametrize("seed", SEEDS)
def test_a_seeded_run_completes_with_all_the_data(seed: int) -> None:
    rec = _run(seed)
    _assert_complete(rec)
    _assert_consistent(rec)
    # Both targets were trailed, in some order, each as the focus of its own trail.
    foci = {c.focus for c in rec.result.changes if c.dest == "trail"}
    assert foci == {"rgv_a", "rgv_b"}


def test_the_mission_completes_on_19_of_20_seeds_with_half_the_detections_lost() -> None:
    # The bar for the mission and the engine together: half of all detections fail
    # and one frame in twenty shows a false blob, and still at least 19 of seeds 0 to 19
    # reach complete with every kind of data, inside the 8 minutes.
    mission = _mission()
    failed = [seed for seed in range(20)
              if not Run(mission, RunOptions(seed=seed, detection_failure=0.5,
                                             false_positive=0.05)).run().success]
    assert len(failed) <= 1, failed


def test_a_run_is_deterministic() -> None:
    first, second = _run(SEEDS[0]), _run(SEEDS[0], copy=1)
    assert first is not second
    a, b = first.result, second.result
    assert [(c.time_s, c.source, c.dest, c.reason, c.focus) for c in a.changes] == [
        (c.time_s, c.source, c.dest, c.reason, c.focus) for c in b.changes]
    assert a.changes == b.changes
    assert a.targets == b.targets  # data seconds, estimates, errors, observation counts
    assert a.phases == b.phases
    assert (a.duration_s, a.mission_time_s) == (b.duration_s, b.mission_time_s)
    assert [d.setpoint for d in first.decisions] == [d.setpoint for d in second.decisions]


def test_still_targets_go_through_every_phase_in_order() -> None:
    rec = _scripted()
    _assert_complete(rec)
    _assert_consistent(rec)
    changes = rec.result.changes
    assert (changes[0].source, changes[0].dest) == ("takeoff", "search")
    # From the first trail on, the mission's whole plan, with no detour.
    first_trail = next(i for i, c in enumerate(changes) if c.dest == "trail")
    assert all(c.dest in ("search", "boundary") for c in changes[1:first_trail])
    plan = [(c.source, c.dest, c.focus) for c in changes[first_trail:]]
    assert plan == [
        ("search", "trail", "rgv_a"),
        ("trail", "coarse", "rgv_a"),
        ("coarse", "fine", "rgv_a"),
        ("fine", "search", "rgv_a"),
        ("search", "trail", "rgv_b"),
        ("trail", "coarse", "rgv_b"),
        ("coarse", "fine", "rgv_b"),
        ("fine", "joint", "rgv_b"),
        ("joint", "complete", "rgv_b"),
    ]
    reasons = [c.reason for c in changes[first_trail:]]
    assert reasons == [
        "next_target.in_view and not next_target.coarse_done",
        "held(focus.speed < 0.2 m/s, 3 s)",
        "focus.coarse_done",
        "focus.fine_done and not all_localized",
        "next_target.in_view and not next_target.coarse_done",
        "held(focus.speed < 0.2 m/s, 3 s)",
        "focus.coarse_done",
        "focus.fine_done and all_localized",
        "joint_done",
    ]
    # Standing still, the vehicles are found, stopped, at once: trail lasts the held() 3 s
    # and the vote, no more than a few seconds beyond.
    for i, c in enumerate(changes):
        if c.source == "trail":
            assert c.time_s - changes[i - 1].time_s < 15.0
    # And each is localized where it stands.
    for t in rec.result.targets:
        for kind in ("coarse", "fine", "joint"):
            est = t.estimates[kind]
            assert est is not None
            assert math.isfinite(est[0])
            assert t.errors_m[kind] is not None
            assert t.errors_m[kind] < 0.25  # type: ignore[operator]
