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
