"""The plugin is found through its entry point: this file never imports its module."""

from __future__ import annotations

from pathlib import Path

from alligatr.api import DroneState, MotionContext, MotionPrimitive, TargetView
from alligatr.mission.schema import resolve_params
from alligatr.registry import Registry
from alligatr.validation import load

MISSION_PATH = Path(__file__).parents[3] / "missions" / "expanding_square.yaml"


def test_the_registry_finds_expanding_square_by_its_entry_point() -> None:
    registry = Registry()
    info = registry.find("motions", "expanding_square")
    assert (info.distribution, info.value) == ("alligatr-expanding-square",
                                               "alligatr_expanding_square:ExpandingSquare")
    assert [i.distribution for i in registry.available("motions")["expanding_square"]] == [
        "alligatr-expanding-square"]
    assert registry.find("motions", "expanding_square", "alligatr-expanding-square") == info
    cls = registry.load(info)
    assert (cls.__module__, cls.__name__) == ("alligatr_expanding_square", "ExpandingSquare")
    assert registry.follows_focus("motions", "expanding_square", None) is True


def test_the_registry_builds_a_working_primitive_from_a_missions_parameters() -> None:
    registry = Registry()
    info = registry.find("motions", "expanding_square")
    cls = registry.load(info)
    motion = registry.build(info, resolve_params(cls.params_schema,
                                                 {"altitude": "40 ft", "spacing": "10 m"}))
    assert isinstance(motion, MotionPrimitive)
    field = load(MISSION_PATH).field
    ctx = MotionContext(0.0, DroneState(20.0, 20.0, 12.0), field,
                        {"rgv_a": TargetView("rgv_a", 20.0, 20.0)}, "rgv_a")
    sp = motion.step(ctx)  # over the datum already: on to the end of the first leg
    assert (sp.x_m, sp.y_m) == (30.0, 20.0)
