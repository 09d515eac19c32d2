"""Sweeps: a campaign at each value of one or two parameters, as a table and a plot.

``detection-failure=0:0.9:0.1`` is 0, 0.1, ... 0.9 (the stop included, as a person reads it);
``vote=0,1`` lists the values. Two sweeps make a grid. Every point flies the same seeds, so
the points differ only by their parameters.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from alligatr.campaign.campaign import PARAMETERS, check_param

__all__ = ["MAX_POINTS", "grid", "parse_sweep", "plot_sweep", "sweep_rows"]

MAX_POINTS = 400


def parse_sweep(text: str) -> tuple[str, list[float]]:
    """``NAME=START:STOP:STEP`` or ``NAME=V1,V2,...`` as the name and its values.

    Raises:
        ValueError: Not a sweep (the message says what one looks like), or values out of the
            parameter's range.
    """
    name, sep, spec = text.partition("=")
    name = name.strip()
    if not sep or not spec.strip():
        raise ValueError(f"{text!r}: expected NAME=START:STOP:STEP or NAME=V1,V2 (such as "
                         "detection-failure=0:0.9:0.1)")
    if name not in PARAMETERS:
        raise ValueError(f"{text!r}: unknown parameter {name!r}: the parameters are "
                         + ", ".join(PARAMETERS))
    try:
        if ":" in spec:
            start, stop, step = (float(x) for x in spec.split(":"))
            if not (all(map(math.isfinite, (start, stop, step))) and step > 0
                    and stop >= start):
                raise ValueError
            steps = (stop - start) / step  # finite, but perhaps huge (a step of 1e-320)
            if not steps < MAX_POINTS:
                raise ValueError(f"{text!r}: more than {MAX_POINTS} values; a sweep has "
                                 f"{MAX_POINTS} at most")
            count = math.floor(steps + 1e-9) + 1
            values = [round(start + i * step, 12) for i in range(count)]
        else:
            values = [float(x) for x in spec.split(",")]
    except ValueError as exc:
        if str(exc).startswith(repr(text)):
            raise
        raise ValueError(f"{text!r}: expected NAME=START:STOP:STEP with STOP >= START and "
                         "STEP > 0, or NAME=V1,V2") from None
    for value in values:
        problem = check_param(name, value)
        if problem:
            raise ValueError(f"{text!r}: {problem}")
    return name, values


def grid(sweeps: Sequence[tuple[str, list[float]]],
         fixed: Mapping[str, float]) -> list[dict[str, float]]:
    """Every point of the sweeps (the first varying slowest), each with the fixed values."""
    points: list[dict[str, float]] = [dict(fixed)]
    for name, values in sweeps:
        points = [{**p, name: v} for p in points for v in values]
    if len(points) > MAX_POINTS:
        raise ValueError(f"{len(points)} points: a sweep has {MAX_POINTS} at most")
    return points


def sweep_rows(names: Sequence[str], summaries: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """A row per point: its values, the success rate with its interval, each kind's 2DRMS."""
    rows = []
    for s in summaries:
        row: dict[str, Any] = {name: s["params"][name] for name in names}
        row.update({"runs": s["runs"], "success": s["success"]["rate"],
                    "ci95_low": s["success"]["ci95"][0], "ci95_high": s["success"]["ci95"][1]})
        for kind, a in s["accuracy"].items():
            row[f"{kind}_2drms_m"] = a["two_drms_m"]
        failures = s["failures"]
        row["top_failure"] = next(iter(failures), "")
        rows.append(row)
    return rows


def plot_sweep(names: Sequence[str], rows: Sequence[dict[str, Any]], path: Path,
               title: str, required_m: Mapping[str, float]) -> None:
    """The sweep's plot, as a PNG.

    Success against the first parameter, a line per value of the second; and each kind's
    2DRMS against it, with the requirements.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_name = names[0]
    series: dict[Any, list[dict[str, Any]]] = {}
    for row in rows:
        series.setdefault(row[names[1]] if len(names) > 1 else None, []).append(row)
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    span = (max(r[x_name] for r in rows) - min(r[x_name] for r in rows)) or 1.0
    for i, (key, points) in enumerate(series.items()):
        points = sorted(points, key=lambda r: r[x_name])
        dodge = (i - (len(series) - 1) / 2) * 0.012 * span  # series that agree stay visible
        xs = [p[x_name] + dodge for p in points]
        ys = [100 * p["success"] for p in points]
        low = [max(0.0, 100 * (p["success"] - p["ci95_low"])) for p in points]
        high = [max(0.0, 100 * (p["ci95_high"] - p["success"])) for p in points]
        label = None if key is None else f"{names[1]} {_switch(names[1], key)}"
        left.errorbar(xs, ys, yerr=[low, high], marker="o", capsize=3, label=label)
    left.set_xlabel(_axis(x_name))
    left.set_ylabel("success (%), with 95% intervals")
    left.set_ylim(-3, 103)
    left.grid(True, color="#eee")
    left.set_title("mission success")
    if len(series) > 1:
        left.legend(fontsize=8)
    styles = ["-", "--", ":", "-."]
    from alligatr.graph.model import KIND_COLORS as colors

    plotted = False
    for i, (key, points) in enumerate(series.items()):
        points = sorted(points, key=lambda r: r[x_name])
        for kind, color in colors.items():
            xs = [p[x_name] for p in points if _finite(p.get(f"{kind}_2drms_m"))]
            ys = [p[f"{kind}_2drms_m"] for p in points if _finite(p.get(f"{kind}_2drms_m"))]
            if xs:
                suffix = "" if key is None else f", {names[1]} {_switch(names[1], key)}"
                right.plot(xs, ys, color=color, ls=styles[i % 4], marker=".",
                           label=f"{kind}{suffix}")
                plotted = True
    for kind, color in colors.items():
        need = required_m.get(kind)
        if need is not None:
            right.axhline(need, color=color, lw=0.8, ls=(0, (1, 3)))
    right.set_yscale("log")
    right.set_xlabel(_axis(x_name))
    right.set_ylabel("2DRMS of the errors against the truth (m)")
    right.set_title("localization (dotted: the requirements)")
    right.grid(True, color="#eee", which="both")
    if plotted:
        right.legend(fontsize=7)
    else:
        right.text(0.5, 0.5, "no estimates at any point", ha="center",
                   transform=right.transAxes)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def _switch(name: str, value: Any) -> str:
    if PARAMETERS[name].switch:
        return "on" if value else "off"
    return f"{value:g}"


def _axis(name: str) -> str:
    return {"detection-failure": "detection failure (probability per frame)",
            "false-positive": "false positives (probability per frame)",
            "fps": "camera frame rate (frames per second)"}.get(name, name)
