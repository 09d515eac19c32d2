"""The post-flight report: a flight's pictures (matplotlib and Graphviz) in one HTML page.

:func:`write_report` reads a flight file (one cut short too) and writes ``report.html`` with
its figures beside it, in ``<name>_files/``:

- ``flight-path.png``: the field with the geofence and the pad, the drone's path coloured by
  phase, the targets' true paths on a simulated flight, and where each estimate put them;
- ``estimates.png``: each target's estimates close up, where the field's scale would hide
  them. Each shows its 95% error ellipse and the circle of its 2DRMS requirement, placed by
  its error from the truth (simulated) or about the estimates' mean (no truth);
- ``timeline.png``: the phases over the flight's time, with the operator's commands and the
  faults marked;
- ``data.png``: the data gathered per target over time, against the mission's thresholds;
- ``diagram.png``: the state diagram, each phase filled by the time spent in it and each
  arrow by how often it was taken (:func:`alligatr.graph.flight_diagram`; also drawn alone
  by ``alligatr-fsm graph MISSION --flight FLIGHT``), when Graphviz's ``dot`` is installed.

:func:`phase_times` is what the diagram is drawn from: the seconds in each phase and the
transitions taken.
"""

from __future__ import annotations

import html
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from alligatr.errors import OutputError
from alligatr.graph.model import KIND_COLORS, phase_colors

if TYPE_CHECKING:
    from alligatr.flightdata.package import Package
    from alligatr.flightdata.reader import FlightFile
    from alligatr.mission.model import Mission

__all__ = ["FIGURES", "PhaseTimes", "phase_times", "write_report"]

#: The figures, by file name, with the size each is drawn at (inches, at :data:`DPI`).
FIGURES: Mapping[str, tuple[float, float]] = {
    "flight-path.png": (10.0, 8.0),
    "estimates.png": (10.0, 5.0),
    "timeline.png": (11.0, 2.8),
    "data.png": (11.0, 3.6),
}
DPI = 110
#: On the path, where the phases' colours are, the estimates differ by shape, in black.
KIND_MARKERS = {"coarse": "^", "fine": "s", "joint": "D"}
CHI2_95 = math.sqrt(5.991)  # the 95% ellipse of a 2-D normal, in standard deviations


@dataclass(frozen=True)
class PhaseTimes:
    """How one flight used its mission's phases.

    Attributes:
        time_s: Seconds spent in each phase (from tick to tick).
        taken: How often each transition was taken: ``(phase left, phase entered)``, or for a
            safety rule ``(its name, phase entered)``.
        spans: The phases in order, ``(phase, from_s, to_s)``.
        changes: Every change, ``(time_s, source, dest, reason)``.
    """

    time_s: Mapping[str, float]
    taken: Mapping[tuple[str, str], int]
    spans: tuple[tuple[str, float, float], ...]
    changes: tuple[tuple[float, str, str, str], ...]


def phase_times(flight: FlightFile) -> PhaseTimes:
    """The seconds in each phase and the transitions taken, from a flight's records."""
    time_s: dict[str, float] = {}
    taken: dict[tuple[str, str], int] = {}
    spans: list[list[Any]] = []
    changes = []
    last: tuple[float, str] | None = None
    for r in flight.records:
        if r.topic == "/tick":
            now, phase = float(r.data["time_s"]), str(r.data.get("phase") or "")
            if last is not None:
                time_s[last[1]] = time_s.get(last[1], 0.0) + now - last[0]
            if not spans or spans[-1][0] != phase:
                spans.append([phase, now, now])
            spans[-1][2] = now
            last = (now, phase)
        elif r.topic == "/transition":
            d = r.data
            key = (str(d["reason"]) if d.get("safety") else str(d["source"]), str(d["dest"]))
            taken[key] = taken.get(key, 0) + 1
            changes.append((float(d["time_s"]), str(d["source"]), str(d["dest"]),
                            str(d["reason"])))
    if last is not None:
        time_s.setdefault(last[1], 0.0)
    return PhaseTimes(time_s, taken, tuple((p, a, b) for p, a, b in spans), tuple(changes))


def write_report(flight_path: str | Path, output: str | Path) -> list[Path]:
    """Write the report of a flight: ``output`` (HTML) and its figures; the files written.

    Raises:
        FlightFileError: The flight cannot be read.
        OutputError: ``output`` cannot be written (a directory, no permission).
    """
    from alligatr.flightdata.package import build_package
    from alligatr.flightdata.reader import read_flight
    from alligatr.flightdata.replay import Recording, flight_mission

    flight = read_flight(flight_path)
    package = build_package(flight, Path(flight_path).name)
    mission = flight_mission(Recording.of(flight))
    times = phase_times(flight)
    out = Path(output)
    if out.is_dir():
        raise OutputError(f"{out} is a directory: name the report's file, such as "
                          f"{out / 'report.html'}")
    folder = out.with_name(f"{out.stem}_files")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot make {folder}: {exc.strerror or exc}") from exc
    written = _figures(flight, package, mission, times, folder)
    page = _page(package, mission, times, [p.relative_to(out.parent) for p in written])
    try:
        out.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write {out}: {exc.strerror or exc}") from exc
    return [out, *written]


# -- the figures


def _figures(flight: FlightFile, package: Package, mission: Mission, times: PhaseTimes,
             folder: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    with plt.rc_context({"font.size": 9, "axes.titlesize": 10, "figure.dpi": DPI,
                         "savefig.dpi": DPI}):
        for name, draw in (("flight-path.png", _path), ("estimates.png", _estimates),
                           ("timeline.png", _timeline), ("data.png", _data)):
            fig = plt.figure(figsize=FIGURES[name])
            try:
                draw(fig, flight, package, mission, times)
                path = folder / name
                fig.savefig(path)
            except OSError as exc:
                raise OutputError(f"cannot write {folder / name}: {exc.strerror or exc}") from exc
            finally:
                plt.close(fig)
            written.append(path)
    diagram = _diagram(mission, times, folder)
    if diagram is not None:
        written.append(diagram)
    return written


def _path(fig: Any, flight: FlightFile, package: Package, mission: Mission,
          times: PhaseTimes) -> None:
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    ax = fig.add_subplot()
    f = mission.field
    colors = phase_colors(mission)
    ax.add_patch(Rectangle((0, 0), f.width_m, f.length_m, fill=False, ls="--", lw=1.5,
                           ec="#c0392b"))
    ax.text(0, f.length_m + 0.8, f"geofence: the field, {f.altitude_min_m:.1f} to "
            f"{f.altitude_max_m:.1f} m up", color="#c0392b")
    hx, hy = f.home_m
    ax.plot([hx], [hy], marker="s", ms=10, color="#2d3e50", ls="none")
    ax.annotate("pad", (hx, hy), xytext=(8, -3), textcoords="offset points")
    track = package.track
    segments = [((a.state.x_m, a.state.y_m), (b.state.x_m, b.state.y_m))
                for a, b in itertools.pairwise(track)]
    ax.add_collection(LineCollection(segments, colors=[colors.get(b.phase, "#888")
                                                       for b in track[1:]], lw=2))
    handles = [Line2D([], [], color=colors[p], lw=2, label=p) for p in mission.phases
               if times.time_s.get(p)]
    for target in package.targets:
        if target.truth:
            xs, ys = [t[1] for t in target.truth], [t[2] for t in target.truth]
            ax.plot(xs, ys, color="#999", lw=1, ls=(0, (4, 2)), zorder=1)
            ax.plot(xs[-1:], ys[-1:], marker="o", mfc="none", mec="#555", ms=7)
            ax.annotate(f"{target.name} (truth, end)", (xs[-1], ys[-1]), xytext=(6, 6),
                        textcoords="offset points", color="#555")
        for kind, data in target.kinds.items():
            est = data.estimate
            if est is not None:
                ax.plot([est.x_m], [est.y_m], marker=KIND_MARKERS[kind], ms=8, mfc="white",
                        mec="black", mew=1.5, ls="none", zorder=5)
    if any(t.truth for t in package.targets):
        handles.append(Line2D([], [], color="#999", lw=1, ls=(0, (4, 2)),
                              label="targets' true paths"))
    handles += [Line2D([], [], marker=m, ms=8, mfc="white", mec="black", mew=1.5, ls="none",
                       label=f"{k} estimate") for k, m in KIND_MARKERS.items()]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8,
              title="track by phase", title_fontsize=8)
    ax.set_aspect("equal")
    pad = 4.0
    ax.set_xlim(min(0.0, hx) - pad, max(f.width_m, hx) + pad)
    ax.set_ylim(min(0.0, hy) - pad, max(f.length_m, hy) + pad + 4)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(f"{package.mission}: the flight's path over the field")
    ax.grid(True, color="#eee")
    fig.tight_layout()


def _estimates(fig: Any, flight: FlightFile, package: Package, mission: Mission,
               times: PhaseTimes) -> None:
    from matplotlib.patches import Circle, Ellipse

    targets = package.targets
    axes = fig.subplots(1, max(1, len(targets)), squeeze=False)[0]
    for ax, target in zip(axes, targets, strict=False):
        found = {k: d for k, d in target.kinds.items() if d.estimate is not None}
        truthful = all(d.found is not None and d.found.truth_m is not None
                       for d in found.values()) and bool(found)
        points = [(d.found.estimate.x_m, d.found.estimate.y_m) for d in found.values()
                  if d.found is not None]
        mx = sum(p[0] for p in points) / max(len(points), 1)
        my = sum(p[1] for p in points) / max(len(points), 1)
        reach = 1.0
        for kind, d in found.items():
            est = d.estimate
            assert est is not None
            assert d.found is not None
            if truthful:
                assert d.found.truth_m is not None
                cx, cy = est.x_m - d.found.truth_m[0], est.y_m - d.found.truth_m[1]
            else:
                cx, cy = est.x_m - mx, est.y_m - my
            (a, b), (_, c) = est.covariance_m2
            mid, r = (a + c) / 2, math.hypot((a - c) / 2, b)
            w, h = 2 * CHI2_95 * math.sqrt(max(mid + r, 0)), 2 * CHI2_95 * math.sqrt(
                max(mid - r, 0))
            angle = math.degrees(0.5 * math.atan2(2 * b, a - c))
            color = KIND_COLORS[kind]
            ax.add_patch(Ellipse((cx, cy), w, h, angle=angle, fc=color, ec=color, alpha=0.35))
            ax.add_patch(Circle((cx, cy), d.required_two_drms_m, fill=False, ls="--",
                                ec=color, lw=1))
            ax.plot([cx], [cy], marker="+", ms=10, mew=2, color=color, ls="none",
                    label=f"{kind}: 2DRMS {est.two_drms_m:.2f} m (required "
                    f"{d.required_two_drms_m:g} m)"
                    + (f", {d.found.error_m:.2f} m off" if d.found.error_m is not None else ""))
            reach = max(reach, abs(cx) + d.required_two_drms_m, abs(cy) + d.required_two_drms_m)
        if truthful:
            ax.plot([0], [0], marker="x", ms=9, mew=2, color="#111", ls="none",
                    label="the truth (each kind's)")
        lim = 1.15 * reach
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.axhline(0, color="#ddd", lw=0.8, zorder=0)
        ax.axvline(0, color="#ddd", lw=0.8, zorder=0)
        where = "from the truth" if truthful else "from the estimates' mean"
        ax.set_xlabel(f"east {where} (m)")
        ax.set_ylabel(f"north {where} (m)")
        ax.set_title(f"{target.name}" + ("" if found else ": no estimate"))
        if found:
            ax.legend(loc="lower left", fontsize=7, framealpha=0.9)
    fig.suptitle("Estimates close up: 95% ellipses (filled), requirements dashed")
    fig.tight_layout()


def _timeline(fig: Any, flight: FlightFile, package: Package, mission: Mission,
              times: PhaseTimes) -> None:
    ax = fig.add_subplot()
    colors = phase_colors(mission)
    for phase, start, end in times.spans:
        ax.broken_barh([(start, max(end - start, 0.5))], (0, 1), color=colors.get(phase, "#888"))
    shown: set[str] = set()
    for phase, start, end in times.spans:  # each phase named once, on its longest span
        longest = max((s for s in times.spans if s[0] == phase), key=lambda s: s[2] - s[1])
        if phase not in shown and longest == (phase, start, end) and (
                end - start) > _label_span_s(phase, times):
            ax.text((start + end) / 2, 0.5, phase, ha="center", va="center", color="white",
                    fontsize=8, fontweight="bold")
            shown.add(phase)
    marks = []
    for r in flight.records:
        if r.topic == "/operator":
            marks.append((float(r.data["time_s"]), str(r.data["command"]), "#0b5394"))
        elif r.topic == "/fault":
            marks.append((float(r.data["time_s"]), "fault", "#b2182b"))
    for t, text, color in marks:
        ax.axvline(t, color=color, lw=1.2, ls="--")
        ax.text(t, 1.05, text, color=color, fontsize=7, rotation=30, va="bottom")
    ax.set_ylim(0, 1.6)
    ax.set_yticks([])
    end = times.spans[-1][2] if times.spans else 1.0
    ax.set_xlim(0, max(end, 1.0))
    ax.set_xlabel("flight time (s)")
    legend = [p for p in mission.phases if times.time_s.get(p)]
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color=colors[p], label=f"{p} {times.time_s[p]:.0f} s")
                       for p in legend], loc="upper center", ncol=min(len(legend), 8) or 1,
              fontsize=7, bbox_to_anchor=(0.5, -0.45), frameon=False)
    ax.set_title("Phases over the flight (time in each below)")
    fig.tight_layout()


def _label_span_s(phase: str, times: PhaseTimes) -> float:
    """The shortest span, in flight seconds, that holds the phase's name on the timeline."""
    end = times.spans[-1][2] if times.spans else 1.0
    return (len(phase) + 2) * max(end, 1.0) / 140.0  # (a character: about 1/140 of the axis)


def _data(fig: Any, flight: FlightFile, package: Package, mission: Mission,
          times: PhaseTimes) -> None:
    series: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for r in flight.records:
        if r.topic == "/tick":
            t = float(r.data["time_s"])
            for name, kinds in (r.data.get("data_s") or {}).items():
                for kind, seconds in kinds.items():
                    series.setdefault((name, kind), []).append((t, float(seconds)))
    c = mission.collection
    thresholds = {"coarse": c.coarse_s, "fine": c.fine_s, "joint": c.joint_s}
    axes = fig.subplots(1, 3, sharex=True)
    styles = ["-", "--", ":", "-."]
    for ax, kind in zip(axes, ("coarse", "fine", "joint"), strict=True):
        for i, name in enumerate(mission.targets):
            points = series.get((name, kind), [])
            if points:
                ax.plot([p[0] for p in points], [p[1] for p in points], ls=styles[i % 4],
                        color=KIND_COLORS[kind], label=name)
        ax.axhline(thresholds[kind], color="#333", lw=1, ls="--")
        ax.text(0, thresholds[kind], f" needed: {thresholds[kind]:g} s", va="bottom",
                fontsize=7)
        ax.set_title(f"{kind} data")
        ax.set_xlabel("flight time (s)")
        ax.set_ylim(0, thresholds[kind] * 1.3)
        ax.legend(loc="lower right", fontsize=7)
    axes[0].set_ylabel("seconds gathered")
    fig.tight_layout()


def _diagram(mission: Mission, times: PhaseTimes, folder: Path) -> Path | None:
    from alligatr.errors import GraphvizMissing
    from alligatr.graph import flight_diagram, render, to_dot

    try:
        data = render(to_dot(flight_diagram(mission, times.time_s, times.taken)), "png")
    except (GraphvizMissing, RuntimeError):
        return None
    path = folder / "diagram.png"
    try:
        path.write_bytes(data)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    return path


# -- the page


def _page(package: Package, mission: Mission, times: PhaseTimes,
          figures: Sequence[Path]) -> str:
    e = html.escape
    end = package.end
    verdict = ("cut short: the file ends without the flight's end" if end is None else
               f"{'SUCCESS' if end.success else 'FAILED'}: {end.cause}")
    rows = []
    misses: list[str] = []
    for target in package.targets:
        for kind, d in target.kinds.items():
            est = d.estimate
            if est is None:
                rows.append(f"<tr><td>{e(target.name)}</td><td>{kind}</td>"
                            f"<td colspan=6>no estimate ({d.data_s:.1f} s gathered)</td></tr>")
                continue
            off = None if d.found is None else d.found.error_m
            error = "-" if off is None else f"{off:.2f} m"
            off_truth = off is not None and off > d.required_two_drms_m
            if off_truth:
                misses.append(f"{target.name} {kind}: {off:.2f} m from the truth, required "
                              f"{d.required_two_drms_m:g} m")
            over = "" if d.meets and not off_truth else ' class="over"'
            rows.append(
                f"<tr{over}><td>{e(target.name)}</td><td>{kind}</td>"
                f"<td>{est.x_m:.2f}, {est.y_m:.2f}</td><td>{est.two_drms_m:.2f} m</td>"
                f"<td>{d.required_two_drms_m:g} m</td><td>{error}</td>"
                f"<td>{len(d.collected)} ({', '.join(d.sensors)})</td>"
                f"<td>{d.data_s:.1f} s</td></tr>")
    if misses:  # in simulation, an estimate off the truth: the data does not localize it
        verdict += "; OFF THE TRUTH: " + "; ".join(misses)
    total = sum(times.time_s.values()) or 1.0
    phases = "".join(f"<tr><td>{e(p)}</td><td>{times.time_s.get(p, 0.0):.1f} s</td>"
                     f"<td>{100 * times.time_s.get(p, 0.0) / total:.0f}%</td></tr>"
                     for p in mission.phases)
    changes = "".join(f"<li>{t:.1f} s: {e(a)} &rarr; {e(b)}: <code>{e(why)}</code></li>"
                      for t, a, b, why in times.changes)
    images = "".join(f'<figure><img src="{e(str(p))}" alt="{e(p.stem)}">'
                     f"<figcaption>{e(_CAPTIONS.get(p.name, p.name))}</figcaption></figure>"
                     for p in figures)
    warnings = "".join(f"<li>{e(w)}</li>" for w in package.warnings)
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{e(package.mission)}: flight report</title>
<style>
body {{ font: 14px/1.45 system-ui, sans-serif; color: #1d2733; max-width: 1200px;
       margin: 24px auto; padding: 0 16px; }}
table {{ border-collapse: collapse; margin: 8px 0 16px; }}
td, th {{ border-bottom: 1px solid #d5dbe1; padding: 3px 10px; text-align: left; }}
tr.over td {{ color: #b2182b; font-weight: 600; }}
figure {{ margin: 16px 0; }} img {{ max-width: 100%; border: 1px solid #d5dbe1; }}
figcaption {{ color: #5b6773; font-size: 13px; }}
.verdict {{ font-size: 18px; font-weight: 700; }}
</style></head><body>
<h1>{e(package.mission)}: flight report</h1>
<p class="verdict">{e(verdict)}</p>
<p>Flight file <code>{e(package.flight)}</code>, started {e(package.started_utc)},
alligatr {e(package.alligatr)}; {package.records} records.</p>
{f"<ul>{warnings}</ul>" if warnings else ""}
<h2>Estimates</h2>
<table><tr><th>target</th><th>kind</th><th>x, y (m)</th><th>2DRMS</th><th>required</th>
<th>off the truth</th><th>observations (sensors)</th><th>data</th></tr>{"".join(rows)}</table>
<h2>Figures</h2>{images}
<h2>Time in each phase</h2><table><tr><th>phase</th><th>time</th><th>share</th></tr>{phases}
</table>
<h2>Phase changes</h2><ol>{changes}</ol>
</body></html>
"""


_CAPTIONS = {
    "flight-path.png": "The flight's path over the field, coloured by phase; the geofence "
    "dashed; the targets' true paths (simulated flights) and the estimates.",
    "estimates.png": "Each target's estimates close up: the 95% ellipse of each, its 2DRMS "
    "requirement dashed, placed by its error from the truth.",
    "timeline.png": "The phases over the flight's time; operator commands and faults marked.",
    "data.png": "Data gathered per target over time, against the mission's thresholds.",
    "diagram.png": "The state diagram as flown: each phase filled by its time, each arrow "
    "labelled with how often it was taken (dotted: never).",
}
