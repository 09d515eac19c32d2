"""A campaign's summary: the success rate with its confidence interval, and what went wrong.

:func:`summarize` turns a campaign's outcomes into plain data (written as ``summary.json``):

- the success rate, with its 95% Wilson score interval (sound near 0 and 1, where the normal
  approximation is not);
- the mission time of the runs that completed: mean, percentiles, extremes;
- the mean seconds in each phase;
- per kind of estimate: the 2DRMS of the errors against the truth over the campaign
  (``2 sqrt(mean(e^2))``), against the requirement; the share of estimates within the
  requirement; the mean predicted 2DRMS; and the share of runs whose truth lay within the
  estimate's own predicted 2DRMS;
- the failure reasons, counted, with the seeds of each.

:func:`write_runs` writes one CSV row per run.
"""

from __future__ import annotations

import csv
import io
import math
import statistics
from collections.abc import Mapping, Sequence
from typing import Any

from alligatr.campaign.campaign import CampaignResult
from alligatr.campaign.outcome import KINDS, Outcome

__all__ = ["runs_csv", "summarize", "wilson"]

Z_95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``successes / n`` (0 to 1 without runs)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    # (rounding can put a bound a hair past p itself, at p = 0 or 1: the interval holds p)
    return (max(0.0, min(centre - half, p)), min(1.0, max(centre + half, p)))


def _quantile(values: Sequence[float], q: float) -> float:
    ordered = sorted(values)
    if not ordered:
        return math.nan
    at = q * (len(ordered) - 1)
    low = math.floor(at)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (at - low)


def summarize(result: CampaignResult, required_m: Mapping[str, float]) -> dict[str, Any]:
    """The campaign's summary, as plain data."""
    outcomes = result.outcomes
    n = len(outcomes)
    wins = sum(o.success for o in outcomes)
    low, high = wilson(wins, n)
    times = [o.mission_time_s for o in outcomes if o.completed and o.mission_time_s is not None]
    phases: dict[str, float] = {}
    for o in outcomes:
        for phase, seconds in o.phase_s.items():
            phases[phase] = phases.get(phase, 0.0) + seconds
    reasons: dict[str, list[int]] = {}
    for o in outcomes:
        if not o.success:
            reasons.setdefault(o.reason, []).append(o.seed)
    return {
        "runs": n, "planned": result.planned, "interrupted": result.interrupted,
        "seed": result.seed, "workers": result.workers, "params": dict(result.params),
        "wall_s": result.wall_s,
        "success": {"count": wins, "rate": wins / n if n else math.nan,
                    "ci95": [low, high]},
        "completed": sum(o.completed for o in outcomes),
        "mission_time_s": {
            "runs": len(times),
            "mean": statistics.fmean(times) if times else math.nan,
            "p10": _quantile(times, 0.1), "p50": _quantile(times, 0.5),
            "p90": _quantile(times, 0.9),
            "min": min(times, default=math.nan), "max": max(times, default=math.nan)},
        "phase_s": {p: s / n for p, s in phases.items()} if n else {},
        "altitude": _in_band(outcomes),
        "accuracy": {kind: _accuracy(outcomes, kind, required_m.get(kind, math.nan))
                     for kind in KINDS},
        "failures": {reason: {"count": len(seeds), "seeds": seeds}
                     for reason, seeds in sorted(reasons.items(),
                                                 key=lambda kv: (-len(kv[1]), kv[0]))},
    }


def _in_band(outcomes: Sequence[Outcome]) -> dict[str, Any]:
    """The share of autonomous flight over the field with the true altitude in the band."""
    flown = sum(o.flown_s for o in outcomes)
    inside = sum(o.in_band_s for o in outcomes)
    shares = [o.in_band_s / o.flown_s for o in outcomes if o.flown_s > 0.0]
    return {"flown_s": flown, "in_band_s": inside,
            "in_band": inside / flown if flown > 0.0 else math.nan,
            "runs_always_in_band": sum(s >= 1.0 for s in shares),
            "runs": len(shares)}


def _accuracy(outcomes: Sequence[Outcome], kind: str, required: float) -> dict[str, Any]:
    errors, predicted, covered = [], [], 0
    for o in outcomes:
        for target, kinds in o.error_m.items():
            error = kinds.get(kind)
            claim = o.predicted_m.get(target, {}).get(kind)
            if error is None or not math.isfinite(error):
                continue
            errors.append(error)
            if claim is not None:
                predicted.append(claim)
                covered += error <= claim
    two_drms = 2.0 * math.sqrt(statistics.fmean(e * e for e in errors)) if errors else math.nan
    return {
        "estimates": len(errors), "required_m": required,
        "two_drms_m": two_drms,  # of the errors over the campaign
        "meets": bool(two_drms <= required) if errors else None,
        "within_requirement": (sum(e <= required for e in errors) / len(errors)
                               if errors else math.nan),
        "mean_predicted_m": statistics.fmean(predicted) if predicted else math.nan,
        "truth_within_predicted": covered / len(predicted) if predicted else math.nan,
        "worst_m": max(errors, default=math.nan),
    }


def runs_csv(result: CampaignResult, mission_targets: Sequence[str],
             mission_phases: Sequence[str]) -> str:
    """One row per run: its seed, verdict, times, each estimate's error and prediction."""
    params = sorted(result.params)
    columns = ["index", "seed", "success", "completed", "reason", "mission_time_s",
               "duration_s", "wall_s", "flown_s", "in_band_s", *params]
    for target in mission_targets:
        for kind in KINDS:
            columns += [f"{target}_{kind}_error_m", f"{target}_{kind}_predicted_m"]
    columns += [f"{phase}_s" for phase in mission_phases]
    columns.append("detail")
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(columns)
    for o in result.outcomes:
        row: list[Any] = [o.index, o.seed, int(o.success), int(o.completed), o.reason,
                          _num(o.mission_time_s), _num(o.duration_s), _num(o.wall_s),
                          _num(o.flown_s), _num(o.in_band_s)]
        row += [o.params.get(p, result.params.get(p)) for p in params]
        for target in mission_targets:
            for kind in KINDS:
                row += [_num(o.error_m.get(target, {}).get(kind)),
                        _num(o.predicted_m.get(target, {}).get(kind))]
        row += [_num(o.phase_s.get(phase, 0.0)) for phase in mission_phases]
        row.append(o.detail)
        writer.writerow(row)
    return out.getvalue()


def _num(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return ""
    return repr(float(value))
