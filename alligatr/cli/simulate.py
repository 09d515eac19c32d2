"""``alligatr-fsm simulate``: a Monte Carlo campaign of a mission on the mock vehicle.

Flies ``--runs N`` missions (run ``i`` is ``alligatr-fsm run --seed S+i``) in ``--workers K``
processes, with a progress bar on a terminal, then prints the summary: the success rate with
its 95% interval, the mission time, the time per phase, each kind's 2DRMS against the truth
and its requirement, and the failures counted with their seeds. ``--out DIR`` writes
``runs.csv`` and ``summary.json``.

Exit 0 when every run was flown (whatever their verdicts), 1 when a run crashed or the
mission is invalid, 2 for a usage error, 130 when Ctrl-C stopped it (the partial summary
printed first).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, TextIO

from alligatr.campaign.dask import CampaignError
from alligatr.cli.output import (
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    EXIT_USAGE,
    print_diagnostics,
    usage,
)

__all__ = ["format_campaign", "simulate"]

MAX_RUNS = 1_000_000


def simulate(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """The ``simulate`` command; the exit code."""
    from alligatr.campaign.campaign import default_workers, fly_campaign
    from alligatr.campaign.summary import runs_csv, summarize
    from alligatr.flightdata.package import REQUIRED_TWO_DRMS_M, json_ready
    from alligatr.registry import Registry
    from alligatr.validation import validate_path

    problem = _check(args)
    if problem:
        return usage("simulate", problem, err)
    output = Path(args.out) if args.out else None
    if output is not None and output.exists() and not output.is_dir():
        return usage("simulate", f"--out {args.out}: is a file, not a directory", err)
    checked = validate_path(args.file, Registry())
    print_diagnostics(checked.file, checked.diagnostics, err, debug=False)
    mission = checked.mission
    if mission is None:
        e = len(checked.errors)
        print(f"{checked.file}: invalid: {e} error{'s' * (e != 1)}; nothing flown", file=err)
        return EXIT_INVALID
    workers = args.workers or default_workers()
    params: dict[str, float] = {"detection-failure": args.detection_failure,
                                "false-positive": args.false_positive}
    if args.fps is not None:
        params["fps"] = args.fps
    if args.no_vote:
        params["vote"] = 0.0
    if args.no_smoother:
        params["smoother"] = 0.0
    if args.errors == "field":
        params["field-errors"] = 1.0
    if args.position_sigma is not None:
        params["position-sigma"] = args.position_sigma
    if args.sweep:
        return _sweep(args, mission, params, workers, output, out, err)
    bar = _progress(args.runs, err, quiet=args.quiet)
    try:
        result = fly_campaign(args.file, args.runs, seed=args.seed, workers=workers,
                              params=params, progress=bar.update, executor=args.executor)
    except CampaignError as exc:
        bar.close()
        print(f"alligatr-fsm simulate: --executor {args.executor}: {exc}", file=err)
        return EXIT_USAGE
    bar.close()
    summary = summarize(result, REQUIRED_TWO_DRMS_M)
    print(format_campaign(summary, str(args.file)), file=out)
    if output is not None:
        try:
            output.mkdir(parents=True, exist_ok=True)
            (output / "runs.csv").write_text(
                runs_csv(result, list(mission.targets), list(mission.phases)), encoding="utf-8")
            (output / "summary.json").write_text(
                json.dumps(json_ready(summary), indent=2) + "\n", encoding="utf-8")
        except OSError as exc:
            print(f"alligatr-fsm simulate: --out {args.out}: {exc.strerror or exc}", file=err)
            return EXIT_USAGE
        print(f"results: {output / 'runs.csv'}, {output / 'summary.json'}", file=out)
    return _exit(result.interrupted, [result])


def _sweep(args: argparse.Namespace, mission: Any, params: dict[str, float], workers: int,
           output: Path | None, out: TextIO, err: TextIO) -> int:
    """``--sweep``: a campaign at every point; the table, and with ``--out`` the files."""
    import csv
    import io

    from alligatr.campaign.campaign import fly_sweep
    from alligatr.campaign.summary import runs_csv, summarize
    from alligatr.campaign.sweep import grid, parse_sweep, plot_sweep, sweep_rows
    from alligatr.flightdata.package import REQUIRED_TWO_DRMS_M, json_ready

    try:
        sweeps = [parse_sweep(text) for text in args.sweep]
        names = [name for name, _ in sweeps]
        if len(set(names)) != len(names):
            raise ValueError(f"{names[0]} is swept twice: sweep two different parameters")
        fixed = {k: v for k, v in params.items() if k not in names}
        points = grid(sweeps, fixed)
    except ValueError as exc:
        return usage("simulate", f"--sweep {exc}", err)
    bar = _progress(args.runs * len(points), err, quiet=args.quiet)
    try:
        results = fly_sweep(args.file, args.runs, points, seed=args.seed, workers=workers,
                            progress=bar.update, executor=args.executor)
    except CampaignError as exc:
        bar.close()
        print(f"alligatr-fsm simulate: --executor {args.executor}: {exc}", file=err)
        return EXIT_USAGE
    bar.close()
    summaries = [summarize(r, REQUIRED_TWO_DRMS_M) for r in results]
    rows = sweep_rows(names, summaries)
    interrupted = any(r.interrupted for r in results)
    print(f"sweep of {args.file}: {' x '.join(names)}, {len(points)} points of {args.runs} "
          f"runs (seeds {args.seed} to {args.seed + args.runs - 1} at each), "
          f"{results[0].wall_s:.1f} s" + ("; INTERRUPTED" if interrupted else ""), file=out)
    print(_table(names, rows), file=out)
    if output is None:
        print("  (--out DIR writes the table, the plot and every run)", file=out)
        return _exit(interrupted, results)
    try:
        output.mkdir(parents=True, exist_ok=True)
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        (output / "sweep.csv").write_text(text.getvalue(), encoding="utf-8")
        (output / "sweep.json").write_text(json.dumps(json_ready(summaries), indent=2) + "\n",
                                           encoding="utf-8")
        with (output / "runs.csv").open("w", encoding="utf-8") as f:
            for i, r in enumerate(results):
                body = runs_csv(r, list(mission.targets), list(mission.phases))
                f.write(body if i == 0 else body.split("\n", 1)[1])
        title = (f"{mission.name}: {args.runs} runs a point, seeds {args.seed} to "
                 f"{args.seed + args.runs - 1}")
        plot_sweep(names, rows, output / "sweep.png", title, REQUIRED_TWO_DRMS_M)
    except OSError as exc:
        print(f"alligatr-fsm simulate: --out {args.out}: {exc.strerror or exc}", file=err)
        return EXIT_USAGE
    print(f"results: {output / 'sweep.csv'}, {output / 'sweep.png'}, {output / 'runs.csv'}",
          file=out)
    return _exit(interrupted, results)


def _exit(interrupted: bool, results: list[Any]) -> int:
    """130 when interrupted; 1 when a run crashed (its seed is among the failures); else 0."""
    if interrupted:
        return EXIT_INTERRUPTED
    crashed = any(o.crashed for r in results for o in r.outcomes)
    return EXIT_INVALID if crashed else EXIT_OK


def _table(names: list[str], rows: list[dict[str, Any]]) -> str:
    head = "".join(f"{n:>18}" for n in names) + "   success (95% interval)      2DRMS coarse" \
        "    fine   joint  most common failure"
    lines = [head]
    for r in rows:
        cells = "".join(f"{r[n]:>18g}" for n in names)
        rate = f"{100 * r['success']:5.1f}% ({100 * r['ci95_low']:5.1f} to " \
            f"{100 * r['ci95_high']:5.1f})"
        acc = "  ".join(f"{r[f'{k}_2drms_m']:6.2f}" if _is_number(r[f"{k}_2drms_m"])
                        else "     -" for k in ("coarse", "fine", "joint"))
        lines.append(f"{cells}   {rate:<26} {acc}  {r['top_failure']}")
    return "\n".join(lines)


def _is_number(value: Any) -> bool:
    return isinstance(value, float) and math.isfinite(value)


def _check(args: argparse.Namespace) -> str:
    if not 1 <= args.runs <= MAX_RUNS:
        return f"--runs {args.runs}: expected 1 to {MAX_RUNS:,}"
    if args.workers is not None and not 1 <= args.workers <= 512:
        return f"--workers {args.workers}: expected 1 to 512"
    for flag, value in (("--detection-failure", args.detection_failure),
                        ("--false-positive", args.false_positive)):
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            return f"{flag} {value!r}: expected a probability from 0 to 1"
    if not -(2**62) <= args.seed <= 2**62:
        return f"--seed {args.seed}: too large"
    if args.fps is not None and not (math.isfinite(args.fps) and 0.5 <= args.fps <= 120):
        return f"--fps {args.fps!r}: expected 0.5 to 120 frames per second"
    if args.position_sigma is not None and not (math.isfinite(args.position_sigma)
                                                and 0.0 <= args.position_sigma <= 100.0):
        return f"--position-sigma {args.position_sigma!r}: expected 0 to 100 metres"
    if len(args.sweep) > 2:
        return "--sweep: one or two parameters at a time"
    if args.executor != "processes" and not (args.executor.startswith("dask://")
                                             and len(args.executor) > len("dask://")):
        return (f"--executor {args.executor!r}: expected processes or dask://HOST:PORT (a "
                "Dask scheduler's address)")
    return ""


class _Bar:
    """A progress bar on a terminal (tqdm), nothing elsewhere; counts successes as it goes."""

    def __init__(self, total: int, stream: TextIO, quiet: bool) -> None:
        self.done = self.wins = 0
        self._bar: Any = None
        self._total, self._stream = total, stream
        self._log = not quiet and not stream.isatty()  # a log: a line each tenth of the way
        if not quiet and stream.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, file=stream, unit="run", dynamic_ncols=True,
                             smoothing=0.1)

    def update(self, outcome: Any) -> None:
        self.done += 1
        self.wins += bool(outcome.success)
        if self._bar is not None:
            self._bar.set_postfix_str(f"{self.wins}/{self.done} succeeded", refresh=False)
            self._bar.update(1)
        elif self._log and (self.done == 1 or self.done * 10 // self._total
                            != (self.done - 1) * 10 // self._total):
            print(f"simulate: {self.done} of {self._total} runs flown, {self.wins} "
                  "succeeded", file=self._stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _progress(total: int, stream: TextIO, *, quiet: bool) -> _Bar:
    return _Bar(total, stream, quiet)


def format_campaign(s: dict[str, Any], mission: str) -> str:
    """The summary a person reads."""
    lines = []
    rate, (low, high) = s["success"]["rate"], s["success"]["ci95"]
    head = (f"campaign of {mission}: {s['runs']} runs (seeds {s['seed']} to "
            f"{s['seed'] + s['planned'] - 1}), {s['workers']} workers, {s['wall_s']:.1f} s")
    if s["interrupted"]:
        head += f"; INTERRUPTED after {s['runs']} of {s['planned']}"
    lines.append(head)
    params = ", ".join(f"{k} {v:g}" for k, v in s["params"].items())
    lines.append(f"  parameters: {params}")
    lines.append(f"  success: {s['success']['count']} of {s['runs']} = {100 * rate:.1f}% "
                 f"(95% interval {100 * low:.1f}% to {100 * high:.1f}%); completed with "
                 f"their data: {s['completed']}")
    t = s["mission_time_s"]
    if t["runs"]:
        lines.append(f"  mission time: mean {t['mean']:.1f} s, p10 {t['p10']:.1f}, p50 "
                     f"{t['p50']:.1f}, p90 {t['p90']:.1f}, from {t['min']:.1f} to "
                     f"{t['max']:.1f} s")
    if s["phase_s"]:
        lines.append("  time per phase (mean): " + ", ".join(
            f"{p} {sec:.1f} s" for p, sec in s["phase_s"].items()))
    band = s.get("altitude") or {}
    if band.get("flown_s"):
        lines.append(f"  true altitude in the band: {100 * band['in_band']:.1f}% of "
                     f"{band['flown_s']:.0f} s of autonomous flight over the field; "
                     f"{band['runs_always_in_band']} of {band['runs']} runs never left it")
    lines.append("  accuracy against the truth   2DRMS   required  within  predicted  "
                 "truth inside prediction")
    for kind, a in s["accuracy"].items():
        if not a["estimates"]:
            lines.append(f"    {kind:<8} no estimates")
            continue
        verdict = "meets" if a["meets"] else "MISSES"
        lines.append(
            f"    {kind:<8} {a['estimates']:4d} estimates  {a['two_drms_m']:6.2f} m  "
            f"{a['required_m']:4g} m {verdict:<6} {100 * a['within_requirement']:5.1f}%  "
            f"{a['mean_predicted_m']:6.2f} m   {100 * a['truth_within_predicted']:5.1f}%")
    if s["failures"]:
        lines.append("  failures:")
        for reason, f in s["failures"].items():
            seeds = ", ".join(map(str, f["seeds"][:8])) + (", ..." if f["count"] > 8 else "")
            lines.append(f"    {f['count']:4d}  {reason} (seeds {seeds})")
    else:
        lines.append("  failures: none")
    return "\n".join(lines)
