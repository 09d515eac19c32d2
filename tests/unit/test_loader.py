import dataclasses
import math
import os
from pathlib import Path

import pytest
from support import with_tracking

from alligatr.mission.loader import check_text
from alligatr.perception.camera import PRESETS, CalibrationError, CameraModel, read_intrinsics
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
    assert "  rate: 2 Hz " in text
    assert "radius: 15 ft, speed: 2 m/s," in text
    slow = text.replace("  rate: 2 Hz ", "  rate: 0.5 Hz ", 1).replace(
        "radius: 15 ft, speed: 2 m/s,", "radius: 15 ft, speed: 15 m/s,", 1)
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


# -- the tracking: section ------------------------------------------------------------------

def test_a_mission_without_tracking_tracks_with_the_constants_it_always_had():
    from alligatr.mission.model import Tracking

    without = load_text(with_tracking(""))
    assert "tracking:" not in with_tracking("")
    # The trackers' constants before the section existed, in SI units.
    assert without.tracking == Tracking(
        lost_after_s=3.0, stopped_below_mps=0.2, moving_above_mps=0.5, hysteresis_s=1.0,
        speed_window_s=4.0, confirm_hits=6, confirm_window_s=1.0, gate_chi2=13.8,
        prediction_sigma_m=0.5, max_target_speed_mps=3.0, ignore_radius_m=2.0,
        marker_memory_s=1.0, identified_takes_blobs=False)
    assert without.tracking == Tracking()
    # The reference mission writes every default out: the same settings, to the bit.
    assert load(REFERENCE).tracking == without.tracking
    assert load_text(with_tracking("tracking: {}\n\n")).tracking == without.tracking


def test_the_tracking_section_is_read_in_si_units_with_defaults_for_what_it_leaves_out():
    mission = load_text(with_tracking(
        "tracking:\n  lost_after: 1500 ms\n  stopped_below: 1 ft/s\n  moving_above: 2 km/h\n"
        "  confirm: {hits: 4}\n  ignore_radius: 10 ft\n  gate: 9\n"
        "  identified_takes_blobs: true\n\n"))
    t = mission.tracking
    assert t.lost_after_s == 1.5
    assert t.stopped_below_mps == pytest.approx(0.3048)
    assert t.moving_above_mps == pytest.approx(2 / 3.6)
    assert (t.confirm_hits, t.confirm_window_s) == (4, 1.0)  # within: its default
    assert t.ignore_radius_m == pytest.approx(3.048)
    assert t.gate_chi2 == 9.0
    assert t.identified_takes_blobs is True
    assert (t.hysteresis_s, t.speed_window_s, t.marker_memory_s) == (1.0, 4.0, 1.0)


def _line_at(text: str, d) -> str:
    return text.splitlines()[d.span.line - 1][d.span.col - 1:]


@pytest.mark.parametrize(("section", "code", "at", "message", "hint"), [
    ("lost_after: 3 m", "E111", "3 m", "'3 m' is a length, not a time", "unit of time"),
    ("lost_after: 3 fortnights", "E110", "3 fortnights", "fortnights", ""),
    ("stopped_below: 0.2", "E112", "0.2", "has no unit", "0.2 m/s"),
    ("lost_after: 0 s", "E103", "0 s", "must be more than 0 s", "change the value"),
    ("speed_window: -4 s", "E103", "-4 s", "must be more than 0 s", "change the value"),
    ("hysteresis: -1 s", "E103", "-1 s", "must be at least 0 s", "change the value"),
    ("confirm: {hits: 0}", "E103", "0}", "confirm.hits must be at least 1", "change"),
    ("gate: 0", "E103", "0", "tracking.gate: 0 must be more than 0", "take no blob"),
    ("ignore_radius: 0 m", "E103", "0 m", "must be more than 0 m", "AUT 5.2"),
    ("moving_above: 0.2 m/s", "E103", "0.2 m/s",
     "tracking.moving_above (0.2 m/s) must be more than tracking.stopped_below (0.2 m/s)",
     "write moving_above above stopped_below"),
    ("stopped_below: 1 m/s", "E103", "1 m/s",
     "tracking.moving_above (0.5 m/s) must be more than tracking.stopped_below (1 m/s)",
     "write moving_above above stopped_below"),
    ("lost_after: 400 ms", "E103", "400 ms",
     "tracking.lost_after (0.4 s) is shorter than a target stays in view (0.5 s", "0.5 s or more"),
    ("lost_aftr: 3 s", "E101", "lost_aftr", "unknown key 'lost_aftr' in tracking",
     "did you mean 'lost_after'?"),
    ("confirm: {hits: 6, whithin: 1 s}", "E101", "whithin", "unknown key 'whithin'",
     "did you mean 'within'?"),
    ("identified_takes_blobs: 1", "E102", "1", "must be a boolean", "true or false"),
])
def test_a_bad_tracking_setting_is_an_error_where_it_stands(section, code, at, message, hint,
                                                           tmp_path, capsys):
    from alligatr import cli

    text = with_tracking(f"tracking:\n  {section}\n\n")
    result = validate_text(text, "m.yaml")
    assert result.mission is None
    [d] = result.diagnostics
    assert (d.code, d.severity) == (code, "error"), d.format()
    assert _line_at(text, d).startswith(at), d.format()
    assert message in d.message, d.format()
    assert d.hint
    assert hint in d.hint, d.format()
    path = tmp_path / "m.yaml"
    path.write_text(text, encoding="utf-8")
    assert cli.main(["validate", str(path)]) == 1
    out = capsys.readouterr().out
    assert f"{path}:{d.span.line}:{d.span.col}: error[{code}]: " in out


def test_a_misspelt_tracking_section_is_told_its_name():
    text = with_tracking("trackng:\n  lost_after: 3 s\n\n")
    [d] = validate_text(text, "m.yaml").diagnostics
    assert d.code == "E101"
    assert _line_at(text, d).startswith("trackng:")
    assert d.hint == "did you mean 'tracking'?"


def test_lost_after_is_checked_against_the_window_the_mission_keeps_targets_in_view():
    # 60 frames at 30 Hz keep a target in view for 2 s: lost after 1.5 s would contradict it.
    slow = with_tracking("tracking:\n  lost_after: 1.5 s\n\n").replace(
        "estimate_window: 15 ", "estimate_window: 60 ")
    [d] = validate_text(slow, "m.yaml").diagnostics
    assert d.code == "E103"
    assert "in view (2 s: planner.estimate_window, 60 frames" in d.message
    assert "lengthen lost_after to 2 s or more" in d.hint
    assert load_text(slow.replace("lost_after: 1.5 s", "lost_after: 2 s")).tracking.lost_after_s \
        == 2.0
    # Unwritten, lost_after is the default the tracker always had, and is not checked.
    assert load_text(with_tracking("").replace("estimate_window: 15 ", "estimate_window: 60 "))


# --- calibration files ------------------------------------------------------------------------

SECONDARY_FOV = "    fov: [66 deg, 41 deg]\n"


def _calibrated(written: str, fov: str = SECONDARY_FOV) -> str:
    """The reference mission with the secondary camera's calibration at ``written``."""
    text = REFERENCE.read_text(encoding="utf-8")
    assert text.count(SECONDARY_FOV) == 1
    return text.replace(SECONDARY_FOV, f"{fov}    calibration: '{written}'\n")


def _barrel(path: Path, width: int = 2304, height: int = 1296) -> Path:
    """A distorting lens of the secondary camera's field of view, saved at ``path``."""
    lens = dataclasses.replace(PRESETS["imx708-binned"], distortion=(-0.1, 0.02, 0.0, 0.0, 0.0))
    lens.scaled(width, height).save_calibration(path)
    return path


def test_a_calibration_is_read_beside_the_mission_file_and_kept_in_the_model(tmp_path):
    (tmp_path / "cameras").mkdir()
    _barrel(tmp_path / "cameras" / "lens.yaml")
    lens = read_intrinsics(tmp_path / "cameras" / "lens.yaml")
    mission_file = tmp_path / "m.yaml"
    fov = "    fov: [{:.1f} deg, {:.1f} deg]\n"  # the lens's: nothing to report
    mission_file.write_text(_calibrated("cameras/lens.yaml", fov.format(
        *(math.degrees(f) for f in lens.fov_rad))), encoding="utf-8")

    mission = load(mission_file)

    calibration = mission.sensors["secondary"].calibration
    assert calibration is not None
    assert calibration.path == str(tmp_path / "cameras" / "lens.yaml")
    assert calibration.written == "cameras/lens.yaml"
    assert calibration.intrinsics == lens
    assert mission.sensors["primary"].calibration is None


def test_an_absolute_calibration_path_is_taken_as_it_is_and_text_resolves_from_the_cwd(
        tmp_path, monkeypatch):
    lens = str(_barrel(tmp_path / "lens.yaml"))
    fov = "    fov: [69.3 deg, 42.6 deg]\n"  # roughly: the fov is not what this is about
    absolute = validate_text(_calibrated(lens, fov), "elsewhere/m.yaml")
    assert absolute.errors == []
    assert absolute.mission.sensors["secondary"].calibration.path == lens
    monkeypatch.chdir(tmp_path)
    relative = validate_text(_calibrated("lens.yaml", fov))
    assert relative.errors == []
    assert relative.mission.sensors["secondary"].calibration.path == "lens.yaml"


def test_the_mission_layer_alone_reads_no_calibration_file(tmp_path):
    result = check_text(_calibrated("nowhere.yaml"), str(tmp_path / "m.yaml"))

    assert result.diagnostics == []
    calibration = result.mission.sensors["secondary"].calibration
    assert (calibration.path, calibration.intrinsics) == (str(tmp_path / "nowhere.yaml"), None)
    with pytest.raises(CalibrationError, match=r"nowhere\.yaml"):  # read when built
        CameraModel.from_sensor(result.mission.sensors["secondary"])


@pytest.mark.parametrize(("written", "message"), [
    ("", "sensor 'secondary': calibration names no file"),
    ("  ", "sensor 'secondary': calibration names no file"),
    ("nowhere.yaml", "sensor 'secondary': calibration 'nowhere.yaml' not found: there is no "
                     "{dir}/nowhere.yaml"),
    (".", "sensor 'secondary': calibration '.' is a directory ({dir}), not a file"),
])
def test_a_calibration_that_names_no_file_is_e600_at_its_value(tmp_path, written, message):
    text = _calibrated(written)
    result = validate_text(text, str(tmp_path / "m.yaml"))

    [d] = result.diagnostics
    assert (d.code, d.message) == ("E600", message.format(dir=tmp_path))
    assert "relative to the mission file's directory" in d.hint
    assert text.splitlines()[d.span.line - 1][d.span.col - 1:].startswith(f"'{written}'")
    assert result.mission is None


def test_a_calibration_that_cannot_be_read_is_e600(tmp_path, monkeypatch):
    _barrel(tmp_path / "lens.yaml")
    monkeypatch.setattr(os, "access", lambda path, mode: False)  # root reads anything

    [d] = validate_text(_calibrated("lens.yaml"), str(tmp_path / "m.yaml")).diagnostics

    assert (d.code, d.message) == ("E600", f"sensor 'secondary': calibration 'lens.yaml' cannot "
                                           f"be read: {tmp_path}/lens.yaml is not readable "
                                           "(permission denied)")


@pytest.mark.parametrize(("content", "reason"), [
    ("", "the file is empty"),
    ("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n", "no camera_matrix node"),
    ("%YAML:1.0\n: : [\n", "OpenCV cannot parse it (Parsing error: "),
    ("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n"
     "   rows: 3\n   cols: 3\n   dt: d\n   data: [ 500, 0, 320, 0, -500, 240, 0, 0, 1 ]\n",
     "focal lengths must be positive, not fx=500.0, fy=-500.0"),
], ids=["empty", "no matrix", "not parsed", "no camera"])
def test_a_file_that_is_not_a_calibration_is_e601_with_opencvs_reason(tmp_path, content,
                                                                       reason):
    (tmp_path / "lens.yaml").write_text(content)

    [d] = validate_text(_calibrated("lens.yaml"), str(tmp_path / "m.yaml")).diagnostics

    assert d.code == "E601"
    assert d.message.startswith(f"sensor 'secondary': calibration 'lens.yaml' is not a "
                                f"calibration: {reason}")
    assert "\n" not in d.message
    assert "camera_matrix (3 x 3)" in d.hint


def test_a_calibration_readers_own_failure_is_e601_never_raised(tmp_path):
    (tmp_path / "lens.yaml").write_text("anything")

    def broken(path: str):  # type: ignore[no-untyped-def]
        raise RuntimeError("the reader's bug\non two lines")

    result = check_text(_calibrated("lens.yaml"), str(tmp_path / "m.yaml"),
                        read_calibration=broken)

    [d] = result.diagnostics
    assert (d.code, d.message) == ("E601", "sensor 'secondary': calibration 'lens.yaml' is not "
                                           "a calibration: reading it failed (RuntimeError: "
                                           "the reader's bug on two lines)")
    assert "RuntimeError" in (d.details or "")
    assert result.mission is None


def test_a_calibration_of_another_size_is_e602_at_the_resolution_and_not_also_w603(tmp_path):
    _barrel(tmp_path / "lens.yaml", 4608, 2592)
    text = _calibrated("lens.yaml", "    fov: [10 deg, 10 deg]\n")

    [d] = validate_text(text, str(tmp_path / "m.yaml")).diagnostics

    assert (d.code, d.message) == ("E602", "sensor 'secondary': resolution [2304, 1296] is not "
                                           "the image size of its calibration, 4608 x 2592")
    assert text.splitlines()[d.span.line - 1][d.span.col - 1:].startswith("[2304, 1296]")
    [note] = d.related
    assert text.splitlines()[note.span.line - 1][note.span.col - 1:].startswith("'lens.yaml'")
    assert "resolution: [4608, 2592]" in d.hint
    assert ".scaled(2304, 1296)" in d.hint


def test_a_fov_unlike_the_calibrations_is_w603_whose_hint_is_a_fov_that_passes(tmp_path):
    _barrel(tmp_path / "lens.yaml")  # barrel distortion: the edges see beyond 66 x 41 deg
    text = _calibrated("lens.yaml")

    result = validate_text(text, str(tmp_path / "m.yaml"))

    [d] = result.diagnostics
    assert d.code == "W603"
    assert d.message.startswith("sensor 'secondary': fov [66.0 deg, 41.0 deg] is not the field "
                                "of view of its calibration, [")
    assert text.splitlines()[d.span.line - 1][d.span.col - 1:].startswith("[66 deg, 41 deg]")
    assert result.mission is not None  # a warning
    fixed = d.hint.rpartition("write fov: ")[2]
    assert validate_text(_calibrated("lens.yaml", f"    fov: {fixed}\n"),
                         str(tmp_path / "m.yaml")).diagnostics == []
