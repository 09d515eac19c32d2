"""Diagrams of a mission, drawn from the same model the engine runs.

:func:`mission_diagram` draws the whole mission: each phase with its motion and what it
collects, each transition labelled with its order and its guard as written, the initial and
final phases marked, and the safety rules (boundary, time limit) in a style of their own.
Rules that leave many phases are drawn compactly, as one box and one edge, unless ``expand``
asks for every edge. :func:`phase_diagram` draws one phase's conditionals as a decision chain,
in the order the engine checks them.

A :class:`Diagram` is plain data; :func:`to_dot` and :func:`to_mermaid` write it out, and
:func:`render` turns DOT into SVG, PNG or PDF with Graphviz's ``dot``. Nothing here reads the
YAML: a diagram cannot disagree with the mission the engine would fly.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field
from html import escape

from alligatr.mission.model import Mission, Phase, Transition
from alligatr.units import TIME, format_quantity

# Generated nodes have upper-case ids, which no phase name can have (they are lower-case).
INITIAL_NODE = "START"
GUARD_WIDTH = 24  # characters per line of a guard label

# Colours chosen to stay distinct in greyscale print as well.
SAFETY_COLOR = "#c0392b"
HIGHLIGHT_FILL = "#ffd54f"
FINAL_FILL = "#e8f5e9"
PHASE_FILL = "#f5f7fa"
RULE_FILL = "#fdecea"
# Each phase's border and outgoing arrows share a colour, so a label is easy to tie to the
# phase it leaves. Dark, colour-blind-safe hues (Okabe and Ito, darkened); red is kept for
# safety rules.
PHASE_COLORS = ("#0b5394", "#1b7837", "#8c510a", "#762a83", "#01665e", "#c51b7d", "#2d3e50",
                "#b35806")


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
    """

    source: str
    dest: str
    label: tuple[str, ...] = ()
    safety: bool = False
    back: bool = False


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


class GraphvizMissing(RuntimeError):
    """Graphviz's ``dot`` is not installed, so DOT cannot be turned into an image."""

    HINT = ("install it with apt-get install graphviz (Debian, Ubuntu, Jetson), "
            "brew install graphviz (macOS) or choco install graphviz (Windows); "
            ".dot and --format mermaid work without it")


# ---------------------------------------------------------------------------------------------
# Building diagrams from a mission


def _wrap(text: str, width: int = GUARD_WIDTH) -> list[str]:
    # Break only between top-level words (never inside a call's parentheses), and before
    # `and` / `or` once a line is half full, so each line of a long guard is one condition.
    words: list[str] = []
    depth = 0
    # A number stays with its unit ("8 min").
    text = re.sub(r"(\d) (?=[A-Za-z/]+\b)", "\\1\u00a0", " ".join(text.split()))
    for word in text.split(" "):
        if depth > 0 and words:
            words[-1] += " " + word
        else:
            words.append(word)
        depth += word.count("(") - word.count(")")
    lines: list[str] = []
    current = ""
    for word in words:
        starts_clause = word in ("and", "or") and len(current) > width // 2
        numbered = re.fullmatch(r"\d+\.", current) is not None  # keep "3." with its guard
        if current and not numbered and (len(current) + 1 + len(word) > width or starts_clause):
            lines.append(current)
            current = word
        else:
            current = f"{current} {word}" if current else word
    if current:
        lines.append(current)
    return [line.replace("\u00a0", " ") for line in lines] or [""]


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
    colors = {n: PHASE_COLORS[i % len(PHASE_COLORS)] for i, n in enumerate(names)}
    return Diagram(f"mission {mission.name}", tuple(nodes), tuple(edges), order=tuple(names),
                   colors=colors)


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


# ---------------------------------------------------------------------------------------------
# DOT


def _html_lines(lines: tuple[str, ...], width: int) -> list[str]:
    return [escape(part) for line in lines for part in _wrap(line, width)]


def _html_label(node: Node) -> str:
    parts = []
    if node.title:
        parts.append(f"<b>{escape(node.title)}</b>")
    width = 28 if node.kind == "rule" else GUARD_WIDTH if node.kind == "decision" else 60
    parts += _html_lines(node.lines, width)
    return "<" + "<br/>".join(parts) + ">"


def to_dot(diagram: Diagram) -> str:
    """The diagram in Graphviz's DOT language, laid out left to right."""
    import graphviz  # the Python package only writes DOT; no Graphviz is needed here

    g = graphviz.Digraph(name="mission", comment=diagram.title)
    g.attr(rankdir=diagram.direction, fontname="Helvetica", nodesep="0.3", ranksep="0.4",
           newrank="true",
           label=diagram.title, labelloc="t", fontsize="14", pad="0.2")
    g.attr("node", fontname="Helvetica", fontsize="11", shape="box", style="rounded,filled",
           fillcolor=PHASE_FILL, color="#37474f", margin="0.12,0.06")
    g.attr("edge", fontname="Helvetica", fontsize="9", color="#37474f", arrowsize="0.7")
    for node in diagram.nodes:
        attrs: dict[str, str] = {}
        if node.kind == "initial":
            attrs = {"shape": "circle", "style": "filled", "fillcolor": "#37474f",
                     "width": "0.18", "label": "", "fixedsize": "true"}
        elif node.kind == "rule":
            attrs = {"shape": "note", "style": "filled,dashed", "fillcolor": RULE_FILL,
                     "color": SAFETY_COLOR, "fontcolor": SAFETY_COLOR, "fontsize": "9"}
        elif node.kind == "decision":
            attrs = {"shape": "box", "style": "filled,dashed" if node.safety else "filled",
                     "fillcolor": RULE_FILL if node.safety else "white", "fontsize": "9",
                     "color": SAFETY_COLOR if node.safety else "#37474f"}
        elif node.kind == "stay":
            attrs = {"shape": "box", "style": "rounded,dotted", "fillcolor": "white"}
        else:
            if node.id in diagram.colors:
                attrs["color"] = diagram.colors[node.id]
            if node.final:
                attrs.update({"peripheries": "2", "fillcolor": FINAL_FILL})
            if node.highlight:
                attrs.update({"fillcolor": HIGHLIGHT_FILL, "penwidth": "2.5"})
        label = attrs.pop("label", None)
        g.node(node.id, label if label is not None else _html_label(node), **attrs)
    for edge in diagram.edges:
        attrs = {}
        if edge.label:
            attrs["label"] = "<" + "<br/>".join(_html_lines(edge.label, GUARD_WIDTH)) + ">"
        if edge.source in diagram.colors:
            attrs.update({"color": diagram.colors[edge.source],
                          "fontcolor": diagram.colors[edge.source]})
        if edge.safety:
            attrs.update({"color": SAFETY_COLOR, "fontcolor": SAFETY_COLOR, "style": "dashed"})
        if edge.back:
            # Loops back run under the row of phases, leaving the top for the forward path.
            attrs["constraint"] = "false"
        g.edge(edge.source, edge.dest, **attrs)
    for row in diagram.rows:
        with g.subgraph() as same:
            same.attr(rank="same")
            for node_id in row:
                same.node(node_id)
    if diagram.order:
        # An invisible chain holds the phases left to right in the order the mission is
        # written, however the transitions loop back.
        with g.subgraph(name="order") as chain:
            chain.attr("edge", style="invis", weight="20")
            for a, b in zip(diagram.order, diagram.order[1:], strict=False):
                chain.edge(a, b)
    return str(g.source)


def source_digest(dot: str) -> str:
    """A short, stable fingerprint of DOT source (written into rendered SVGs)."""
    return hashlib.sha256(dot.encode("utf-8")).hexdigest()[:16]


def render(dot: str, fmt: str) -> bytes:
    """Render DOT to ``svg``, ``png`` or ``pdf`` with Graphviz's ``dot``.

    An SVG carries a comment with :func:`source_digest` of the DOT it was drawn from, so a
    committed diagram can be checked against the mission without depending on the Graphviz
    version that drew it.

    Raises:
        GraphvizMissing: ``dot`` is not installed.
        RuntimeError: ``dot`` failed (its message is included).
    """
    import graphviz

    try:
        out: bytes = graphviz.Source(dot).pipe(format=fmt, engine="dot")
    except graphviz.ExecutableNotFound as exc:
        raise GraphvizMissing(f"rendering {fmt.upper()} needs Graphviz's dot, which is not "
                              "installed") from exc
    except graphviz.CalledProcessError as exc:
        raise RuntimeError(f"dot failed: {exc.stderr!r}") from exc
    if fmt == "svg":
        marker = f"<!-- alligatr source digest: {source_digest(dot)} -->\n".encode()
        head, sep, rest = out.partition(b"<svg")
        out = head + marker + sep + rest
    return out


def svg_digest(svg: bytes | str) -> str | None:
    """The source digest a rendered SVG carries, or None."""
    text = svg.decode("utf-8", "replace") if isinstance(svg, bytes) else svg
    key = "<!-- alligatr source digest: "
    start = text.find(key)
    if start < 0:
        return None
    return text[start + len(key):text.find(" -->", start)]


# ---------------------------------------------------------------------------------------------
# Mermaid


_MERMAID_CODES = {"#": "#35;", "<": "#lt;", ">": "#gt;", ":": "#58;", ";": "#59;",
                  '"': "#quot;"}


def _mermaid_text(text: str) -> str:
    # Mermaid's entity codes, in one pass: its parser treats < > : ; # " as syntax.
    return re.sub(r'[#<>:;"]', lambda m: _MERMAID_CODES[m.group(0)], text)


def _mermaid_id(node_id: str) -> str:
    return node_id.replace(":", "_").replace("-", "_")


def to_mermaid(diagram: Diagram) -> str:
    """The diagram as a Mermaid ``stateDiagram-v2`` (GitHub renders it in Markdown)."""
    lines = ["stateDiagram-v2", f"    direction {diagram.direction}"]
    ids = {n.id: ("[*]" if n.kind == "initial" else _mermaid_id(n.id)) for n in diagram.nodes}
    for n in diagram.nodes:
        if n.kind == "initial":
            continue
        title = _mermaid_text(" · ".join((n.title, *n.lines)))
        lines.append(f'    state "{title}" as {ids[n.id]}')
    finals = [n for n in diagram.nodes if n.final and n.kind == "phase"]
    for e in diagram.edges:
        label = _mermaid_text(" / ".join(e.label))
        arrow = f"    {ids[e.source]} --> {ids[e.dest]}"
        lines.append(f"{arrow} : {label}" if label else arrow)
    for n in finals:
        lines.append(f"    {ids[n.id]} --> [*]")
    safety = [ids[n.id] for n in diagram.nodes if n.safety]
    if safety:
        lines.append(f"    classDef safety fill:{RULE_FILL},stroke:{SAFETY_COLOR},"
                     f"color:{SAFETY_COLOR},stroke-dasharray:4 3")
        lines.append(f"    class {','.join(safety)} safety")
    highlighted = [ids[n.id] for n in diagram.nodes if n.highlight]
    if highlighted:
        lines.append(f"    classDef current fill:{HIGHLIGHT_FILL},stroke-width:3px")
        lines.append(f"    class {','.join(highlighted)} current")
    return "\n".join(lines) + "\n"
