"""Plugin discovery, loading and checking, on real distributions built on disk.

Each test writes ``NAME-VERSION.dist-info`` folders and plugin modules into ``tmp_path``, which
goes on ``sys.path``; module names carry the test's name so the import cache never leaks from
one test into another.
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
import re
import sys
import textwrap
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

from alligatr import cli
from alligatr.errors import (
    Diagnostic,
    Interrupted,
    PluginError,
    Span,
    interrupt_off,
    interrupt_on,
    plugins_fault,
)
from alligatr.mission.yamlsrc import SourceMap
from alligatr.registry import Registry
from alligatr.validation import validate_path, validate_text

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "alligatr.yaml"
REFERENCE = MISSION.read_text(encoding="utf-8")
# The reference mission's fine phase; tests swap its motion for a fake plugin.
FINE_MOTION = "motion: {use: orbit, radius: 8 ft, speed: 1 m/s, altitude: 45 ft}"
FINE_LINE = next(i for i, line in enumerate(REFERENCE.splitlines(), 1) if FINE_MOTION in line)
COARSE_MOTION = "motion: {use: orbit, radius: 15 ft, speed: 2 m/s, altitude: 45 ft}"
ALLIGATR = md.distribution("alligatr")

GOOD = '''
class Plugin:
    """A well-formed plugin whose schema requires a length."""

    description = "a plugin for tests"
    params_schema = {
        "type": "object",
        "properties": {"altitude": {"x-quantity": "length"}},
        "required": ["altitude"],
        "additionalProperties": False,
    }

    def __init__(self, params):
        self.params = dict(params)
'''
BROKEN_IMPORT = '''
raise RuntimeError("boom at import time")
'''
BROKEN_CONSTRUCTOR = '''
class Plugin:
    description = "a plugin whose constructor raises"
    params_schema = {"type": "object"}

    def __init__(self, params):
        raise ValueError("cannot build offline")
'''
EXITS_AT_IMPORT = '''
import sys
sys.exit(7)
'''
EXITS_IN_CONSTRUCTOR = '''
class Plugin:
    description = "a plugin whose constructor ends the process"
    params_schema = {"type": "object"}

    def __init__(self, params):
        raise SystemExit(9)
'''
COUNTS_CONSTRUCTIONS = '''
BUILT = []


class Plugin:
    description = "a plugin that records each construction"
    params_schema = {"type": "object", "properties": {"altitude": {"x-quantity": "length"}}}

    def __init__(self, params):
        BUILT.append(dict(params))
'''


@dataclass
class Site:
    """A folder on ``sys.path`` holding plugin modules and distributions' metadata."""

    root: Path
    prefix: str

    def module(self, stem: str, source: str) -> str:
        """Write a plugin module; returns its (test-unique) importable name."""
        name = f"{self.prefix}_{stem}"
        (self.root / f"{name}.py").write_text(textwrap.dedent(source), encoding="utf-8")
        importlib.invalidate_caches()
        return name

    def dist(self, name: str, version: str = "1.0", *, where: Path | None = None,
             **groups: Mapping[str, str]) -> Path:
        """Write ``NAME-VERSION.dist-info`` with METADATA and entry_points.txt.

        ``groups`` maps a kind (``motions``) to entry points, name to ``module:attribute``.
        """
        folder = (where or self.root) / f"{name.replace('-', '_')}-{version}.dist-info"
        folder.mkdir(parents=True)
        (folder / "METADATA").write_text(
            f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n", encoding="utf-8")
        lines = []
        for kind, points in groups.items():
            lines.append(f"[alligatr.{kind}]")
            lines += [f"{ep} = {value}" for ep, value in points.items()]
            lines.append("")
        (folder / "entry_points.txt").write_text("\n".join(lines), encoding="utf-8")
        return folder

    def distributions(self, *paths: Path) -> list[md.Distribution]:
        """The distributions found in ``paths`` (default: the site's folder), sorted by name."""
        found = md.distributions(path=[str(p) for p in (paths or (self.root,))])
        return sorted(found, key=lambda d: d.metadata["Name"])


@pytest.fixture
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
         request: pytest.FixtureRequest) -> Iterator[Site]:
    prefix = "alligatr_t_" + re.sub(r"\W+", "_", request.node.name).strip("_")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield Site(tmp_path, prefix)
    for name in [m for m in sys.modules if m.startswith(prefix)]:
        del sys.modules[name]


def with_fine_motion(label: str, params: str = ", altitude: 45 ft") -> str:
    """The reference mission with the fine phase flying ``label``."""
    text = REFERENCE.replace(FINE_MOTION, f"motion: {{use: {label}{params}}}")
    assert text != REFERENCE
    return text


def codes(diagnostics: list[Diagnostic]) -> list[str]:
    return [d.code for d in diagnostics]


def only(diagnostics: list[Diagnostic], code: str) -> Diagnostic:
    found = [d for d in diagnostics if d.code == code]
    assert len(found) == 1, [d.format() for d in diagnostics]
    return found[0]


# -- discovery ---------------------------------------------------------------------------


def test_discovery_lists_each_name_under_its_kind_with_distribution_and_version(
        site: Site) -> None:
    mod = site.module("zig", GOOD)
    site.dist("fake-tools", "2.3", motions={"zigzag": f"{mod}:Plugin"},
              detectors={"blob": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())

    motions = registry.available("motions")
    detectors = registry.available("detectors")

    assert list(motions) == ["zigzag"]
    (info,) = motions["zigzag"]
    assert (info.kind, info.name, info.distribution, info.version, info.value) == (
        "motions", "zigzag", "fake-tools", "2.3", f"{mod}:Plugin")
    assert info.label == "fake-tools:zigzag"
    assert [i.kind for i in detectors["blob"]] == ["detectors"]
    assert registry.available("vehicles") == {}
    assert registry.available("localizers") == {}


def test_discovery_lists_names_in_sorted_order(site: Site) -> None:
    mod = site.module("p", GOOD)
    site.dist("fake", motions={"zeta": f"{mod}:Plugin", "alpha": f"{mod}:Plugin",
                               "mid": f"{mod}:Plugin"})

    names = list(Registry(distributions=site.distributions()).available("motions"))

    assert names == ["alpha", "mid", "zeta"]


def test_discovery_ignores_entry_points_outside_alligatrs_groups(site: Site) -> None:
    mod = site.module("p", GOOD)
    folder = site.dist("fake", motions={"zigzag": f"{mod}:Plugin"})
    with (folder / "entry_points.txt").open("a", encoding="utf-8") as f:
        f.write(f"\n[console_scripts]\nfake = {mod}:Plugin\n\n"
                f"[alligatr.nonsense]\nthing = {mod}:Plugin\n")

    registry = Registry(distributions=site.distributions())

    assert list(registry.available("motions")) == ["zigzag"]
    assert all("thing" not in registry.available(k) for k in
               ("detectors", "localizers", "motions", "vehicles"))


def test_discovery_and_find_import_no_plugin_module(site: Site) -> None:
    mod = site.module("zig", GOOD)
    site.dist("fake", motions={"zigzag": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())

    registry.available("motions")
    info = registry.find("motions", "zigzag")

    assert info.distribution == "fake"
    assert mod not in sys.modules


def test_loading_imports_only_the_plugin_named(site: Site) -> None:
    wanted = site.module("wanted", GOOD)
    other = site.module("other", GOOD)
    site.dist("fake", motions={"wanted": f"{wanted}:Plugin", "other": f"{other}:Plugin"})
    registry = Registry(distributions=site.distributions())

    cls = registry.load(registry.find("motions", "wanted"))

    assert cls.__module__ == wanted
    assert wanted in sys.modules
    assert other not in sys.modules


def test_validating_a_mission_imports_only_the_plugins_it_names(site: Site) -> None:
    named = site.module("named", GOOD)
    unnamed = site.module("unnamed", GOOD)
    site.dist("fake", motions={"zigzag": f"{named}:Plugin", "spiral": f"{unnamed}:Plugin"})
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])

    result = validate_text(with_fine_motion("zigzag"), "m.yaml", registry)

    assert result.errors == []
    assert named in sys.modules
    assert unnamed not in sys.modules


def test_registry_without_arguments_searches_importlib_metadata_distributions(
        site: Site, monkeypatch: pytest.MonkeyPatch) -> None:
    mod = site.module("zig", GOOD)
    site.dist("fake", "4.5", motions={"zigzag": f"{mod}:Plugin"})
    dists = site.distributions()
    monkeypatch.setattr(importlib.metadata, "distributions", lambda **kwargs: iter(dists))

    registry = Registry()

    assert {n: [(i.distribution, i.version) for i in infos]
            for n, infos in registry.available("motions").items()} == {
        "zigzag": [("fake", "4.5")]}
    assert registry.load(registry.find("motions", "zigzag")).__module__ == mod


# -- loading -----------------------------------------------------------------------------


def test_a_plugin_whose_import_raises_is_a_plugin_error_naming_its_distribution(
        site: Site) -> None:
    mod = site.module("broken", BROKEN_IMPORT)
    site.dist("shaky-plugins", "0.3", motions={"wobble": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())
    info = registry.find("motions", "wobble")

    with pytest.raises(PluginError) as caught:
        registry.load(info)

    err = caught.value
    assert "shaky-plugins" in str(err)
    assert "RuntimeError: boom at import time" in str(err)
    assert (err.kind, err.name, err.distribution) == ("motions", "wobble", "shaky-plugins")
    assert err.details is not None
    assert err.details.startswith("Traceback (most recent call last)")
    assert f"{mod}.py" in err.details
    assert "RuntimeError: boom at import time" in err.details


def test_a_plugin_that_fails_to_import_does_not_stop_other_plugins_from_loading(
        site: Site) -> None:
    broken = site.module("broken", BROKEN_IMPORT)
    same_dist = site.module("same", GOOD)
    other_dist = site.module("other", GOOD)
    site.dist("shaky", motions={"wobble": f"{broken}:Plugin", "steady": f"{same_dist}:Plugin"})
    site.dist("solid", motions={"firm": f"{other_dist}:Plugin"})
    registry = Registry(distributions=site.distributions())

    with pytest.raises(PluginError):
        registry.load(registry.find("motions", "wobble"))
    steady = registry.load(registry.find("motions", "steady"))
    firm = registry.load(registry.find("motions", "firm"))

    assert steady.__module__ == same_dist
    assert firm.__module__ == other_dist


def test_a_constructor_that_raises_is_a_plugin_error_with_the_traceback(site: Site) -> None:
    mod = site.module("ctor", BROKEN_CONSTRUCTOR)
    site.dist("fussy", "1.2", motions={"picky": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())
    info = registry.find("motions", "picky")

    with pytest.raises(PluginError) as caught:
        registry.build(info, {})

    err = caught.value
    assert "fussy" in str(err)
    assert "ValueError: cannot build offline" in str(err)
    assert err.details is not None
    assert "Traceback (most recent call last)" in err.details
    assert "cannot build offline" in err.details


def test_a_plugin_module_that_calls_sys_exit_is_a_plugin_error_not_an_exit(site: Site) -> None:
    mod = site.module("quitter", EXITS_AT_IMPORT)
    site.dist("abrupt", motions={"quit": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())

    with pytest.raises(PluginError) as caught:
        registry.load(registry.find("motions", "quit"))

    assert "failed to import: SystemExit: 7" in str(caught.value)
    assert caught.value.details is not None
    assert "SystemExit: 7" in caught.value.details


def test_a_constructor_that_raises_system_exit_is_a_plugin_error(site: Site) -> None:
    mod = site.module("ctor_exit", EXITS_IN_CONSTRUCTOR)
    site.dist("abrupt", motions={"quit": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())

    with pytest.raises(PluginError) as caught:
        registry.build(registry.find("motions", "quit"), {})

    assert "could not be built: SystemExit: 9" in str(caught.value)
    assert caught.value.details is not None


def test_keyboard_interrupt_in_a_plugin_still_interrupts(site: Site) -> None:
    mod = site.module("ctrl_c", "raise KeyboardInterrupt\n")
    site.dist("abrupt", motions={"quit": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())

    with pytest.raises(KeyboardInterrupt):
        registry.load(registry.find("motions", "quit"))


@pytest.mark.parametrize(("source", "words"), [
    (EXITS_AT_IMPORT, "SystemExit: 7"), (EXITS_IN_CONSTRUCTOR, "SystemExit: 9")],
    ids=["at import", "in the constructor"])
def test_validate_and_the_cli_report_a_plugin_that_exits_as_e402(
        site: Site, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        tmp_path: Path, source: str, words: str) -> None:
    mod = site.module("exits", source)
    site.dist("abrupt", motions={"quit": f"{mod}:Plugin"})
    dists = [ALLIGATR, *site.distributions()]
    text = with_fine_motion("quit", "")

    result = validate_text(text, "m.yaml", Registry(distributions=dists))

    d = only(result.diagnostics, "E402")
    assert codes(result.errors) == ["E402"]
    assert words in d.message
    path = tmp_path / "m.yaml"
    path.write_text(text, encoding="utf-8")
    monkeypatch.setattr(importlib.metadata, "distributions", lambda **kwargs: iter(dists))
    sys.modules.pop(mod, None)
    code = cli.main(["validate", str(path)])
    out, err = capsys.readouterr()
    assert code == 1
    assert f"{path}:{FINE_LINE}:" in out
    assert "error[E402]" in out
    assert "Traceback" not in out + err


def test_a_dangling_ref_reached_only_by_the_missions_parameters_is_e402(site: Site) -> None:
    mod = site.module("deep_ref", '''
        class Plugin:
            description = "a plugin whose schema refers to nothing, deep inside"
            params_schema = {"type": "object", "properties": {
                "shape": {"type": "object", "properties": {"size": {"$ref": "#/$defs/no"}}}}}
            def __init__(self, params):
                pass
        ''')
    site.dist("odd", motions={"deep": f"{mod}:Plugin"})
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])

    result = validate_text(with_fine_motion("deep", ", shape: {size: 3}"), "m.yaml", registry)

    d = only(result.diagnostics, "E402")
    assert "declares a params_schema that cannot be used" in d.message
    assert d.span is not None
    assert d.span.line == FINE_LINE
    assert d.details is not None


def test_resolve_checks_and_converts_without_constructing_the_plugin(site: Site) -> None:
    mod = site.module("counted", COUNTS_CONSTRUCTIONS)
    site.dist("fake", motions={"counted": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())
    span = Span("m.yaml", 1, 1)

    params, diags = registry.resolve("motions", "counted", None, {"altitude": "30 ft"},
                                     SourceMap("m.yaml"), ("phases", "fine", "motion"), span)

    assert diags == []
    assert params == {"altitude": pytest.approx(30 * 0.3048)}
    built = sys.modules[mod].BUILT
    assert built == []
    registry.build(registry.find("motions", "counted"), params)
    assert len(built) == 1


FOCUS_FOLLOWER = '''
class Follower:
    description = "follows the focus"
    params_schema = {"type": "object"}
    uses_focus = True

    def __init__(self, params):
        raise AssertionError("follows_focus must not construct")


class Loiterer:
    description = "flies its own way"
    params_schema = {"type": "object"}


class Truthy:
    description = "says yes, but not True"
    params_schema = {"type": "object"}
    uses_focus = "yes"
'''


def test_follows_focus_reads_uses_focus_without_constructing(site: Site) -> None:
    mod = site.module("focus", FOCUS_FOLLOWER)
    broken = site.module("broken", BROKEN_IMPORT)
    site.dist("fake", motions={"follower": f"{mod}:Follower", "loiterer": f"{mod}:Loiterer",
                               "truthy": f"{mod}:Truthy", "wobble": f"{broken}:Plugin"})
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])

    assert registry.follows_focus("motions", "follower", None) is True
    assert registry.follows_focus("motions", "follower", "fake") is True
    assert registry.follows_focus("motions", "loiterer", None) is False
    assert registry.follows_focus("motions", "truthy", None) is False
    assert registry.follows_focus("motions", "wobble", None) is False
    assert registry.follows_focus("motions", "nowhere", None) is False
    assert registry.follows_focus("motions", "follower", "other") is False
    assert registry.follows_focus("motions", "trail", None) is True
    assert registry.follows_focus("motions", "lawnmower", None) is False


def test_a_plugin_builds_from_its_parameters(site: Site) -> None:
    mod = site.module("zig", GOOD)
    site.dist("fake", motions={"zigzag": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())

    plugin = registry.build(registry.find("motions", "zigzag"), {"altitude": 9.0})

    assert type(plugin).__module__ == mod
    assert plugin.params == {"altitude": 9.0}


BAD_DECLARATIONS = {
    "a function": ("def Plugin(params):\n    return None\n", "is not a class"),
    "an instance": (
        "class _C:\n    description = 'x'\n    params_schema = {}\nPlugin = _C()\n",
        "is not a class"),
    "no description": ("class Plugin:\n    params_schema = {'type': 'object'}\n",
                       "does not declare 'description'"),
    "no params_schema": ("class Plugin:\n    description = 'x'\n",
                         "does not declare 'params_schema'"),
    "a description that is not text": (
        "class Plugin:\n    description = 3\n    params_schema = {}\n",
        "description that is not text"),
    "a params_schema that is not a mapping": (
        "class Plugin:\n    description = 'x'\n    params_schema = ['type']\n",
        "params_schema that is not a mapping"),
    "an invalid params_schema": (
        "class Plugin:\n    description = 'x'\n    params_schema = {'type': 'no-such-type'}\n",
        "invalid params_schema"),
    "an invalid params_schema deep inside": (
        "class Plugin:\n    description = 'x'\n"
        "    params_schema = {'type': 'object', 'properties': {'a': {'minimum': 'low'}}}\n",
        "invalid params_schema"),
    "a params_schema whose $ref points nowhere": (
        "class Plugin:\n    description = 'x'\n"
        "    params_schema = {'$ref': '#/$defs/nowhere'}\n",
        "declares a params_schema that cannot be used: PointerToNowhere"),
    "a property whose $ref points nowhere": (
        "class Plugin:\n    description = 'x'\n"
        "    params_schema = {'type': 'object', 'properties': {'a': {'$ref': '#/$defs/no'}}}\n",
        "declares a params_schema that cannot be used: KeyError"),
}


@pytest.mark.parametrize(("source", "problem"), list(BAD_DECLARATIONS.values()),
                         ids=list(BAD_DECLARATIONS))
def test_an_object_that_is_not_a_well_declared_plugin_class_is_a_plugin_error(
        site: Site, source: str, problem: str) -> None:
    mod = site.module("bad", source)
    site.dist("sloppy", motions={"thing": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())

    with pytest.raises(PluginError, match=re.escape(problem)) as caught:
        registry.load(registry.find("motions", "thing"))

    assert "sloppy" in str(caught.value)
    assert f"{mod}:Plugin" in str(caught.value)
    assert caught.value.distribution == "sloppy"


def test_an_unknown_quantity_dimension_in_params_schema_is_reported_not_raised(
        site: Site) -> None:
    # A plugin author's typo in x-quantity must become a diagnostic like any other
    # declaration problem, never an exception out of validate (an internal error).
    mod = site.module("furlong", """
        class Plugin:
            description = "a plugin with a made-up dimension"
            params_schema = {"type": "object",
                             "properties": {"reach": {"x-quantity": "furlongs"}}}
            def __init__(self, params):
                pass
        """)
    site.dist("odd", motions={"stretch": f"{mod}:Plugin"})
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])

    result = validate_text(with_fine_motion("stretch", ", reach: 3 m"), "m.yaml", registry)

    assert result.mission is None
    assert only(result.diagnostics, "E402").span.line == FINE_LINE


# -- ambiguity and pinning -------------------------------------------------------------


def two_offers(site: Site) -> dict[str, str]:
    """Distributions fake-a 1.0 and fake-b 2.0, both offering motion ``zigzag``.

    Returns their modules' names by "a" and "b".
    """
    mod_a = site.module("a", GOOD)
    mod_b = site.module("b", GOOD)
    site.dist("fake-a", "1.0", motions={"zigzag": f"{mod_a}:Plugin"})
    site.dist("fake-b", "2.0", motions={"zigzag": f"{mod_b}:Plugin"})
    return {"a": mod_a, "b": mod_b}


def test_two_distributions_offering_one_name_is_an_error_listing_both(site: Site) -> None:
    two_offers(site)
    registry = Registry(distributions=site.distributions())

    with pytest.raises(PluginError) as caught:
        registry.find("motions", "zigzag")

    message = str(caught.value)
    assert "fake-a 1.0" in message
    assert "fake-b 2.0" in message
    assert "pin" in caught.value.hint  # type: ignore[attr-defined]
    assert "fake-a:zigzag" in caught.value.hint  # type: ignore[attr-defined]


def test_discovery_keeps_both_offers_of_one_name(site: Site) -> None:
    two_offers(site)

    offers = Registry(distributions=site.distributions()).available("motions")["zigzag"]

    assert [(i.distribution, i.version) for i in offers] == [("fake-a", "1.0"),
                                                             ("fake-b", "2.0")]


@pytest.mark.parametrize(("pin", "expected"), [("fake-a", "a"), ("fake-b", "b"),
                                               ("fake_b", "b"), ("FAKE.B", "b")])
def test_pinning_distribution_and_name_picks_that_distributions_plugin(
        site: Site, pin: str, expected: str) -> None:
    mods = two_offers(site)
    registry = Registry(distributions=site.distributions())

    info = registry.find("motions", "zigzag", pin)

    assert info.distribution == f"fake-{expected}"
    assert registry.load(info).__module__ == mods[expected]


def test_pinning_a_distribution_that_does_not_offer_the_name_lists_who_does(
        site: Site) -> None:
    two_offers(site)
    registry = Registry(distributions=site.distributions())

    with pytest.raises(PluginError, match="fake-a, fake-b") as caught:
        registry.find("motions", "zigzag", "fake-c")

    assert "fake-c" in str(caught.value)


def test_the_two_offers_of_one_name_are_separate_classes_once_pinned(site: Site) -> None:
    mods = two_offers(site)
    registry = Registry(distributions=site.distributions())

    a = registry.load(registry.find("motions", "zigzag", "fake-a"))
    b = registry.load(registry.find("motions", "zigzag", "fake-b"))

    assert (a.__module__, b.__module__) == (mods["a"], mods["b"])
    assert a is not b


def test_the_answer_does_not_depend_on_the_order_distributions_are_given_in(
        site: Site) -> None:
    two_offers(site)
    mod = site.module("solo", GOOD)
    site.dist("fake-c", motions={"spiral": f"{mod}:Plugin"})
    dists = site.distributions()
    forward, backward = Registry(distributions=dists), Registry(distributions=dists[::-1])

    def ambiguity(registry: Registry) -> tuple[str, str]:
        with pytest.raises(PluginError) as caught:
            registry.find("motions", "zigzag")
        return str(caught.value), caught.value.hint  # type: ignore[attr-defined]

    assert forward.available("motions") == backward.available("motions")
    assert ambiguity(forward) == ambiguity(backward)
    assert (forward.find("motions", "zigzag", "fake-b")
            == backward.find("motions", "zigzag", "fake-b"))


def test_the_unknown_name_hint_does_not_depend_on_the_order_distributions_are_given_in(
        site: Site) -> None:
    mod = site.module("p", GOOD)
    site.dist("fake-a", motions={"alpha": f"{mod}:Plugin"})
    site.dist("fake-b", motions={"beta": f"{mod}:Plugin"})
    dists = site.distributions()

    def hint(registry: Registry) -> str:
        with pytest.raises(PluginError) as caught:
            registry.find("motions", "gamma")
        return caught.value.hint  # type: ignore[attr-defined]

    assert hint(Registry(distributions=dists)) == hint(Registry(distributions=dists[::-1]))


def test_the_same_distribution_found_twice_counts_once(site: Site) -> None:
    mod = site.module("zig", GOOD)
    first, second = site.root / "first", site.root / "second"
    site.dist("fake", "2.0", where=first, motions={"zigzag": f"{mod}:Plugin"})
    site.dist("fake", "1.0", where=second, motions={"zigzag": f"{mod}:Plugin"})
    dists = list(md.distributions(path=[str(first), str(second)]))
    assert len(dists) == 2
    registry = Registry(distributions=dists)

    info = registry.find("motions", "zigzag")

    assert [i.version for i in registry.available("motions")["zigzag"]] == ["2.0"]
    assert (info.distribution, info.version) == ("fake", "2.0")


def test_the_same_distribution_object_given_twice_counts_once(site: Site) -> None:
    mod = site.module("zig", GOOD)
    site.dist("fake", motions={"zigzag": f"{mod}:Plugin"})
    (dist,) = site.distributions()

    registry = Registry(distributions=[dist, dist])

    assert len(registry.available("motions")["zigzag"]) == 1
    assert registry.find("motions", "zigzag").distribution == "fake"


# -- unknown names -----------------------------------------------------------------------


def test_an_unknown_name_suggests_the_closest_installed_one(site: Site) -> None:
    mod = site.module("zig", GOOD)
    site.dist("fake", motions={"zigzag": f"{mod}:Plugin", "spiral": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())

    with pytest.raises(PluginError, match="no motion primitive named 'zigzg'") as caught:
        registry.find("motions", "zigzg")

    hint = caught.value.hint  # type: ignore[attr-defined]
    assert hint.startswith("did you mean 'zigzag'?")
    assert "spiral" in hint


def test_an_unknown_name_with_nothing_close_lists_the_installed_names_only(
        site: Site) -> None:
    mod = site.module("zig", GOOD)
    site.dist("fake", motions={"zigzag": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())

    with pytest.raises(PluginError) as caught:
        registry.find("motions", "orbit")

    assert caught.value.hint == "installed: zigzag"  # type: ignore[attr-defined]


def test_an_unknown_name_of_a_kind_with_no_plugins_says_none_are_installed(
        site: Site) -> None:
    mod = site.module("zig", GOOD)
    site.dist("fake", motions={"zigzag": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())

    with pytest.raises(PluginError) as caught:
        registry.find("detectors", "zigzag")

    assert "no detector plugins are installed" in caught.value.hint  # type: ignore[attr-defined]


# -- end to end through validate ---------------------------------------------------------


@pytest.fixture
def fake(site: Site) -> Registry:
    """The built-in plugins plus distribution ``fake`` offering ``zigzag`` (needs altitude)."""
    mod = site.module("zig", GOOD)
    site.dist("fake", motions={"zigzag": f"{mod}:Plugin"})
    return Registry(distributions=[ALLIGATR, *site.distributions()])


@pytest.mark.parametrize("label", ["zigzag", "fake:zigzag"])
def test_a_mission_naming_a_good_third_party_plugin_is_valid_with_si_parameters(
        fake: Registry, label: str) -> None:
    result = validate_text(with_fine_motion(label), "m.yaml", fake)

    assert result.errors == [], [d.format() for d in result.errors]
    assert result.mission is not None
    motion = result.mission.phases["fine"].motion
    assert (motion.name, motion.distribution) == ("zigzag", "fake" if ":" in label else None)
    assert motion.params["altitude"] == pytest.approx(45 * 0.3048)


@pytest.mark.parametrize(("label", "words"), [
    ("zigzg", "did you mean 'zigzag'?"),
    ("fake:zigzg", "offered by: nothing"),
    ("other:zigzag", "offered by: fake"),
])
def test_validate_reports_an_unknown_plugin_as_e400_where_it_is_named(
        fake: Registry, label: str, words: str) -> None:
    result = validate_text(with_fine_motion(label), "m.yaml", fake)

    d = only(result.diagnostics, "E400")
    assert result.mission is None
    assert d.severity == "error"
    assert d.span is not None
    assert (d.span.file, d.span.line) == ("m.yaml", FINE_LINE)
    assert words in f"{d.message} {d.hint}"


@pytest.mark.parametrize("label", ["zigzag", "fake:zigzag"])
def test_validate_reports_parameters_against_the_plugins_schema_as_e401(
        fake: Registry, label: str) -> None:
    result = validate_text(with_fine_motion(label, ""), "m.yaml", fake)

    d = only(result.diagnostics, "E401")
    assert result.mission is None
    assert "altitude" in d.message
    assert d.span is not None
    assert d.span.line == FINE_LINE


@pytest.mark.parametrize("label", ["zigzag", "fake:zigzag"])
def test_validate_reports_an_unknown_parameter_of_a_plugin_as_e401(
        fake: Registry, label: str) -> None:
    result = validate_text(with_fine_motion(label, ", altitude: 45 ft, wiggle: 2"), "m.yaml",
                           fake)

    d = only(result.diagnostics, "E401")
    assert "wiggle" in d.message


@pytest.mark.parametrize("label", ["wobble", "shaky:wobble"])
def test_validate_reports_a_plugin_that_fails_to_import_as_e402_with_its_traceback(
        site: Site, label: str) -> None:
    mod = site.module("broken", BROKEN_IMPORT)
    site.dist("shaky", motions={"wobble": f"{mod}:Plugin"})
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])

    result = validate_text(with_fine_motion(label), "m.yaml", registry)

    d = only(result.diagnostics, "E402")
    assert result.mission is None
    assert codes(result.errors) == ["E402"]
    assert "shaky" in d.message
    assert d.span is not None
    assert d.span.line == FINE_LINE
    assert d.details is not None
    assert "Traceback (most recent call last)" in d.details
    assert "RuntimeError: boom at import time" in d.details
    assert "--debug" in (d.hint or "")
    assert "Traceback" not in d.format()
    assert "boom at import time" in d.format()  # the message names the error
    debug = d.format(debug=True)
    assert "  | Traceback (most recent call last)" in debug
    assert f"{mod}.py" in debug


def test_validate_reports_a_constructor_that_raises_as_e402(site: Site) -> None:
    mod = site.module("ctor", BROKEN_CONSTRUCTOR)
    site.dist("fussy", motions={"picky": f"{mod}:Plugin"})
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])

    result = validate_text(with_fine_motion("picky", ""), "m.yaml", registry)

    d = only(result.diagnostics, "E402")
    assert codes(result.errors) == ["E402"]
    assert "ValueError: cannot build offline" in d.message
    assert d.details is not None
    assert "cannot build offline" in d.details


def test_validate_reports_a_class_without_declarations_as_e402_with_a_hint(
        site: Site) -> None:
    mod = site.module("bare", "class Plugin:\n    pass\n")
    site.dist("sloppy", motions={"bare": f"{mod}:Plugin"})
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])

    result = validate_text(with_fine_motion("bare", ""), "m.yaml", registry)

    d = only(result.diagnostics, "E402")
    assert "does not declare 'description'" in d.message
    assert "params_schema" in (d.hint or "")
    assert d.details is None


def test_a_broken_plugin_in_one_phase_does_not_stop_another_phases_plugin_from_loading(
        site: Site) -> None:
    broken = site.module("broken", BROKEN_IMPORT)
    good = site.module("good", GOOD)
    site.dist("shaky", motions={"wobble": f"{broken}:Plugin"})
    site.dist("solid", motions={"zigzag": f"{good}:Plugin"})
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])
    text = with_fine_motion("wobble").replace(COARSE_MOTION, "motion: {use: zigzag}")

    result = validate_text(text, "m.yaml", registry)

    assert codes(result.errors) == ["E401", "E402"]  # coarse's zigzag lacks its altitude
    assert only(result.diagnostics, "E402").span.line == FINE_LINE  # type: ignore[union-attr]
    assert good in sys.modules


@pytest.mark.parametrize(("label", "chosen"), [("fake-a:zigzag", "a"), ("fake-b:zigzag", "b")])
def test_validate_accepts_an_ambiguous_name_once_pinned(
        site: Site, label: str, chosen: str) -> None:
    mods = two_offers(site)
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])

    result = validate_text(with_fine_motion(label), "m.yaml", registry)

    assert result.errors == []
    assert result.mission is not None
    assert result.mission.phases["fine"].motion.distribution == f"fake-{chosen}"
    assert mods[chosen] in sys.modules
    assert mods["b" if chosen == "a" else "a"] not in sys.modules


def test_validate_reports_an_ambiguous_name_as_e403_with_a_hint_to_pin(site: Site) -> None:
    two_offers(site)
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])

    result = validate_text(with_fine_motion("zigzag"), "m.yaml", registry)

    d = only(result.diagnostics, "E403")
    assert result.mission is None
    assert codes(result.errors) == ["E403"]
    assert "fake-a" in d.message
    assert "fake-b" in d.message
    assert d.hint is not None
    assert "pin" in d.hint
    assert "fake-a:zigzag" in d.hint
    assert d.span is not None
    assert d.span.line == FINE_LINE


def test_validate_passes_with_a_broken_plugin_installed_that_the_mission_does_not_name(
        site: Site) -> None:
    broken = site.module("broken", BROKEN_IMPORT)
    ctor = site.module("ctor", BROKEN_CONSTRUCTOR)
    site.dist("shaky", motions={"wobble": f"{broken}:Plugin", "picky": f"{ctor}:Plugin"},
              detectors={"blind": f"{broken}:Plugin"})
    registry = Registry(distributions=[ALLIGATR, *site.distributions()])

    result = validate_path(MISSION, registry)

    assert result.diagnostics == []
    assert result.mission is not None
    assert broken not in sys.modules
    assert ctor not in sys.modules


def test_cli_validate_exits_0_with_a_broken_plugin_installed_that_the_mission_does_not_name(
        site: Site, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    broken = site.module("broken", BROKEN_IMPORT)
    site.dist("shaky", motions={"wobble": f"{broken}:Plugin"})
    dists = [ALLIGATR, *site.distributions()]
    monkeypatch.setattr(importlib.metadata, "distributions", lambda **kwargs: iter(dists))

    code = cli.main(["validate", str(MISSION)])

    out, err = capsys.readouterr()
    assert code == 0
    assert ": ok: " in out
    assert "shaky" not in out + err
    assert "Traceback" not in out + err


def test_cli_plugins_lists_a_broken_plugin_as_broken_and_still_exits_0(
        site: Site, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    broken = site.module("broken", BROKEN_IMPORT)
    site.dist("shaky", "0.9", motions={"wobble": f"{broken}:Plugin"})
    dists = [ALLIGATR, *site.distributions()]
    monkeypatch.setattr(importlib.metadata, "distributions", lambda **kwargs: iter(dists))

    code = cli.main(["plugins"])

    out, err = capsys.readouterr()
    assert code == 0
    (line,) = [x for x in out.splitlines() if "wobble" in x]
    assert "BROKEN" in line
    assert "shaky 0.9" in line
    assert "climb" in out
    assert "--debug" in out
    assert "Traceback" not in out + err


# -- a plugin cannot end or interrupt a run (issue 13) ----------------------------------------

ENDS_IN_STEP = '''
import sys

from alligatr.api import Setpoint


class Plugin:
    description = "a motion whose step ends the process, or interrupts it"
    params_schema = {"type": "object"}

    def __init__(self, params):
        pass

    def start(self, ctx):
        pass

    def step(self, ctx):
        {how}

    def stop(self):
        pass
'''


@pytest.mark.parametrize("how", ["sys.exit(0)", "raise KeyboardInterrupt",
                                 "raise SystemExit('done')"])
def test_a_motion_that_exits_or_interrupts_in_step_is_a_fault_and_the_run_goes_on(
        site: Site, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        tmp_path: Path, how: str) -> None:
    mod = site.module("ends", ENDS_IN_STEP.replace("{how}", how))
    site.dist("abrupt", motions={"quit": f"{mod}:Plugin"})
    dists = [ALLIGATR, *site.distributions()]
    path = tmp_path / "m.yaml"
    path.write_text(with_fine_motion("quit", ""), encoding="utf-8")
    monkeypatch.setattr(importlib.metadata, "distributions", lambda **kwargs: iter(dists))

    code = cli.main(["run", str(path), "--quiet"])

    out, err = capsys.readouterr()
    # The run went on to its end and its summary (the fine phase held its last safe setpoint
    # meanwhile): the exit code is the summary's, never the plugin's 0 nor Ctrl-C's 130.
    summary = out.splitlines()[0]
    assert summary.startswith("mission 'alligatr': "), out
    assert code == (0 if ": SUCCESS:" in summary else 1), out + err
    assert "interrupted" not in summary
    assert re.search(r"faults: .*quit x\d+", out), out  # counted, with the plugin's name
    assert "Traceback" not in out + err


def test_a_plugin_s_keyboard_interrupt_is_its_fault_where_alligatr_handles_the_signals(
        site: Site) -> None:
    mod = site.module("ctrl_c", "raise KeyboardInterrupt\n")
    site.dist("abrupt", motions={"quit": f"{mod}:Plugin"})
    registry = Registry(distributions=site.distributions())
    saved = interrupt_on()
    try:
        with pytest.raises(PluginError, match="KeyboardInterrupt"):
            registry.load(registry.find("motions", "quit"))
    finally:
        interrupt_off(saved)


def test_the_run_s_own_interrupt_goes_through_a_plugin() -> None:
    saved = interrupt_on()
    try:
        assert not plugins_fault(Interrupted("SIGTERM"))
        assert plugins_fault(KeyboardInterrupt())  # raised by a plugin, not by a signal
        assert plugins_fault(SystemExit(0))
    finally:
        interrupt_off(saved)
    assert not plugins_fault(KeyboardInterrupt())  # no handler of alligatr's: maybe Ctrl-C


# -- a plugin call that overruns its budget is a fault, counted and told (issue 13) -----------

SLOW_FIRST_STEP = '''
import time

from alligatr.motions import Hold


class Plugin(Hold):
    description = "hold, whose first step takes 0.6 s"
    slept = False

    def step(self, ctx):
        if not Plugin.slept:
            Plugin.slept = True
            time.sleep(0.6)
        return super().step(ctx)
'''


def test_a_motion_step_longer_than_a_planner_tick_is_told_and_counted_by_the_cli(
        site: Site, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        tmp_path: Path) -> None:
    # Through the command as it is run, on the wall clock: the sleep makes the overrun
    # certain (0.6 s against the reference mission's tick, 0.5 s) and costs 0.6 s once.
    mod = site.module("slow", SLOW_FIRST_STEP)
    site.dist("sluggish", motions={"slow_hold": f"{mod}:Plugin"})
    dists = [ALLIGATR, *site.distributions()]
    path = tmp_path / "m.yaml"
    path.write_text(with_fine_motion("slow_hold"), encoding="utf-8")
    monkeypatch.setattr(importlib.metadata, "distributions", lambda **kwargs: iter(dists))

    code = cli.main(["run", str(path)])

    out, err = capsys.readouterr()
    assert code == 0, out + err  # late, not wrong: the mission completed
    told = [line for line in out.splitlines() if line.startswith("  fault: ")]
    assert len(told) == 1, out
    assert re.fullmatch(r"  fault: slow_hold\.step: took [0-9.]+ s, over its 0\.5 s budget",
                        told[0]), told
    assert re.search(r"^faults: slow_hold x1 \(step ran [0-9.]+ s, over the 0\.5 s budget\)$",
                     out, re.M), out
    assert err == ""
