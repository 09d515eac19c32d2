"""A campaign: many independent simulated runs of one mission, in parallel processes.

Run ``i`` of a campaign seeded ``S`` flies seed ``S + i``, with the options ``alligatr-fsm run
--seed S+i`` would give it, so any run can be flown again alone, alike. Runs go to worker
processes (each loads the mission once); a run that raises is recorded with its seed and
reason, and a worker process that dies is replaced: its runs are flown again one by one, and
the one that kills its worker again is recorded as crashed. Ctrl-C (``KeyboardInterrupt``)
stops the campaign cleanly: the runs not started are dropped, and the result says so.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from alligatr.campaign.outcome import Outcome

if TYPE_CHECKING:
    from alligatr.mission.model import Mission
    from alligatr.run.options import RunOptions

__all__ = ["PARAMETERS", "CampaignResult", "Parameter", "check_param", "fly_campaign",
           "fly_sweep", "mission_for", "run_options"]


@dataclass(frozen=True)
class Parameter:
    """A simulation parameter a campaign may set (and sweep).

    Attributes:
        name: As the command line writes it (``detection-failure``).
        option: The :class:`~alligatr.run.RunOptions` field it sets, or "" for one that
            changes the mission (:func:`mission_for`).
        low, high: Its range.
        meaning: One line.
        switch: 0 (off) or 1 (on, as the mission has it) only.
    """

    name: str
    option: str
    low: float
    high: float
    meaning: str
    switch: bool = False


#: The simulation's parameters, by name.
PARAMETERS: Mapping[str, Parameter] = {p.name: p for p in (
    Parameter("detection-failure", "detection_failure", 0.0, 1.0,
              "the probability a camera misses a vehicle in view, per frame"),
    Parameter("false-positive", "false_positive", 0.0, 1.0,
              "the probability of a false detection, per frame"),
    Parameter("fps", "", 0.5, 120.0, "every camera's frame rate, frames per second"),
    Parameter("vote", "", 0.0, 1.0, "the phase vote (the seed's phase smoother): 1 as the "
              "mission has it, 0 off (every proposal taken at once)", switch=True),
    Parameter("smoother", "", 0.0, 1.0, "the computer-vision smoother: 1 the mission's "
              "estimate window, 0 off (each frame's observations alone)", switch=True),
    Parameter("smoothers", "", 0.0, 1.0, "both smoothers, the phase vote and the "
              "computer-vision smoother, as the seed's Figure 26 compares them", switch=True),
    Parameter("field-errors", "", 0.0, 1.0, "the mock's error model: 0 seed (the seed "
              "design's), 1 field (what a real flight adds, docs/errors.md)", switch=True),
    Parameter("position-sigma", "", 0.0, 100.0, "the mock's reported horizontal position "
              "error, metres, one sigma per axis: 1 under field (a standalone GPS), a few "
              "centimetres with an RTK GPS (docs/errors.md)"),
)}


def check_param(name: str, value: float) -> str:
    """What is wrong with ``name=value`` as a campaign's parameter, or ""."""
    import math

    p = PARAMETERS.get(name)
    if p is None:
        return f"unknown parameter {name!r}: the parameters are {', '.join(PARAMETERS)}"
    if not math.isfinite(value) or not p.low <= value <= p.high:
        return f"{name}={value!r}: expected {p.low:g} to {p.high:g} ({p.meaning})"
    if p.switch and value not in (0.0, 1.0):
        return f"{name}={value!r}: expected 0 (off) or 1 (on)"
    return ""


def run_options(seed: int, params: Mapping[str, Any]) -> RunOptions:
    """The options of one run, as ``alligatr-fsm run --seed SEED`` with them would fly it."""
    from alligatr.run import RunOptions

    values: dict[str, Any] = {PARAMETERS[name].option: value for name, value in params.items()
                              if PARAMETERS[name].option}
    vehicle: dict[str, Any] = {}
    if params.get("field-errors"):
        vehicle["errors"] = "field"
    if "position-sigma" in params:
        vehicle["position_sigma"] = f"{float(params['position-sigma'])!r} m"
    if vehicle:
        values["vehicle_params"] = vehicle
    return RunOptions(seed=seed, **values)


def mission_for(mission: Mission, params: Mapping[str, Any]) -> Mission:
    """The mission as the parameters change it (the frame rate, the smoothers switched off).

    A run flown with these is the run of a mission file written so: ``rate:`` on each
    sensor, ``planner: {vote: {window: 1, majority: 1}}``, ``estimate_window: 1``.
    """
    from dataclasses import replace

    planner = mission.planner
    both = params.get("smoothers", 1.0)
    if not params.get("vote", 1.0) or not both:
        planner = replace(planner, vote_window=1, vote_majority=1)
    if not params.get("smoother", 1.0) or not both:
        planner = replace(planner, estimate_window=1)
    changed = replace(mission, planner=planner) if planner is not mission.planner else mission
    if "fps" in params:
        sensors = {name: replace(s, rate_hz=float(params["fps"]))
                   for name, s in mission.sensors.items()}
        changed = replace(changed, sensors=sensors)
    return changed


@dataclass(frozen=True)
class CampaignResult:
    """What a campaign flew.

    Attributes:
        outcomes: Each run flown, in the campaign's order.
        planned: The runs asked for.
        interrupted: Ctrl-C stopped it before every run was flown.
        wall_s: Wall seconds from the first run sent to the last one back.
        workers: The worker processes it used.
        seed: The campaign's seed.
        params: The simulation's parameters.
    """

    outcomes: tuple[Outcome, ...]
    planned: int
    interrupted: bool
    wall_s: float
    workers: int
    seed: int
    params: Mapping[str, Any] = field(default_factory=dict)


#: A run to fly: (its index in the campaign, its seed, its parameters).
_Task = tuple[int, int, Mapping[str, Any]]

# -- the workers

_MISSION: Mission | None = None


def _start_worker(path: str) -> None:
    """A worker's start: Ctrl-C is the campaign's to handle; load the mission once."""
    global _MISSION
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from alligatr.validation import load

    _MISSION = load(path)


def _fly(index: int, seed: int, params: Mapping[str, Any]) -> Outcome:
    from alligatr.campaign.outcome import fly

    assert _MISSION is not None
    return fly(mission_for(_MISSION, params), index, seed, params)


# -- the campaign


def fly_campaign(mission_path: str | Path, runs: int, *, seed: int = 0, workers: int = 1,
                 params: Mapping[str, Any] | None = None,
                 progress: Callable[[Outcome], None] | None = None,
                 executor: str = "processes") -> CampaignResult:
    """Fly ``runs`` runs of the mission at ``mission_path``, seeds ``seed`` to ``seed + runs - 1``.

    Args:
        mission_path: A valid mission file (each worker loads it).
        runs: How many runs.
        seed: The first run's seed.
        workers: Worker processes (1 flies every run in one worker process all the same, so
            that a crash cannot take the campaign with it).
        params: The simulation's parameters, by :data:`PARAMETERS`' names, in SI.
        progress: Told of each run as it comes back (in the order they finish).
        executor: ``processes`` (worker processes on this machine) or ``dask://HOST:PORT``
            (the workers of a Dask distributed scheduler; ``workers`` is then ignored).

    Returns:
        The outcomes in the campaign's order (by seed), complete unless interrupted.
    """
    [result] = fly_sweep(mission_path, runs, [dict(params or {})], seed=seed,
                         workers=workers, progress=progress, executor=executor)
    return result


def fly_sweep(mission_path: str | Path, runs: int, points: list[dict[str, Any]], *,
              seed: int = 0, workers: int = 1,
              progress: Callable[[Outcome], None] | None = None,
              executor: str = "processes") -> list[CampaignResult]:
    """A campaign at each of ``points`` (parameters), the same seeds at each, in one pool.

    Every point flies seeds ``seed`` to ``seed + runs - 1``, so the points differ only by
    their parameters (common random numbers: a difference between points is theirs, not the
    seeds'). The runs of all points share the workers.

    Raises:
        ValueError: A parameter is unknown or out of its range, or the executor is neither
            ``processes`` nor ``dask://HOST:PORT``.
        CampaignError: The Dask scheduler cannot be reached, or Dask is not installed.
    """
    if executor != "processes" and not executor.startswith("dask://"):
        raise ValueError(f"executor {executor!r}: expected processes or dask://HOST:PORT")
    for params in points:
        for name, value in params.items():
            problem = check_param(name, float(value))
            if problem:
                raise ValueError(problem)
    tasks: list[_Task] = [(p * runs + i, seed + i, params) for p, params in enumerate(points)
                          for i in range(runs)]
    done: dict[int, Outcome] = {}
    start = time.perf_counter()
    interrupted = False
    try:
        if executor.startswith("dask://"):
            from alligatr.campaign.dask import fly_on_dask

            workers = fly_on_dask(executor.removeprefix("dask://"), Path(mission_path), tasks,
                                  done, progress)
        else:
            _fly_all(str(mission_path), tasks, workers, done, progress)
    except KeyboardInterrupt:
        interrupted = True
    wall = time.perf_counter() - start
    out = []
    for p, params in enumerate(points):
        mine = [_renumbered(done[k], k - p * runs) for k in sorted(done)
                if p * runs <= k < (p + 1) * runs]
        out.append(CampaignResult(tuple(mine), runs, interrupted, wall, workers, seed,
                                  dict(params)))
    return out


def _renumbered(outcome: Outcome, index: int) -> Outcome:
    from dataclasses import replace

    return outcome if outcome.index == index else replace(outcome, index=index)


#: How often the loop looks whether Ctrl-C asked it to stop, seconds.
_STOP_POLL_S = 0.2


def _pool(path: str, workers: int) -> concurrent.futures.ProcessPoolExecutor:
    # spawn: a fresh interpreter per worker, never a fork of a process with threads
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
        initializer=_start_worker, initargs=(path,))


def _fly_all(path: str, tasks: list[_Task], workers: int, done: dict[int, Outcome],
             progress: Callable[[Outcome], None] | None) -> None:
    """Fly ``tasks`` with a window of a few runs per worker in flight, into ``done``."""
    pending = list(reversed(tasks))
    suspects: list[_Task] = []  # runs in flight when a worker died
    window = max(1, workers) * 4
    pool = _pool(path, workers)
    flying: dict[concurrent.futures.Future[Outcome], _Task] = {}
    # Ctrl-C only sets a flag that the loop reads between waits: a KeyboardInterrupt raised
    # at any instant could land inside the executor's own bookkeeping (a submit, the wait)
    # and leave its shutdown hanging.
    stop = threading.Event()
    previous = (signal.signal(signal.SIGINT, lambda *_: stop.set())
                if threading.current_thread() is threading.main_thread() else None)
    try:
        while pending or flying:
            if stop.is_set():
                raise KeyboardInterrupt
            while pending and len(flying) < window:
                task = pending.pop()
                flying[pool.submit(_fly, *task)] = task
            finished, _ = concurrent.futures.wait(
                flying, timeout=_STOP_POLL_S, return_when=concurrent.futures.FIRST_COMPLETED)
            broken = False
            for future in finished:
                task = flying.pop(future)
                try:
                    outcome = future.result()
                except concurrent.futures.process.BrokenProcessPool:
                    broken = True
                    suspects.append(task)
                    continue
                done[task[0]] = outcome
                if progress is not None:
                    progress(outcome)
            if broken:  # a worker died: the runs it may have been flying, alone, one by one
                suspects.extend(flying.values())
                flying.clear()
                pool.shutdown(wait=True, cancel_futures=True)
                _fly_suspects(path, suspects, done, progress)
                suspects = []
                pool = _pool(path, workers)
    except KeyboardInterrupt:
        # the runs not started are dropped; those in flight finish, and are kept
        pool.shutdown(wait=True, cancel_futures=True)
        for future, task in flying.items():
            if future.done() and not future.cancelled() and future.exception() is None:
                done[task[0]] = future.result()
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    pool.shutdown(wait=True)


def _fly_suspects(path: str, suspects: Iterable[_Task], done: dict[int, Outcome],
                  progress: Callable[[Outcome], None] | None) -> None:
    """Each run alone in a new worker: the one whose worker dies again is the crash."""
    for index, seed, params in sorted(suspects, key=lambda t: t[0]):
        pool = _pool(path, 1)
        try:
            outcome = pool.submit(_fly, index, seed, params).result()
        except concurrent.futures.process.BrokenProcessPool:
            outcome = Outcome(index, seed, False, False, "crashed",
                              "the worker process flying it died", None, float("nan"),
                              params=dict(params))
        finally:
            pool.shutdown(wait=True)
        done[index] = outcome
        if progress is not None:
            progress(outcome)


def default_workers() -> int:
    """The worker processes a campaign uses by default: one per core it may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # (not on every platform)
        return max(1, os.cpu_count() or 1)
