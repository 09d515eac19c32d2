"""Write the generated reference pages of ``docs/``, or check that they are current.

Usage: ``python -m alligatr.docgen [--check] [DOCS_DIR]``. With ``--check`` nothing is written;
the exit code is 1 if any page differs from what the code generates. The test suite runs the
check, so a change to the catalogue, the schema, the codes or a built-in plugin that is not
followed by a regeneration fails CI.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from alligatr import graph
from alligatr.mission import reference
from alligatr.mission.model import Mission
from alligatr.mission.schema import range_text
from alligatr.registry import KINDS, Registry


def _plugin_kind(node: Mapping[str, Any]) -> str:
    if "x-quantity" in node:
        return str(node["x-quantity"])
    if "enum" in node:
        return " \\| ".join(f"`{v}`" for v in node["enum"])
    return str(node.get("type", "any")).replace("string", "text")


def plugins_markdown(registry: Registry | None = None) -> str:
    """``docs/motions.md``: every plugin alligatr ships, with its parameters."""
    registry = registry if registry is not None else Registry()
    lines = [reference.GENERATED.rstrip(), "", "# Built-in plugins", "",
             "Found through entry points like any other plugin; the name is the one a mission "
             "uses. Parameters are written with units in the mission file and reach the plugin "
             "in SI units.", ""]
    for kind in KINDS:
        infos = [i for offers in registry.available(kind).values() for i in offers
                 if i.distribution == "alligatr"]
        if not infos:
            continue
        lines += [f"## {kind.capitalize()}", ""]
        for info in infos:
            cls = registry.load(info)
            schema = cls.params_schema
            required = set(schema.get("required", []))
            lines += [f"### `{info.name}`", "", str(cls.description), "",
                      "| parameter | kind | required | default | range | meaning |",
                      "|---|---|---|---|---|---|"]
            for name, sub in schema.get("properties", {}).items():
                default = sub.get("default")
                lines.append(f"| `{name}` | {_plugin_kind(sub)} | "
                             f"{'yes' if name in required else ''} | "
                             f"{'' if default is None else f'`{default}`'} | "
                             f"{range_text(sub)} | {sub.get('description', '')} |")
            lines.append("")
    return "\n".join(lines)


REFERENCE_MISSION = Path(__file__).resolve().parents[1] / "missions" / "alligatr.yaml"


def _mission() -> Mission:
    from alligatr.validation import load

    return load(REFERENCE_MISSION)


def diagram_sources(mission: Mission) -> dict[str, str]:
    """The DOT source of each committed diagram, by its path under docs/."""
    sources = {"mission.svg": graph.to_dot(graph.mission_diagram(mission))}
    for name in mission.phases:
        sources[f"phases/{name}.svg"] = graph.to_dot(graph.phase_diagram(mission, name))
    return sources


def diagrams_markdown() -> str:
    """``docs/diagrams.md``: the reference mission's diagrams, and how to make them."""
    mission = _mission()
    lines = [reference.GENERATED.rstrip(), "", "# Diagrams of the reference mission", "",
             "Drawn by `alligatr-fsm graph` from the validated `missions/alligatr.yaml`, the same "
             "model the engine runs, so they cannot disagree with its behaviour. Regenerate "
             "them (with Graphviz installed) with:", "", "```sh", "python -m alligatr.docgen",
             "```", "", "or one at a time, for any mission:", "", "```sh",
             "alligatr-fsm graph missions/alligatr.yaml -o docs/mission.svg",
             "alligatr-fsm graph missions/alligatr.yaml --phase search -o docs/phases/search.svg",
             "alligatr-fsm graph missions/alligatr.yaml --format mermaid",
             "```", "", "## The whole mission", "",
             "Each phase shows its motion primitive and the data it collects; each arrow is "
             "labelled with its place among the phase's transitions and its guard as written, "
             "in the colour of the phase it leaves. The dashed red boxes are the safety rules, "
             "checked before every phase's own transitions (`--expand` draws each of their "
             "edges).", "", "![The mission's state diagram](mission.svg)", "",
             "The same diagram in Mermaid, which GitHub renders:", "", "```mermaid",
             graph.to_mermaid(graph.mission_diagram(mission)).rstrip(), "```", "",
             "## Each phase's conditionals", "",
             "The transitions of one phase in the order the planner checks them: the first "
             "guard that is true is the phase's proposal.", ""]
    for name in mission.phases:
        lines += [f"### {name}", "", f"![Conditionals of {name}](phases/{name}.svg)", ""]
    return "\n".join(lines)


def arducopter_markdown() -> str:
    """``docs/arducopter.md``: what the simulated autopilot does as ArduCopter's source does."""
    from alligatr.sim import arducopter

    def cell(text: str) -> str:
        return text.replace("|", "\\|")
    lines = [reference.GENERATED.rstrip(), "", "# The simulated autopilot and ArduCopter", "",
             "`alligatr-fsm autopilot` (and every MAVLink test) flies against "
             "`alligatr/sim/autopilot/`, whose flight logic (`alligatr/sim/arducopter/`) "
             "follows ArduCopter's source: ArduPilot's master at commit 90700977c5, "
             "ArduCopter 4.7.0-dev. Each row is one behaviour, where ArduCopter's source has it "
             "(files under the ArduPilot repository), and the test that holds the simulation "
             "to it (under `tests/`). Where the simulation and ArduPilot's SITL disagree, SITL "
             "is right: `tests/sitl` flies the same probes against both.", "",
             "| behaviour | ArduCopter file: function | test |", "|---|---|---|"]
    for b in arducopter.BEHAVIOURS:
        path, _, name = b.test.partition("::")
        lines.append(f"| {cell(b.what)} | `{cell(b.source)}` | `{path}`: `{name}` |")
    doc = arducopter.__doc__ or ""
    missing = doc[doc.index("Not reproduced:"):].split("\n\n")[0] if "Not reproduced:" in doc \
        else ""
    if missing:
        lines += ["", " ".join(missing.split())]
    lines += ["", "The parameters it has, with ArduCopter's defaults (`alligatr-fsm autopilot "
              "--param NAME=VALUE` sets one):", "", "| parameter | default |", "|---|---|"]
    lines += [f"| `{name}` | {value:g} |" for name, value in sorted(arducopter.DEFAULTS.items())]
    return "\n".join(lines) + "\n"


def _summary(path: Path) -> str:
    """The first line of a module's docstring ("" for none)."""
    doc = ast.get_docstring(ast.parse(path.read_text("utf-8"))) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def layout_markdown(package: Path | None = None) -> str:
    """``docs/layout.md``: every package and module of alligatr, with what it is for."""
    root = package or Path(__file__).resolve().parent
    lines = ["# Where things live", "",
             "Generated by `python -m alligatr.docgen` from each module's docstring: the first",
             "line of every package and module of `alligatr/`, in the tree's order. The layers",
             "they form, and how a frame and a tick go through them, are in",
             "[architecture.md](architecture.md).", ""]
    for path in sorted(root.rglob("*.py"), key=lambda p: p.relative_to(root).parts):
        rel = path.relative_to(root.parent)
        if path.name == "__main__.py":
            continue
        depth = len(rel.parts) - 2
        if path.name == "__init__.py":
            if depth < 0:
                continue
            name, depth = f"{rel.parent}/", depth - 0
        else:
            name = str(rel)
        indent = "  " * max(depth - (path.name == "__init__.py"), 0)
        lines.append(f"{indent}- `{name}`: {_summary(path)}")
    return "\n".join(lines) + "\n"


PAGES: dict[str, Callable[[], str]] = {
    "layout.md": layout_markdown,
    "arducopter.md": arducopter_markdown,
    "guards.md": reference.guards_markdown,
    "mission-file.md": reference.mission_markdown,
    "diagnostics.md": reference.diagnostics_markdown,
    "motions.md": plugins_markdown,
    "diagrams.md": diagrams_markdown,
}


def stale_pages(docs: Path) -> list[str]:
    """The generated files under ``docs`` that differ from what the code generates now.

    A diagram counts as current when the source digest it carries is that of the DOT the
    mission gives now, whichever Graphviz version drew it; checking needs no Graphviz.
    """
    stale = [name for name, make in PAGES.items()
             if not (docs / name).exists() or (docs / name).read_text("utf-8") != make()]
    for name, dot in diagram_sources(_mission()).items():
        path = docs / name
        if not path.exists() or graph.svg_digest(path.read_bytes()) != graph.source_digest(dot):
            stale.append(name)
    return stale


def main(argv: list[str] | None = None) -> int:
    """Write or check the generated pages; returns the exit code."""
    parser = argparse.ArgumentParser(prog="python -m alligatr.docgen")
    parser.add_argument("docs", nargs="?", default="docs", type=Path)
    parser.add_argument("--check", action="store_true", help="only check; exit 1 if stale")
    args = parser.parse_args(argv)
    if args.check:
        stale = stale_pages(args.docs)
        for name in stale:
            print(f"{args.docs / name} is stale: run python -m alligatr.docgen")
        return 1 if stale else 0
    args.docs.mkdir(parents=True, exist_ok=True)
    for name, make in PAGES.items():
        (args.docs / name).write_text(make(), "utf-8")
        print(f"wrote {args.docs / name}")
    for name, dot in diagram_sources(_mission()).items():
        path = args.docs / name
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            path.write_bytes(graph.render(dot, "svg"))
        except graph.GraphvizMissing as exc:
            print(f"{exc}; {exc.HINT}")
            return 1
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
