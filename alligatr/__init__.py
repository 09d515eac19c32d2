"""alligatr: declarative mission state machines for autonomous drones.

A mission is a YAML file of phases, guarded transitions, motion primitives and sensors;
:func:`load` reads and checks one, :func:`validate_path` reports every problem without raising.
"""

from __future__ import annotations

__version__ = "0.1.0"

from alligatr.errors import (
    AlligatrError,
    Diagnostic,
    MissionError,
    PluginError,
    Span,
    VehicleError,
)
from alligatr.mission.guards import Guard, Snapshot, compile_guard
from alligatr.mission.loader import LoadResult, check_path, check_text, load_mission
from alligatr.mission.model import Mission, Phase, Transition
from alligatr.registry import Registry
from alligatr.validation import load, validate_path, validate_text

__all__ = [
    "AlligatrError",
    "Diagnostic",
    "Guard",
    "LoadResult",
    "Mission",
    "MissionError",
    "Phase",
    "PluginError",
    "Registry",
    "Snapshot",
    "Span",
    "Transition",
    "VehicleError",
    "__version__",
    "check_path",
    "check_text",
    "compile_guard",
    "load",
    "load_mission",
    "validate_path",
    "validate_text",
]
