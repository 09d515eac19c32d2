"""A run: the mission flown, one loop over declared parts.

- ``loop``: :class:`Run`, the loop itself, and the schedule of its moments;
- ``assembly``: every part built from the mission, the options and the plugins;
- ``options``: :class:`RunOptions`, how to run;
- ``clocks``: the run's time, stepped (a simulation) or followed (an autopilot's);
- ``sources``: the frame sources: simulated detections, rendered frames, real cameras;
- ``vehicle``: the vehicle plugin with its capabilities, looked up once;
- ``operating``: the operator's commands (start, hover, resume, abort, manual);
- ``faults``: the plugins' faults, counted and told, and the stall an overrun causes;
- ``observers``: several observers as one, and functions as an observer;
- ``timing``: the motion primitives' calls timed against their budget;
- ``result``: :class:`RunResult` and the verdict.

The parts' protocols (:class:`~alligatr.api.RunClock`, :class:`~alligatr.api.FrameSource`,
:class:`~alligatr.api.RunObserver`, the vehicle's capabilities) are in :mod:`alligatr.api`.
"""

from alligatr.run.loop import HOME_GRACE_S, HOME_RADIUS_M, LANDED_FOR_S, TELEMETRY_PERIOD_S, Run
from alligatr.run.observers import Callbacks, Observers
from alligatr.run.options import CameraMode, RunOptions
from alligatr.run.result import Overruns, RunResult, TargetReport

__all__ = ["HOME_GRACE_S", "HOME_RADIUS_M", "LANDED_FOR_S", "TELEMETRY_PERIOD_S", "Callbacks",
           "CameraMode", "Observers", "Overruns", "Run", "RunOptions", "RunResult",
           "TargetReport"]
