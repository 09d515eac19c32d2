"""alligatr: declarative mission state machines for autonomous drones.

A mission is a YAML file of phases, guarded transitions, motion primitives and sensors;
:func:`load` reads and checks one, :func:`validate_path` reports every problem without raising,
and :class:`Run` flies it (on the simulated mock vehicle by default).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from alligatr._lazy import lazy_getattr

__version__ = "0.1.0"

if TYPE_CHECKING:  # what type checkers and editors see; at run time, __getattr__ below
    from alligatr.api import RunObserver
    from alligatr.errors import (
        AlligatrError,
        Diagnostic,
        MissionError,
        PluginError,
        Span,
        VehicleError,
    )
    from alligatr.mission.guards import Guard, GuardState, Snapshot, compile_guard
    from alligatr.mission.loader import LoadResult, check_path, check_text, load_mission
    from alligatr.mission.model import Mission, Phase, Transition
    from alligatr.registry import Registry
    from alligatr.run import Run, RunOptions, RunResult
    from alligatr.validation import load, validate_path, validate_text

# The public names are imported on first use (PEP 562), so `alligatr-fsm --version` and tools
# that need one corner of the package do not pay for loading all of it.
_EXPORTS = {
    "AlligatrError": "alligatr.errors",
    "Diagnostic": "alligatr.errors",
    "MissionError": "alligatr.errors",
    "PluginError": "alligatr.errors",
    "Span": "alligatr.errors",
    "VehicleError": "alligatr.errors",
    "Guard": "alligatr.mission.guards",
    "GuardState": "alligatr.mission.guards",
    "Snapshot": "alligatr.mission.guards",
    "compile_guard": "alligatr.mission.guards",
    "LoadResult": "alligatr.mission.loader",
    "check_path": "alligatr.mission.loader",
    "check_text": "alligatr.mission.loader",
    "load_mission": "alligatr.mission.loader",
    "Mission": "alligatr.mission.model",
    "Phase": "alligatr.mission.model",
    "Transition": "alligatr.mission.model",
    "Registry": "alligatr.registry",
    "Run": "alligatr.run",
    "RunObserver": "alligatr.api",
    "RunOptions": "alligatr.run",
    "RunResult": "alligatr.run",
    "load": "alligatr.validation",
    "validate_path": "alligatr.validation",
    "validate_text": "alligatr.validation",
}


__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "AlligatrError",
    "Diagnostic",
    "Guard",
    "GuardState",
    "LoadResult",
    "Mission",
    "MissionError",
    "Phase",
    "PluginError",
    "Registry",
    "Run",
    "RunObserver",
    "RunOptions",
    "RunResult",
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
