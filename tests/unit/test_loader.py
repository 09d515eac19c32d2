from pathlib import Path

import pytest

from alligatr.validation import load, validate_text

REFERENCE = Path(__file__).parents[2] / "missions" / "alligatr.yaml"


def test_sensors_take_the_missions_localizers_unless_they_name_their_own():
    mission = load(REFERENCE)
    assert [d.name for d in mission.sensors["primary"].detectors] == ["aruco", "blob"]
    assert [d.name for d in mission.sensors["secondary"].detectors] == ["aruco"]
    default = mission.localizers_for("primary")
    assert [r.name for r in default] == ["aruco_scale", "pinhole"]
    assert default[0].params["marker_size"] == 0.3
    assert mission.localizers_for("secondary") == default
    text = REFERENCE.read_text(encoding="utf-8").replace(
        "    detector: {use: aruco, dictionary: DICT_4X4_50}   #",
        "    localizer: {use: aruco_scale, marker_size: 20 cm}\n"
        "    detector: {use: aruco, dictionary: DICT_4X4_50}   #")
    own = load_text(text)
    [secondary] = own.localizers_for("secondary")
    assert secondary.name == "aruco_scale"
    assert secondary.params["marker_size"] == 0.2
    assert [(r.name, dict(r.params)) for r in own.localizers_for("primary")] == [
        (r.name, dict(r.params)) for r in default]


def test_a_localizer_after_one_that_takes_everything_is_reported():
    text = REFERENCE.read_text(encoding="utf-8").replace(
        "  - {use: aruco_scale, marker_size: 30 cm}\n  - pinhole",
        "  - pinhole\n  - {use: aruco_scale, marker_size: 30 cm}")
    result = validate_text(text, "m.yaml")
    [d] = result.diagnostics
    assert (d.code, d.severity) == ("W206", "warning")
    assert "'aruco_scale' never gets a detection" in d.message
    line = text.splitlines()[d.span.line - 1]
    assert line[d.span.col - 1:].startswith("aruco_scale, marker_size")
    assert result.mission is not None


def test_a_sensors_localizer_parameters_are_checked_where_they_stand():
    text = REFERENCE.read_text(encoding="utf-8").replace("marker_size: 30 cm", "marker_size: 30")
    [d] = validate_text(text, "m.yaml").diagnostics
    line = text.splitlines()[d.span.line - 1]
    assert d.code == "E112"
    assert line[d.span.col - 1:].startswith("30}")


def load_text(text):
    result = validate_text(text, "m.yaml")
    assert result.mission is not None, [d.format() for d in result.diagnostics]
    return result.mission


def test_the_fields_heading_and_the_operator_modes_are_read_with_their_defaults():
    import math

    mission = load(REFERENCE)
    assert mission.field.heading_rad == 0.0
    assert (mission.operator.abort_mode, mission.operator.manual_mode,
            mission.operator.on_crash) == ("RTL", "LOITER", "LOITER")
    text = REFERENCE.read_text(encoding="utf-8").replace(
        "  standoff: 30 ft", "  standoff: 30 ft\n  heading: 15 deg").replace(
        "  abort: RTL  ", "  abort: LAND ").replace("  on_crash: LOITER", "  on_crash: RTL")
    turned = load_text(text)
    assert turned.field.heading_rad == pytest.approx(math.radians(15.0))
    assert (turned.operator.abort_mode, turned.operator.on_crash) == ("LAND", "RTL")
    bad = validate_text(text.replace("abort: LAND", "abort: HOVER"), "m.yaml")
    assert bad.mission is None
    [d] = bad.diagnostics
    line = text.replace("abort: LAND", "abort: HOVER").splitlines()[d.span.line - 1]
    assert line[d.span.col - 1:].startswith("HOVER")
    assert "RTL" in d.message or "RTL" in (d.hint or "")


def test_an_unusual_value_is_a_warning_and_the_mission_still_loads():
    text = REFERENCE.read_text(encoding="utf-8")
    slow = text.replace("  rate: 2 Hz ", "  rate: 0.5 Hz ", 1).replace(
        "speed: 2 m/s, altitude: 40 ft}", "speed: 15 m/s, altitude: 40 ft}", 1)
    assert slow != text
    result = validate_text(slow, "slow.yaml")
    assert [(d.code, d.severity) for d in result.diagnostics] == [("W103", "warning")] * 2
    assert result.mission is not None
    assert result.mission.planner.rate_hz == 0.5
    assert result.mission.phases["coarse"].motion.params["speed"] == 15.0  # a plugin's too


def test_an_impossible_value_beside_an_unusual_one_is_told_once_as_the_error():
    text = REFERENCE.read_text(encoding="utf-8").replace("mission_time: 8 min",
                                                         "mission_time: 1.2 s", 1)
    result = validate_text(text, "short.yaml")
    at = [(d.code, d.span.line) for d in result.diagnostics if "mission_time" in d.message]
    assert [code for code, _ in at] == ["E103"]  # not also W103 ("less than 60 s")
    assert result.mission is None


def test_each_guard_text_is_compiled_once_and_each_transition_has_a_guard_of_its_own(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from alligatr.mission import builder

    compiled: list[str] = []
    compile_guard = builder.compile_guard
    monkeypatch.setattr(builder, "compile_guard",
                        lambda text, table: compiled.append(text) or compile_guard(text, table))
    mission = load(REFERENCE)
    # The boundary rule stands in five phases and the time limit in seven: each compiled once.
    assert sorted(compiled) == sorted(set(compiled))
    transitions = [t for p in mission.phases for t in mission.transitions_from(p)]
    assert len({t.when for t in transitions}) == len(compiled)
    assert len({id(t.guard) for t in transitions}) == len(transitions)


def test_a_hint_names_a_dozen_phases_at_the_most() -> None:
    from support import DONE, PREAMBLE

    phases = "".join(f"  p{i}: {{motion: goto_center, transitions: [{{to: done, when: "
                     f"joint_done}}]}}\n" for i in range(40))
    text = (PREAMBLE + "phases:\n  start: {motion: goto_center, transitions: [{to: p39x, "
            "when: joint_done}]}\n" + phases + DONE)
    [d] = [d for d in validate_text(text, "t.yaml").diagnostics if d.code == "E203"]
    assert d.hint == ("did you mean 'p39'? known: start, p0, p1, p2, p3, p4, p5, p6, p7, p8, "
                      "p9, p10, ... (42 in all)")


def test_suggestions_stop_at_their_budget_and_answer_a_name_once() -> None:
    from alligatr.mission.suggest import Suggestions

    suggestions = Suggestions(comparisons=10)
    options = ["search", "trail", "coarse", "fine", "joint", "complete"]
    assert suggestions.closest("serch", options) == "search"
    assert suggestions.closest("serch", options) == "search"  # known: no comparison
    assert suggestions.left == 4
    assert suggestions.closest("trial", options) is None  # 6 more than the 4 left
    assert suggestions.closest("coarse", options[:2]) is None  # and nothing after


def test_loading_pauses_the_garbage_collector_and_restores_it() -> None:
    import gc

    text = REFERENCE.read_text(encoding="utf-8")
    assert gc.isenabled()
    validate_text(text, "m.yaml")
    assert gc.isenabled()
    gc.disable()
    try:
        validate_text(text, "m.yaml")
        assert not gc.isenabled()
    finally:
        gc.enable()
