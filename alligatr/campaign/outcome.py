"""One simulated run of a campaign: what it did, judged against the truth.

In simulation a run succeeds only when the mission completed in time with all its data
**and** every estimate lies within its requirement of the ground truth (2 m coarse, 1 m fine,
1 m joint): a run that reports SUCCESS while an estimate misses is its own failure,
``estimate off the truth``. :func:`fly` flies one seed and never raises: a run that crashes is
an outcome too, with its reason.
"""

from __future__ import annotations

import math
import re
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from alligatr.mission.model import Mission
    from alligatr.registry import Registry
    from alligatr.run.result import RunResult
    from alligatr.sim.scoring import BandWatch

__all__ = ["KINDS", "MISSED", "Outcome", "fly", "misses", "outcome_of", "reason_kind"]

KINDS = ("coarse", "fine", "joint")
#: The failure of a run that completed with its data while an estimate missed the truth.
MISSED = "estimate off the truth"


@dataclass(frozen=True)
class Outcome:
    """One run of a campaign.

    Attributes:
        index: Its place in the campaign, from 0.
        seed: Its seed (``alligatr-fsm run --seed SEED`` flies it again, alike).
        success: Completed in time with all its data, every estimate within its requirement.
        completed: What the run itself reports: completed in time with all its data.
        reason: Why it failed (a kind: :func:`reason_kind`), or ``success``.
        detail: The run's own words (or the crash's), for the reader.
        mission_time_s: From the first tick to the final phase, or None.
        duration_s: Simulated seconds flown.
        phase_s: Seconds in each phase.
        error_m: Each target's error of each kind from the truth, metres (None: no estimate).
        predicted_m: Each target's predicted 2DRMS of each kind, metres (None: no estimate).
        wall_s: Wall seconds the run took.
        params: The simulation's parameters the run flew with.
        flown_s: Seconds of autonomous flight over the field
            (:class:`~alligatr.sim.scoring.BandWatch`).
        in_band_s: ... of them with the true altitude inside the band.
    """

    index: int
    seed: int
    success: bool
    completed: bool
    reason: str
    detail: str
    mission_time_s: float | None
    duration_s: float
    phase_s: Mapping[str, float] = field(default_factory=dict)
    error_m: Mapping[str, Mapping[str, float | None]] = field(default_factory=dict)
    predicted_m: Mapping[str, Mapping[str, float | None]] = field(default_factory=dict)
    wall_s: float = 0.0
    params: Mapping[str, Any] = field(default_factory=dict)
    flown_s: float = 0.0
    in_band_s: float = 0.0

    @property
    def crashed(self) -> bool:
        """The run raised instead of returning a result."""
        return self.reason == "crashed"


def reason_kind(reason: str, phases: Mapping[str, Any]) -> str:
    """The kind of a run's failure, as a campaign counts it.

    The run's reason with its phase and numbers left out, so that runs failing alike count
    together.
    """
    if reason.startswith("complete"):
        return "success"
    for start, kind in (("interrupted", "interrupted"), ("aborted", "aborted by the operator"),
                        ("landed", "landed before the mission was done"),
                        ("out of time", "out of time: never reached a final phase"),
                        ("never reached a final phase", "never reached a final phase"),
                        ("the time limit ended", "the time limit ended the mission"),
                        ("reached", "reached a final phase without all the data")):
        if reason.startswith(start):
            return kind
    text = re.sub(r"\d+(\.\d+)?", "N", reason)
    for name in phases:
        text = re.sub(rf"\b{re.escape(name)}\b", "PHASE", text)
    return text


def misses(result: RunResult, required_m: Mapping[str, float]) -> list[str]:
    """Each estimate of a run further from the truth than its requirement, a line each.

    For example ``rgv_b joint: 2.70 m from the truth, required 1 m, predicted 2DRMS 3.09 m``.
    """
    out = []
    for target in result.targets:
        for kind in KINDS:
            error = target.errors_m.get(kind)
            estimate = target.estimates.get(kind)
            need = required_m.get(kind)
            if error is None or need is None or estimate is None:
                continue
            if not error <= need:
                out.append(f"{target.name} {kind}: {error:.2f} m from the truth, required "
                           f"{need:g} m, predicted 2DRMS {estimate[2]:.2f} m")
    return out


def outcome_of(index: int, seed: int, result: RunResult, mission: Mission,
               params: Mapping[str, Any] | None = None, band: BandWatch | None = None
               ) -> Outcome:
    """The campaign's view of one run's result (and of its time in the band, if watched)."""
    from alligatr.flightdata.package import REQUIRED_TWO_DRMS_M

    phase_s: dict[str, float] = {}
    for phase, start, end in result.phases:
        phase_s[phase] = phase_s.get(phase, 0.0) + max(0.0, end - start)
    error = {t.name: {k: t.errors_m.get(k) for k in KINDS} for t in result.targets}
    predicted = {t.name: {k: _predicted(t.estimates.get(k)) for k in KINDS}
                 for t in result.targets}
    missed = misses(result, REQUIRED_TWO_DRMS_M) if result.success else []
    no_truth = result.success and any(e is None for kinds in error.values()
                                      for e in kinds.values())
    if missed:
        reason, detail = MISSED, "; ".join(missed)
    elif no_truth:
        reason, detail = "an estimate without a truth", result.reason
    else:
        reason, detail = reason_kind(result.reason, mission.phases), result.reason
    return Outcome(index, seed, result.success and not missed and not no_truth,
                   result.success, reason, detail, result.mission_time_s, result.duration_s,
                   phase_s, error, predicted, result.wall_s, dict(params or {}),
                   band.flown_s if band else 0.0, band.in_band_s if band else 0.0)


def _predicted(estimate: tuple[float, float, float] | None) -> float | None:
    return None if estimate is None else estimate[2]


_REGISTRY: list[Registry] = []


def _registry() -> Registry:
    """This process's plugin registry, one for all its runs.

    So each plugin is found, imported and its declaration checked once, not once a run
    (36 ms a run).
    """
    if not _REGISTRY:
        from alligatr.registry import Registry

        _REGISTRY.append(Registry())
    return _REGISTRY[0]


def fly(mission: Mission, index: int, seed: int, params: Mapping[str, Any]) -> Outcome:
    """Fly one run of the campaign as ``alligatr-fsm run --seed SEED`` would; never raises.

    Args:
        mission: The mission.
        index: The run's place in the campaign.
        seed: Its seed.
        params: The simulation's parameters (:data:`~.campaign.PARAMETERS`' names, in SI).
    """
    from alligatr.campaign.campaign import run_options
    from alligatr.run import Run
    from alligatr.sim.scoring import BandWatch

    start = time.perf_counter()
    band = BandWatch(mission)
    try:
        result = Run(mission, run_options(seed, params), _registry(), observers=[band]).run()
    except Exception as exc:  # a crash is one run's failure, never the campaign's
        frames = traceback.extract_tb(exc.__traceback__)
        where = f" at {frames[-1].filename}:{frames[-1].lineno}" if frames else ""
        return Outcome(index, seed, False, False, "crashed",
                       f"{type(exc).__name__}: {exc}{where}", None, math.nan,
                       wall_s=time.perf_counter() - start, params=dict(params))
    return outcome_of(index, seed, result, mission, params, band)
