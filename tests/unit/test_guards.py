import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from alligatr.mission.guards import GuardError, Snapshot, compile_guard
from alligatr.mission.signals import SignalTable

TABLE = SignalTable(["rgv_a", "rgv_b"], {"field.altitude.min": 9.144, "field.altitude.max": 18.288,
                                         "collection.coarse": 60.0})


def g(text):
    return compile_guard(text, TABLE)


def snap(t=0.0, **values):
    """A snapshot at ``t`` whose values are all fresh (``a__b`` names signal ``a.b``)."""
    return Snapshot.at(t, {k.replace("__", "."): v for k, v in values.items()})


def error(text):
    with pytest.raises(GuardError) as info:
        g(text)
    return info.value


# -- three-valued logic ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("guard", "expected"),
    [
        ("focus.lost", None),
        ("not focus.lost", None),
        ("focus.lost and rgv_a.in_view", None),
        ("focus.lost and not rgv_a.in_view", False),
        ("focus.lost or rgv_a.in_view", True),
        ("focus.lost or not rgv_a.in_view", None),
        ("focus.speed < 1 m/s", None),
        ("not (focus.speed < 1 m/s)", None),
    ],
)
def test_a_missing_signal_is_unknown_and_follows_kleene_logic(guard, expected):
    assert g(guard)(snap(rgv_a__in_view=True)) is expected


def test_a_stale_signal_is_unknown_and_a_fresh_one_is_read():
    guard = g("drone.altitude >= field.altitude.min")
    fresh = Snapshot(10.0, {"drone.altitude": 10.0}, {"drone.altitude": 9.5})
    stale = Snapshot(10.0, {"drone.altitude": 10.0}, {"drone.altitude": 8.5})
    assert guard(fresh) is True
    assert guard(stale) is None
    assert g("not (drone.altitude < field.altitude.min)")(stale) is None


def test_a_signal_that_can_go_stale_is_unknown_without_a_stamp():
    unstamped = Snapshot(1000.0, {"drone.altitude": 10.0, "rgv_a.in_view": True,
                                  "phase.elapsed": 5.0})
    assert g("drone.altitude > 1 m")(unstamped) is None
    assert g("rgv_a.in_view")(unstamped) is None  # a silent tracker is not a true in_view
    assert g("phase.elapsed > 1 s")(unstamped) is True  # the engine's own timers never age
    assert g("drone.altitude > 1 m")(Snapshot(1.0, {"drone.altitude": 10.0},
                                              {"drone.altitude": "now"})) is None
    # A stamp no float can hold (a plugin's integer) is no time: unknown, not an OverflowError.
    assert g("drone.altitude > 1 m")(Snapshot(1.0, {"drone.altitude": 10.0},
                                              {"drone.altitude": 10**400})) is None


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "3", b"3", [3.0], None, True,
                                   10**400, -(10**400)])
def test_a_number_signal_of_the_wrong_kind_is_unknown(value):
    assert g("drone.x < 3 m")(snap(drone__x=value)) is None
    assert g("not (drone.x >= 3 m)")(snap(drone__x=value)) is None
    assert g("min(100 m, drone.x) < 200 m")(snap(drone__x=value)) is None


@pytest.mark.parametrize("value", [1, 0, 1.0, "true", None, math.nan])
def test_a_boolean_signal_of_the_wrong_kind_is_unknown(value):
    assert g("drone.in_bounds")(snap(drone__in_bounds=value)) is None
    assert g("not drone.in_bounds")(snap(drone__in_bounds=value)) is None


def test_mission_settings_are_folded_and_not_read():
    guard = g("drone.altitude >= field.altitude.min and drone.altitude <= field.altitude.max")
    assert guard.reads == {"drone.altitude"}
    assert guard(snap(drone__altitude=9.144)) is True
    assert guard(snap(drone__altitude=9.14)) is False


def test_units_are_converted_so_sixty_seconds_is_a_minute():
    for t in (59.9, 60.0, 60.1):
        s = snap(focus__coarse_time=t)
        assert g("focus.coarse_time >= 60 s")(s) is g("focus.coarse_time >= 1 min")(s)
        assert g("focus.coarse_time >= 60 s")(s) is g("focus.coarse_time >= collection.coarse")(s)
    assert g("drone.altitude > 30 ft")(snap(drone__altitude=9.15)) is True
    assert g("drone.altitude > 30 ft")(snap(drone__altitude=9.14)) is False


def test_arithmetic_carries_units_and_division_by_zero_is_unknown():
    assert g("drone.x / mission.elapsed > 1 m/s")(snap(drone__x=10.0, mission__elapsed=5.0))
    assert g("drone.x / mission.elapsed > 1 m/s")(snap(drone__x=10.0, mission__elapsed=0.0)) is None
    assert g("abs(drone.x - rgv_a.x) < 2 m")(snap(drone__x=3.0, rgv_a__x=4.5)) is True
    assert g("max(drone.x, drone.y) >= 5 m")(snap(drone__x=1.0, drone__y=5.0)) is True
    assert g("0 m < drone.x < 10 m")(snap(drone__x=10.0)) is False


def test_held_is_true_once_the_condition_has_held_for_the_duration():
    guard = g("held(focus.speed < 0.2 m/s, 3 s)")
    results = [guard(snap(t, focus__speed=v)) for t, v in
               [(0, 0.1), (1, 0.1), (2.9, 0.1), (3.0, 0.1), (3.5, 0.5), (4, 0.1), (6.9, 0.1),
                (7.0, 0.1)]]
    assert results == [False, False, False, True, False, False, False, True]


def test_held_restarts_when_the_condition_becomes_unknown_and_on_reset():
    guard = g("held(focus.speed < 0.2 m/s, 3 s)")
    assert guard(snap(0, focus__speed=0.1)) is False
    assert guard(snap(2, focus__speed=0.1)) is False
    assert guard(snap(2.5)) is None
    assert guard(snap(3, focus__speed=0.1)) is False
    assert guard(snap(6, focus__speed=0.1)) is True
    guard.reset()
    assert guard(snap(7, focus__speed=0.1)) is False


def test_recently_bridges_a_short_gap():
    guard = g("recently(rgv_a.in_view, 2 s)")
    assert guard(snap(0, rgv_a__in_view=True)) is True
    assert guard(snap(1.5, rgv_a__in_view=False)) is True
    assert guard(snap(2.0, rgv_a__in_view=False)) is True
    assert guard(snap(2.1, rgv_a__in_view=False)) is False
    assert guard(snap(3.0)) is None


def test_recently_is_unknown_until_the_phase_is_as_old_as_its_window():
    lost_for_5s = g("not recently(focus.in_view, 5 s)")
    results = [lost_for_5s(snap(t, focus__in_view=False)) for t in (0, 2, 4.9, 5.0, 6)]
    assert results == [None, None, None, True, True]
    assert g("recently(focus.in_view, 5 s)")(snap(1.0)) is None


def test_held_keeps_its_history_when_and_skips_it():
    # The first operand is false at t=1 and t=2, so `and` never reaches held() there; held must
    # still see that focus.stopped was false then.
    guard = g("drone.in_bounds and held(focus.stopped, 3 s)")
    ticks = [(0, True, True), (1, False, False), (2, False, False), (3.5, True, True),
             (5.0, True, True), (6.5, True, True)]
    results = [guard(snap(t, drone__in_bounds=a, focus__stopped=b)) for t, a, b in ticks]
    assert results == [False, False, False, False, False, True]


def test_nested_temporal_functions_update_inner_first():
    guard = g("held(recently(rgv_a.in_view, 1 s), 2 s)")
    seen = [guard(snap(t, rgv_a__in_view=t < 0.5 or 1.0 <= t <= 1.2 or t >= 1.9))
            for t in (0, 0.5, 1.0, 1.5, 2.0, 2.5)]
    # recently() stays true from 0 to 2.5 (no gap longer than 1 s), so held() fires at 2.0.
    assert seen == [False, False, False, False, True, True]


def test_each_run_keeps_its_own_temporal_state():
    guard = g("held(drone.in_bounds, 1 s)")
    first, second = guard.new_state(), guard.new_state()
    guard(snap(0, drone__in_bounds=True), first)
    assert guard(snap(1, drone__in_bounds=True), first) is True
    assert guard(snap(1, drone__in_bounds=True), second) is False
    first.reset()
    assert guard(snap(2, drone__in_bounds=True), first) is False


def test_guards_hash_and_compare_by_identity():
    a, b = g("drone.in_bounds"), g("drone.in_bounds")
    assert a != b
    assert len({a, b, a}) == 2


def test_constant_guards_are_recognised():
    assert g("true").constant is True
    assert g("1 m > 2 ft").constant is True
    assert g("false or 1 s > 2 s").constant is False
    assert g("drone.in_bounds").constant is None


# -- errors, each located ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("guard", "code", "offset", "fragment"),
    [
        ("drone.altitude >= 30", "E302", 18, "has no unit"),
        ("drone.altitude >= 30 s", "E302", 18, "mixes a length with a time"),
        ("drone.in_bounds > 3 m", "E302", 18, "cannot compare a condition"),
        ("drone.in_bounds < focus.lost", "E302", 18, "no order"),
        ("not drone.altitude", "E302", 4, "needs conditions"),
        ("drone.altitude", "E303", 0, "not a condition"),
        ("drone.altitud > 3 m", "E301", 0, "unknown name"),
        ("rgv_c.in_view", "E301", 0, "unknown name"),
        ("drone > 3 m", "E301", 0, "group of signals"),
        ("helt(drone.in_bounds, 3 s)", "E306", 0, "unknown function"),
        ("held(drone.in_bounds)", "E306", 0, "takes 2 arguments"),
        ("held(drone.in_bounds, 3 m)", "E302", 22, "needs a duration"),
        ("held(drone.in_bounds, mission.elapsed)", "E302", 22, "must be a constant"),
        ("held(drone.in_bounds, 3)", "E302", 22, "with a unit"),
        ("drone.x ** 2 > 3 m", "E304", 11, "**"),
        ("drone.x % 2 m > 3 m", "E304", 10, "%"),
        ("drone.in_bounds and", "E300", 19, "ends unexpectedly"),
        ("(drone.in_bounds", "E300", 0, "never closed"),
        ("drone.x = 3 m", "E300", 8, "syntax"),
        ("", "E300", 0, "empty"),
        ("held", "E306", 0, "is a function"),
        ("(5 m).x > 1 m", "E304", 0, "attributes may be read only"),
        ("5 m(1) > 1 m", "E304", 0, "cannot be called"),
        ("drone.x > 0x" + "f" * 30, "E305", 10, "too large"),
        ("drone.x > 1e9 km", "E305", 10, "too large"),
        ("drone.x > \u0663\u0660 ft", "E304", 10, "not allowed"),
        ("drone.x > 5or drone.in_band", "E300", 10, "syntax"),
    ],
)
def test_guard_errors_say_what_and_where(guard, code, offset, fragment):
    err = error(guard)
    assert err.code == code
    assert err.offset == offset
    assert fragment in err.message
    assert err.hint


def test_an_unknown_name_suggests_the_nearest_signal():
    assert "'rgv_a.in_view'" in error("rgv_a.in_veiw").hint
    assert error("rgv_c.in_view").hint in ("did you mean 'rgv_a.in_view'?",
                                           "did you mean 'rgv_b.in_view'?")


def test_leading_space_shifts_the_reported_offset():
    assert error("   drone.altitude >= 30").offset == 21


def test_a_bare_zero_needs_no_unit():
    assert g("drone.speed > 0")(snap(drone__speed=0.1)) is True


@pytest.mark.parametrize("text", ["'a' * 10", "x[0]", "{1: 2}", "lambda: 1", "1 if x else 2",
                                  "[1]", "(1, 2)", "drone.x @ drone.y", "__import__('os')",
                                  "drone.__class__", "_0 > 1"])
def test_constructs_outside_the_language_are_refused(text):
    assert error(text).code == "E304"


@pytest.mark.parametrize("text", ["1" * 60 + " > 1", "1e10 > 1", "(" * 40 + "true" + ")" * 40,
                                  "x" * 1001, " or ".join(["drone.in_bounds"] * 120)])
def test_size_limits_are_enforced(text):
    assert error(text).code == "E305"


# -- never raises ------------------------------------------------------------------------------

NAMES = sorted(TABLE.entries)
atoms = st.one_of(
    st.sampled_from(NAMES),
    st.sampled_from(["0", "1", "2.5", "60 s", "1 min", "3 ft", "0.2 m/s", "true", "false",
                     "70 deg", "-1 m"]),
)
expr = st.recursive(
    atoms,
    lambda inner: st.one_of(
        st.tuples(inner, st.sampled_from(["<", "<=", ">", ">=", "==", "!=", "and", "or", "+",
                                          "-", "*", "/"]), inner).map(" ".join),
        inner.map(lambda e: f"not {e}"),
        inner.map(lambda e: f"({e})"),
        st.tuples(st.sampled_from(["held", "recently", "abs", "min", "max"]),
                  st.lists(inner, min_size=1, max_size=3)).map(
            lambda t: f"{t[0]}({', '.join(t[1])})"),
    ),
    max_leaves=12,
)
values = st.dictionaries(st.sampled_from(NAMES), st.one_of(
    st.booleans(), st.floats(allow_nan=True, allow_infinity=True)), max_size=12)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(expr, values, st.floats(min_value=0, max_value=1e6))
def test_compilation_raises_only_guard_errors_and_evaluation_never_raises(text, vals, t):
    try:
        guard = g(text)
    except GuardError as exc:
        refused: GuardError | None = exc
    else:
        refused = None
    if refused is not None:
        assert refused.code.startswith("E3")
        assert 0 <= refused.offset <= len(text)
        return
    result = guard(Snapshot(t, vals, {k: t - 0.5 for k in vals}))
    assert result in (True, False, None)
    if guard.constant is not None:
        assert result is guard.constant


def test_arithmetic_that_overflows_is_unknown():
    assert g("drone.x * drone.x * drone.x > 1 m * 1 m * 1 m")(snap(drone__x=1e300)) is None


@pytest.mark.parametrize(("guard", "typo", "unit"), [("phase.elapsed > 60 sec", "sec", "s"),
                                                     ("drone.x > 3 feet", "feet", "ft")])
def test_a_misspelt_unit_in_a_guard_suggests_the_right_one(guard, typo, unit):
    err = error(guard)
    assert err.code == "E300"
    assert err.hint == f"{typo!r} is not a unit; did you mean {unit!r}?"


def test_comparing_a_condition_with_a_constant_is_the_condition_itself():
    assert g("focus.lost == true").logic == g("focus.lost").logic
    assert g("focus.lost == false").logic == g("not focus.lost").logic
    assert g("focus.lost != true").logic == g("not focus.lost").logic


def test_a_copy_is_the_same_guard_with_a_history_of_its_own():
    guard = g("held(drone.in_band, 2 s)")
    twin = guard.copy()
    assert twin is not guard
    assert (twin.source, twin.reads, twin.logic, twin.temporal) == (
        guard.source, guard.reads, guard.logic, guard.temporal)
    assert guard(snap(0.0, drone__in_band=True)) is False
    assert guard(snap(3.0, drone__in_band=True)) is True
    assert twin(snap(3.0, drone__in_band=True)) is False  # held only from now on
    assert twin(snap(5.0, drone__in_band=True)) is True


def test_a_long_guard_is_counted_and_a_short_one_need_not_be():
    import ast

    text = " or ".join(["rgv_a.lost"] * 60)
    parts = sum(1 for _ in ast.walk(ast.parse(text, mode="eval")))
    assert error(text).message == f"guard has {parts} parts; the limit is 200"
    # The densest short guards: two nodes a character, so 99 characters stay within 200.
    assert g(" or ".join(["-drone.x<-drone.y"] * 4) + " or drone.in_bounds").reads
