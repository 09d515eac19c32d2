"""The Mermaid backend: a :class:`~alligatr.graph.model.Diagram` as a ``stateDiagram-v2``.

Plain text written here, no third-party package: GitHub renders it in Markdown.
"""

from __future__ import annotations

import re

from alligatr.graph.model import HIGHLIGHT_FILL, RULE_FILL, SAFETY_COLOR, Diagram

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
