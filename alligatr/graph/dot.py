"""The DOT backend: a :class:`~alligatr.graph.model.Diagram` in Graphviz's DOT, and images of it.

:func:`to_dot` writes the DOT text (with the ``graphviz`` package, which only writes text and
needs no Graphviz installed), :func:`render` turns it into SVG, PNG or PDF with Graphviz's
``dot``, and :func:`source_digest` / :func:`svg_digest` tie a rendered SVG to the DOT it was
drawn from. The only importer of the ``graphviz`` package: without it (a missing backend, as
the ``transitions`` library treats its diagram backends) a warning is logged on the
``alligatr.graph`` logger and :mod:`alligatr.graph.dotsource` writes the same DOT, byte for byte,
and runs ``dot`` itself.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import math
import re
from html import escape
from typing import Any

from alligatr.errors import GraphvizMissing
from alligatr.graph import dotsource
from alligatr.graph.model import (
    FINAL_FILL,
    HIGHLIGHT_FILL,
    PHASE_FILL,
    RULE_FILL,
    SAFETY_COLOR,
    Diagram,
    Node,
)

GUARD_WIDTH = 24  # characters per line of a guard label

LOGGER = logging.getLogger("alligatr.graph")
# A library's logger: silent unless the application configures logging (no last-resort
# output on stderr, which would change what the commands print).
LOGGER.addHandler(logging.NullHandler())


@functools.cache
def _warn_fallback() -> None:
    """Say, once per process, that the ``graphviz`` package is missing and what replaces it."""
    LOGGER.warning("the graphviz Python package is not importable: alligatr writes the DOT "
                   "text and runs Graphviz's dot itself (pip install graphviz to use it)")


def _digraph_class() -> Any:
    """``graphviz.Digraph``, or, without the package, :class:`dotsource.Digraph` (logged)."""
    try:
        import graphviz
    except ImportError:
        _warn_fallback()
        return dotsource.Digraph
    return graphviz.Digraph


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
    g = _digraph_class()(name="mission", comment=diagram.title)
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
            if node.id in diagram.fills:
                attrs["fillcolor"] = diagram.fills[node.id]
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
        if edge.taken is not None:  # a flight's: thicker the more it was taken, dotted never
            attrs["penwidth"] = f"{1.0 + 1.5 * math.log2(1 + edge.taken):.2f}"
            if edge.taken == 0:
                attrs["style"] = "dotted"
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
    version that drew it. Without the ``graphviz`` package, ``dot`` is run directly
    (:func:`alligatr.graph.dotsource.pipe`), to the same bytes.

    Raises:
        GraphvizMissing: ``dot`` is not installed.
        RuntimeError: ``dot`` failed (its message is included).
    """
    try:
        import graphviz
    except ImportError:
        _warn_fallback()
        out = dotsource.pipe(dot, fmt)
    else:
        try:
            out = graphviz.Source(dot).pipe(format=fmt, engine="dot")
        except graphviz.ExecutableNotFound as exc:
            raise GraphvizMissing(dotsource.missing_message(fmt)) from exc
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
