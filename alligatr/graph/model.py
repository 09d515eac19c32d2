"""The diagram model: a mission's phases and transitions as plain nodes and edges.

:func:`mission_diagram` draws the whole mission: each phase with its motion and what it
collects, each transition labelled with its order and its guard as written, the initial and
final phases marked, and the safety rules (boundary, time limit) in a style of their own.
Rules that leave many phases are drawn compactly, as one box and one edge, unless ``expand``
asks for every edge. :func:`phase_diagram` draws one phase's conditionals as a decision chain,
in the order the engine checks them.

A :class:`Diagram` is plain data, built from the loaded mission (never the YAML) with no
third-party import; the backends (:mod:`alligatr.graph.dot`, :mod:`alligatr.graph.mermaid`)
write it out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from alligatr.mission.model import Mission, Phase, Transition
from alligatr.units import TIME, format_quantity

# Generated nodes have upper-case ids, which no phase name can have (they are lower-case).
INITIAL_NODE = "START"

# Colours chosen to stay distinct in greyscale print as well.
SAFETY_COLOR = "#c0392b"
HIGHLIGHT_FILL = "#ffd54f"
FINAL_FILL = "#e8f5e9"
PHASE_FILL = "#f5f7fa"
RULE_FILL = "#fdecea"
# Each phase's border and outgoing arrows share a colour, so a label is easy to tie to the
# phase it leaves. Dark, colour-blind-safe hues (Okabe and Ito, darkened); red is kept for
# safety rules. The eighth is a mid grey: an orange there read as the third's brown on a
# flight's path (search and complete, in the reference mission).
PHASE_COLORS = ("#0b5394", "#1b7837", "#8c510a", "#762a83", "#01665e", "#c51b7d", "#2d3e50",
                "#808080")
#: The colour of each kind of localization data, in figures and on the dashboard's map.
KIND_COLORS: Mapping[str, str] = {"coarse": "#8c510a", "fine": "#762a83", "joint": "#01665e"}


def phase_colors(mission: Mission) -> dict[str, str]:
    """Each phase's colour: :data:`PHASE_COLORS` in the order the mission writes its phases."""
    return {name: PHASE_COLORS[i % len(PHASE_COLORS)] for i, name in enumerate(mission.phases)}


@dataclass(frozen=True)
class Node:
    """A box of the diagram.

    Attributes:
        id: Unique within the diagram (a phase's name, or a generated id).
        title: The first line, in bold.
        lines: Further lines of the label.
        kind: ``phase``, ``initial`` (the start dot), ``rule`` (a compact safety rule),
            ``decision`` (a guard in a phase's chain) or ``stay``.
        final: A final phase.
        highlight: The phase marked as current.
        safety: Belongs to a safety rule.
    """

    id: str
    title: str
    lines: tuple[str, ...] = ()
    kind: str = "phase"
    final: bool = False
    highlight: bool = False
    safety: bool = False


@dataclass(frozen=True)
class Edge:
    """An arrow of the diagram.

    Attributes:
        source: The id of the node it leaves.
        dest: The id of the node it enters.
        label: Its text lines (order and guard, the focus change), or empty.
        safety: A safety rule's edge.
        back: It runs against the mission's order; it does not push phases apart.
        taken: On a flight's diagram, how often the flight took it (None: not a flight's).
    """

    source: str
    dest: str
    label: tuple[str, ...] = ()
    safety: bool = False
    back: bool = False
    taken: int | None = None


@dataclass(frozen=True)
class Diagram:
    """Nodes in drawing order and edges, with a title."""

    title: str
    nodes: tuple[Node, ...]
    edges: tuple[Edge, ...]
    order: tuple[str, ...] = field(default=())  # phase ids in mission order, left to right
    direction: str = "LR"
    rows: tuple[tuple[str, ...], ...] = ()  # groups of node ids drawn side by side
    colors: dict[str, str] = field(default_factory=dict)  # node id -> its colour
    fills: dict[str, str] = field(default_factory=dict)  # node id -> its fill (a flight's heat)


def _duration(seconds: float) -> str:
    if seconds >= 60 and seconds % 60 == 0:
        return f"{seconds / 60:g} min"
    return format_quantity(seconds, TIME)


def phase_lines(mission: Mission, phase: Phase) -> tuple[str, ...]:
    """The label lines under a phase's name: its motion, and what it collects."""
    lines = [phase.motion.label]
    if phase.collect is not None:
        c = phase.collect
        amount = {"coarse": mission.collection.coarse_s, "fine": mission.collection.fine_s,
                  "joint": mission.collection.joint_s}[c.kind]
        whom = "" if c.target == "focus" else f" of {c.target}"
        lines.append(f"{_duration(amount)} {c.kind}{whom} · {c.sensor}")
    return tuple(lines)


def _transition_label(t: Transition, order: int) -> tuple[str, ...]:
    lines = [f"{order}. {t.when}"]
    if t.focus:
        lines.append(f"focus := {t.focus}")
    return tuple(lines)


def _rule_text(mission: Mission, rule_name: str) -> tuple[str, str]:
    rule = next(r for r in mission.safety if r.name == rule_name)
    when = rule.when
    if rule.name == "time_limit":
        when = f"mission.elapsed >= {_duration(mission.mission_time_s)}"
    left_out = [p for p in mission.phases if p not in rule.applies_to
                and not mission.phases[p].final]
    scope = "from every phase" + (f" but {', '.join(left_out)}" if left_out else "")
    return when, scope


def mission_diagram(mission: Mission, *, expand: bool = False,
                    highlight: str | None = None) -> Diagram:
    """The whole mission, left to right in the order its phases are written.

    Args:
        mission: The loaded mission.
        expand: Draw every safety transition as its own edge, instead of one box per rule.
        highlight: A phase to mark as current.
    """
    names = list(mission.phases)
    rank = {n: i for i, n in enumerate(names)}
    nodes = [Node(INITIAL_NODE, "", kind="initial")]
    for name, phase in mission.phases.items():
        nodes.append(Node(name, name, phase_lines(mission, phase), final=phase.final,
                          highlight=name == highlight))
    edges = [Edge(INITIAL_NODE, mission.initial)]
    for name in names:
        # Expanded, transitions are numbered in evaluation order, safety rules first; compact,
        # a phase's own are numbered from 1 and the rule boxes say they are checked first.
        shown = (mission.transitions_from(name) if expand
                 else mission.phases[name].transitions)
        # Transitions between the same two phases share one arrow, their labels stacked.
        merged: dict[tuple[str, bool], list[str]] = {}
        for i, t in enumerate(shown, 1):
            label = _transition_label(t, i) if not t.safety else (f"{i}. {t.name}",)
            merged.setdefault((t.dest, t.safety), []).extend(label)
        for (dest, safety), label_lines in merged.items():
            edges.append(Edge(name, dest, tuple(label_lines), safety=safety,
                              back=rank[dest] <= rank[name]))
    if not expand:
        for rule in mission.safety:
            when, scope = _rule_text(mission, rule.name)
            rid = f"RULE_{rule.name}"
            nodes.append(Node(rid, f"{rule.name} (checked first)",
                              (scope, f"when {when}"), kind="rule",
                              safety=True))
            edges.append(Edge(rid, rule.dest, safety=True))
    colors = phase_colors(mission)
    return Diagram(f"mission {mission.name}", tuple(nodes), tuple(edges), order=tuple(names),
                   colors=colors)


#: A flight's diagram fills each phase by its share of the flight's time, from the first colour
#: (no time) to the last (the most time of any phase): light enough that labels stay legible.
HEAT = ("#ffffff", "#fee8c8", "#fdd49e", "#fdbb84", "#fc8d59")


def _heat(share: float) -> str:
    return HEAT[min(len(HEAT) - 1, max(0, math.ceil(share * (len(HEAT) - 1))))]


def flight_diagram(mission: Mission, time_s: Mapping[str, float],
                   taken: Mapping[tuple[str, str], int]) -> Diagram:
    """The mission's diagram as one flight flew it: time in each phase, transitions taken.

    Each phase's box says how long the flight spent in it and is filled by that time (the
    phase with the most time darkest); each arrow says how often it was taken, drawn thicker
    the more it was, and one never taken is dotted. A safety rule's arrow counts every
    phase's taking of it.

    Args:
        mission: The mission flown.
        time_s: Seconds spent in each phase.
        taken: How often the flight went from one phase (or a safety rule's name) to another.
    """
    base = mission_diagram(mission)
    total = sum(time_s.values()) or 1.0
    most = max(time_s.values(), default=0.0) or 1.0
    nodes = []
    fills = {}
    for node in base.nodes:
        if node.id in mission.phases:
            spent = time_s.get(node.id, 0.0)
            node = Node(node.id, node.title, (*node.lines, f"{spent:.1f} s, "
                        f"{100.0 * spent / total:.0f}% of the flight"), node.kind, node.final,
                        node.highlight, node.safety)
            fills[node.id] = _heat(spent / most)
        nodes.append(node)
    rules = {f"RULE_{r.name}": r.name for r in mission.safety}
    edges = []
    for edge in base.edges:
        if edge.source in rules:
            count = sum(n for (source, dest), n in taken.items()
                        if source == rules[edge.source] and dest == edge.dest)
        elif edge.source in mission.phases:
            count = taken.get((edge.source, edge.dest), 0)
        else:  # the start
            count = 1 if time_s else 0
        label = edge.label if edge.source not in mission.phases and (
            edge.source not in rules) else (f"taken {count}x", *edge.label)
        edges.append(Edge(edge.source, edge.dest, label, edge.safety, edge.back, count))
    return Diagram(f"mission {mission.name}: the flight (time in each phase, transitions "
                   "taken)", tuple(nodes), tuple(edges), base.order, base.direction, base.rows,
                   base.colors, fills)


def phase_diagram(mission: Mission, phase: str, *, highlight: str | None = None) -> Diagram:
    """One phase's conditionals as a decision chain, in evaluation order.

    The phase's box leads to its first guard; each guard's ``yes`` leads to the phase it
    proposes and its ``no`` to the next guard; the last ``no`` stays in the phase. Safety rules
    come first, as the engine checks them first.

    Raises:
        KeyError: ``phase`` is not a phase of the mission.
    """
    p = mission.phases[phase]
    nodes = [Node(phase, phase, phase_lines(mission, p), final=p.final,
                  highlight=phase == highlight)]
    edges: list[Edge] = []
    previous = phase
    previous_label: tuple[str, ...] = ()
    for i, t in enumerate(mission.transitions_from(phase), 1):
        did = f"Q{i}"
        when = t.when
        if t.name == "time_limit":
            when = f"mission.elapsed >= {_duration(mission.mission_time_s)}"
        title = f"{i}. {t.name}" if t.safety else f"{i}."
        nodes.append(Node(did, title, (when,), kind="decision", safety=t.safety))
        edges.append(Edge(previous, did, previous_label))
        target = f"TO{i}"
        dest = mission.phases[t.dest]
        nodes.append(Node(target, t.dest, phase_lines(mission, dest), final=dest.final,
                          highlight=t.dest == highlight, safety=t.safety))
        yes = ("yes",) + ((f"focus := {t.focus}",) if t.focus else ())
        edges.append(Edge(did, target, yes, safety=t.safety))
        previous, previous_label = did, ("no",)
    stay = "STAY"
    nodes.append(Node(stay, f"stay in {phase}", ("propose no transition",) if not p.final
                      else ("the mission is over",), kind="stay"))
    edges.append(Edge(previous, stay, previous_label))
    rows = tuple((f"Q{i}", f"TO{i}") for i in range(1, len(mission.transitions_from(phase)) + 1))
    return Diagram(f"phase {phase} of mission {mission.name}", tuple(nodes), tuple(edges),
                   direction="TB", rows=rows)
