"""The mission corpus: invalid files that declare their diagnostics, and valid variants.

Every file in ``invalid/`` starts with comment lines that declare, one per line, each
diagnostic the validator must report for it::

    # expect: E203 41:17
    # expect: W302 120:15 related 118:15
    # expect-hint: E203 did you mean 'coarse'?

``expect`` lines give the code and the 1-based line:column; ``related`` lists the places the
diagnostic's notes point to (duplicate keys, shadowed and overlapping guards), and a
diagnostic without ``related`` must have none. ``expect-hint`` lines name text the hint of a
diagnostic with that code must contain. The declared set must equal the reported set exactly,
errors and warnings alike.

Files in ``valid/`` must validate with no diagnostic at all.
"""

from __future__ import annotations

import importlib.metadata as md
import json
import re
import subprocess
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest
from support import DONE, PREAMBLE

from alligatr import cli
from alligatr.errors import Diagnostic
from alligatr.mission.codes import CODES
from alligatr.mission.loader import LoadResult
from alligatr.mission.yamlsrc import MAX_FILE_BYTES
from alligatr.registry import Registry
from alligatr.validation import validate_path, validate_text

HERE = Path(__file__).parent
INVALID = sorted((HERE / "invalid").glob("*.yaml"))
VALID = sorted((HERE / "valid").glob("*.yaml"))
REFERENCE = HERE.parents[1] / "missions" / "alligatr.yaml"
ESCAPE_MARKER = Path("/tmp/alligatr_escape_marker")

EXPECT_RE = re.compile(
    r"^# expect: (?P<code>[EW]\d{3}) (?P<line>\d+):(?P<col>\d+)"
    r"(?P<related>(?: related \d+:\d+)*)\s*$")
HINT_RE = re.compile(r"^# expect-hint: (?P<code>[EW]\d{3}) (?P<text>\S.*?)\s*$")
CLI_LINE_RE = re.compile(
    r"^(?P<file>.+):(?P<line>\d+):(?P<col>\d+): (?P<severity>error|warning)"
    r"\[(?P<code>[EW]\d{3})\]: \S")
JSON_KEYS = {"file", "line", "column", "code", "severity", "message", "hint"}

# Codes no file of the corpus can produce, each with the test of this module that covers it.
TESTED_ELSEWHERE = {
    "E001": ("test_e001_missing_file_and_directory",
             "a missing path or a directory: there is no file to hold an expect header"),
    "E002": ("test_e002_file_too_large",
             "a file over 1 MiB is written in tmp_path rather than kept in the repository"),
    "E003": ("test_e003_invalid_utf8",
             "invalid UTF-8 bytes could not hold a readable header; written in tmp_path"),
    "E211": ("test_e211_too_many_safety_transitions",
             "needs more than 100,000 safety transitions: 320 rules over 321 phases, written in "
             "tmp_path"),
    "W307": ("test_w307_guard_analysis_incomplete",
             "more than ten overlapping pairs, all of which a corpus file would have to declare "
             "while the command line shows five"),
    "E402": ("test_e402_plugin_fails_to_import",
             "needs a broken plugin installed; built from a fake distribution"),
    "E403": ("test_e403_ambiguous_plugin_and_pin",
             "needs two distributions offering one name; built from fake distributions"),
}

# A few files also go through a real `python -m alligatr.cli` process.
SUBPROCESS_FILES = [
    "e005_billion_laughs",
    "e007_python_object_tag",
    "e009_duplicate_key",
    "e203_transition_target_typo",
    "e601_calibration_opencv_cannot_parse",
    "e304_quoted_guard_column",
    "multi_structure_errors",
    "w302_overlapping_guards",
]


@dataclass(frozen=True)
class Expected:
    code: str
    line: int
    col: int
    related: frozenset[tuple[int, int]]

    @property
    def where(self) -> tuple[str, int, int]:
        return (self.code, self.line, self.col)


@dataclass(frozen=True)
class Header:
    expected: tuple[Expected, ...]
    hints: tuple[tuple[str, str], ...]

    @property
    def wanted(self) -> set[tuple[str, int, int]]:
        return {e.where for e in self.expected}

    @property
    def has_errors(self) -> bool:
        return any(e.code.startswith("E") for e in self.expected)


def read_header(path: Path) -> Header:
    """The declarations at the top of a corpus file (its leading comment lines)."""
    expected: list[Expected] = []
    hints: list[tuple[str, str]] = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        if line.startswith("# expect:"):
            m = EXPECT_RE.match(line)
            if m is None:
                raise ValueError(f"{path.name}: malformed expect line {line!r}")
            related = frozenset(
                (int(a), int(b)) for a, b in re.findall(r"(\d+):(\d+)", m["related"]))
            expected.append(Expected(m["code"], int(m["line"]), int(m["col"]), related))
        elif line.startswith("# expect-hint:"):
            m = HINT_RE.match(line)
            if m is None:
                raise ValueError(f"{path.name}: malformed expect-hint line {line!r}")
            hints.append((m["code"], m["text"]))
    return Header(tuple(expected), tuple(hints))


@cache
def _registry() -> Registry:
    return Registry()


@cache
def result_for(path: Path) -> LoadResult:
    return validate_path(path, _registry())


def where(d: Diagnostic) -> tuple[str, int, int]:
    assert d.span is not None, f"{d.code} has no location: {d.message}"
    return (d.code, d.span.line, d.span.col)


def report(result: LoadResult) -> str:
    return "\n".join(d.format() for d in result.diagnostics) or "(no diagnostics)"


def ids(paths: list[Path]) -> list[str]:
    return [p.stem for p in paths]


invalid_files = pytest.mark.parametrize("path", INVALID, ids=ids(INVALID))
valid_files = pytest.mark.parametrize("path", VALID, ids=ids(VALID))


# ---------------------------------------------------------------------------------------------
# The corpus itself


def test_corpus_is_large_enough() -> None:
    assert len(INVALID) >= 40
    assert len(VALID) >= 3


@invalid_files
def test_header_is_well_formed(path: Path) -> None:
    header = read_header(path)
    assert header.expected, f"{path.name} declares no diagnostic"
    for e in header.expected:
        assert e.code in CODES, f"{path.name} expects {e.code}, which codes.py does not define"
    for code, _ in header.hints:
        assert code in {e.code for e in header.expected}, f"hint for undeclared {code}"
    # Files are named after their problem: the code they are about, or multi_ for several.
    prefix = path.stem.split("_", 1)[0]
    assert prefix == "multi" or prefix.upper() in {e.code for e in header.expected}, path.name


def test_corpus_covers_every_code() -> None:
    covered = {e.code for p in INVALID for e in read_header(p).expected}
    assert covered | set(TESTED_ELSEWHERE) == set(CODES), (
        f"not covered: {sorted(set(CODES) - covered - set(TESTED_ELSEWHERE))}; "
        f"unknown: {sorted((covered | set(TESTED_ELSEWHERE)) - set(CODES))}")
    # An exception that the corpus now covers should be removed from the list.
    assert not covered & set(TESTED_ELSEWHERE), sorted(covered & set(TESTED_ELSEWHERE))
    for code, (test_name, reason) in TESTED_ELSEWHERE.items():
        assert callable(globals().get(test_name)), f"{code}: no test named {test_name}"
        assert reason


# ---------------------------------------------------------------------------------------------
# What the validator reports for each invalid file


@invalid_files
def test_reports_exactly_the_declared_diagnostics(path: Path) -> None:
    header = read_header(path)
    result = result_for(path)
    got = {where(d) for d in result.diagnostics}
    assert sorted(got) == sorted(header.wanted), report(result)


@invalid_files
def test_related_locations(path: Path) -> None:
    header = read_header(path)
    result = result_for(path)
    declared = {e.where: e.related for e in header.expected}
    for d in result.diagnostics:
        if where(d) not in declared:
            continue  # test_reports_exactly_the_declared_diagnostics reports it
        related = {(r.span.line, r.span.col) for r in d.related}
        assert related == declared[where(d)], d.format()
        for r in d.related:
            assert r.span.file == str(path)
            assert r.message.strip(), d.format()


@invalid_files
def test_no_diagnostic_is_reported_twice(path: Path) -> None:
    result = result_for(path)
    places = [where(d) for d in result.diagnostics]
    assert len(places) == len(set(places)), report(result)


@invalid_files
def test_every_diagnostic_is_well_written(path: Path) -> None:
    result = result_for(path)
    assert result.diagnostics, "no diagnostics"
    for d in result.diagnostics:
        text = d.format()
        assert d.code in CODES, text
        assert d.severity == ("error" if d.code.startswith("E") else "warning"), text
        assert d.span is not None, text
        assert d.span.file == str(path), text
        assert d.message.strip(), text
        assert "\n" not in d.message, f"message on several lines: {d.message!r}"
        assert not d.message.endswith("."), f"message ends with a full stop: {d.message!r}"
        assert d.hint is not None, f"no hint: {text}"
        assert d.hint.strip(), f"empty hint: {text}"
        assert "\n" not in d.hint, f"hint on several lines: {d.hint!r}"


@pytest.mark.parametrize("path", [p for p in INVALID if read_header(p).hints],
                         ids=ids([p for p in INVALID if read_header(p).hints]))
def test_declared_hints(path: Path) -> None:
    result = result_for(path)
    for code, text in read_header(path).hints:
        hints = [d.hint or "" for d in result.diagnostics if d.code == code]
        assert any(text in h for h in hints), f"no {code} hint contains {text!r}: {hints}"


@invalid_files
def test_errors_mean_no_mission(path: Path) -> None:
    header = read_header(path)
    result = result_for(path)
    if header.has_errors:
        assert result.mission is None
        assert result.errors
    else:
        assert result.mission is not None, report(result)
        assert not result.errors
        assert result.warnings


def test_python_tag_is_never_executed() -> None:
    ESCAPE_MARKER.unlink(missing_ok=True)
    result = validate_path(HERE / "invalid" / "e007_python_object_tag.yaml", _registry())
    assert [d.code for d in result.diagnostics] == ["E007"]
    assert not ESCAPE_MARKER.exists()


# ---------------------------------------------------------------------------------------------
# The command line


@invalid_files
def test_cli_text(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    header = read_header(path)
    code = cli.main(["validate", str(path)])
    out, err = capsys.readouterr()
    assert code == (1 if header.has_errors else 0), out + err
    assert err == ""
    printed = set()
    for line in out.splitlines():
        m = CLI_LINE_RE.match(line)
        if m:
            assert m["file"] == str(path)
            assert m["severity"] == ("error" if m["code"].startswith("E") else "warning")
            printed.add((m["code"], int(m["line"]), int(m["col"])))
    assert printed == header.wanted, out
    if header.has_errors:
        assert f"{path}: invalid: " in out
    else:
        assert f"{path}: ok: " in out


@invalid_files
def test_cli_json(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    header = read_header(path)
    code = cli.main(["validate", "--format", "json", str(path)])
    out, err = capsys.readouterr()
    assert code == (1 if header.has_errors else 0), out + err
    assert err == ""
    payload = json.loads(out)
    assert payload["valid"] is (not header.has_errors)
    reported = set()
    for d in payload["diagnostics"]:
        assert set(d) >= JSON_KEYS, sorted(JSON_KEYS - set(d))
        assert d["file"] == str(path)
        assert isinstance(d["message"], str)
        assert d["message"]
        assert isinstance(d["hint"], str)
        assert d["hint"]
        assert d["severity"] in ("error", "warning")
        reported.add((d["code"], d["line"], d["column"]))
    assert reported == header.wanted, out


@pytest.mark.parametrize("name", SUBPROCESS_FILES)
def test_cli_subprocess(name: str) -> None:
    path = HERE / "invalid" / f"{name}.yaml"
    header = read_header(path)
    proc = subprocess.run([sys.executable, "-m", "alligatr.cli", "validate", str(path)],
                          capture_output=True, text=True, timeout=120, check=False)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr == ""
    assert proc.returncode == (1 if header.has_errors else 0), proc.stdout
    printed = set()
    for line in proc.stdout.splitlines():
        if line.startswith(("  note: ", "  hint: ")) or line.startswith(f"{path}: "):
            continue
        m = CLI_LINE_RE.match(line)
        assert m is not None, f"not FILE:LINE:COL: severity[CODE]: message: {line!r}"
        assert m["file"] == str(path)
        printed.add((m["code"], int(m["line"]), int(m["col"])))
    assert printed == header.wanted, proc.stdout


def test_strict_turns_warnings_into_errors(capsys: pytest.CaptureFixture[str]) -> None:
    path = HERE / "invalid" / "w201_unreachable_phase.yaml"
    assert not read_header(path).has_errors
    assert cli.main(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "warning[W201]" in out
    assert f"{path}: ok: " in out
    assert cli.main(["validate", "--strict", str(path)]) == 1
    out = capsys.readouterr().out
    assert "error[W201]" in out
    assert "warning[W201]" not in out
    assert cli.main(["validate", "--strict", "--format", "json", str(path)]) == 1
    payload = json.loads(capsys.readouterr().out)
    assert payload["valid"] is False
    assert payload["strict"] is True
    assert [(d["code"], d["severity"]) for d in payload["diagnostics"]] == [("W201", "error")]


def test_cli_collects_several_files(capsys: pytest.CaptureFixture[str]) -> None:
    good = VALID[0]
    bad = HERE / "invalid" / "e203_transition_target_typo.yaml"
    assert cli.main(["validate", str(good), str(bad)]) == 1
    out = capsys.readouterr().out
    assert f"{good}: ok: " in out
    assert f"{bad}: invalid: 1 error" in out


# ---------------------------------------------------------------------------------------------
# The valid variants


@valid_files
def test_valid_mission_has_no_diagnostics(path: Path, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    result = validate_path(path, _registry())
    assert result.diagnostics == [], report(result)
    assert result.mission is not None
    assert cli.main(["validate", "--strict", str(path)]) == 0
    assert f"{path}: ok: " in capsys.readouterr().out


def test_valid_variants_cover_what_they_claim() -> None:
    """Each valid file exercises the feature its name promises (else it proves nothing)."""
    def mission(name: str):  # type: ignore[no-untyped-def]
        result = validate_path(HERE / "valid" / f"{name}.yaml", _registry())
        assert result.mission is not None, report(result)
        return result.mission

    minimal = mission("minimal_one_target")
    assert len(minimal.targets) == 1
    assert len(minimal.phases) == 3
    text = (HERE / "valid" / "minimal_one_target.yaml").read_text(encoding="utf-8")
    for optional in ("planner:", "collection:", "limits:", "safety:"):
        assert f"\n{optional}" not in text
    only = mission("only_safety_rules")
    boundary = next(r for r in only.safety if r.name == "boundary")
    assert boundary.applies_to == frozenset({"search", "trail", "coarse"})
    assert all(p.distribution is None for p in only.plugins)
    styles = mission("quoted_and_multiline_guards")
    sources = [t.guard.source for p in styles.phases.values() for t in p.transitions]
    assert any("\n" in s for s in sources), "no guard kept a line break (literal style)"
    pinned = mission("pinned_plugins")
    assert {p.distribution for p in pinned.plugins} == {"alligatr"}
    calibrated = mission("calibrated_cameras")
    for sensor in calibrated.sensors.values():
        assert sensor.calibration is not None
        assert sensor.calibration.intrinsics is not None, "validate did not read the file"


# ---------------------------------------------------------------------------------------------
# Codes no corpus file can hold


def _cli_codes(path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = cli.main(["validate", str(path)])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out


def test_e001_missing_file_and_directory(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nowhere.yaml"
    for path in (missing, tmp_path):
        result = validate_path(path)
        assert [where(d) for d in result.diagnostics] == [("E001", 1, 1)]
        assert result.mission is None
        assert result.diagnostics[0].hint
        code, out = _cli_codes(path, capsys)
        assert code == 1
        assert f"{path}:1:1: error[E001]: " in out


def test_e002_file_too_large(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    big = tmp_path / "big.yaml"
    text = REFERENCE.read_text(encoding="utf-8")
    padding = "# padding\n" * ((MAX_FILE_BYTES - len(text.encode())) // 10 + 1)
    big.write_text(text + padding, encoding="utf-8")
    assert big.stat().st_size > MAX_FILE_BYTES
    result = validate_path(big)
    assert [where(d) for d in result.diagnostics] == [("E002", 1, 1)]
    assert result.mission is None
    assert result.diagnostics[0].hint
    assert [where(d) for d in validate_text(text + padding).diagnostics] == [("E002", 1, 1)]
    code, out = _cli_codes(big, capsys)
    assert code == 1
    assert f"{big}:1:1: error[E002]: " in out
    # Exactly at the limit is still read.
    edge = tmp_path / "edge.yaml"
    edge.write_bytes((text + padding).encode()[:MAX_FILE_BYTES])
    assert "E002" not in {d.code for d in validate_path(edge).diagnostics}


def test_e003_invalid_utf8(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "latin1.yaml"
    text = REFERENCE.read_text(encoding="utf-8")
    # 'caf\xe9' in Latin-1 on the line of the mission's name.
    raw = text.replace("mission: alligatr", "mission: alligatr  # caf\xe9").encode("latin-1")
    bad.write_bytes(raw)
    line = text.splitlines().index("mission: alligatr") + 1
    result = validate_path(bad)
    col = len("mission: alligatr  # caf") + 1
    assert [where(d) for d in result.diagnostics] == [("E003", line, col)]
    assert result.mission is None
    assert result.diagnostics[0].hint
    code, out = _cli_codes(bad, capsys)
    assert code == 1
    assert f"{bad}:{line}:{col}: error[E003]: " in out


def test_e211_too_many_safety_transitions(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    rules = "".join(f"  - {{name: r{i}, to: done, when: drone.altitude > {i + 100} m}}\n"
                    for i in range(320))
    phases = "".join(f"  p{i}:\n    motion: goto_center\n    transitions:\n"
                     f"      - {{to: {f'p{i + 1}' if i < 319 else 'done'}, when: drone.in_band}}\n"
                     for i in range(320))
    path = tmp_path / "rules.yaml"
    path.write_text(PREAMBLE + "safety:\n" + rules + "phases:\n  start:\n    motion: goto_center"
                    "\n    transitions:\n      - {to: p0, when: drone.in_band}\n" + phases + DONE,
                    encoding="utf-8")
    result = validate_path(path)
    [d] = result.diagnostics
    assert where(d) == ("E211", 8, 1)  # the safety: key
    assert d.message == ("the 320 safety rules and the time limit make 103,041 transitions over "
                         "322 phases; the limit is 100,000")
    assert d.hint
    assert result.mission is None
    code, out = _cli_codes(path, capsys)
    assert code == 1
    assert f"{path}:8:1: error[E211]: " in out


def test_w307_guard_analysis_incomplete(monkeypatch: pytest.MonkeyPatch) -> None:
    from alligatr.mission.check import transitions

    lines = [f"      - {{to: {'ab'[i % 2]}, when: 'drone.x < {i + 1} m'}}" for i in range(12)]
    text = (PREAMBLE + "phases:\n  start:\n    motion: goto_center\n    transitions:\n"
            + "\n".join(lines) + "\n  a: {motion: goto_center, transitions: [{to: done, when: "
            "joint_done}]}\n  b: {motion: goto_center, transitions: [{to: done, when: "
            "joint_done}]}\n" + DONE)
    found = validate_text(text, "t.yaml").diagnostics
    assert [d.code for d in found].count("W302") == transitions.MAX_OVERLAPS
    [stop] = [d for d in found if d.code == "W307"]
    assert where(stop) == ("W307", 9, 3)  # the phase whose overlaps were not all looked for
    assert stop.hint
    # Where the analysis runs out of steps, the W307 stands at the transition it stopped at.
    monkeypatch.setattr(transitions, "PHASE_STEPS", 200)
    [stop] = [d for d in validate_text(text, "t.yaml").diagnostics if d.code == "W307"]
    assert stop.message.startswith("the guard analysis of phase 'start' stopped at its limit "
                                   "of 200 steps, at its transition to ")
    assert stop.span.line > 12


def test_e003_column_counts_characters(tmp_path: Path) -> None:
    """Columns count characters as editors do, also for E003: 'é' is one column."""
    bad = tmp_path / "mixed.yaml"
    bad.write_bytes("mission: x\n# café ".encode() + b"\xff\n")
    result = validate_path(bad)
    assert [where(d) for d in result.diagnostics] == [("E003", 2, 8)]


def _fake_distribution(root: Path, name: str, motions: dict[str, str]) -> md.Distribution:
    info = root / f"{name}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n",
                                   encoding="utf-8")
    lines = ["[alligatr.motions]", *(f"{k} = {v}" for k, v in motions.items())]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return md.PathDistribution(info)


def _position(text: str, needle: str, offset: int = 0) -> tuple[int, int]:
    index = text.index(needle) + offset
    line = text.count("\n", 0, index) + 1
    return line, index - (text.rfind("\n", 0, index) + 1) + 1


def test_e403_ambiguous_plugin_and_pin(tmp_path: Path) -> None:
    orbit = "alligatr.motions.orbit:Orbit"
    registry = Registry([
        md.distribution("alligatr"),
        _fake_distribution(tmp_path, "orbits_one", {"orbit": orbit}),
        _fake_distribution(tmp_path, "orbits_two", {"orbit": orbit}),
    ])
    text = REFERENCE.read_text(encoding="utf-8")
    path = tmp_path / "ambiguous.yaml"
    path.write_text(text, encoding="utf-8")
    result = validate_path(path, registry)
    # each use of it: the coarse phase's and the fine phase's
    first = _position(text, "{use: orbit", 6)
    second = _position(text[text.index("{use: orbit") + 1:], "{use: orbit", 6)
    second = (first[0] + second[0] - 1, second[1])  # lines after the first's (not on it)
    assert [where(d) for d in result.diagnostics] == [
        ("E403", *first), ("E403", *second)], report(result)
    assert result.mission is None
    d = result.diagnostics[0]
    assert "orbits_one" in d.message
    assert "orbits_two" in d.message
    assert d.hint
    assert "pin" in d.hint
    # Pinning one distribution settles it.
    pinned = tmp_path / "pinned.yaml"
    pinned.write_text(text.replace("{use: orbit", "{use: 'orbits_two:orbit'"), encoding="utf-8")
    result = validate_path(pinned, registry)
    assert result.diagnostics == [], report(result)
    assert result.mission is not None
    ref = next(p for p in result.mission.plugins if p.name == "orbit")
    assert ref.distribution == "orbits_two"


@pytest.mark.parametrize("target", ["alligatr_no_such_module_xyz:Broken", "os:sep"])
def test_e402_plugin_fails_to_import(tmp_path: Path, target: str) -> None:
    registry = Registry([
        md.distribution("alligatr"),
        _fake_distribution(tmp_path, "broken_plugins", {"broken": target}),
    ])
    text = REFERENCE.read_text(encoding="utf-8").replace(
        "{use: trail, altitude: 45 ft}", "{use: broken, altitude: 45 ft}")
    path = tmp_path / "broken.yaml"
    path.write_text(text, encoding="utf-8")
    result = validate_path(path, registry)
    assert [where(d) for d in result.diagnostics] == [
        ("E402", *_position(text, "{use: broken", 6))], report(result)
    assert result.mission is None
    d = result.diagnostics[0]
    assert "broken_plugins" in d.message
    assert d.hint
