"""Diagrams of a mission, drawn from the same model the engine runs.

A :class:`Diagram` is plain data built from the loaded mission, never from the YAML: a
diagram cannot disagree with the mission the engine would fly. Backends write it out, each in
a module of its own, as the ``transitions`` library keeps its diagram backends; a backend whose
package is missing logs a warning (logger ``alligatr.graph``) and falls back.

Modules:
    model: the diagram model, :func:`mission_diagram` and :func:`phase_diagram` (no
        third-party import).
    dot: DOT text (:func:`to_dot`), images with Graphviz's ``dot`` (:func:`render`) and
        source digests; the only importer of the ``graphviz`` package.
    dotsource: the same DOT written, and ``dot`` run, by alligatr itself, when the ``graphviz``
        package is not importable.
    mermaid: Mermaid's ``stateDiagram-v2`` (:func:`to_mermaid`).
"""

from alligatr.errors import GraphvizMissing
from alligatr.graph.dot import GUARD_WIDTH, render, source_digest, svg_digest, to_dot
from alligatr.graph.mermaid import to_mermaid
from alligatr.graph.model import (
    FINAL_FILL,
    HEAT,
    HIGHLIGHT_FILL,
    INITIAL_NODE,
    PHASE_COLORS,
    PHASE_FILL,
    RULE_FILL,
    SAFETY_COLOR,
    Diagram,
    Edge,
    Node,
    flight_diagram,
    mission_diagram,
    phase_diagram,
    phase_lines,
)

__all__ = [
    "FINAL_FILL",
    "GUARD_WIDTH",
    "HEAT",
    "HIGHLIGHT_FILL",
    "INITIAL_NODE",
    "PHASE_COLORS",
    "PHASE_FILL",
    "RULE_FILL",
    "SAFETY_COLOR",
    "Diagram",
    "Edge",
    "GraphvizMissing",
    "Node",
    "flight_diagram",
    "mission_diagram",
    "phase_diagram",
    "phase_lines",
    "render",
    "source_digest",
    "svg_digest",
    "to_dot",
    "to_mermaid",
]
