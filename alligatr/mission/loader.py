"""Load a mission file into the model, collecting every problem on the way.

:func:`load_mission` is what programs call: it returns a :class:`~alligatr.mission.model.Mission`
or raises :class:`~alligatr.errors.MissionError` with every diagnostic. :func:`check_path` and
:func:`check_text` never raise for a user's mistake; they return a :class:`LoadResult` with
the mission (None if it has errors) and the diagnostics, which is what ``validate`` prints.

The mission layer knows no plugin registry: a :class:`PluginResolver` is passed in to check
and convert each plugin's parameters (the registry is one). Once the schema accepts the
document, :class:`~alligatr.mission.builder.MissionBuilder` builds the model.
"""

from __future__ import annotations

import contextlib
import gc
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from alligatr.errors import Diagnostic, MissionError
from alligatr.mission import check, schema, yamlsrc
from alligatr.mission.builder import (
    CalibrationReader,
    MissionBuilder,
    PluginResolver,
    guard_span,
)
from alligatr.mission.guards import GuardError, compile_guard
from alligatr.mission.model import Mission
from alligatr.mission.names import is_name, suggest_name
from alligatr.mission.signals import SignalTable
from alligatr.mission.yamlsrc import Path_, SourceMap

# The mission settings a guard may read, as the schema's defaults give them: enough to check a
# guard's names and units when the mission itself could not be read.
_DEFAULT_CONSTANTS = {
    "field.width": 45.72, "field.length": 45.72, "field.altitude.min": 9.144,
    "field.altitude.max": 18.288, "field.standoff": 9.144, "collection.coarse": 60.0,
    "collection.fine": 30.0, "collection.joint": 20.0, "limits.mission_time": 480.0,
}


@dataclass
class LoadResult:
    """What loading a mission file found.

    Attributes:
        file: The file's name as given.
        mission: The mission, or None if there were errors.
        diagnostics: Errors and warnings, in file order.
        source: Where each part of the document stands (None if it could not be parsed).
    """

    file: str
    mission: Mission | None
    diagnostics: list[Diagnostic] = field(default_factory=list)
    source: SourceMap | None = None

    @property
    def errors(self) -> list[Diagnostic]:
        """The diagnostics of severity error."""
        return [d for d in self.diagnostics if d.severity == "error"]

    @property
    def warnings(self) -> list[Diagnostic]:
        """The diagnostics of severity warning."""
        return [d for d in self.diagnostics if d.severity == "warning"]


def load_mission(path: str | Path, resolver: PluginResolver | None = None, *,
                 read_calibration: CalibrationReader | None = None) -> Mission:
    """Load and check a mission file.

    Raises:
        MissionError: The file has errors (warnings alone do not raise).
    """
    result = check_path(path, resolver, read_calibration=read_calibration)
    if result.mission is None:
        raise MissionError(result.diagnostics)
    return result.mission


def check_path(path: str | Path, resolver: PluginResolver | None = None, *,
               read_calibration: CalibrationReader | None = None) -> LoadResult:
    """Load ``path`` and report every problem; never raises for bad input."""
    name = str(path)
    text, diags = yamlsrc.read_file(path)
    if text is None:
        return LoadResult(name, None, diags)
    return check_text(text, name, resolver, read_calibration=read_calibration)


def check_text(text: str, file: str = "<mission>", resolver: PluginResolver | None = None, *,
               read_calibration: CalibrationReader | None = None) -> LoadResult:
    """Load a mission from ``text``, named ``file`` in diagnostics; never raises for bad input.

    A sensor's ``calibration:`` is a path relative to ``file``'s directory. With
    ``read_calibration`` (``validate``'s reads it with OpenCV) the file is read and checked
    against the sensor, and its intrinsics kept in the model; without, no file but the
    mission is read, and the camera model reads the calibration when it is built.
    """
    with _collector_paused():
        return _check_text(text, file, resolver, read_calibration)


@contextlib.contextmanager
def _collector_paused() -> Iterator[None]:
    """Pause Python's cyclic garbage collector while a mission loads.

    Loading a large mission makes hundreds of thousands of small objects (nodes, closures,
    spans) and frees few; the collector would walk the growing heap again and again, for
    about half the time of loading a mebibyte. What little is cyclic garbage waits until the
    load is done.
    """
    paused = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if paused:
            gc.enable()


def _check_text(text: str, file: str, resolver: PluginResolver | None,
                read_calibration: CalibrationReader | None) -> LoadResult:
    doc = yamlsrc.parse(text, file)
    result = LoadResult(file, None, list(doc.diagnostics), doc.source)
    if doc.data is None or any(d.severity == "error" for d in doc.diagnostics):
        return _finish(result)
    if not isinstance(doc.data, dict):
        result.diagnostics.append(Diagnostic(
            "E006", "error", "the top level of a mission file must be a mapping",
            doc.source.value(()), "start from missions/alligatr.yaml"))
        return _finish(result)
    problems = schema.validate(schema.mission_schema(), doc.data, doc.source)
    result.diagnostics.extend(problems)
    if any(p.severity == "error" for p in problems):
        # The model cannot be built, but guards and plugin names stand on their own: check
        # them too, so one misspelt key does not hide every other mistake.
        result.diagnostics.extend(_salvage(doc.data, doc.source, resolver, problems))
        return _finish(result)
    data = schema.convert(schema.mission_schema(), doc.data)
    builder = MissionBuilder(file, data, doc.data, doc.source, resolver, read_calibration)
    mission = builder.build()
    result.diagnostics.extend(builder.diags)
    if mission is not None:
        follows = getattr(resolver, "follows_focus", None)
        result.diagnostics.extend(check.check_mission(
            mission, structural_errors=bool(builder.errors),
            follows_focus=(lambda ref: bool(follows(ref.kind, ref.name, ref.distribution)))
            if follows is not None else None))
    if any(d.severity == "error" for d in result.diagnostics):
        mission = None
    result.mission = mission
    return _finish(result)


def _salvage(raw: dict[str, Any], source: SourceMap, resolver: PluginResolver | None,
             problems: list[Diagnostic]) -> list[Diagnostic]:
    """Guard and plugin-name problems of a document the schema rejected.

    Only parts the schema did not complain about are looked at, and only checks that need no
    model: compiling each guard against the targets' names, and finding each motion plugin.
    """
    flagged = {d.span for d in problems}
    targets = raw.get("targets")
    names = [t for t in targets if isinstance(t, str)] if isinstance(targets, dict) else []
    table = SignalTable(names, _DEFAULT_CONSTANTS)
    refused = [t for t in names if not is_name(t)]  # E104 from the schema
    out: list[Diagnostic] = []
    phases = raw.get("phases")
    if not isinstance(phases, dict):
        return out
    for pname, phase in phases.items():
        if not isinstance(phase, dict):
            continue
        for i, t in enumerate(phase.get("transitions") or []):
            path: Path_ = ("phases", pname, "transitions", i, "when")
            when = t.get("when") if isinstance(t, dict) else None
            if isinstance(when, str) and source.value(path) not in flagged:
                try:
                    compile_guard(when, table)
                except GuardError as exc:
                    out.append(Diagnostic(exc.code, "error", exc.message,
                                          guard_span(source, path, exc.offset),
                                          _refused_name_hint(when, refused, names) or exc.hint))
        motion = phase.get("motion")
        use = motion.get("use") if isinstance(motion, dict) else motion
        find = getattr(resolver, "find", None)
        if isinstance(use, str) and find is not None:
            mpath: Path_ = ("phases", pname, "motion") + (("use",) if isinstance(motion, dict)
                                                          else ())
            distribution, _, name = use.rpartition(":")
            try:
                find("motions", name, distribution or None)
            except Exception as exc:  # the registry's PluginError, reported as validate does
                hint = getattr(exc, "hint", None) or "run alligatr-fsm plugins to list them"
                code = "E403" if "distributions:" in str(exc) else "E400"
                out.append(Diagnostic(code, "error", str(exc), source.value(mpath), hint))
    return out


def _refused_name_hint(guard: str, refused: list[str], names: list[str]) -> str | None:
    """The hint for a guard that cannot compile because it names a target by a refused name.

    ``not rgv b.localized`` cannot parse, and renaming the target alone would not mend it.
    """
    for name in refused:
        if re.search(rf"(?<![\w.]){re.escape(name)}\s*\.\s*[A-Za-z_]", guard):
            suggestion = suggest_name(name, "target", [n for n in names if is_name(n)])
            rename = f"rename it {suggestion}" if suggestion else "rename it"
            return (f"the guard names the target {name!r}, which no guard can name (E104): "
                    f"{rename} here and in targets:")
    return None


def _finish(result: LoadResult) -> LoadResult:
    from alligatr.errors import sort_key
    # An unusual value that is also wrong is told once, by the error (W103 beside E103).
    errors = {(d.span, d.code[1:]) for d in result.diagnostics if d.severity == "error"}
    result.diagnostics = [d for d in result.diagnostics
                          if d.severity == "error" or (d.span, d.code[1:]) not in errors]
    result.diagnostics.sort(key=sort_key)
    return result
