"""``validate`` as a library call: load a mission with its plugins and check it all."""

from __future__ import annotations

import traceback
from pathlib import Path

from alligatr.api import ParamProblem
from alligatr.errors import Diagnostic, MissionError, PluginError, plugins_fault, sort_key
from alligatr.mission.codes import CODES
from alligatr.mission.loader import LoadResult, check_path, check_text
from alligatr.mission.model import Intrinsics, Mission, PluginRef
from alligatr.registry import Registry


def validate_path(path: str | Path, registry: Registry | None = None) -> LoadResult:
    """Check a mission file completely: YAML, schema, units, guards, graph, cameras, plugins.

    Each sensor's calibration file is read (with OpenCV, which is imported only for a mission
    that names one) and held to the sensor. Never raises for a user's mistake; problems are
    in the result's ``diagnostics``.
    """
    registry = registry if registry is not None else Registry()
    return _with_plugin_checks(check_path(path, registry, read_calibration=read_calibration),
                               registry)


def validate_text(text: str, file: str = "<mission>",
                  registry: Registry | None = None) -> LoadResult:
    """As :func:`validate_path`, for a mission held in memory.

    Calibration files are relative to ``file``'s directory (the working directory for
    ``<mission>``).
    """
    registry = registry if registry is not None else Registry()
    return _with_plugin_checks(check_text(text, file, registry,
                                          read_calibration=read_calibration), registry)


def read_calibration(path: str) -> Intrinsics:
    """A sensor's calibration file read by the camera model, as the run will read it.

    Raises:
        CalibrationError: The file is not a usable calibration.
    """
    from alligatr.perception.camera.model import read_intrinsics

    return read_intrinsics(path)


def load(path: str | Path, registry: Registry | None = None) -> Mission:
    """Load a mission and its plugins' parameters, as ``run`` will.

    Raises:
        MissionError: The mission has errors.
    """
    result = validate_path(path, registry)
    if result.mission is None:
        raise MissionError(result.diagnostics)
    return result.mission


def _with_plugin_checks(result: LoadResult, registry: Registry) -> LoadResult:
    mission = result.mission
    if mission is None:
        return result
    problems: list[Diagnostic] = []
    for ref in mission.plugins:
        problems += _plugin_fit(ref, mission, registry)
    problems += _shadowed_localizers(mission, registry)
    if problems:
        result.diagnostics.extend(problems)
        result.diagnostics.sort(key=sort_key)
        if any(d.severity == "error" for d in problems):
            result.mission = None
    return result


def _shadowed_localizers(mission: Mission, registry: Registry) -> list[Diagnostic]:
    """W206 for each localizer listed after one that accepts every detection."""
    lists = {id(mission.localizers): mission.localizers}
    for sensor in mission.sensors.values():
        lists.setdefault(id(sensor.localizers), sensor.localizers)
    out = []
    for refs in lists.values():
        for i, ref in enumerate(refs[:-1]):
            try:
                cls = registry.load(registry.find(ref.kind, ref.name, ref.distribution))
                takes_all = getattr(cls, "accepts", None) is None
            except Exception:  # PluginError is reported elsewhere; a class that cannot be read
                break
            if takes_all:
                out += [Diagnostic("W206", "warning", f"localizer {later.name!r} never gets a "
                                   f"detection: {ref.name!r} before it accepts them all",
                                   later.span, f"list {later.name!r} before {ref.name!r}")
                        for later in refs[i + 1:]]
                break
    return out


def _plugin_fit(ref: PluginRef, mission: Mission, registry: Registry) -> list[Diagnostic]:
    """Build the plugin (as ``run`` will) and ask whether its parameters suit this mission.

    An altitude outside the band, say. Any failure of the plugin's is reported, never raised
    at the user.
    """
    try:
        info = registry.find(ref.kind, ref.name, ref.distribution)
    except PluginError:
        return []  # already reported by the loader
    try:
        plugin = registry.build(info, ref.params)
    except PluginError as exc:
        return [Diagnostic("E402", "error", str(exc), ref.span,
                           "run with --debug for the traceback", details=exc.details)]
    check = getattr(plugin, "check", None)
    if check is None:
        return []
    try:
        found = list(check(mission))
    except BaseException as exc:  # a plugin's bug is reported, never raised at the user
        if not plugins_fault(exc):
            raise
        return [Diagnostic("E402", "error", f"{ref.name}.check() failed: "
                           f"{type(exc).__name__}: {exc}", ref.span,
                           f"report this to the plugin's authors ({info.distribution})",
                           details=traceback.format_exc())]
    out = []
    for problem in found:
        if not isinstance(problem, ParamProblem):
            return [Diagnostic("E402", "error", f"{ref.name}.check() returned "
                               f"{type(problem).__name__}, not ParamProblem", ref.span,
                               f"report this to the plugin's authors ({info.distribution})")]
        span = ref.param_spans.get(problem.param, ref.span)
        code = problem.code if problem.code in CODES and problem.code.startswith("E") else "E404"
        out.append(Diagnostic(code, "error", f"{ref.name}: {problem.message}", span,
                              problem.hint))
    return out
