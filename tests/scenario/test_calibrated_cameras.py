"""Cameras as flown: a sensor's calibration file is its camera everywhere a run uses one.

The simulated cameras (detections and rendered frames), the localizers and the flight file's
camera records all take the calibration's lens, so a distorting lens flown with its
calibration localizes as well as an ideal one; and the presets written as calibration files
fly the reference mission exactly as their fields of view do.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from scenario.harness import MISSION_PATH

from alligatr.flightdata.format import camera_from
from alligatr.flightdata.reader import read_flight
from alligatr.flightdata.recorder import Recorder
from alligatr.perception.camera import PRESETS
from alligatr.run import Run, RunOptions, RunResult
from alligatr.validation import load

CAMERAS = MISSION_PATH.parent / "cameras"
PRIMARY_FOV = "    fov: [102 deg, 67 deg]\n"
SECONDARY_FOV = "    fov: [66 deg, 41 deg]\n"
# A wide lens with a fair barrel, as a Camera Module 3 Wide's calibration might read.
BARREL = dataclasses.replace(PRESETS["imx708-wide-binned"],
                             distortion=(-0.08, 0.012, 0.0004, -0.0003, -0.001))
# Its field of view, as validate's W603 would have it written.
BARREL_FOV = "    fov: [{:.1f} deg, {:.1f} deg]\n".format(
    *(math.degrees(f) for f in BARREL.equivalent_fov_rad))


def _mission_file(folder: Path, primary: str, secondary: str | None = None,
                  primary_fov: str = PRIMARY_FOV) -> Path:
    """The reference mission in ``folder``, its cameras calibrated by those files."""
    text = MISSION_PATH.read_text(encoding="utf-8")
    assert text.count(PRIMARY_FOV) == text.count(SECONDARY_FOV) == 1
    text = text.replace(PRIMARY_FOV, f"{primary_fov}    calibration: {primary}\n")
    if secondary is not None:
        text = text.replace(SECONDARY_FOV, f"{SECONDARY_FOV}    calibration: {secondary}\n")
    path = folder / "calibrated.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _outcome(result: RunResult) -> tuple[object, ...]:
    return (result.success, result.reason, result.duration_s, result.phases,
            [(c.source, c.dest, c.time_s) for c in result.changes], result.targets)


def test_the_presets_written_as_calibrations_fly_the_reference_mission_exactly(tmp_path):
    mission = load(_mission_file(tmp_path, str(CAMERAS / "imx708-wide-binned.yaml"),
                                 str(CAMERAS / "imx708-binned.yaml")))
    assert all(s.calibration is not None and s.calibration.intrinsics is not None
               for s in mission.sensors.values())

    calibrated = Run(mission, RunOptions(seed=0))
    reference = Run(load(MISSION_PATH), RunOptions(seed=0))

    assert calibrated.cameras == reference.cameras
    assert _outcome(calibrated.run()) == _outcome(reference.run())


def test_a_distorting_lens_is_the_camera_of_every_part_of_the_run(tmp_path):
    BARREL.save_calibration(tmp_path / "barrel.yaml")
    mission = load(_mission_file(tmp_path, "barrel.yaml", primary_fov=BARREL_FOV))
    lens = dataclasses.replace(BARREL, name="primary")
    flight = tmp_path / "flight.mcap"

    run = Run(mission, RunOptions(seed=0), observers=[Recorder(flight)])

    assert run.cameras["primary"] == lens
    assert run.pipelines["primary"].camera == lens
    assert run.source.cameras["primary"].camera == lens  # the simulated detections'
    rendered = Run(mission, RunOptions(seed=0, camera="render"))
    assert rendered.cameras["primary"].distortion == BARREL.distortion  # scaled to draw
    result = run.run()
    assert result.success, result.reason
    # the localizers undistort what the simulated lens distorted: the estimates stay exact
    for target in result.targets:
        for kind, error_m in target.errors_m.items():
            assert error_m is not None
            assert error_m < 0.2, (target.name, kind)  # 0.7 to 1 m in joint with the ideal lens
    start = read_flight(flight).first("/flight/start")
    assert start is not None
    assert camera_from(start.data["cameras"]["primary"]) == lens


def test_a_calibration_is_read_once_when_the_mission_loads_and_only_for_its_sensor(tmp_path):
    BARREL.save_calibration(tmp_path / "barrel.yaml")
    mission = load(_mission_file(tmp_path, "barrel.yaml", primary_fov=BARREL_FOV))
    (tmp_path / "barrel.yaml").unlink()  # gone by the flight: not needed again

    run = Run(mission, RunOptions(seed=0))

    assert run.cameras["primary"].distortion == BARREL.distortion
    assert run.cameras["secondary"] == dataclasses.replace(PRESETS["imx708-binned"],
                                                           name="secondary")
