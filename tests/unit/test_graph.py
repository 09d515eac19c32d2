"""The diagrams' structure: what :mod:`alligatr.graph` draws, before any Graphviz runs.

On the reference mission and on small missions made here: the nodes and edges of the mission
and phase diagrams, the DOT and Mermaid text written from them, and the source digest. Nothing
here needs Graphviz's ``dot`` but the fallback's rendering tests (``graphviz_dot``);
tests/integration/test_graph_cli.py renders for real. The tests of the DOT backend without the
``graphviz`` package make it unimportable for one test; those that compare with the package
skip without it (tests/integration/test_without_graphviz.py runs this file so).
"""

from __future__ import annotations

import html
import logging
import re
import subprocess
import sys
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml
from support import DONE, PREAMBLE

from alligatr import errors, graph
from alligatr.graph import (
    HIGHLIGHT_FILL,
    INITIAL_NODE,
    SAFETY_COLOR,
    Diagram,
    Edge,
    GraphvizMissing,
    Node,
    mission_diagram,
    phase_diagram,
    source_digest,
    svg_digest,
    to_dot,
    to_mermaid,
)
from alligatr.graph import dot as dot_backend
from alligatr.mission.model import Mission
from alligatr.validation import load, validate_text

ROOT = Path(__file__).resolve().parents[2]
REFERENCE_PATH = ROOT / "missions" / "alligatr.yaml"
RAW = yaml.safe_load(REFERENCE_PATH.read_text(encoding="utf-8"))
PHASES = list(RAW["phases"])  # in file order
REFERENCE_SAFETY_TRANSITIONS = 12  # time limit from 7 phases, boundary from 5

HEAD = PREAMBLE

# Guards with <, >= and >; two transitions to one phase; a rule with an exception; every kind
# of collection, amounts of the mission's own.
SMALL = HEAD + """\
collection: {coarse: 45 s, fine: 2 min, joint: 10 s}
limits: {mission_time: 5 min, then: done}
safety:
  - {name: fence, to: back, when: not drone.in_bounds, except: [start, back]}
phases:
  start:
    motion: goto_center
    transitions:
      - {to: orbiting, when: 'drone.x < 5 m and drone.x >= 3 m', focus: rgv_a}
      - {to: orbiting, when: drone.in_bounds, focus: rgv_b}
  orbiting:
    motion: {use: orbit, radius: 15 ft, speed: 2 m/s, altitude: 40 ft}
    collect: {kind: coarse, target: rgv_b, sensor: primary}
    transitions:
      - {to: hovering, when: rgv_b.coarse_done, focus: rgv_b}
      - {to: back, when: 'mission.elapsed > 1 s and not rgv_b.coarse_done'}
  hovering:
    motion: {use: hold, altitude: 30 ft}
    collect: {kind: fine, target: focus, sensor: primary}
    transitions:
      - {to: both, when: focus.fine_done}
  both:
    motion: {use: joint, sensor: primary, margin: 3 m}
    collect: {kind: joint, target: all, sensor: primary}
    transitions:
      - {to: done, when: joint_done}
  back:
    motion: goto_center
    transitions:
      - {to: start, when: drone.in_bounds}
""" + DONE


def mission_from(text: str) -> Mission:
    result = validate_text(text, "t.yaml")
    assert result.mission is not None, [d.format() for d in result.diagnostics]
    return result.mission


@pytest.fixture(scope="module")
def mission() -> Mission:
    return load(REFERENCE_PATH)


@pytest.fixture(scope="module")
def compact(mission: Mission) -> Diagram:
    return mission_diagram(mission)


@pytest.fixture(scope="module")
def expanded(mission: Mission) -> Diagram:
    return mission_diagram(mission, expand=True)


@pytest.fixture(scope="module")
def small() -> Mission:
    return mission_from(SMALL)


def nodes_by_id(diagram: Diagram) -> dict[str, Node]:
    return {n.id: n for n in diagram.nodes}


def edges_from(diagram: Diagram, source: str) -> list[Edge]:
    return [e for e in diagram.edges if e.source == source]


def numbered(line: str) -> tuple[int, str] | None:
    """``(3, "guard")`` for a label line ``"3. guard"``, None for other lines."""
    m = re.fullmatch(r"(\d+)\. (.*)", line)
    return (int(m.group(1)), m.group(2)) if m else None


# -- mission_diagram: phases ---------------------------------------------------------------


def test_each_phase_is_one_node_titled_with_its_name_with_its_motion_first(
        mission: Mission, compact: Diagram) -> None:
    phase_nodes = [n for n in compact.nodes if n.kind == "phase"]

    assert [n.id for n in phase_nodes] == PHASES
    for node in phase_nodes:
        assert node.title == node.id
        assert node.lines[0] == mission.phases[node.id].motion.label


@pytest.mark.parametrize(("phase", "line"), [
    ("coarse", "1 min coarse · primary"),
    ("fine", "30 s fine · secondary"),
    ("joint", "20 s joint of all · primary"),
])
def test_a_collecting_phase_shows_the_amount_kind_and_sensor(
        compact: Diagram, phase: str, line: str) -> None:
    assert nodes_by_id(compact)[phase].lines[1:] == (line,)


def test_phases_that_collect_nothing_show_only_their_motion(compact: Diagram) -> None:
    for name in ("takeoff", "boundary", "search", "trail", "complete"):
        assert len(nodes_by_id(compact)[name].lines) == 1


def test_collect_lines_take_their_amounts_and_targets_from_the_mission(small: Mission) -> None:
    nodes = nodes_by_id(mission_diagram(small))

    assert nodes["orbiting"].lines == ("orbit", "45 s coarse of rgv_b · primary")
    assert nodes["hovering"].lines == ("hold", "2 min fine · primary")
    assert nodes["both"].lines == ("joint", "10 s joint of all · primary")


def test_the_initial_marker_has_one_edge_to_the_initial_phase(
        mission: Mission, compact: Diagram) -> None:
    (start,) = [n for n in compact.nodes if n.kind == "initial"]
    (edge,) = edges_from(compact, start.id)
    incoming = [e for e in compact.edges if e.dest == start.id]

    assert start.id == INITIAL_NODE
    assert edge.dest == mission.initial == "takeoff"
    assert incoming == []


def test_final_phases_and_only_they_are_marked_final(compact: Diagram) -> None:
    assert [n.id for n in compact.nodes if n.final] == RAW["final"] == ["complete"]


# -- mission_diagram: transitions ----------------------------------------------------------


@pytest.mark.parametrize("which", ["reference", "small"])
def test_every_declared_transition_is_one_line_of_exactly_one_edge(
        mission: Mission, small: Mission, which: str) -> None:
    m = mission if which == "reference" else small
    diagram = mission_diagram(m)
    shown: Counter[tuple[str, str, int, str]] = Counter()
    for e in diagram.edges:
        if not e.safety:
            for line in e.label:
                if (parsed := numbered(line)) is not None:
                    shown[(e.source, e.dest, *parsed)] += 1
    declared = Counter((name, t.dest, i, t.when) for name, p in m.phases.items()
                       for i, t in enumerate(p.transitions, 1))

    assert shown == declared


def test_labels_carry_the_guards_exactly_as_the_yaml_writes_them(compact: Diagram) -> None:
    for name, phase in RAW["phases"].items():
        lines = [line for e in edges_from(compact, name) for line in e.label]
        for i, t in enumerate(phase.get("transitions", []), 1):
            assert f"{i}. {t['when']}" in lines


def test_transitions_between_the_same_two_phases_share_one_edge_with_stacked_labels(
        compact: Diagram, small: Mission) -> None:
    (fine_search,) = [e for e in compact.edges if (e.source, e.dest) == ("fine", "search")]
    (start_orbiting,) = [e for e in mission_diagram(small).edges
                         if (e.source, e.dest) == ("start", "orbiting")]

    assert fine_search.label == ("2. focus.fine_done and not all_localized",
                                 "4. focus.lost and not focus.fine_done")
    assert start_orbiting.label == ("1. drone.x < 5 m and drone.x >= 3 m", "focus := rgv_a",
                                    "2. drone.in_bounds", "focus := rgv_b")


def test_each_pair_of_phases_has_at_most_one_edge(compact: Diagram) -> None:
    pairs = Counter((e.source, e.dest) for e in compact.edges)

    assert max(pairs.values()) == 1


def test_a_focus_change_follows_its_guard_on_the_label(
        mission: Mission, compact: Diagram) -> None:
    for name, phase in mission.phases.items():
        for i, t in enumerate(phase.transitions, 1):
            (edge,) = [e for e in edges_from(compact, name) if e.dest == t.dest and not e.safety]
            at = edge.label.index(f"{i}. {t.when}")
            after = edge.label[at + 1] if at + 1 < len(edge.label) else None
            if t.focus:
                assert after == f"focus := {t.focus}"
            else:
                assert after is None or not after.startswith("focus := ")


def test_search_sets_the_focus_to_next_target(compact: Diagram) -> None:
    (to_trail,) = [e for e in compact.edges if (e.source, e.dest) == ("search", "trail")]

    assert to_trail.label[-1] == "focus := next_target"


@pytest.mark.parametrize("expand", [False, True])
def test_edges_against_the_mission_order_are_marked_back(mission: Mission, expand: bool) -> None:
    rank = {name: i for i, name in enumerate(mission.phases)}
    between_phases = [e for e in mission_diagram(mission, expand=expand).edges
                      if e.source in rank and e.dest in rank]

    assert between_phases
    for e in between_phases:
        assert e.back == (rank[e.dest] <= rank[e.source]), e


def test_a_transition_to_its_own_phase_is_back() -> None:
    m = mission_from(HEAD + "phases:\n" + """\
  start:
    motion: goto_center
    transitions:
      - {to: start, when: drone.x < 3 m}
      - {to: done, when: drone.in_bounds}
""" + DONE)
    edges = {(e.source, e.dest): e for e in mission_diagram(m).edges}

    assert edges[("start", "start")].back
    assert edges[("start", "start")].label == ("1. drone.x < 3 m",)
    assert not edges[("start", "done")].back


def test_loops_back_to_search_are_back_and_the_way_forward_is_not(compact: Diagram) -> None:
    back = {(e.source, e.dest) for e in compact.edges if e.back}

    assert {("trail", "search"), ("coarse", "trail"), ("coarse", "search"),
            ("fine", "search"), ("fine", "trail")} == back


# -- mission_diagram: safety rules ---------------------------------------------------------


def test_compact_draws_each_safety_rule_as_one_rule_node_with_one_dashed_edge(
        mission: Mission, compact: Diagram) -> None:
    rules = [n for n in compact.nodes if n.kind == "rule"]

    assert len(rules) == len(mission.safety) == 2
    for rule, node in zip(mission.safety, rules, strict=True):
        assert rule.name in node.title
        assert node.safety
        (edge,) = edges_from(compact, node.id)
        assert edge.dest == rule.dest
        assert edge.safety
        assert [e for e in compact.edges if e.dest == node.id] == []


def test_compact_has_no_safety_edge_leaving_a_phase(compact: Diagram) -> None:
    rule_ids = {n.id for n in compact.nodes if n.kind == "rule"}
    safety = [e for e in compact.edges if e.safety]

    assert len(safety) == len(rule_ids)
    assert {e.source for e in safety} == rule_ids


@pytest.mark.parametrize("which", ["reference", "small"])
def test_a_rule_names_the_phases_it_does_not_apply_to(
        mission: Mission, small: Mission, which: str) -> None:
    m = mission if which == "reference" else small
    rules = {n.title.split()[0]: n for n in mission_diagram(m).nodes if n.kind == "rule"}
    for rule in m.safety:
        scope = rules[rule.name].lines[0]
        left_out = [p for p, phase in m.phases.items()
                    if p not in rule.applies_to and not phase.final]
        named = scope.partition(" but ")[2].split(", ") if " but " in scope else []
        assert named == left_out, scope


def test_the_reference_rules_read_as_the_mission_says(compact: Diagram) -> None:
    rules = nodes_by_id(compact)

    assert rules["RULE_boundary"].lines == ("from every phase but takeoff, boundary",
                                            "when not drone.in_bounds")
    assert rules["RULE_time_limit"].lines == ("from every phase",
                                              "when mission.elapsed >= 8 min")


def test_expanded_draws_no_rule_node_and_an_edge_per_safety_transition(
        mission: Mission, expanded: Diagram) -> None:
    expected = Counter((p, t.dest) for p in mission.phases for t in mission.transitions_from(p)
                       if t.safety)
    drawn = Counter((e.source, e.dest) for e in expanded.edges if e.safety)

    assert [n for n in expanded.nodes if n.kind == "rule"] == []
    assert sum(expected.values()) == REFERENCE_SAFETY_TRANSITIONS
    assert drawn == expected


def test_expanded_numbers_transitions_in_evaluation_order_safety_first(
        mission: Mission, expanded: Diagram) -> None:
    for name in mission.phases:
        lines = [numbered(line) for e in edges_from(expanded, name) for line in e.label]
        shown = dict(parsed for parsed in lines if parsed is not None)
        expected = {i: (t.name if t.safety else t.when)
                    for i, t in enumerate(mission.transitions_from(name), 1)}
        assert shown == expected, name


def test_expanded_search_checks_time_limit_then_boundary_then_its_own(
        expanded: Diagram) -> None:
    labels = {e.dest: e.label[0] for e in edges_from(expanded, "search")}

    assert labels == {"complete": "1. time_limit", "boundary": "2. boundary",
                      "joint": "3. all_localized", "fine": "4. next_target.coarse_done",
                      "trail": "5. next_target.in_view and not next_target.coarse_done"}


@pytest.mark.parametrize("phase", PHASES)
def test_highlight_marks_exactly_that_one_node(mission: Mission, phase: str) -> None:
    for expand in (False, True):
        marked = [n.id for n in mission_diagram(mission, expand=expand,
                                                highlight=phase).nodes if n.highlight]
        assert marked == [phase]


def test_without_highlight_no_node_is_marked(compact: Diagram, expanded: Diagram) -> None:
    assert [n for n in compact.nodes + expanded.nodes if n.highlight] == []


def test_node_ids_are_unique_when_a_phase_is_named_like_a_rule_box() -> None:
    m = mission_from(HEAD + "phases:\n" + """\
  start:
    motion: goto_center
    transitions:
      - {to: rule_time_limit, when: drone.in_bounds}
  rule_time_limit:
    motion: goto_center
    transitions:
      - {to: done, when: mission.elapsed > 2 s}
""" + DONE)
    ids = [n.id for n in mission_diagram(m).nodes]

    assert len(ids) == len(set(ids)), ids


# -- phase_diagram -------------------------------------------------------------------------


def walk_chain(diagram: Diagram, phase: str) -> tuple[list[Node], list[tuple[Edge, Edge]], Node]:
    """Follow the chain from the phase: its decisions, their (yes, no) edges, the stay node."""
    nodes = nodes_by_id(diagram)
    (first,) = edges_from(diagram, phase)
    assert first.label == ()
    decisions, branches = [], []
    current = nodes[first.dest]
    while current.kind == "decision":
        decisions.append(current)
        by_label = {e.label[0]: e for e in edges_from(diagram, current.id)}
        assert sorted(by_label) == ["no", "yes"], current
        branches.append((by_label["yes"], by_label["no"]))
        current = nodes[by_label["no"].dest]
    return decisions, branches, current


@pytest.mark.parametrize("phase", PHASES)
def test_a_phase_diagram_is_a_decision_chain_in_evaluation_order(
        mission: Mission, phase: str) -> None:
    diagram = phase_diagram(mission, phase)
    nodes = nodes_by_id(diagram)
    transitions = mission.transitions_from(phase)

    decisions, branches, stay = walk_chain(diagram, phase)

    assert diagram.nodes[0].id == phase
    assert diagram.nodes[0].title == phase
    assert diagram.nodes[0].kind == "phase"
    assert len(decisions) == len(transitions)
    for i, (t, decision, (yes, _)) in enumerate(zip(transitions, decisions, branches,
                                                    strict=True), 1):
        assert decision.title == (f"{i}. {t.name}" if t.safety else f"{i}.")
        assert decision.safety == t.safety
        if not t.safety:
            assert decision.lines == (t.when,)
        assert nodes[yes.dest].title == t.dest
        assert yes.label == ("yes",) + ((f"focus := {t.focus}",) if t.focus else ())
        assert edges_from(diagram, yes.dest) == []
    assert stay.kind == "stay"
    assert stay.title == f"stay in {phase}"
    assert edges_from(diagram, stay.id) == []
    assert len(diagram.nodes) == 2 + 2 * len(transitions)
    assert len(diagram.edges) == 1 + 2 * len(transitions)


def test_search_checks_time_limit_and_boundary_before_its_own_guards(mission: Mission) -> None:
    decisions, branches, _ = walk_chain(phase_diagram(mission, "search"), "search")
    nodes = nodes_by_id(phase_diagram(mission, "search"))

    assert [d.title for d in decisions] == ["1. time_limit", "2. boundary", "3.", "4.", "5."]
    assert [d.safety for d in decisions] == [True, True, False, False, False]
    assert [nodes[yes.dest].title for yes, _ in branches] == ["complete", "boundary", "joint",
                                                              "fine", "trail"]
    assert decisions[0].lines == ("mission.elapsed >= 8 min",)
    assert [yes.safety for yes, _ in branches] == [True, True, False, False, False]


def test_a_final_phase_diagram_is_its_node_and_the_stay_node(mission: Mission) -> None:
    diagram = phase_diagram(mission, "complete")

    assert [(n.id, n.kind) for n in diagram.nodes] == [("complete", "phase"), ("STAY", "stay")]
    assert diagram.nodes[0].final
    assert diagram.nodes[1].title == "stay in complete"
    assert [(e.source, e.dest) for e in diagram.edges] == [("complete", "STAY")]


def test_a_phase_diagram_of_an_unknown_phase_raises_key_error(mission: Mission) -> None:
    with pytest.raises(KeyError):
        phase_diagram(mission, "serch")


@pytest.mark.parametrize("name", ["stay", "q1", "to_1"])
def test_phase_diagram_node_ids_are_unique_when_a_phase_is_named_like_a_generated_node(
        name: str) -> None:
    m = mission_from(HEAD + "phases:\n" + f"""\
  start:
    motion: goto_center
    transitions:
      - {{to: {name}, when: drone.in_bounds}}
  {name}:
    motion: goto_center
    transitions:
      - {{to: done, when: mission.elapsed > 2 s}}
""" + DONE)
    diagram = phase_diagram(m, name)
    ids = [n.id for n in diagram.nodes]

    assert len(ids) == len(set(ids)), ids
    decisions, _, stay = walk_chain(diagram, name)
    assert [d.title for d in decisions] == ["1. time_limit", "2."]
    assert stay.title == f"stay in {name}"


# -- to_dot --------------------------------------------------------------------------------

DOT_NODE = re.compile(r"\t(?!(?:node|edge|graph) )(\w+) \[(.*)\]")  # not the defaults
DOT_EDGE = re.compile(r"\t(\w+) -> (\w+)(?: \[(.*)\])?")
DOT_LABEL = re.compile(r"label=<(.*?)>(?= \w+=|$)")
ALLOWED_TAGS = re.compile(r"<br/>|</?b>")
ENTITY = re.compile(r"&(?:lt|gt|amp|quot|#x?[0-9a-fA-F]+);")


def dot_nodes(dot: str) -> dict[str, str]:
    return {m.group(1): m.group(2) for line in dot.splitlines()
            if (m := DOT_NODE.fullmatch(line))}


def dot_edges(dot: str) -> list[tuple[str, str, str]]:
    return [(m.group(1), m.group(2), m.group(3) or "") for line in dot.splitlines()
            if (m := DOT_EDGE.fullmatch(line))]


def order_chain(dot: str) -> list[str]:
    lines = dot.splitlines()
    start = lines.index("\tsubgraph order {")
    end = lines.index("\t}", start)
    body = lines[start + 1:end]
    assert body[0] == "\t\tedge [style=invis weight=20]"
    pairs = [re.fullmatch(r"\t\t(\w+) -> (\w+)", line) for line in body[1:]]
    assert all(pairs), body
    chain = [pairs[0].group(1)] if pairs and pairs[0] else []
    for m in pairs:
        assert m is not None
        assert m.group(1) == chain[-1]
        chain.append(m.group(2))
    return chain


def label_text(attrs: str) -> str:
    """The HTML label in a DOT attribute list, as checked for escaping."""
    m = DOT_LABEL.search(attrs)
    assert m is not None, attrs
    return m.group(1)


def test_the_mission_is_laid_out_left_to_right_and_a_phase_top_to_bottom(
        mission: Mission, compact: Diagram) -> None:
    assert "rankdir=LR" in to_dot(compact)
    assert "rankdir=TB" in to_dot(phase_diagram(mission, "search"))


@pytest.mark.parametrize("expand", [False, True])
def test_the_invisible_chain_holds_the_phases_in_mission_order(
        mission: Mission, expand: bool) -> None:
    assert order_chain(to_dot(mission_diagram(mission, expand=expand))) == PHASES


def test_a_phase_diagram_has_no_ordering_chain(mission: Mission) -> None:
    assert "subgraph order" not in to_dot(phase_diagram(mission, "search"))


@pytest.mark.parametrize("expand", [False, True])
def test_every_node_and_edge_of_the_diagram_is_in_the_dot(mission: Mission, expand: bool) -> None:
    diagram = mission_diagram(mission, expand=expand)
    dot = to_dot(diagram)

    assert set(PHASES) <= set(dot_nodes(dot))
    assert list(dot_nodes(dot)) == [n.id for n in diagram.nodes]
    assert [(s, d) for s, d, _ in dot_edges(dot)] == [(e.source, e.dest) for e in diagram.edges]


@pytest.mark.parametrize("phase", PHASES)
def test_a_phase_diagrams_nodes_and_edges_are_in_the_dot(mission: Mission, phase: str) -> None:
    diagram = phase_diagram(mission, phase)
    dot = to_dot(diagram)

    assert list(dot_nodes(dot)) == [n.id for n in diagram.nodes]
    assert [(s, d) for s, d, _ in dot_edges(dot)] == [(e.source, e.dest) for e in diagram.edges]


@pytest.mark.parametrize("kind", ["compact", "expanded", "phase"])
def test_safety_edges_are_dashed_and_red_and_others_are_not(
        mission: Mission, compact: Diagram, expanded: Diagram, kind: str) -> None:
    diagram = {"compact": compact, "expanded": expanded,
               "phase": phase_diagram(mission, "search")}[kind]
    lines = dot_edges(to_dot(diagram))

    assert any(e.safety for e in diagram.edges)
    for edge, (_, _, attrs) in zip(diagram.edges, lines, strict=True):
        if edge.safety:
            assert "style=dashed" in attrs
            assert f'color="{SAFETY_COLOR}"' in attrs
        else:
            assert "dashed" not in attrs
            assert SAFETY_COLOR not in attrs


def test_the_highlighted_phase_alone_has_the_highlight_fill(mission: Mission) -> None:
    nodes = dot_nodes(to_dot(mission_diagram(mission, highlight="trail")))
    filled = [node_id for node_id, attrs in nodes.items() if HIGHLIGHT_FILL in attrs]

    assert filled == ["trail"]
    assert f'fillcolor="{HIGHLIGHT_FILL}"' in nodes["trail"]


def test_without_highlight_no_node_has_the_highlight_fill(compact: Diagram) -> None:
    assert HIGHLIGHT_FILL not in to_dot(compact)


def assert_escaped(label: str) -> None:
    rest = ALLOWED_TAGS.sub("", label)
    assert "<" not in rest, label
    assert ">" not in rest, label
    assert "&" not in ENTITY.sub("", rest), label


def test_comparisons_in_guards_are_html_escaped_in_dot_labels(small: Mission) -> None:
    dot = to_dot(mission_diagram(small))
    (attrs,) = [a for s, d, a in dot_edges(dot) if (s, d) == ("start", "orbiting")]
    label = label_text(attrs)

    assert_escaped(label)
    assert "&lt; 5 m" in label
    assert "&gt;= 3 m" in label
    shown = " ".join(html.unescape(ALLOWED_TAGS.sub(" ", label)).split())
    assert shown == ("1. drone.x < 5 m and drone.x >= 3 m focus := rgv_a "
                     "2. drone.in_bounds focus := rgv_b")


@pytest.mark.parametrize("kind", ["compact", "expanded", "phase"])
def test_every_html_label_is_escaped(
        mission: Mission, compact: Diagram, expanded: Diagram, kind: str) -> None:
    diagram = {"compact": compact, "expanded": expanded,
               "phase": phase_diagram(mission, "trail")}[kind]
    dot = to_dot(diagram)
    labels = [label_text(a) for a in dot_nodes(dot).values() if "label=<" in a]
    labels += [label_text(a) for _, _, a in dot_edges(dot) if "label=<" in a]

    assert labels
    for label in labels:
        assert_escaped(label)


def test_ampersands_and_angle_brackets_are_escaped_in_node_and_edge_labels() -> None:
    diagram = Diagram("t", (Node("a", "a & b", ("x < y",)), Node("b", "b")),
                      (Edge("a", "b", ("p & q > r",)),))
    dot = to_dot(diagram)
    node_label = label_text(dot_nodes(dot)["a"])
    ((_, _, edge_attrs),) = dot_edges(dot)
    edge_label = label_text(edge_attrs)

    assert node_label == "<b>a &amp; b</b><br/>x &lt; y"
    assert edge_label == "p &amp; q &gt; r"


@pytest.mark.parametrize("kind", ["compact", "expanded", "phase"])
def test_dot_output_is_deterministic(mission: Mission, kind: str) -> None:
    def make() -> str:
        if kind == "phase":
            return to_dot(phase_diagram(mission, "fine"))
        return to_dot(mission_diagram(mission, expand=kind == "expanded"))

    assert make() == make()


# -- to_mermaid ----------------------------------------------------------------------------

MM_STATE = re.compile(r'    state "([^"]*)" as (\w+)')
MM_EDGE = re.compile(r"    (\[\*\]|\w+) --> (\[\*\]|\w+)(?: : (.*))?")
MM_CLASSDEF = re.compile(r"    classDef (\w+) (\S+(?: \S+)*)")
MM_CLASS = re.compile(r"    class ([\w,]+) (\w+)")
MM_ENTITY = re.compile(r"#(?:\d+|[a-z]+);")
MM_SYNTAX = re.compile(r'[:;<>#"]')


@dataclass
class Mermaid:
    """A parsed ``stateDiagram-v2``."""

    direction: str
    states: dict[str, str] = field(default_factory=dict)  # id -> title
    edges: list[tuple[str, str, str]] = field(default_factory=list)
    classdefs: set[str] = field(default_factory=set)
    classes: dict[str, list[str]] = field(default_factory=dict)  # class -> ids


def parse_mermaid(text: str) -> Mermaid:
    """Parse the subset of Mermaid that to_mermaid writes, failing on anything else."""
    assert text.endswith("\n")
    lines = text.splitlines()
    assert lines[0] == "stateDiagram-v2"
    direction = re.fullmatch(r"    direction (LR|TB)", lines[1])
    assert direction is not None, lines[1]
    parsed = Mermaid(direction.group(1))
    for line in lines[2:]:
        if m := MM_STATE.fullmatch(line):
            title, sid = m.groups()
            assert sid not in parsed.states, f"{sid} declared twice"
            assert not MM_SYNTAX.search(MM_ENTITY.sub("", title)), line
            parsed.states[sid] = title
        elif m := MM_EDGE.fullmatch(line):
            source, dest, label = m.groups()
            assert not MM_SYNTAX.search(MM_ENTITY.sub("", label or "")), line
            parsed.edges.append((source, dest, label or ""))
        elif m := MM_CLASSDEF.fullmatch(line):
            parsed.classdefs.add(m.group(1))
        elif m := MM_CLASS.fullmatch(line):
            assert m.group(2) in parsed.classdefs, f"class {m.group(2)} used before classDef"
            parsed.classes[m.group(2)] = m.group(1).split(",")
        else:
            pytest.fail(f"not a line to_mermaid should write: {line!r}")
    return parsed


def mermaid_cases(mission: Mission) -> dict[str, Diagram]:
    cases = {"compact": mission_diagram(mission), "expanded": mission_diagram(mission, expand=True),
             "highlighted": mission_diagram(mission, highlight="coarse")}
    cases.update({f"phase {p}": phase_diagram(mission, p) for p in mission.phases})
    return cases


def test_mermaid_starts_with_state_diagram_v2(compact: Diagram) -> None:
    assert to_mermaid(compact).startswith("stateDiagram-v2\n")


@pytest.mark.parametrize("case", ["compact", "expanded", "highlighted",
                                  *(f"phase {p}" for p in PHASES)])
def test_mermaid_declares_every_state_it_uses_and_uses_every_state_it_declares(
        mission: Mission, case: str) -> None:
    diagram = mermaid_cases(mission)[case]

    parsed = parse_mermaid(to_mermaid(diagram))

    used = {end for s, d, _ in parsed.edges for end in (s, d)} - {"[*]"}
    assert used == set(parsed.states)
    assert set(parsed.states) == {n.id for n in diagram.nodes if n.kind != "initial"}
    for ids in parsed.classes.values():
        assert set(ids) <= set(parsed.states)


def test_mermaid_of_a_mission_with_comparisons_is_well_formed(small: Mission) -> None:
    parsed = parse_mermaid(to_mermaid(mission_diagram(small)))
    (label,) = [lab for s, d, lab in parsed.edges if (s, d) == ("start", "orbiting")]

    assert label.startswith("1. drone.x #lt; 5 m and drone.x #gt;= 3 m / focus #58;= rgv_a")


def test_mermaid_enters_the_initial_phase_and_leaves_from_the_final_one(
        compact: Diagram) -> None:
    edges = [(s, d) for s, d, _ in parse_mermaid(to_mermaid(compact)).edges]

    assert ("[*]", "takeoff") in edges
    assert ("complete", "[*]") in edges
    assert [e for e in edges if "[*]" in e] == [("[*]", "takeoff"), ("complete", "[*]")]


def test_mermaid_labels_keep_the_order_and_guard(compact: Diagram) -> None:
    edges = {(s, d): lab for s, d, lab in parse_mermaid(to_mermaid(compact)).edges}

    assert edges[("takeoff", "search")] == "1. drone.in_band"
    assert edges[("search", "trail")] == ("3. next_target.in_view and not next_target.coarse_done"
                                          " / focus #58;= next_target")


def test_mermaid_gives_the_rule_boxes_the_safety_class(compact: Diagram) -> None:
    parsed = parse_mermaid(to_mermaid(compact))

    assert parsed.classes["safety"] == ["RULE_time_limit", "RULE_boundary"]
    assert "current" not in parsed.classes


def test_mermaid_gives_the_highlighted_phase_the_current_class(mission: Mission) -> None:
    parsed = parse_mermaid(to_mermaid(mission_diagram(mission, highlight="fine")))

    assert parsed.classes["current"] == ["fine"]


# -- digests -------------------------------------------------------------------------------


def test_an_svg_carrying_the_marker_gives_back_the_source_digest(compact: Diagram) -> None:
    dot = to_dot(compact)
    digest = source_digest(dot)
    svg = ('<?xml version="1.0"?>\n<!-- Generated by graphviz -->\n'
           f"<!-- alligatr source digest: {digest} -->\n<svg><g/></svg>\n")

    assert re.fullmatch(r"[0-9a-f]{16}", digest)
    assert svg_digest(svg) == digest
    assert svg_digest(svg.encode()) == digest


def test_an_svg_without_the_marker_has_no_digest() -> None:
    assert svg_digest('<?xml version="1.0"?>\n<svg><!-- a comment --></svg>') is None
    assert svg_digest(b"<svg/>") is None


def test_different_dot_sources_have_different_digests(mission: Mission) -> None:
    digests = {source_digest(to_dot(d)) for d in mermaid_cases(mission).values()}

    assert len(digests) == len(mermaid_cases(mission))


# -- render without Graphviz ---------------------------------------------------------------


def test_render_without_dot_on_path_raises_graphviz_missing(
        compact: Diagram, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))

    with pytest.raises(GraphvizMissing, match="SVG"):
        graph.render(to_dot(compact), "svg")
    assert "apt-get install graphviz" in GraphvizMissing.HINT


# -- the DOT backend without the graphviz package ------------------------------------------

# Identifiers the DOT language wants quoted (a keyword, a dash, a quote, a space), bare
# numerals, an edge end with a port, and labels that are HTML strings or plain text.
ODD = Diagram(
    'odd "names"',
    (Node("node", "node", ("x < 5 m and y >= 3 m",)), Node("a-b", "a b"),
     Node("-1.5", "numeral", kind="decision", safety=True), Node('say "hi"', "quote"),
     Node("Digraph", "keyword", kind="rule"), Node("x", "", kind="initial"),
     Node('a\\"b\\\\"c', "escaped quotes", kind="stay")),
    (Edge("node", "a-b", ("1. drone.x < 5 m", "focus := rgv_a")),
     Edge("a-b", "-1.5", back=True), Edge("-1.5", 'say "hi"', safety=True),
     Edge("x", "node:port"), Edge("Digraph", "node")),
    order=("node", "a-b"), rows=(("-1.5", "Digraph"),), colors={"node": "#0b5394"})


def dot_cases(mission: Mission, small: Mission) -> dict[str, Diagram]:
    return {**mermaid_cases(mission), "small": mission_diagram(small),
            "small expanded": mission_diagram(small, expand=True), "odd": ODD}


def block_graphviz(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make ``import graphviz`` fail for the rest of the test, as if it were not installed."""
    monkeypatch.setitem(sys.modules, "graphviz", None)


@pytest.fixture
def without_graphviz(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    block_graphviz(monkeypatch)
    dot_backend._warn_fallback.cache_clear()  # the warning is logged once per process
    yield
    dot_backend._warn_fallback.cache_clear()


@pytest.mark.parametrize("case", ["compact", "expanded", "highlighted",
                                  *(f"phase {p}" for p in PHASES), "small", "small expanded",
                                  "odd"])
def test_without_the_graphviz_package_to_dot_writes_the_same_dot(
        mission: Mission, small: Mission, monkeypatch: pytest.MonkeyPatch, case: str) -> None:
    pytest.importorskip("graphviz", reason="compares with the graphviz package's DOT")
    diagram = dot_cases(mission, small)[case]
    expected = to_dot(diagram)
    block_graphviz(monkeypatch)

    assert to_dot(diagram) == expected


def test_without_the_graphviz_package_a_warning_is_logged_once(
        without_graphviz: None, compact: Diagram, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="alligatr.graph"):
        to_dot(compact)
        to_dot(compact)

    (record,) = caplog.records
    assert record.name == "alligatr.graph"
    assert record.levelno == logging.WARNING
    assert "graphviz Python package is not importable" in record.getMessage()


def test_the_graph_logger_prints_nothing_unless_logging_is_configured() -> None:
    code = ("import logging, sys; sys.modules['graphviz'] = None; "
            "from alligatr import graph; from alligatr.validation import load; "
            "graph.to_dot(graph.mission_diagram(load('missions/alligatr.yaml')))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=60, check=False)

    assert (done.returncode, done.stdout, done.stderr) == (0, "", "")


def test_without_the_graphviz_package_render_runs_dot_to_the_same_svg(
        graphviz_dot: str, compact: Diagram, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("graphviz", reason="compares with the graphviz package's SVG")
    source = to_dot(compact)
    expected = graph.render(source, "svg")
    block_graphviz(monkeypatch)

    svg = graph.render(source, "svg")

    assert svg == expected
    assert svg_digest(svg) == source_digest(source)


def test_without_the_graphviz_package_a_failing_dot_raises_runtime_error(
        graphviz_dot: str, without_graphviz: None, capfd: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(RuntimeError, match=r"^dot failed: b'"):
        graph.render("digraph {", "svg")
    assert "syntax error" in capfd.readouterr().err  # dot's own message, passed on


def test_without_the_graphviz_package_or_dot_render_raises_graphviz_missing(
        without_graphviz: None, compact: Diagram, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))

    with pytest.raises(GraphvizMissing, match=r"^rendering PNG needs Graphviz's dot, which is "
                                              r"not installed$"):
        graph.render(to_dot(compact), "png")


def test_graphviz_missing_is_an_alligatr_error_and_a_runtime_error() -> None:
    assert GraphvizMissing is errors.GraphvizMissing
    assert issubclass(GraphvizMissing, errors.AlligatrError)
    assert issubclass(GraphvizMissing, RuntimeError)


def test_the_model_and_mermaid_import_no_graphviz() -> None:
    code = ("import sys; from alligatr import graph; from alligatr.validation import load; "
            "graph.to_mermaid(graph.mission_diagram(load('missions/alligatr.yaml'))); "
            "print('graphviz' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=60, check=True)

    assert done.stdout == "False\n"
