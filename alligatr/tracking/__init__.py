"""Tracking: observations on the ground become one track per target, and its estimates.

- :mod:`alligatr.tracking.tracker`: :class:`~alligatr.tracking.tracker.Tracker`, which
  associates each frame's observations with the mission's targets and gives the guards their
  signals, every planner tick (pure Python: it runs for every target on every tick).
- :mod:`alligatr.tracking.estimation`: robust least squares of one target's observations,
  stationary or moving, in a batch or over a window of frames (numpy; scipy on request).

The tracker's names are imported with the package (the engine needs them); the estimator's on
first use, so the engine's tick never loads numpy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from alligatr._lazy import lazy_getattr
from alligatr.tracking.tracker import KINDS, Track, Tracker, TrackerSettings

if TYPE_CHECKING:
    from alligatr.tracking.estimation import (
        DEFAULT_F_SCALE,
        Estimate,
        Loss,
        Solver,
        WindowedEstimator,
        estimate_moving,
        estimate_stationary,
    )

_EXPORTS = {
    "DEFAULT_F_SCALE": "alligatr.tracking.estimation",
    "Estimate": "alligatr.tracking.estimation",
    "Loss": "alligatr.tracking.estimation",
    "Solver": "alligatr.tracking.estimation",
    "WindowedEstimator": "alligatr.tracking.estimation",
    "estimate_moving": "alligatr.tracking.estimation",
    "estimate_stationary": "alligatr.tracking.estimation",
}

__all__ = [
    "DEFAULT_F_SCALE",
    "KINDS",
    "Estimate",
    "Loss",
    "Solver",
    "Track",
    "Tracker",
    "TrackerSettings",
    "WindowedEstimator",
    "estimate_moving",
    "estimate_stationary",
]


__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())
