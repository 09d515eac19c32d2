"""The generated phase decision equals the guards' closures on any snapshot, tick after tick."""

from __future__ import annotations

import re
from pathlib import Path

from hypothesis import assume, given, settings
from hypothesis import strategies as st
from test_guards import NAMES, TABLE, expr

from alligatr.mission.guards import GuardError, Snapshot, compile_decision, compile_guard
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]

VALUE = st.one_of(st.booleans(), st.floats(allow_nan=True, allow_infinity=True),
                  st.integers(-10, 10), st.sampled_from(["text", None, 10**400]))
STAMP = st.one_of(st.floats(0.0, 3.0), st.sampled_from([None, "now", True, float("nan")]),
                  st.integers(0, 3))


@st.composite
def ticks(draw: st.DrawFn) -> list[Snapshot]:
    """A run of snapshots half a second apart, each value with its own age (or odd stamp)."""
    out = []
    t = draw(st.floats(0.0, 100.0))
    for _ in range(draw(st.integers(1, 8))):
        values = draw(st.dictionaries(st.sampled_from(NAMES), VALUE, max_size=10))
        ages = {k: draw(STAMP) for k in values}
        stamps = {k: (t - a if isinstance(a, float) and not isinstance(a, bool) else a)
                  for k, a in ages.items()}
        out.append(Snapshot(t, values, stamps))
        t += 0.5
    return out


def _compile(texts: list[str]):
    guards = []
    for text in texts:
        try:
            guards.append(compile_guard(text, TABLE))
        except GuardError:
            continue
    return guards


def _reference(guards, snapshot, states):
    first = None
    for i, (g, state) in enumerate(zip(guards, states, strict=True)):
        if g(snapshot, state) is True and first is None:
            first = i
    return first


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(expr, min_size=1, max_size=4), ticks())
def test_the_generated_decision_is_the_closures_decision(texts: list[str],
                                                         run: list[Snapshot]) -> None:
    guards = _compile(texts)
    assume(guards)
    decide = compile_decision(guards)
    by_closures = [g.new_state() for g in guards]
    by_code = [g.new_state() for g in guards]
    for snapshot in run:
        assert decide(snapshot, by_code) == _reference(guards, snapshot, by_closures)


def test_every_phase_of_the_missions_decides_as_its_closures() -> None:
    import random

    rng = random.Random(4)
    for path in [ROOT / "missions" / "alligatr.yaml", ROOT / "missions" /
                 "expanding_square.yaml"]:
        mission = load(path)
        names = sorted({n for p in mission.phases for t in mission.transitions_from(p)
                        for n in t.guard.reads})
        for phase in mission.phases:
            guards = [t.guard for t in mission.transitions_from(phase)]
            decide = compile_decision(guards)
            a, b = [g.new_state() for g in guards], [g.new_state() for g in guards]
            decided = set()
            for k in range(400):
                values = {n: rng.choice([True, False, None, rng.uniform(-5, 500), 0.1])
                          for n in names}
                snapshot = Snapshot.at(0.5 * k, {n: v for n, v in values.items()
                                                 if v is not None})
                result = decide(snapshot, b)
                assert result == _reference(guards, snapshot, a)
                decided.add(result)
            assert len(decided) > 1 or not guards  # the decision was put to the test


def test_the_generated_code_names_nothing_from_the_mission_but_signals_and_numbers() -> None:
    guards = _compile(["drone.altitude > 30 ft and not rgv_a.lost",
                       "held(focus.speed < 0.2 m/s, 3 s) or abs(drone.x - 3 m) < 1 m"])
    source = compile_decision(guards).__doc__ or ""
    assert "'drone.altitude'" in source
    assert "import" not in source
    assert "__" not in source  # no dunder reached through the generated text


@st.composite
def fresh_ticks(draw: st.DrawFn) -> list[Snapshot]:
    """Snapshots whose every value is stamped no more than 1 s before the tick."""
    out = []
    t = draw(st.floats(0.0, 100.0))
    for _ in range(draw(st.integers(1, 8))):
        values = draw(st.dictionaries(st.sampled_from(NAMES), VALUE, max_size=10))
        out.append(Snapshot(t, values, {k: t - draw(st.floats(0.0, 1.0)) for k in values}))
        t += 0.5
    return out


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(expr, min_size=1, max_size=4), fresh_ticks())
def test_a_promise_of_freshness_leaves_the_decision_unchanged(texts: list[str],
                                                              run: list[Snapshot]) -> None:
    guards = _compile(texts)
    assume(guards)
    decide = compile_decision(guards, fresh_within_s=1.0)
    assert "st.get" not in (decide.__doc__ or "")  # every catalogue bound is at least 1 s
    by_closures = [g.new_state() for g in guards]
    by_code = [g.new_state() for g in guards]
    for snapshot in run:
        assert decide(snapshot, by_code) == _reference(guards, snapshot, by_closures)


DURATION = st.sampled_from(["0.5 s", "1 s", "1.5 s", "3 s"])
held_guard = st.one_of(
    st.tuples(expr, DURATION).map(lambda t: f"held({t[0]}, {t[1]})"),
    st.tuples(expr, DURATION, st.sampled_from(["and", "or"]), expr).map(
        lambda t: f"held({t[0]}, {t[1]}) {t[2]} {t[3]}"),
    st.tuples(expr, DURATION).map(lambda t: f"not held({t[0]}, {t[1]})"),
    st.tuples(expr, DURATION, expr, DURATION).map(
        lambda t: f"held(held({t[0]}, {t[1]}) or {t[2]}, {t[3]})"),
)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.one_of(held_guard, expr), min_size=1, max_size=3), ticks())
def test_held_updated_by_the_generated_code_itself_decides_as_its_closure(
        texts: list[str], run: list[Snapshot]) -> None:
    # held() is written into the generated function (no closure call per tick): its state
    # must evolve exactly as the closure's, tick after tick, whatever the guards before it
    # decide.
    guards = _compile(texts)
    assume(any(g._updaters for g in guards))
    decide = compile_decision(guards)
    by_closures = [g.new_state() for g in guards]
    by_code = [g.new_state() for g in guards]
    for snapshot in run:
        assert decide(snapshot, by_code) == _reference(guards, snapshot, by_closures)
        for a, b in zip(by_code, by_closures, strict=True):
            assert [(t.since, t.value) for t in a.slots] == [(t.since, t.value)
                                                              for t in b.slots]


def test_the_reference_missions_decisions_are_straight_tests() -> None:
    # Each guard is one test on the raw reads: no three-valued temporaries for plain guards,
    # no boolean normalization when a read is only tested against True or False, and
    # held() updated inline rather than through its closure.
    mission = load(ROOT / "missions" / "alligatr.yaml")
    for phase in ("coarse", "fine", "trail"):
        source = compile_decision([t.guard for t in mission.transitions_from(phase)],
                                  fresh_within_s=1.0).__doc__ or ""
        temporaries = re.findall(r"\bG\d+_\d+ = (.*)", source)
        assert all(re.fullmatch(r"S\d+\[\d+\]\.value", t) for t in temporaries), source
        assert "is True or" not in source, source
        assert "for u in" not in source, source


def test_a_guard_with_recently_keeps_its_closures() -> None:
    # recently() has no inline form: a guard using it (and any held() in it) updates through
    # the closures, in their order, as Guard.__call__ does.
    guards = _compile(["held(recently(rgv_a.in_view, 1 s), 2 s)"])
    source = compile_decision(guards).__doc__ or ""
    assert "for u in U0" in source
    assert "_h.since" not in source


def test_a_temporal_function_inside_another_decides_without_the_closures_run_first() -> None:
    # The engine never calls a guard's closure: the generated decision alone must bring
    # recently() inside held() up to date (its state is found through the guard's cell).
    guards = _compile(["held(recently(rgv_a.in_view, 1 s), 0.5 s)"])
    decide = compile_decision(guards)
    states = [g.new_state() for g in guards]
    results = [decide(Snapshot.at(0.5 * k, {"rgv_a.in_view": True}), states) for k in range(6)]
    assert results == [None, 0, 0, 0, 0, 0]  # held for 0.5 s from the first tick
