"""Tracking: observations on the ground become one track per target, and its estimates.

- :mod:`~alligatr.tracking.tracker`: :class:`Tracker`: association, smoothing, the signals.
- :mod:`~alligatr.tracking.track`: one target's :class:`Track`, and :class:`TrackerSettings`.
- :mod:`~alligatr.tracking.estimation`: robust least-squares estimates of one target's state.
- :mod:`~alligatr.tracking.least_squares`: the estimator's whitened system and its solvers.

The tracker runs every planner tick in plain Python; the estimator (numpy; scipy on request) makes
each target's estimate for a run's report. The tracker's names are imported with the package (the
engine needs them), the estimator's on first use, so the engine's tick never loads numpy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from alligatr._lazy import lazy_getattr
from alligatr.tracking.track import KINDS, Track, TrackerSettings
from alligatr.tracking.tracker import Tracker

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
