from pathlib import Path

from alligatr.validation import load, validate_text

REFERENCE = Path(__file__).parents[2] / "missions" / "alligatr.yaml"


def test_each_sensor_names_its_own_localizer_or_takes_the_missions():
    mission = load(REFERENCE)
    assert mission.localizer_for("primary").name == "pinhole"
    secondary = mission.localizer_for("secondary")
    assert secondary.name == "aruco_scale"
    assert secondary.params["marker_size"] == 0.3
    text = REFERENCE.read_text(encoding="utf-8").replace(
        "    localizer: pinhole ", "    # localizer: pinhole ").replace(
        "initial: takeoff", "localizer: pinhole\ninitial: takeoff")
    fallback = load_text(text)
    assert fallback.sensors["primary"].localizer is None
    assert fallback.localizer_for("primary").name == "pinhole"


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
