"""Fixtures of the scenario tests: the reference mission and an engine driven by hand."""

from __future__ import annotations

import pytest
from scenario.harness import MISSION_PATH, Drive

from alligatr.mission.model import Mission
from alligatr.registry import Registry
from alligatr.validation import load


@pytest.fixture(scope="session")
def mission() -> Mission:
    """The reference mission, loaded as ``run`` loads it."""
    return load(MISSION_PATH)


@pytest.fixture(scope="session")
def registry() -> Registry:
    """One registry for the session (its entry-point scan is cached)."""
    return Registry()


@pytest.fixture
def drive(mission: Mission, registry: Registry) -> Drive:
    """A fresh engine on the reference mission, in takeoff, never ticked."""
    return Drive(mission, registry)
