"""Write the generated reference pages of ``docs/``, or check that they are current.

Usage: ``python -m alligatr.docgen [--check] [DOCS_DIR]``. With ``--check`` nothing is written;
the exit code is 1 if any page differs from what the code generates. The test suite runs the
check, so a change to the catalogue, the schema, the codes or a built-in plugin that is not
followed by a regeneration fails CI.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import json
import re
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


#: The flight-format page's example: a whole flight read with the ``mcap`` package alone.
#: ``tests/unit/test_docs_examples.py`` runs it on a recorded flight.
FLIGHT_EXAMPLE = """\
import json
import sys

from mcap.reader import make_reader

with open(sys.argv[1], "rb") as f:  # python read_flight.py flights/alligatr-....mcap
    for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
        record = json.loads(message.data)  # file order: the order recorded (sequence)
        if channel.topic == "/flight/start":
            print(record["mission"]["name"], "started", record["started_utc"])
        elif channel.topic == "/transition":
            print(f"{message.log_time / 1e9:6.1f} s", record["source"], "->", record["dest"])
        elif channel.topic == "/flight/end":
            print("phases:", " -> ".join(record["phases"]))
"""

#: ... and a flight cut short (no summary, no footer, a torn last chunk), front to back.
CUT_SHORT_EXAMPLE = """\
import json
import struct
import sys

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader

reached = []
with open(sys.argv[1], "rb") as f:
    try:  # front to back: every whole chunk, then an error where the file was cut
        for _, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
            if channel.topic == "/transition":
                reached.append(json.loads(message.data)["dest"])
    except (McapError, struct.error) as exc:
        print("cut short:", type(exc).__name__)
print("phases reached:", " -> ".join(reached))
"""

#: What a unit suffix of a field's name says, for fields nothing else describes.
_UNITS = {"_m": "metres", "_s": "seconds", "_rad": "radians", "_mps": "metres per second",
          "_px": "pixels", "_m2": "square metres", "_deg": "degrees"}

#: The class each record (or a part of one, by its dotted path) is written from, whose
#: docstring's Attributes describe the fields its schema leaves undescribed. A nested object
#: whose schema's description names its class, ``(alligatr.api.Detection)``, needs no entry.
_RECORD_CLASSES = {
    "/camera model": "alligatr.perception.camera:CameraModel",
    "/tick": "alligatr.engine.core:Decision",
    "/tick proposal": "alligatr.mission.model:Transition",
    "/tick changes[]": "alligatr.engine.core:Change",
    "/transition": "alligatr.engine.core:Change",
    "/operator": "alligatr.operator:Record",
    "/flight/end": "alligatr.flightdata.package:FlightEnd",
}


def _sentence(text: str) -> str:
    """A description as a sentence: capitalized, with its full stop."""
    text = " ".join(text.split())
    if not text:
        return ""
    if not re.match(r"\w+ or ", text):  # a list of values (jpeg or png) keeps its case
        text = text[0].upper() + text[1:]
    return text if text.endswith(".") else text + "."


def _markdown(text: str) -> str:
    """Docstring markup (``code``, :attr:`name`) as Markdown."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text).replace("``", "`")
    return re.sub(r"\bNone\b", "null", text)  # as the record writes it


def _attributes(target: str) -> dict[str, str]:
    """A class's fields as its docstring's Attributes section describes them.

    ``target`` is ``module:Class``; ``x_m, y_m: text`` describes both names.
    """
    module, _, name = target.partition(":")
    doc = inspect.getdoc(getattr(importlib.import_module(module), name)) or ""
    section = doc.partition("\nAttributes:\n")[2]
    out: dict[str, str] = {}
    names: list[str] = []
    for line in section.splitlines():
        if not line.strip():
            break
        entry = re.match(r"    ([A-Za-z_][\w, ]*): (.*)", line)
        if entry and not line.startswith("     "):
            names = [n.strip() for n in entry.group(1).split(",")]
            for n in names:
                out[n] = entry.group(2).strip()
        elif names:
            for n in names:
                out[n] += " " + line.strip()
    return {n: _markdown(text) for n, text in out.items()}


def _schema_type(node: Mapping[str, Any], *, inner: bool = False) -> str:
    """A JSON Schema node's type, in words: ``number or null``, ``array of integer``.

    With ``inner`` (an array's items, an object's values), a choice is in parentheses.
    """
    if "const" in node:
        return f"`{json.dumps(node['const'])}`"
    kind = node.get("type", "any")
    if "anyOf" in node or isinstance(kind, list):
        options = ([_schema_type(n, inner=True) for n in node["anyOf"]] if "anyOf" in node
                   else [str(k) for k in kind])
        if len(options) == 1:
            return options[0]
        text = ", ".join(options[:-1]) + " or " + options[-1]
        return f"({text})" if inner else text
    if kind == "array":
        items = node.get("items")
        return "array" if items is None else f"array of {_schema_type(items, inner=True)}"
    if kind == "object" and isinstance(node.get("additionalProperties"), Mapping):
        return f"object {{name: {_schema_type(node['additionalProperties'], inner=True)}}}"
    if kind == "string" and node.get("contentEncoding"):
        return f"string ({node['contentEncoding']})"
    return str(kind)


def _object_of(node: Mapping[str, Any]) -> Mapping[str, Any] | None:
    """The object schema with properties that ``node`` is (or may be, with anyOf), or None."""
    for option in (node, *node.get("anyOf", ())):
        if option.get("type") == "object" and "properties" in option:
            return option
    return None


def _class_named(node: Mapping[str, Any] | None, path: str) -> dict[str, str]:
    """The field descriptions of the class ``node`` (at ``path``) is written from, if known."""
    target = _RECORD_CLASSES.get(path)
    if target is None and node is not None:
        named = re.search(r"\((alligatr(?:\.\w+)+)\.(\w+)\)", str(node.get("description", "")))
        target = f"{named.group(1)}:{named.group(2)}" if named else None
    return _attributes(target) if target else {}


def _description(name: str, node: Mapping[str, Any], documented: Mapping[str, str]) -> str:
    """A field's description: its schema's, else its class's docstring's, else its unit."""
    options = (*node.get("anyOf", ()), node.get("items") or {})
    text = str(node.get("description") or "") or next(
        (str(o["description"]) for o in options if o.get("description")), "")
    values = node.get("additionalProperties")
    if isinstance(values, Mapping) and values.get("description"):
        text = f"{text}; each {values['description']}" if text else str(values["description"])
    text = text or documented.get(name, "")
    if not text:
        return next((unit for suffix, unit in _UNITS.items() if name.endswith(suffix)), "")
    return _sentence(text)


def _field_rows(node: Mapping[str, Any], path: str,
                prefix: str = "") -> list[tuple[str, str, str]]:
    """Every field of an object schema as (dotted name, type, description), in order.

    Nested objects are walked with dotted names, and the objects an array holds with ``[]``
    (``sightings[].detections[].u_px``); an array of arrays is told by its type alone.
    ``path`` is the channel and the prefix (``/tick changes[]``), for :data:`_RECORD_CLASSES`.
    """
    rows = []
    documented = _class_named(node, path)
    required = set(node.get("required", ()))
    topic = path.split(" ")[0]
    for name, sub in node.get("properties", {}).items():
        full = f"{prefix}{name}"
        kind = _schema_type(sub)
        if name not in required:
            kind += ", may be absent"
        rows.append((full, kind, _description(name, sub, documented)))
        inner = _object_of(sub)
        if inner is None and sub.get("type") == "array":
            inner, full = _object_of(sub.get("items") or {}), f"{full}[]"
        if inner is not None:
            rows += _field_rows(inner, f"{topic} {full}", f"{full}.")
    return rows


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _channels() -> list[tuple[str, str, Mapping[str, Any]]]:
    """Every channel a flight file has, the writer's dropout channel too.

    Each as (topic, schema name, JSON Schema).
    """
    from alligatr.flightdata.format import CHANNELS
    from alligatr.flightdata.writer import DROPOUT, DROPOUT_SCHEMA, DROPOUT_SCHEMA_NAME

    channels = dict(CHANNELS)
    channels.setdefault(DROPOUT, (DROPOUT_SCHEMA_NAME, DROPOUT_SCHEMA))  # as the writer adds it
    return [(topic, name, schema) for topic, (name, schema) in channels.items()]


def flight_format_markdown() -> str:
    """``docs/flight-format.md``: the flight file, for reading one without alligatr."""
    from alligatr.flightdata.format import FORMAT, FORMAT_VERSION
    from alligatr.flightdata.writer import DROPOUT

    channels = _channels()
    lines = [reference.GENERATED.rstrip(), "", "# The flight file", "",
             "Every `alligatr-fsm run` records its flight in one file (when, where and what "
             "else it writes: [flights.md](flights.md)). This page is what a person or a "
             "program needs to read one without alligatr: the container, the clocks, the "
             "numbering, what a crash leaves, and every channel with its fields. It is "
             "generated from the channel catalogue the recorder writes with "
             "(`alligatr/flightdata/format.py`'s `CHANNELS`, and the writer's dropout "
             "channel), so it is the format the code writes.", "",
             "## The container", "",
             "A flight file is an [MCAP](https://mcap.dev) file, the container of ROS 2 "
             "bags: chunked, each chunk compressed with lz4 and carrying a CRC, and, when "
             "the recorder closed it, a summary (chunk and message indexes, statistics) and "
             "a footer. Each channel (a topic, such as `/tick`) has a schema whose encoding "
             "is `jsonschema`: the schema's data is a JSON Schema, the ones below. Each "
             "message is one JSON object in UTF-8 (`message_encoding: json`), written "
             "compact.", "",
             "Open one with:", "",
             "- the `mcap` Python package (`pip install mcap`, which brings zstandard and "
             "lz4): the examples below use nothing else;",
             "- the `mcap` command-line tool (`mcap info FLIGHT.mcap` for the channels, "
             "counts and time span; `mcap cat FLIGHT.mcap --json` for the messages);",
             "- [Foxglove](https://foxglove.dev), which plots any JSON field over time and "
             "shows `/frame` (recorded with `--record-frames`), whose schema is Foxglove's "
             "own `foxglove.CompressedImage`, in its Image panel.", "",
             "### Why MCAP, not SQLite", "",
             "The issue allowed either. MCAP is what the robotics field's tools open as it "
             "is: it is ROS 2's bag format, and Foxglove and the `mcap` tools read it, with "
             "the schema of every channel carried in the file, so a flight can be looked at "
             "without alligatr and without a schema of ours to install. And its layout suits "
             "a recorder that must survive a crash: it is append-only, written chunk after "
             "chunk with a CRC each, so a killed run leaves every chunk before the last "
             "whole and checkable, and the torn one is recognized and skipped. SQLite would "
             "be crash-safe too, through its journal or write-ahead log (a second file that "
             "must travel with the database until it is checkpointed) and a transaction per "
             "sync, but its tables mean nothing to the tools that plot flights.", "",
             "## The clocks", "",
             "Every message's `log_time` (and `publish_time`, the same) is its time on the "
             "run's clock, in integer nanoseconds: on a simulated flight the simulated time "
             "from the start (0); on a live flight the autopilot's clock since its boot (its "
             "`time_boot_ms`), the clock of the autopilot's own log. The JSON fields "
             "`time_s` and `tick_s` are the same times in seconds, exactly as the run had "
             "them; `log_time` is the record's `time_s` (or `tick_s`) rounded to the "
             "nanosecond. The wall "
             "clock "
             "appears once: `/flight/start`'s `started_utc` (UTC, ISO 8601, to the second), "
             "and `/flight/start` itself is at `log_time` 0.", "",
             "A record is at the time of the planner tick that made it, but for a `/frame` "
             "(at its frame's time); the times inside a record are its own (a sighting's "
             "`time_s` is its frame's, before the tick that placed it). Sort by `sequence` "
             "for the order the records were made in (the file's), by `log_time` for their "
             "time.", "",
             "## Sequence numbers", "",
             "Every message's `sequence` is one counter across all the channels, from 1, in "
             "the order the run made the records, and the file holds them in that order. A "
             "number missing from the file is either explained by a "
             f"[`{DROPOUT}`](#recorderdropout) record, whose `first_sequence` to "
             "`last_sequence` span covers it (the recorder's queue was full, or a record "
             "could not be written as JSON: then the dropout record takes the record's own "
             "number), or else it is a loss: a chunk that was torn or damaged. alligatr's "
             "reader warns of every gap no dropout record explains. A resumed flight's file "
             "counts from 1 again; its `/flight/start` names the flight it resumes and that "
             "file's last sequence number.", "",
             "## Syncing, and what a crash leaves", "",
             "The recorder writes on a thread of its own and never holds up the run: a full "
             "queue (8,192 records) drops records, counts them and tells them in a dropout "
             "record as soon as there is room. The writer ends the chunk in progress, "
             "flushes and fsyncs at least every 250 ms (of the wall clock) while anything is "
             "unsynced, and at once after a safety event: the first record, a safety "
             "transition, a fault, an operator's command, a vehicle's event, and the last "
             "record. So a `kill -9` or a power cut loses at most the last 250 ms of "
             "records, and a safety event is on the disk as soon as the writer has it, not "
             "up to 250 ms later. Each sync ends a chunk: a live flight's file has about "
             "four chunks a second. The schemas and channels are written right after the "
             "header, "
             "outside any chunk, and again in the first chunk (identical records, as MCAP "
             "allows), so a damaged first chunk leaves the rest decodable.", "",
             "A flight cut short (killed, power lost, disk full) has no summary and no "
             "footer, and perhaps a torn last chunk or zeros after it. alligatr's reader "
             "(`package`, `replay`, `run --resume`) reads it front to back and skips the "
             "torn chunk with a warning. Without alligatr, read it front to back too (the "
             "second example below); `make_reader` on a file looks for the summary first and "
             "refuses such a file.", "",
             "## Numbers and units", "",
             "A number that is not finite (infinity, NaN) is written as `null`: that is why "
             "most numeric fields are `number or null`. A float is written as its shortest "
             "repr, which reads back to the same float, so a replay sees exactly what the "
             "flight saw. Units are in the names: `_m` metres, `_s` seconds, `_rad` radians, "
             "`_mps` metres per second, `_px` pixels, `_m2` square metres, `_deg` degrees. "
             "Positions are in the field frame: x east, y north, z up from the pad's ground, "
             "from the field's south-west corner.", "",
             "## Versions", "",
             f"`/flight/start`'s `format` is `\"{FORMAT}\"` and its `version` "
             f"{FORMAT_VERSION}. The version changes only when a record changes meaning: a "
             "field renamed, removed or retyped, a unit or a frame changed. New channels and "
             "new fields are added without a new version, so a reader must ignore the "
             "channels and fields it does not know. alligatr reads its own version only: "
             "`package`, `replay` and `run --resume` refuse another, naming the alligatr to "
             "use.", "",
             "## Reading a flight with Python", "",
             "With the `mcap` package alone, a whole flight: its mission, each phase change "
             "and the phases it flew (`python read_flight.py FLIGHT.mcap`):", "",
             "```python", FLIGHT_EXAMPLE.rstrip(), "```", "",
             "A flight cut short, front to back, up to where the file was cut:", "",
             "```python", CUT_SHORT_EXAMPLE.rstrip(), "```", "",
             "Both run in the test suite against a flight recorded by `alligatr-fsm run` "
             "(`tests/unit/test_docs_examples.py`).", "",
             "## The channels", "",
             "| channel | schema | what |", "|---|---|---|"]
    for topic, name, schema in channels:
        anchor = topic.strip("/").replace("/", "")
        lines.append(f"| [`{topic}`](#{anchor}) | `{name}` | "
                     f"{_cell(_sentence(str(schema.get('description', ''))))} |")
    lines.append("")
    for topic, name, schema in channels:
        lines += [f"### {topic}", "", f"Schema `{name}`. "
                  f"{_sentence(str(schema.get('description', '')))}", "",
                  "| field | type | description |", "|---|---|---|"]
        for field, kind, text in _field_rows(schema, topic):
            lines.append(f"| `{field}` | {_cell(kind)} | {_cell(text)} |")
        lines.append("")
    return "\n".join(lines)


PAGES: dict[str, Callable[[], str]] = {
    "layout.md": layout_markdown,
    "flight-format.md": flight_format_markdown,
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
