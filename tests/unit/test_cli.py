"""The command line: output, formats and exit codes.

Most tests call :func:`alligatr.cli.main` in-process with ``capsys``; a few run the module and
the installed console script in a subprocess for the real exit codes and the absence of
tracebacks.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from support import DONE, PREAMBLE

import alligatr
from alligatr.cli import SHOWN_PER_KIND, main
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
REL_MISSION = "missions/alligatr.yaml"
REFERENCE = (ROOT / REL_MISSION).read_text(encoding="utf-8")
RAW = yaml.safe_load(REFERENCE)
PHASES = list(RAW["phases"])  # in file order
BUILTIN_MOTIONS = ["climb", "goto_center", "hold", "joint", "lawnmower", "orbit",
                   "return_home", "trail"]
# the motion primitives the reference mission flies
MISSION_MOTIONS = sorted({phase["motion"]["use"] for phase in RAW["phases"].values()})
DIAGNOSTIC_KEYS = {"file", "line", "column", "code", "severity", "message", "hint"}
SUBPROCESS_TIMEOUT_S = 60

# One wrong transition target: an error (E203) on a known line.
BAD_TARGET = "      - to: search\n        when: drone.in_band"
INVALID = REFERENCE.replace(BAD_TARGET, BAD_TARGET.replace("search", "serch"), 1)
# A phase nothing leads to: a warning (W201) and nothing else.
WARNING_ONLY = REFERENCE + """
  spare:
    description: never entered
    motion: {use: goto_center, altitude: 45 ft}
    transitions:
      - to: complete
        when: drone.in_bounds
"""


def _own_transitions() -> int:
    return sum(len(p.get("transitions", [])) for p in RAW["phases"].values())


def _safety_transitions() -> int:
    finals = set(RAW["final"])
    non_final = [p for p in PHASES if p not in finals]
    count = len(non_final)  # the time limit leaves every non-final phase
    for rule in RAW["safety"]:
        count += len([p for p in non_final if p not in rule.get("except", [])])
    return count


@pytest.fixture(autouse=True)
def _at_root(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)


@pytest.fixture
def invalid_file(tmp_path: Path) -> Path:
    assert INVALID != REFERENCE
    path = tmp_path / "invalid.yaml"
    path.write_text(INVALID, encoding="utf-8")
    return path


@pytest.fixture
def warning_file(tmp_path: Path) -> Path:
    path = tmp_path / "warning.yaml"
    path.write_text(WARNING_ONLY, encoding="utf-8")
    return path


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def run_process(*argv: str, script: bool = False) -> subprocess.CompletedProcess[str]:
    if script:
        exe = shutil.which("alligatr-fsm")
        assert exe is not None, "the alligatr-fsm console script is not on PATH"
        cmd = [exe, *argv]
    else:
        cmd = [sys.executable, "-m", "alligatr.cli", *argv]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                          timeout=SUBPROCESS_TIMEOUT_S, check=False)


# -- validate ----------------------------------------------------------------------------


def _localizers() -> list[str]:
    """The sensing plugins the reference mission names (localizers and detectors), once each."""
    mission = load(ROOT / REL_MISSION)
    return sorted({p.name for p in mission.plugins if p.kind in ("localizers", "detectors")})


def test_validate_the_reference_mission_exits_0_with_one_summary_line(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "validate", REL_MISSION)

    assert code == 0
    assert err == ""
    (line,) = out.splitlines()
    assert line.startswith(f"{REL_MISSION}: ok: mission 'alligatr': ")
    assert "8 phases" in line
    assert f"{_own_transitions()} transitions" in line
    assert f"(+{_safety_transitions()} from 2 safety rules)" in line
    named = sorted({*MISSION_MOTIONS, *_localizers()})
    assert f"{len(MISSION_MOTIONS) + len(_localizers())} plugins (" + ", ".join(named) + ")" in line
    assert "warning" not in line


def test_validate_reports_every_file_and_exits_1_when_one_of_several_is_invalid(
        capsys: pytest.CaptureFixture[str], invalid_file: Path) -> None:
    code, out, _ = run(capsys, "validate", REL_MISSION, str(invalid_file))

    assert code == 1
    lines = out.splitlines()
    assert lines[0].startswith(f"{REL_MISSION}: ok: ")
    assert re.match(rf"{re.escape(str(invalid_file))}:\d+:\d+: error\[E203\]: ", lines[1])
    assert "'serch'" in lines[1]
    assert lines[-1] == f"{invalid_file}: invalid: 1 error"


def test_validate_exits_1_whichever_position_the_invalid_file_has(
        capsys: pytest.CaptureFixture[str], invalid_file: Path) -> None:
    code, out, _ = run(capsys, "validate", str(invalid_file), REL_MISSION)

    assert code == 1
    assert f"{invalid_file}: invalid: 1 error" in out.splitlines()
    assert out.splitlines()[-1].startswith(f"{REL_MISSION}: ok: ")


def test_validate_quiet_prints_nothing_for_a_valid_file(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "validate", "--quiet", REL_MISSION)

    assert (code, out, err) == (0, "", "")


def test_validate_quiet_still_prints_the_problems_of_an_invalid_file(
        capsys: pytest.CaptureFixture[str], invalid_file: Path) -> None:
    code, out, _ = run(capsys, "validate", "-q", REL_MISSION, str(invalid_file))

    assert code == 1
    assert ": ok: " not in out
    assert "error[E203]" in out
    assert out.splitlines()[-1] == f"{invalid_file}: invalid: 1 error"


def test_validate_json_on_an_invalid_file_is_json_with_located_diagnostics(
        capsys: pytest.CaptureFixture[str], invalid_file: Path) -> None:
    code, out, _ = run(capsys, "validate", "--format", "json", str(invalid_file))

    payload = json.loads(out)
    assert code == 1
    assert payload["valid"] is False
    assert [(f["file"], f["valid"], f["errors"]) for f in payload["files"]] == [
        (str(invalid_file), False, 1)]
    (d,) = payload["diagnostics"]
    assert set(d) >= DIAGNOSTIC_KEYS
    line = INVALID.splitlines().index("      - to: serch") + 1
    assert (d["file"], d["line"], d["column"]) == (str(invalid_file), line, 13)
    assert (d["code"], d["severity"]) == ("E203", "error")
    assert "serch" in d["message"]
    assert "search" in d["hint"]


def test_validate_json_on_a_valid_file_summarises_it(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "validate", "--format", "json", REL_MISSION)

    payload = json.loads(out)
    assert code == 0
    assert payload["valid"] is True
    assert payload["diagnostics"] == []
    (summary,) = payload["files"]
    assert summary["valid"] is True
    assert summary["phases"] == PHASES
    assert summary["transitions"] == _own_transitions()
    assert summary["safety_transitions"] == _safety_transitions()
    # every use of a plugin, so the secondary camera's aruco is there beside the primary's
    names = [p["name"] for p in summary["plugins"]]
    assert set(names) == {*MISSION_MOTIONS, *_localizers()}
    assert names.count("aruco") == 2


def test_validate_json_lists_several_files(
        capsys: pytest.CaptureFixture[str], invalid_file: Path) -> None:
    code, out, _ = run(capsys, "validate", "--format", "json", REL_MISSION, str(invalid_file))

    payload = json.loads(out)
    assert code == 1
    assert payload["valid"] is False
    assert [(f["file"], f["valid"]) for f in payload["files"]] == [
        (REL_MISSION, True), (str(invalid_file), False)]
    assert {d["file"] for d in payload["diagnostics"]} == {str(invalid_file)}


def test_a_warning_alone_leaves_a_mission_valid(
        capsys: pytest.CaptureFixture[str], warning_file: Path) -> None:
    code, out, _ = run(capsys, "validate", str(warning_file))

    assert code == 0
    assert "warning[W201]" in out
    assert "'spare'" in out
    assert out.splitlines()[-1].startswith(f"{warning_file}: ok: ")
    assert out.splitlines()[-1].endswith(", 1 warning")


def test_strict_turns_a_warning_into_an_error_and_exits_1(
        capsys: pytest.CaptureFixture[str], warning_file: Path) -> None:
    code, out, _ = run(capsys, "validate", "--strict", str(warning_file))

    assert code == 1
    assert "error[W201]" in out
    assert "warning[W201]" not in out
    assert ": ok: " not in out
    assert f"{warning_file}: invalid: " in out


def test_strict_json_reports_the_warning_as_an_error(
        capsys: pytest.CaptureFixture[str], warning_file: Path) -> None:
    code, out, _ = run(capsys, "validate", "--strict", "--format", "json", str(warning_file))

    payload = json.loads(out)
    assert code == 1
    assert payload["valid"] is False
    assert payload["strict"] is True
    assert [(d["code"], d["severity"]) for d in payload["diagnostics"]] == [("W201", "error")]
    assert payload["files"][0]["valid"] is False


def test_strict_changes_nothing_for_a_mission_without_warnings(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "validate", "--strict", REL_MISSION)

    assert code == 0
    assert ": ok: " in out


def widening(n: int) -> str:
    """A mission whose phase `a` has n transitions, to b and c in turn, all overlapping."""
    lines = ["phases:", "  start:", "    motion: goto_center", "    transitions:",
             "      - {to: a, when: drone.in_bounds, focus: rgv_a}",
             "  a:", "    motion: goto_center", "    transitions:"]
    lines += [f"      - {{to: {'bc'[i % 2]}, when: 'drone.x < {i + 1} m'}}" for i in range(n)]
    for dest in "bc":
        lines += [f"  {dest}:", "    motion: goto_center", "    transitions:",
                  "      - {to: done, when: mission.elapsed > 1 s}"]
    return PREAMBLE + "\n".join(lines) + "\n" + DONE


@pytest.fixture
def overlapping_file(tmp_path: Path) -> Path:
    path = tmp_path / "overlapping.yaml"
    path.write_text(widening(400), encoding="utf-8")
    return path


def test_validate_prints_a_few_of_many_overlapping_guards_and_counts_the_rest(
        capsys: pytest.CaptureFixture[str], overlapping_file: Path) -> None:
    code, out, err = run(capsys, "validate", "--format", "json", str(overlapping_file))
    every = json.loads(out)["diagnostics"]
    w302 = sum(d["code"] == "W302" for d in every)
    assert w302 > SHOWN_PER_KIND

    code, out, err = run(capsys, "validate", str(overlapping_file))

    assert (code, err) == (0, "")
    lines = out.splitlines()
    assert len(lines) < 50  # before: three for each of its 40,000 overlapping pairs
    shown = [line for line in lines if line.startswith(f"{overlapping_file}:")
             and "warning[W302]" in line and "not shown" not in line]
    assert len(shown) == SHOWN_PER_KIND
    assert (f"{overlapping_file}: {w302 - SHOWN_PER_KIND} more warning[W302] not shown, in "
            "phase 'a' (validate --format json lists every one)") in lines
    assert lines[-1].startswith(f"{overlapping_file}: ok: ")
    assert lines[-1].endswith(f", {len(every)} warnings")  # every one is counted


def test_strict_counts_every_one_of_many_overlapping_guards_as_an_error(
        capsys: pytest.CaptureFixture[str], overlapping_file: Path) -> None:
    _, out, _ = run(capsys, "validate", "--format", "json", str(overlapping_file))
    every = json.loads(out)["diagnostics"]

    code, out, _ = run(capsys, "validate", "--strict", str(overlapping_file))

    assert code == 1
    assert "warning[" not in out
    assert " more error[W302] not shown, in phase 'a' " in out
    assert out.splitlines()[-1] == f"{overlapping_file}: invalid: {len(every)} errors"


def test_many_errors_of_one_code_are_counted_after_the_first_few(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "misspelt.yaml"
    guards = "".join(f"      - {{to: done, when: rgv_a.lots and drone.x > {i} m}}\n"
                     for i in range(30))
    path.write_text(PREAMBLE + "phases:\n  start:\n    motion: goto_center\n"
                    "    transitions:\n" + guards + DONE, encoding="utf-8")

    code, out, _ = run(capsys, "validate", str(path))

    assert code == 1
    assert out.count(": error[E301]: ") == SHOWN_PER_KIND
    assert f"{path}: {30 - SHOWN_PER_KIND} more error[E301] not shown (validate --format json " \
           "lists every one)" in out.splitlines()
    assert out.splitlines()[-1] == f"{path}: invalid: 30 errors"
    _, out, _ = run(capsys, "validate", "--format", "json", str(path))
    assert [d["code"] for d in json.loads(out)["diagnostics"]] == ["E301"] * 30


def test_a_missing_file_is_an_e001_diagnostic_and_exit_1(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    missing = tmp_path / "nowhere.yaml"

    code, out, err = run(capsys, "validate", str(missing))

    assert code == 1
    assert out.startswith(f"{missing}:1:1: error[E001]: ")
    assert out.splitlines()[-1] == f"{missing}: invalid: 1 error"
    assert "Traceback" not in out + err


def test_a_directory_is_an_e001_diagnostic_and_exit_1(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = run(capsys, "validate", str(tmp_path))

    assert code == 1
    assert "error[E001]" in out
    assert "Traceback" not in out + err


def test_a_missing_file_in_json_is_an_e001_diagnostic(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    missing = tmp_path / "nowhere.yaml"

    code, out, _ = run(capsys, "validate", "--format", "json", str(missing))

    payload = json.loads(out)
    assert code == 1
    assert [d["code"] for d in payload["diagnostics"]] == ["E001"]
    assert payload["diagnostics"][0]["file"] == str(missing)


@pytest.mark.parametrize("argv", [
    [],
    ["validate"],
    ["validate", "--no-such-option", REL_MISSION],
    ["--no-such-option"],
    ["no-such-command"],
    ["validate", "--format", "xml", REL_MISSION],
    ["show"],
    ["signals", "--format", "yaml"],
], ids=["no command", "validate without files", "unknown validate option",
        "unknown global option", "unknown command", "unknown format", "show without file",
        "unknown signals format"])
def test_usage_errors_exit_2_with_a_usage_message(
        capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    with pytest.raises(SystemExit) as caught:
        main(argv)

    out, err = capsys.readouterr()
    assert caught.value.code == 2
    assert "usage: alligatr-fsm" in err
    assert "Traceback" not in out + err


def test_version_prints_the_package_version_and_exits_0(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as caught:
        main(["--version"])

    out, _ = capsys.readouterr()
    assert caught.value.code == 0
    assert out.strip() == f"alligatr {alligatr.__version__}"


# -- show --------------------------------------------------------------------------------


def show_blocks(out: str) -> dict[str, list[str]]:
    """The phases ``show`` printed, in order, each with its transition lines."""
    blocks: dict[str, list[str]] = {}
    current: list[str] | None = None
    for line in out.splitlines():
        header = re.match(r"^([a-z_][a-z0-9_]*)(?: \([a-z, ]+\))?: ", line)
        if header and not line.startswith("mission "):
            current = blocks.setdefault(header.group(1), [])
        elif current is not None and line.startswith("  "):
            current.append(line)
    return blocks


def test_show_lists_every_phase_in_file_order(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "show", REL_MISSION)

    assert code == 0
    assert out.startswith("mission alligatr: ")
    assert list(show_blocks(out)) == PHASES
    assert len(PHASES) == 8
    assert re.search(r"^takeoff \(initial\): climb ", out, re.M)
    assert re.search(r"^complete \(final\): return_home ", out, re.M)


def test_show_writes_a_description_s_terminal_escapes_as_text(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    text = re.sub(r"^description: >-\n(?:  .*\n)+",
                  'description: "clear\\\\e[2J\\\\e]0;owned\\\\artl\\\\u202eend"\n', REFERENCE,
                  count=1, flags=re.M)
    assert text != REFERENCE
    path = tmp_path / "escapes.yaml"
    path.write_text(text, encoding="utf-8")

    code, out, _ = run(capsys, "show", str(path))

    assert code == 0, out
    first = out.splitlines()[0]
    assert first == "mission alligatr: clear\\x1b[2J\\x1b]0;owned\\x07rtl\\u202eend", first
    assert "\x1b" not in out
    assert "\u202e" not in out


def test_show_numbers_transitions_in_evaluation_order_safety_rules_first(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "show", REL_MISSION)

    blocks = show_blocks(out)
    assert code == 0
    assert blocks["search"] == [
        "  1. [time_limit] -> complete when mission.elapsed >= limits.mission_time",
        "  2. [boundary] -> boundary when not drone.in_bounds",
        "  3. -> joint when all_localized",
        "  4. -> fine when next_target.coarse_done  (focus: next_target)",
        "  5. -> trail when next_target.in_view and not next_target.coarse_done"
        "  (focus: next_target)",
    ]
    # takeoff and boundary are exempt from the boundary rule; the final phase has no exits.
    assert [t.split(" -> ")[0] for t in blocks["takeoff"]] == ["  1. [time_limit]", "  2."]
    assert blocks["complete"] == []


@pytest.mark.parametrize("phase", PHASES)
def test_show_numbers_each_phases_transitions_from_1_with_its_own_in_declared_order(
        capsys: pytest.CaptureFixture[str], phase: str) -> None:
    spec = RAW["phases"][phase]
    final = phase in RAW["final"]
    exempt = phase in RAW["safety"][0]["except"]
    safety = [] if final else ["[time_limit] -> complete"] + (
        [] if exempt else ["[boundary] -> boundary"])
    own = [f"-> {t['to']} when {t['when']}" for t in spec.get("transitions", [])]

    code, out, _ = run(capsys, "show", REL_MISSION)

    lines = show_blocks(out)[phase]
    assert code == 0
    assert [int(line.split(".")[0]) for line in lines] == list(range(1, len(lines) + 1))
    bodies = [line.split(". ", 1)[1] for line in lines]
    assert len(bodies) == len(safety) + len(own)
    assert [b.split(" when ")[0] for b in bodies[:len(safety)]] == safety
    assert [b.split("  (focus")[0] for b in bodies[len(safety):]] == own


def test_show_prints_the_field_in_si_units(capsys: pytest.CaptureFixture[str]) -> None:
    _, out, _ = run(capsys, "show", REL_MISSION)

    assert ("field 45.72 m (150 ft) x 45.72 m (150 ft), band 9.144 m (30 ft) to 18.288 m (60 ft)"
            in out)
    assert "pad at (-9.144 m (-30 ft), -9.144 m (-30 ft))" in out


def test_show_an_invalid_mission_prints_its_diagnostics_and_exits_1(
        capsys: pytest.CaptureFixture[str], invalid_file: Path) -> None:
    code, out, err = run(capsys, "show", str(invalid_file))

    assert code == 1
    assert "error[E203]" in out
    assert "mission alligatr" not in out
    assert show_blocks(out) == {}
    assert "Traceback" not in out + err


def test_show_an_invalid_mission_counts_its_errors_as_validate_does(
        capsys: pytest.CaptureFixture[str], invalid_file: Path) -> None:
    code, out, _ = run(capsys, "show", str(invalid_file))

    assert code == 1
    assert out.splitlines()[-1] == f"{invalid_file}: invalid: 1 error"


def test_show_a_missing_file_exits_1(capsys: pytest.CaptureFixture[str],
                                     tmp_path: Path) -> None:
    code, out, err = run(capsys, "show", str(tmp_path / "nowhere.yaml"))

    assert code == 1
    assert "error[E001]" in out
    assert "Traceback" not in out + err


# -- plugins -----------------------------------------------------------------------------


def plugin_sections(out: str) -> dict[str, list[tuple[str, str, str]]]:
    """``plugins`` text output: kind -> [(name, distribution, version)]."""
    sections: dict[str, list[tuple[str, str, str]]] = {}
    rows: list[tuple[str, str, str]] = []
    for line in out.splitlines():
        if re.fullmatch(r"[a-z]+:", line):
            rows = sections.setdefault(line[:-1], [])
        elif m := re.fullmatch(r"  (\S+)  .*\((\S+) (\S+)\)", line):
            rows.append((m.group(1), m.group(2), m.group(3)))
    return sections


def test_plugins_lists_the_builtin_motions_and_the_installed_figure8(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "plugins")

    sections = plugin_sections(out)
    assert code == 0
    assert list(sections) == ["detectors", "localizers", "motions", "vehicles"]
    motions = {name: (dist, version) for name, dist, version in sections["motions"]}
    assert {n: d for n, (d, _) in motions.items() if d == "alligatr"} == dict.fromkeys(
        BUILTIN_MOTIONS, "alligatr")
    assert motions["climb"][1] == alligatr.__version__
    assert motions["figure8"][0] == "alligatr-figure8"
    assert [name for name, _, _ in sections["motions"]] == sorted(motions)
    assert "BROKEN" not in out
    assert "ambiguous" not in out


def test_plugins_json_lists_each_plugin_with_distribution_and_description(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "plugins", "--format", "json")

    listing = json.loads(out)
    assert code == 0
    assert set(listing) == {"detectors", "localizers", "motions", "vehicles"}
    motions = {row["name"]: row for row in listing["motions"]}
    assert {n for n, r in motions.items() if r["distribution"] == "alligatr"} == set(
        BUILTIN_MOTIONS)
    assert motions["figure8"]["distribution"] == "alligatr-figure8"
    assert motions["figure8"]["value"] == "alligatr_figure8:FigureEight"
    assert motions["orbit"]["value"] == "alligatr.motions.orbit:Orbit"
    assert all(isinstance(r["description"], str) and r["description"]
               for r in motions.values())
    assert not any(r["ambiguous"] for r in motions.values())
    assert "error" not in motions["figure8"]


# -- signals -----------------------------------------------------------------------------


def test_signals_text_lists_signals_by_group(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "signals")

    assert code == 0
    assert out.startswith("drone:\n")
    assert re.search(r"^  drone\.in_bounds +boolean ", out, re.M)
    assert re.search(r"^  <target>\.coarse_done +boolean ", out, re.M)
    assert "mission.elapsed" in out
    assert "held" in out


def test_signals_json_parses_and_holds_the_catalogue(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "signals", "--format", "json")

    catalogue = json.loads(out)
    assert code == 0
    assert {"drone", "target", "mission", "functions"} <= set(catalogue)
    drone = {s["name"]: s for s in catalogue["drone"]}
    assert drone["drone.x"]["type"] == "length"
    assert drone["drone.x"]["unit"] == "m"
    assert "<target>.in_view" in {s["name"] for s in catalogue["target"]}
    assert "mission.elapsed" in {s["name"] for s in catalogue["mission"]}
    assert {"held", "recently"} <= {f["name"] for f in catalogue["functions"]}


def test_signals_markdown_is_the_guard_language_reference(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "signals", "--format", "markdown")

    assert code == 0
    assert re.search(r"^# The guard language$", out, re.M)
    assert "`drone.in_bounds`" in out
    assert "held(" in out


# -- real processes ----------------------------------------------------------------------


def test_the_module_validates_the_reference_mission_with_exit_0() -> None:
    proc = run_process("validate", REL_MISSION)

    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert len(proc.stdout.splitlines()) == 1
    assert "8 phases" in proc.stdout


def test_the_module_exits_1_on_an_invalid_file_without_a_traceback(invalid_file: Path) -> None:
    proc = run_process("validate", str(invalid_file))

    assert proc.returncode == 1
    assert "error[E203]" in proc.stdout
    assert "Traceback" not in proc.stdout + proc.stderr


def test_the_module_exits_2_on_a_usage_error_without_a_traceback() -> None:
    proc = run_process("validate")

    assert proc.returncode == 2
    assert "usage: alligatr-fsm" in proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr


def test_the_console_script_validates_the_reference_mission_with_exit_0() -> None:
    proc = run_process("validate", REL_MISSION, script=True)

    assert proc.returncode == 0, proc.stderr
    assert f"{REL_MISSION}: ok: " in proc.stdout


def test_the_console_script_exits_1_on_a_missing_file_without_a_traceback(
        tmp_path: Path) -> None:
    proc = run_process("validate", str(tmp_path / "nowhere.yaml"), script=True)

    assert proc.returncode == 1
    assert "error[E001]" in proc.stdout
    assert "Traceback" not in proc.stdout + proc.stderr


def test_the_console_script_exits_2_without_a_command() -> None:
    proc = run_process(script=True)

    assert proc.returncode == 2
    assert "usage: alligatr-fsm" in proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr


def test_the_console_script_prints_its_version() -> None:
    proc = run_process("--version", script=True)

    assert proc.returncode == 0
    assert proc.stdout.strip() == f"alligatr {alligatr.__version__}"
