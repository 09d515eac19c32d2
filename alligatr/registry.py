"""Plugin discovery through entry points, and the checks of a mission's plugins.

Plugins are found in the entry-point groups ``alligatr.detectors``, ``alligatr.localizers``,
``alligatr.motions`` and ``alligatr.vehicles``; an entry point's name is the name a mission
uses. alligatr's own plugins register through the same entry points, in its
``pyproject.toml``, as anyone else's.

Discovery reads the installed distributions' metadata and imports nothing. A plugin is
imported only when a mission names it, each on its own: a broken third-party plugin (an import
error, an exception in its constructor) becomes a :class:`~alligatr.errors.PluginError` naming
its distribution, with the traceback kept for ``--debug``, and never breaks a command that
does not need it. When two distributions offer one name, the mission must pin one as
``distribution:name``; the answer never depends on install order.
"""

from __future__ import annotations

import difflib
import importlib.metadata as md
import re
import traceback
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from alligatr.errors import Diagnostic, PluginError, Span, describe_exception, plugins_fault
from alligatr.mission import schema as mschema
from alligatr.mission.yamlsrc import Path_, SourceMap
from alligatr.units import DIMENSIONS_BY_NAME

KINDS = ("detectors", "localizers", "motions", "vehicles")
GROUP_PREFIX = "alligatr."
_ATTRS = ("description", "params_schema")


def _normalize(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


@dataclass(frozen=True)
class PluginInfo:
    """An entry point in one of alligatr's groups, as found in a distribution's metadata.

    Attributes:
        kind: The group's short name (``motions`` ...).
        name: The entry point's name: the name missions use.
        distribution: The distribution's name as it spells it.
        version: The distribution's version.
        value: The entry point's target, ``module:attribute``.
    """

    kind: str
    name: str
    distribution: str
    version: str
    value: str
    entry_point: md.EntryPoint

    @property
    def label(self) -> str:
        """``distribution:name``, the pinned form."""
        return f"{self.distribution}:{self.name}"


class Registry:
    """The plugins installed in this environment.

    Args:
        distributions: The distributions to search; by default every installed one
            (``importlib.metadata.distributions()``). Tests pass their own.
    """

    def __init__(self, distributions: Iterable[md.Distribution] | None = None) -> None:
        self._distributions = distributions
        self._infos: dict[str, dict[str, list[PluginInfo]]] | None = None
        self._loaded: dict[tuple[str, str], type[Any]] = {}

    # -- discovery -----------------------------------------------------------------------

    def _scan(self) -> dict[str, dict[str, list[PluginInfo]]]:
        if self._infos is not None:
            return self._infos
        found: dict[str, dict[str, list[PluginInfo]]] = {k: {} for k in KINDS}
        seen: set[str] = set()
        dists = self._distributions if self._distributions is not None else md.distributions()
        for dist in dists:
            # Entry points first (a small text file); the metadata, which is slow to parse,
            # only for the few distributions that offer alligatr plugins.
            try:
                eps = [ep for ep in dist.entry_points if ep.group.startswith(GROUP_PREFIX)
                       and ep.group[len(GROUP_PREFIX):] in found]
                if not eps:
                    continue
                dist_name = dist.metadata["Name"] or ""
                version = dist.version or "?"
            except Exception:  # unreadable metadata is some other package's problem
                continue
            key = _normalize(dist_name)
            # A distribution found twice on sys.path (an editable install over a regular one)
            # counts once: the first, as Python's import system would use.
            if not dist_name or key in seen:
                continue
            seen.add(key)
            for ep in eps:
                kind = ep.group[len(GROUP_PREFIX):]
                found[kind].setdefault(ep.name, []).append(
                    PluginInfo(kind, ep.name, dist_name, version, ep.value, ep))
        for names in found.values():
            for infos in names.values():
                infos.sort(key=lambda i: _normalize(i.distribution))
        self._infos = found
        return found

    def available(self, kind: str) -> dict[str, list[PluginInfo]]:
        """Every plugin name of ``kind``, each with the distributions that offer it."""
        return dict(sorted(self._scan()[kind].items()))

    def find(self, kind: str, name: str, distribution: str | None = None) -> PluginInfo:
        """The one plugin a mission means by ``name`` (or ``distribution:name``).

        Raises:
            PluginError: No such plugin, or more than one distribution offers it unpinned.
        """
        offers = self._scan()[kind].get(name, [])
        if distribution is not None:
            offers = [i for i in offers if _normalize(i.distribution) == _normalize(distribution)]
            if not offers:
                others = self._scan()[kind].get(name, [])
                where = (", ".join(i.distribution for i in others) if others else "nothing")
                raise PluginError(
                    f"distribution {distribution!r} offers no {_singular(kind)} {name!r}"
                    f" (offered by: {where})", kind=kind, name=name, distribution=distribution)
        if not offers:
            names = sorted(self._scan()[kind])
            close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
            message = f"no {_singular(kind)} named {name!r} is installed"
            err = PluginError(message, kind=kind, name=name)
            err.hint = (f"did you mean {close[0]!r}? " if close else "") + (  # type: ignore
                f"installed: {', '.join(names)}" if names else
                f"no {_singular(kind)} plugins are installed yet")
            raise err
        if len(offers) > 1:
            listing = ", ".join(f"{i.distribution} {i.version}" for i in offers)
            err = PluginError(f"{_singular(kind)} {name!r} is offered by {len(offers)} "
                              f"distributions: {listing}", kind=kind, name=name)
            err.hint = f"pin one, such as {offers[0].distribution}:{name}"  # type: ignore
            raise err
        return offers[0]

    # -- loading -------------------------------------------------------------------------

    def load(self, info: PluginInfo) -> type[Any]:
        """Import the plugin class behind ``info`` (once) and check its declarations.

        Whatever the plugin's module does while it is imported (raise, even call
        ``sys.exit``) becomes a :class:`PluginError`; only the command's own interrupt goes
        through (:func:`~alligatr.errors.plugins_fault`).

        Raises:
            PluginError: The import failed, or the object is not a plugin class.
        """
        key = (info.kind, info.label)
        if key in self._loaded:
            return self._loaded[key]
        try:
            obj = info.entry_point.load()
        except BaseException as exc:  # SystemExit too: a plugin must not end the command
            if not plugins_fault(exc):
                raise
            raise PluginError(
                f"{_singular(info.kind)} {info.name!r} from {info.distribution} "
                f"{info.version} failed to import: {describe_exception(exc)}",
                kind=info.kind, name=info.name, distribution=info.distribution,
                details=traceback.format_exc()) from exc
        try:
            problem = _declaration_problem(obj)
        except Exception as exc:  # an object whose attributes raise when read
            raise PluginError(
                f"{_singular(info.kind)} {info.name!r} from {info.distribution} "
                f"({info.value}) cannot be inspected: {describe_exception(exc)}",
                kind=info.kind, name=info.name, distribution=info.distribution,
                details=traceback.format_exc()) from exc
        if problem:
            raise PluginError(f"{_singular(info.kind)} {info.name!r} from {info.distribution} "
                              f"({info.value}) {problem}", kind=info.kind, name=info.name,
                              distribution=info.distribution)
        cls: type[Any] = obj
        self._loaded[key] = cls
        return cls

    def build(self, info: PluginInfo, params: Mapping[str, Any]) -> Any:
        """Construct the plugin from SI parameters (offline, as every plugin must allow).

        The one place a plugin is constructed. As for :meth:`load`, anything the constructor
        raises but the command's own interrupt (``SystemExit`` included) becomes a PluginError.

        Raises:
            PluginError: The class could not be loaded or its constructor raised.
        """
        cls = self.load(info)
        try:
            return cls(params)
        except BaseException as exc:  # SystemExit too: a plugin must not end the command
            if not plugins_fault(exc):
                raise
            raise PluginError(
                f"{_singular(info.kind)} {info.name!r} from {info.distribution} could not be "
                f"built: {describe_exception(exc)}", kind=info.kind, name=info.name,
                distribution=info.distribution, details=traceback.format_exc()) from exc

    def follows_focus(self, kind: str, name: str, distribution: str | None) -> bool:
        """Whether the plugin declares ``uses_focus = True`` (it flies relative to the focus).

        Loads the class but does not construct it. False for a plugin that cannot be found or
        loaded: that is reported where the mission names it.
        """
        try:
            cls = self.load(self.find(kind, name, distribution))
        except PluginError:
            return False
        try:
            return getattr(cls, "uses_focus", False) is True
        except Exception:  # a class attribute that raises when read
            return False

    # -- the loader's resolver -------------------------------------------------------------

    def resolve(
        self, kind: str, name: str, distribution: str | None, raw: Mapping[str, Any],
        source: SourceMap, path: Path_, name_span: Span,
    ) -> tuple[dict[str, Any] | None, list[Diagnostic]]:
        """Find, import and check one plugin the mission names; convert its parameters.

        The plugin is not constructed here: ``validate`` builds each plugin once (with
        :meth:`build`) to ask it whether its parameters suit the mission.

        Implements :class:`alligatr.mission.loader.PluginResolver`.
        """
        try:
            info = self.find(kind, name, distribution)
        except PluginError as exc:
            code = "E403" if "distributions:" in str(exc) else "E400"
            hint = getattr(exc, "hint", None) or "run alligatr-fsm plugins to list them"
            return None, [Diagnostic(code, "error", str(exc), name_span, hint)]
        try:
            cls = self.load(info)
        except PluginError as exc:
            return None, [_plugin_failed(exc, name_span)]
        what = f"{name}: "
        try:
            problems = mschema.validate(cls.params_schema, dict(raw), source, path, what=what)
            errors = any(p.severity == "error" for p in problems)
            params = None if errors else mschema.convert(cls.params_schema, dict(raw))
        except Exception as exc:  # a schema that fails on these parameters (a dangling $ref)
            err = PluginError(
                f"{_singular(kind)} {name!r} from {info.distribution} ({info.value}) "
                f"{_unusable(exc)}", kind=kind, name=name, distribution=info.distribution,
                details=traceback.format_exc())
            return None, [_plugin_failed(err, name_span)]
        if params is None:
            return None, [_as_plugin_problem(p) for p in problems]
        assert isinstance(params, dict)
        return params, problems  # warnings only, such as an unusual speed (W103)


def _as_plugin_problem(d: Diagnostic) -> Diagnostic:
    # Units keep their own codes (E110-E112); everything else about parameters is E401.
    if d.code in ("E110", "E111", "E112") or d.severity == "warning":
        return d
    return Diagnostic("E401", d.severity, d.message, d.span, d.hint, d.related)


def _plugin_failed(exc: PluginError, span: Span) -> Diagnostic:
    hint = "run with --debug for the traceback" if exc.details else (
        "a plugin class declares description and params_schema; see docs/plugins.md")
    return Diagnostic("E402", "error", str(exc), span, hint, details=exc.details)


def _declaration_problem(obj: object) -> str | None:
    if not isinstance(obj, type):
        return "is not a class"
    cls: Any = obj
    for attr in _ATTRS:
        if not hasattr(obj, attr):
            return f"does not declare {attr!r}"
    if not isinstance(cls.description, str):
        return "declares a description that is not text"
    if not isinstance(cls.params_schema, Mapping):
        return "declares a params_schema that is not a mapping"
    problem = mschema.check_schema(cls.params_schema)
    if problem:
        return f"declares an invalid params_schema: {problem}"
    unknown = mschema.unknown_dimensions(cls.params_schema)
    if unknown:
        return (f"declares x-quantity {unknown[0]!r}, which is not a dimension (known: "
                f"{', '.join(DIMENSIONS_BY_NAME)})")
    # A valid schema may still fail when used: a $ref to nowhere, say. Use it once on
    # nothing, as validate and convert will on the mission's parameters.
    try:
        for _ in mschema.validator_for(cls.params_schema).iter_errors({}):
            pass
        mschema.convert(cls.params_schema, {})
    except Exception as exc:
        return _unusable(exc)
    return None


def _unusable(exc: Exception) -> str:
    return f"declares a params_schema that cannot be used: {describe_exception(exc)}"


def _singular(kind: str) -> str:
    return {"motions": "motion primitive", "detectors": "detector", "localizers": "localizer",
            "vehicles": "vehicle"}.get(kind, kind)
