import functools
import itertools
import math
from pathlib import Path

import pytest
from alligatr_figure8 import FigureEight

from alligatr.api import DroneState, MotionContext, TargetView
from alligatr.mission.schema import resolve_params
from alligatr.registry import Registry
from alligatr.validation import validate_text

REFERENCE = Path(__file__).parents[3] / "missions" / "alligatr.yaml"


def make(**raw):
    return FigureEight(resolve_params(FigureEight.params_schema, raw))


@functools.lru_cache(maxsize=1)
def reference_field():
    from alligatr.validation import load

    return load(REFERENCE).field


def ctx(t, target=(20.0, 20.0)):
    fld = reference_field()
    tv = TargetView("rgv_a", x_m=target[0], y_m=target[1], in_view=True)
    return MotionContext(t, DroneState(0.0, 0.0, 10.0), fld, {"rgv_a": tv}, "rgv_a")


def test_figure8_is_found_through_its_entry_point():
    offers = Registry().available("motions")["figure8"]
    assert [i.distribution for i in offers] == ["alligatr-figure8"]
    assert Registry().load(offers[0]) is FigureEight


def test_figure8_passes_over_the_target_twice_per_lap():
    m = make(size="40 ft", speed="2 m/s", altitude="40 ft")
    m.start(ctx(0.0))
    half = 40 * 0.3048 / 2
    period = half * FigureEight._UNIT_LENGTH / 2.0
    crossings = 0
    previous = None
    # One and a quarter laps: the path crosses over the target at t = pi and t = 2 pi.
    for i in range(1, 3001):
        sp = m.step(ctx(i * 1.25 * period / 3000))
        u = sp.x_m - 20.0
        if previous is not None and (u > 0) != (previous > 0):
            crossings += 1
        previous = u
        assert abs(sp.x_m - 20.0) <= half + 1e-9
        assert sp.z_m == pytest.approx(40 * 0.3048)
    assert crossings == 2


def test_figure8_mean_speed_matches_its_parameter():
    m = make(size="40 ft", speed="2 m/s", altitude="40 ft")
    m.start(ctx(0.0))
    lap_s = (40 * 0.3048 / 2) * FigureEight._UNIT_LENGTH / 2.0
    points = [m.step(ctx(lap_s * i / 1000)) for i in range(1001)]
    length = sum(math.hypot(b.x_m - a.x_m, b.y_m - a.y_m) for a, b in itertools.pairwise(points))
    assert length / lap_s == pytest.approx(2.0, rel=0.01)
    assert math.hypot(points[-1].x_m - points[0].x_m, points[-1].y_m - points[0].y_m) < 0.01


def test_a_mission_using_figure8_validates_and_reports_a_bad_altitude():
    text = REFERENCE.read_text().replace(
        "motion: {use: orbit, radius: 15 ft, speed: 2 m/s, altitude: 45 ft}",
        "motion: {use: figure8, size: 40 ft, altitude: 40 ft}")
    assert "figure8" in text
    assert validate_text(text, "m.yaml").mission is not None
    bad = text.replace("size: 40 ft, altitude: 40 ft", "size: 40 ft, altitude: 90 ft")
    codes = [d.code for d in validate_text(bad, "m.yaml").diagnostics]
    assert codes == ["E404"]
