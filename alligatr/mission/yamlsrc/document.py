"""Parsing one document: the composed node graph built into plain data with its source map.

The builder refuses what a mission file has no use for and what an attacker would try:
duplicate keys, tags beyond YAML's core schema, aliases that expand past :data:`MAX_NODES`,
recursive aliases.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml

from alligatr.errors import Diagnostic, Related, Span
from alligatr.mission.yamlsrc.compose import MAX_DEPTH, TooDeep, compose_all
from alligatr.mission.yamlsrc.files import MAX_FILE_BYTES
from alligatr.mission.yamlsrc.positions import Lines, Path_, SourceMap

# Nodes one document may expand to once aliases are followed; the reference mission has
# about 400, so this leaves room for large missions and none for an expansion attack.
MAX_NODES = 20_000

# Plain words PyYAML reads as booleans (YAML 1.1), with the spelling that says so.
_WORD_BOOLEANS = {"yes": "true", "on": "true", "no": "false", "off": "false"}

_CORE_TAGS = {
    "tag:yaml.org,2002:str",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:null",
    "tag:yaml.org,2002:seq",
    "tag:yaml.org,2002:map",
    "tag:yaml.org,2002:timestamp",  # kept as the text written
    "tag:yaml.org,2002:merge",
}


@dataclass
class Document:
    """A parsed mission file: its data, its source map and the problems found reading it."""

    data: Any
    source: SourceMap
    diagnostics: list[Diagnostic]


class _Limit(Exception):
    def __init__(self, diagnostic: Diagnostic) -> None:
        self.diagnostic = diagnostic


def _too_deep(span: Span) -> Diagnostic:
    return Diagnostic("E005", "error", f"YAML nesting is too deep: this value is at level "
                      f"{MAX_DEPTH + 1}", span, f"mission files nest at most {MAX_DEPTH} levels")


def parse(text: str, file: str) -> Document:
    """Parse one YAML document into plain data with positions.

    Never raises for bad input: every problem becomes a diagnostic, and ``data`` is None when
    the document could not be read at all.
    """
    source = SourceMap(file, text=text)
    diags: list[Diagnostic] = []
    lines = Lines(file, text)
    if len(text.encode("utf-8")) > MAX_FILE_BYTES:
        diags.append(Diagnostic("E002", "error", "document is larger than 1 MiB", Span(file, 1, 1),
                                "mission files are small; check what was pasted in"))
        return Document(None, source, diags)
    try:
        nodes = list(compose_all(text))
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = lines.position(mark.index) if mark else (1, 1)
        problem = exc.problem or exc.context or "invalid YAML"
        context = f" ({exc.context})" if exc.context and exc.problem else ""
        diags.append(Diagnostic("E004", "error", f"YAML syntax: {problem}{context}",
                                Span(file, line, col), _syntax_hint(problem)))
        return Document(None, source, diags)
    except yaml.reader.ReaderError as exc:  # a character YAML does not allow
        line, col = lines.position(exc.position)
        char = exc.character if isinstance(exc.character, str) else chr(exc.character)
        diags.append(Diagnostic("E004", "error", f"character U+{ord(char):04X} is not allowed "
                                "in YAML", Span(file, line, col),
                                "remove it; it is a control character, invisible in most "
                                "editors"))
        return Document(None, source, diags)
    except yaml.YAMLError as exc:
        diags.append(Diagnostic("E004", "error", "YAML syntax: " + " ".join(str(exc).split()),
                                Span(file, 1, 1), "check the file is YAML"))
        return Document(None, source, diags)
    except TooDeep as deep:
        diags.append(_too_deep(lines.at(deep.index)))
        return Document(None, source, diags)
    if not nodes:
        diags.append(Diagnostic("E006", "error", "file is empty", Span(file, 1, 1),
                                "start from missions/alligatr.yaml"))
        return Document(None, source, diags)
    if len(nodes) > 1:
        diags.append(Diagnostic("E006", "error", "file holds more than one YAML document",
                                lines.span(nodes[1]), "put one mission in each file"))
        return Document(None, source, diags)
    builder = _Builder(lines, source, diags)
    try:
        data = builder.build(nodes[0], (), 0, (), -1)
    except _Limit as limit:
        diags.append(limit.diagnostic)
        return Document(None, source, diags)
    if data is None and not diags:
        diags.append(Diagnostic("E006", "error", "file holds an empty document",
                                Span(file, 1, 1), "start from missions/alligatr.yaml"))
    return Document(data, source, diags)


def _syntax_hint(problem: str) -> str:
    if "mapping values are not allowed" in problem:
        return "a value holding ': ' must be quoted, for example when: 'a: b'"
    if "tab" in problem or "'\\t'" in problem:
        return "indent with spaces, not tabs"
    if ("found character" in problem and "'@'" in problem) or "'`'" in problem:
        return "quote values that start with @ or `"
    if "expected ',' or ']'" in problem or "expected ',' or '}'" in problem:
        return "a comma inside [...] or {...} ends the value; quote it or use block style"
    return "check the indentation and quoting around this place"


class _Builder:
    """Turns a composed node graph into plain data, checking limits and recording spans."""

    def __init__(self, lines: Lines, source: SourceMap, diags: list[Diagnostic]) -> None:
        self.file = lines.file
        self.lines = lines
        self.source = source
        self.diags = diags
        self.count = 0
        # Aliases followed: a node object reached a second time (an alias or a merge).
        self.aliases = 0
        # The enclosing collection's start for each node, from where it is written (its first
        # visit): an alias elsewhere must not change how its anchor's text is read.
        self.parents: dict[int, int] = {}
        self.constructor = yaml.SafeLoader("")  # only its scalar constructors are used

    def build(self, node: yaml.Node, path: Path_, depth: int, stack: tuple[int, ...],
              parent: int) -> Any:
        """The plain data of ``node``, found at ``path`` in a collection starting at ``parent``.

        ``parent`` is the start index of the enclosing collection (-1 at the top): it sets
        the indentation of a block scalar, which :meth:`SourceMap.char_span` needs.
        """
        if id(node) in self.parents:
            self.aliases += 1
        parent = self.parents.setdefault(id(node), parent)
        self.count += 1
        if self.count > MAX_NODES:
            if self.aliases:
                raise _Limit(Diagnostic(
                    "E005", "error",
                    f"document expands to more than {MAX_NODES} nodes (aliases are followed)",
                    self.lines.span(node),
                    "YAML aliases (*name) may not multiply the document; write the values out"))
            raise _Limit(Diagnostic(
                "E005", "error", f"document has more than {MAX_NODES} nodes",
                self.lines.span(node),
                "mission files are small (the reference mission has about 400 nodes); check "
                "what was pasted in"))
        if depth > MAX_DEPTH:  # through aliases or merges; _Loader bounds what is written
            raise _Limit(_too_deep(self.lines.span(node)))
        if id(node) in stack:
            raise _Limit(Diagnostic("E005", "error", "recursive YAML alias",
                                    self.lines.span(node),
                                    "an alias may not refer to a node that contains it"))
        span = self.lines.span(node)
        # The first place a path is seen wins: an alias must not move its anchor's position.
        self.source.values.setdefault(path, span)
        self.source.ranges.setdefault(path, (node.start_mark.index, node.end_mark.index))
        if node.tag not in _CORE_TAGS:
            hint = "mission files use plain YAML values; remove the tag"
            if node.tag.startswith("!") and not node.tag.startswith("!!"):
                hint = ("'!' starts a YAML tag; to negate a guard write not (for example "
                        f"when: not {node.tag[1:] or '...'}), or quote the value")
            self.diags.append(Diagnostic(
                "E007", "error", f"YAML tag {_short_tag(node.tag)} is not allowed", span, hint))
            return None
        if isinstance(node, yaml.ScalarNode):
            style = node.style if isinstance(node.style, str) else ""
            if style:
                self.source.styles.setdefault(path, style)
            self.source.scalars.setdefault(path, (node.value, style, parent))
            if node.tag == "tag:yaml.org,2002:timestamp":
                return node.value
            if node.tag == "tag:yaml.org,2002:bool" and node.value.lower() in _WORD_BOOLEANS:
                # YAML 1.1 reads these as booleans and YAML 1.2 as text: either way a reader
                # of the file cannot tell what was meant.
                meant = _WORD_BOOLEANS[node.value.lower()]
                self.diags.append(Diagnostic(
                    "E010", "error", f"{node.value!r} is ambiguous: YAML 1.1 reads it as "
                    f"{meant}, YAML 1.2 as the word {node.value!r}", span,
                    f"write {meant} for a condition, or '{node.value}' in quotes for the word"))
                return meant == "true"
            try:
                return self.constructor.construct_object(node, deep=True)
            except (yaml.YAMLError, ValueError, OverflowError):
                return node.value
        inner = (*stack, id(node))
        if isinstance(node, yaml.SequenceNode):
            here = node.start_mark.index
            return [self.build(item, (*path, i), depth + 1, inner, here)
                    for i, item in enumerate(node.value)]
        assert isinstance(node, yaml.MappingNode)
        out: dict[Any, Any] = {}
        key_spans: dict[Any, Span] = {}
        merged: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                self._merge(value_node, path, depth, inner, merged, node.start_mark.index)
                continue
            if not isinstance(key_node, yaml.ScalarNode):
                self.diags.append(Diagnostic(
                    "E008", "error", "mapping keys must be plain words",
                    self.lines.span(key_node), "write the key as text, such as name:"))
                continue
            if key_node.tag not in _CORE_TAGS:
                self.diags.append(Diagnostic(
                    "E007", "error", f"YAML tag {_short_tag(key_node.tag)} is not allowed",
                    self.lines.span(key_node),
                    "mission files use plain YAML values; remove the tag"))
            # Keys are kept as written: `1:` and `yes:` are the words "1" and "yes".
            key = key_node.value
            kspan = self.lines.span(key_node)
            if key in key_spans:
                where = ".".join(str(p) for p in path)
                what = "phase" if path == ("phases",) else "key"
                self.diags.append(Diagnostic(
                    "E009", "error", f"duplicate {what} {key!r}" + (f" in {where}" if where
                                                                   and what == "key" else ""),
                    kspan,
                    f"each {what} may be defined once; YAML would silently keep the last, so "
                    "remove or rename one",
                    (Related(key_spans[key], f"{key!r} first defined here"),)))
                continue
            key_spans[key] = kspan
            self.source.keys.setdefault((*path, key), kspan)
            out[key] = self.build(value_node, (*path, key), depth + 1, inner,
                                  node.start_mark.index)
        for k, v in merged.items():
            out.setdefault(k, v)
        return out

    def _merge(self, node: yaml.Node, path: Path_, depth: int, stack: tuple[int, ...],
               into: dict[Any, Any], parent: int) -> None:
        sources = node.value if isinstance(node, yaml.SequenceNode) else [node]
        for src in sources:
            value = self.build(src, (*path, "\0merge"), depth + 1, stack, parent)
            if not isinstance(value, dict):
                self.diags.append(Diagnostic("E008", "error", "'<<' merges only mappings",
                                             self.lines.span(src),
                                             "write <<: *anchor where the anchor is a mapping"))
                continue
            for k, v in value.items():
                into.setdefault(k, v)


def _short_tag(tag: str) -> str:
    prefix = "tag:yaml.org,2002:"
    return "!!" + tag[len(prefix):] if tag.startswith(prefix) else tag
