"""``alligatr-fsm graph`` end to end: real subprocesses, real Graphviz ``dot``.

Each command runs once per module (fixtures share a run between the assertions that read it).
Rendering tests need ``dot`` (the ``graphviz_dot`` fixture skips without it, or fails in CI);
the missing-``dot`` path hides it by running with an empty PATH.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import pytest

from alligatr import docgen, graph
from alligatr.graph import mission_diagram, phase_diagram, to_dot, to_mermaid
from alligatr.mission.model import Mission
from alligatr.validation import load, validate_text

ROOT = Path(__file__).resolve().parents[2]
MISSION = "missions/alligatr.yaml"
REFERENCE = (ROOT / MISSION).read_text(encoding="utf-8")
TIMEOUT_S = 60
SVG = "{http://www.w3.org/2000/svg}"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# One wrong transition target (takeoff's), an E203 error.
BAD_TARGET = "      - to: search\n        when: drone.in_band"
INVALID = REFERENCE.replace(BAD_TARGET, BAD_TARGET.replace("search", "serch"), 1)
DIAGNOSTIC = re.compile(r"\S+:\d+:\d+: (error|warning)\[[EW]\d{3}\]: .*")


@dataclass(frozen=True)
class Run:
    """A finished command: its exit code, standard output (bytes) and standard error."""

    code: int
    out: bytes
    err: str

    @property
    def text(self) -> str:
        return self.out.decode("utf-8")


def run(*argv: str | Path, script: bool = False, env: dict[str, str] | None = None) -> Run:
    if script:
        exe = shutil.which("alligatr-fsm")
        assert exe is not None, "the alligatr-fsm console script is not on PATH"
        cmd = [exe, *map(str, argv)]
    else:
        cmd = [sys.executable, "-m", "alligatr.cli", *map(str, argv)]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, timeout=TIMEOUT_S, check=False,
                          env=env)
    return Run(done.returncode, done.stdout, done.stderr.decode("utf-8"))


def graph_run(*argv: str | Path, env: dict[str, str] | None = None) -> Run:
    """``alligatr-fsm graph`` of the reference mission."""
    return run("graph", MISSION, *argv, env=env)


@dataclass(frozen=True)
class Svg:
    """A parsed SVG's node and edge groups, by their titles."""

    nodes: list[str]
    edges: list[str]


def parse_svg(data: bytes) -> Svg:
    root = ET.fromstring(data)
    assert root.tag == f"{SVG}svg"
    groups: dict[str, list[str]] = {"node": [], "edge": []}
    for g in root.iter(f"{SVG}g"):
        if g.get("class") in groups:
            title = g.find(f"{SVG}title")
            assert title is not None
            assert title.text is not None
            groups[str(g.get("class"))].append(title.text)
    return Svg(groups["node"], groups["edge"])


def no_traceback(r: Run) -> None:
    assert "Traceback" not in r.err, r.err


@pytest.fixture(scope="module")
def mission() -> Mission:
    return load(ROOT / MISSION)


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("graph")


# -- SVG of the whole mission ----------------------------------------------------------------


@pytest.fixture(scope="module")
def svg_run(graphviz_dot: str, out_dir: Path) -> tuple[Run, bytes]:
    target = out_dir / "mission.svg"
    r = graph_run("-o", target)
    return r, target.read_bytes() if target.exists() else b""


@pytest.fixture(scope="module")
def svg(svg_run: tuple[Run, bytes]) -> Svg:
    r, data = svg_run
    assert r.code == 0, r.err
    return parse_svg(data)


def test_graph_to_svg_exits_0_and_writes_an_svg_that_parses(svg_run: tuple[Run, bytes]) -> None:
    r, data = svg_run

    assert (r.code, r.out, r.err) == (0, b"", "")
    assert ET.fromstring(data).tag == f"{SVG}svg"


def test_the_svg_has_one_node_group_per_diagram_node(svg: Svg, mission: Mission) -> None:
    diagram = mission_diagram(mission)

    assert len(svg.nodes) == 8 + 1 + 2  # phases, the start dot, two rule boxes
    assert len(svg.nodes) == len(diagram.nodes)
    assert set(svg.nodes) == {n.id for n in diagram.nodes}
    assert set(mission.phases) <= set(svg.nodes)


def test_the_svg_draws_every_edge_and_not_the_invisible_ordering_chain(
        svg: Svg, mission: Mission) -> None:
    diagram = mission_diagram(mission)
    dot = to_dot(diagram)
    chain = len(diagram.order) - 1
    dot_edges = len(re.findall(r"^\t+\w+ -> \w+", dot, flags=re.MULTILINE))

    # to_dot writes the diagram's edges and the invisible chain; dot draws no group for a
    # style=invis edge, so the SVG holds the diagram's edges only.
    assert dot_edges == len(diagram.edges) + chain == 17 + 7
    assert len(svg.edges) == len(diagram.edges) == 17
    assert Counter(svg.edges) == Counter(f"{e.source}->{e.dest}" for e in diagram.edges)
    assert "takeoff->boundary" not in svg.edges  # a link of the chain, not a transition


def test_the_svg_carries_the_digest_of_the_missions_dot(
        svg_run: tuple[Run, bytes], mission: Mission) -> None:
    _, data = svg_run

    assert graph.svg_digest(data) == graph.source_digest(to_dot(mission_diagram(mission)))


def test_the_installed_script_renders_the_same_svg(
        svg_run: tuple[Run, bytes], out_dir: Path) -> None:
    target = out_dir / "script.svg"

    r = run("graph", MISSION, "-o", target, script=True)

    assert (r.code, r.err) == (0, "")
    assert target.read_bytes() == svg_run[1]


# -- other formats ---------------------------------------------------------------------------


@pytest.mark.parametrize(("suffix", "magic"), [(".png", PNG_SIGNATURE), (".pdf", b"%PDF")],
                         ids=["png", "pdf"])
def test_png_and_pdf_outputs_start_with_their_signature(
        graphviz_dot: str, out_dir: Path, suffix: str, magic: bytes) -> None:
    target = out_dir / f"mission{suffix}"

    r = graph_run("-o", target)

    assert (r.code, r.err) == (0, "")
    assert target.read_bytes().startswith(magic)


def test_dot_output_is_the_diagrams_dot(out_dir: Path, mission: Mission) -> None:
    target = out_dir / "mission.dot"

    r = graph_run("-o", target)

    assert (r.code, r.err) == (0, "")
    assert target.read_text(encoding="utf-8") == to_dot(mission_diagram(mission))


def test_mmd_output_is_the_diagrams_mermaid(out_dir: Path, mission: Mission) -> None:
    target = out_dir / "mission.mmd"

    r = graph_run("-o", target)

    assert (r.code, r.err) == (0, "")
    assert target.read_text(encoding="utf-8") == to_mermaid(mission_diagram(mission))


def test_format_mermaid_prints_the_mermaid_to_stdout(mission: Mission) -> None:
    r = graph_run("--format", "mermaid")

    assert (r.code, r.err) == (0, "")
    assert r.text == to_mermaid(mission_diagram(mission))


def test_without_output_dot_goes_to_stdout(mission: Mission) -> None:
    r = graph_run()

    assert (r.code, r.err) == (0, "")
    assert r.text == to_dot(mission_diagram(mission))


def test_highlight_marks_the_phase_in_the_output(mission: Mission) -> None:
    r = graph_run("--highlight", "coarse")

    assert (r.code, r.err) == (0, "")
    assert r.text == to_dot(mission_diagram(mission, highlight="coarse"))


# -- --phase, --highlight, --expand ----------------------------------------------------------


def test_phase_search_renders_its_decision_chain(
        graphviz_dot: str, out_dir: Path, mission: Mission) -> None:
    target = out_dir / "search.svg"
    transitions = len(mission.transitions_from("search"))
    diagram = phase_diagram(mission, "search")

    r = graph_run("--phase", "search", "-o", target)

    assert (r.code, r.err) == (0, "")
    drawn = parse_svg(target.read_bytes())
    assert len(drawn.nodes) == 1 + transitions + transitions + 1 == 12
    assert set(drawn.nodes) == {n.id for n in diagram.nodes}
    assert len(drawn.edges) == len(diagram.edges)


def test_a_misspelt_phase_exits_2_with_a_did_you_mean(out_dir: Path) -> None:
    target = out_dir / "serch.svg"

    r = graph_run("--phase", "serch", "-o", target)

    assert r.code == 2
    assert "did you mean 'search'?" in r.err
    no_traceback(r)
    assert not target.exists()


def test_highlighting_an_unknown_phase_exits_2(out_dir: Path) -> None:
    target = out_dir / "nowhere.dot"

    r = graph_run("--highlight", "nowhere", "-o", target)

    assert r.code == 2
    assert "'nowhere' is not a phase" in r.err
    no_traceback(r)
    assert not target.exists()


def test_expand_draws_more_edges_than_the_compact_default(
        svg: Svg, out_dir: Path, mission: Mission) -> None:
    target = out_dir / "expanded.svg"

    r = graph_run("--expand", "-o", target)

    assert (r.code, r.err) == (0, "")
    drawn = parse_svg(target.read_bytes())
    assert len(drawn.edges) > len(svg.edges)
    assert len(drawn.edges) == len(mission_diagram(mission, expand=True).edges)
    assert not any(node.startswith("RULE_") for node in drawn.nodes)


# -- errors ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def invalid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    assert INVALID != REFERENCE
    path = tmp_path_factory.mktemp("invalid") / "invalid.yaml"
    path.write_text(INVALID, encoding="utf-8")
    return path


def test_an_invalid_mission_exits_1_with_the_diagnostics_of_validate(invalid_file: Path) -> None:
    target = invalid_file.parent / "out.svg"
    lines = INVALID.splitlines()
    line = next(i for i, text in enumerate(lines, 1) if text.endswith("- to: serch"))
    col = lines[line - 1].index("serch") + 1

    r = run("graph", invalid_file, "-o", target)
    checked = run("validate", invalid_file)

    assert r.code == checked.code == 1
    located = [x for x in r.err.splitlines() if DIAGNOSTIC.fullmatch(x)]
    assert located[0].startswith(f"{invalid_file}:{line}:{col}: error[E203]: ")
    assert [x for x in r.err.splitlines() if not x.endswith("invalid: 1 error")] == [
        x for x in checked.text.splitlines() if not x.endswith("invalid: 1 error")]
    assert r.out == b""
    assert sorted(p.name for p in invalid_file.parent.iterdir()) == ["invalid.yaml"]


def test_an_unknown_output_suffix_exits_2(out_dir: Path) -> None:
    target = out_dir / "mission.jpg"

    r = graph_run("-o", target)

    assert r.code == 2
    assert ".jpg" in r.err
    no_traceback(r)
    assert not target.exists()


def test_an_output_directory_that_does_not_exist_exits_1_with_one_line(out_dir: Path) -> None:
    target = out_dir / "no" / "such" / "dir" / "mission.dot"

    r = graph_run("-o", target)

    assert r.code == 1
    (line,) = r.err.splitlines()
    assert str(target) in line
    no_traceback(r)


# -- without Graphviz --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def no_dot_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    empty = tmp_path_factory.mktemp("empty_path")
    return {**os.environ, "PATH": str(empty)}


@pytest.mark.parametrize("suffix", [".svg", ".png", ".pdf"])
def test_rendering_without_dot_exits_1_with_one_line_on_installing_graphviz(
        no_dot_env: dict[str, str], tmp_path: Path, suffix: str) -> None:
    r = graph_run("-o", tmp_path / f"x{suffix}", env=no_dot_env)

    assert r.code == 1
    (line,) = r.err.splitlines()
    assert "apt-get install graphviz" in line
    assert list(tmp_path.iterdir()) == []


def test_dot_output_works_without_dot(
        no_dot_env: dict[str, str], tmp_path: Path, mission: Mission) -> None:
    target = tmp_path / "x.dot"

    r = graph_run("-o", target, env=no_dot_env)

    assert (r.code, r.err) == (0, "")
    assert target.read_text(encoding="utf-8") == to_dot(mission_diagram(mission))


def test_mermaid_output_works_without_dot(no_dot_env: dict[str, str], mission: Mission) -> None:
    r = graph_run("--format", "mermaid", env=no_dot_env)

    assert (r.code, r.err) == (0, "")
    assert r.text == to_mermaid(mission_diagram(mission))


# -- committed diagrams ------------------------------------------------------------------------


def test_the_committed_docs_and_diagrams_are_current() -> None:
    done = subprocess.run([sys.executable, "-m", "alligatr.docgen", "--check"], cwd=ROOT,
                          capture_output=True, text=True, timeout=TIMEOUT_S, check=False)

    assert (done.returncode, done.stdout, done.stderr) == (0, "", "")


@pytest.fixture
def docs_copy(tmp_path: Path) -> Path:
    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", docs)
    assert docgen.stale_pages(docs) == []
    return docs


def test_a_phase_diagram_drawn_from_another_mission_is_stale(
        graphviz_dot: str, docs_copy: Path) -> None:
    changed = validate_text(REFERENCE.replace("when: all_localized\n",
                                              "when: all_localized and drone.in_bounds\n", 1),
                            "changed.yaml").mission
    assert changed is not None
    (docs_copy / "phases" / "search.svg").write_bytes(
        graph.render(to_dot(phase_diagram(changed, "search")), "svg"))

    assert docgen.stale_pages(docs_copy) == ["phases/search.svg"]


def test_a_diagram_without_its_digest_is_stale(docs_copy: Path) -> None:
    path = docs_copy / "mission.svg"
    text = path.read_text(encoding="utf-8")
    stripped = re.sub(r"<!-- alligatr source digest: [0-9a-f]+ -->\n", "", text)
    assert stripped != text
    path.write_text(stripped, encoding="utf-8")

    assert docgen.stale_pages(docs_copy) == ["mission.svg"]
