"""The only YAML reader: plain data plus the line and column of every key and value.

PyYAML's constructors throw positions away, so this module composes the node graph with the
safe loader and builds the data itself. On the way it refuses what a mission file has no use
for and what an attacker would try: duplicate keys (both places are reported), tags beyond
YAML's core schema (``!!python/object`` and friends), aliases that expand past a small bound
(the "billion laughs"), recursive aliases and files larger than :data:`MAX_FILE_BYTES`.
"""

from __future__ import annotations

import bisect
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from alligatr.errors import Diagnostic, Related, Span

MAX_FILE_BYTES = 1 << 20
# Nodes one document may expand to once aliases are followed; the reference mission has
# about 400, so this leaves room for large missions and none for an expansion attack.
MAX_NODES = 20_000
MAX_DEPTH = 64

Path_ = tuple[str | int, ...]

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
class SourceMap:
    """Where each part of a document stands in its file.

    ``values[path]`` is the span of the value at ``path`` (a tuple of mapping keys and sequence
    indices); ``keys[path]`` is the span of the mapping key that introduces it. A scalar's span
    also records its style, so the guard compiler can map a character of the text to a column.
    """

    file: str
    values: dict[Path_, Span] = field(default_factory=dict)
    keys: dict[Path_, Span] = field(default_factory=dict)
    styles: dict[Path_, str] = field(default_factory=dict)

    def value(self, path: Path_) -> Span:
        """The span of the value at ``path``, or of its nearest enclosing value."""
        p = tuple(path)
        while p:
            if p in self.values:
                return self.values[p]
            p = p[:-1]
        return self.values.get((), Span(self.file, 1, 1))

    def key(self, path: Path_) -> Span:
        """The span of the key that introduces ``path``, falling back to its value's span."""
        p = tuple(path)
        if p in self.keys:
            return self.keys[p]
        return self.value(p)


@dataclass
class Document:
    """A parsed mission file: its data, its source map and the problems found reading it."""

    data: Any
    source: SourceMap
    diagnostics: list[Diagnostic]


class _Limit(Exception):
    def __init__(self, diagnostic: Diagnostic) -> None:
        self.diagnostic = diagnostic


class Lines:
    """Line and column of a character offset, counted as editors count them.

    PyYAML also breaks lines at U+0085, U+2028 and U+2029; editors and the Language Server
    Protocol break only at LF, CR LF and CR, so positions are recomputed from the offset.
    """

    _BREAK = re.compile(r"\r\n|\r|\n")

    def __init__(self, file: str, text: str) -> None:
        self.file = file
        self.starts = [0] + [m.end() for m in self._BREAK.finditer(text)]

    def position(self, index: int) -> tuple[int, int]:
        """1-based (line, column) of the character at ``index``."""
        line = bisect.bisect_right(self.starts, index) - 1
        return line + 1, index - self.starts[line] + 1

    def at(self, index: int) -> Span:
        """A span for the single place ``index``."""
        return Span(self.file, *self.position(index))

    def span(self, node: yaml.Node) -> Span:
        """The span of a composed node."""
        line, col = self.position(node.start_mark.index)
        end_line, end_col = self.position(node.end_mark.index)
        return Span(self.file, line, col, end_line, end_col)


def read_file(path: str | Path) -> tuple[str | None, list[Diagnostic]]:
    """Read a mission file's text, refusing what is too large, missing or not UTF-8."""
    name = str(path)
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError as exc:
        return None, [
            Diagnostic(
                "E001",
                "error",
                f"cannot read {name}: {exc.strerror or exc}",
                Span(name, 1, 1),
                "check the path; validate takes mission files such as missions/alligatr.yaml",
            )
        ]
    if p.is_dir():
        return None, [
            Diagnostic("E001", "error", f"{name} is a directory", Span(name, 1, 1),
                       f"name the mission files inside it, such as {name}/*.yaml")
        ]
    if size > MAX_FILE_BYTES:
        return None, [
            Diagnostic(
                "E002",
                "error",
                f"file is {size} bytes; mission files are limited to {MAX_FILE_BYTES} bytes",
                Span(name, 1, 1),
                "a mission this large is almost certainly not a mission file",
            )
        ]
    try:
        raw = p.read_bytes()
    except OSError as exc:
        return None, [
            Diagnostic("E001", "error", f"cannot read {name}: {exc.strerror or exc}",
                       Span(name, 1, 1), "check the file's permissions")
        ]
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        line_start = raw.rfind(b"\n", 0, exc.start) + 1
        col = len(raw[line_start:exc.start].decode("utf-8", errors="replace")) + 1
        return None, [
            Diagnostic("E003", "error", f"byte 0x{raw[exc.start]:02x} is not valid UTF-8",
                       Span(name, line, col), "save the file as UTF-8")
        ]
    return text, []


def parse(text: str, file: str) -> Document:
    """Parse one YAML document into plain data with positions.

    Never raises for bad input: every problem becomes a diagnostic, and ``data`` is None when
    the document could not be read at all.
    """
    source = SourceMap(file)
    diags: list[Diagnostic] = []
    lines = Lines(file, text)
    if len(text.encode("utf-8")) > MAX_FILE_BYTES:
        diags.append(Diagnostic("E002", "error", "document is larger than 1 MiB", Span(file, 1, 1),
                                "mission files are small; check what was pasted in"))
        return Document(None, source, diags)
    try:
        nodes = list(_compose_all(text))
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
    except RecursionError:
        diags.append(Diagnostic("E005", "error", "YAML nesting is too deep", Span(file, 1, 1),
                                f"mission files nest at most {MAX_DEPTH} levels"))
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
        data = builder.build(nodes[0], (), 0, ())
    except _Limit as limit:
        diags.append(limit.diagnostic)
        return Document(None, source, diags)
    if data is None and not diags:
        diags.append(Diagnostic("E006", "error", "file holds an empty document",
                                Span(file, 1, 1), "start from missions/alligatr.yaml"))
    return Document(data, source, diags)


def _compose_all(text: str) -> Iterator[yaml.Node]:
    loader = yaml.SafeLoader(text)
    try:
        while loader.check_node():
            node = loader.get_node()
            if node is not None:
                yield node
    finally:
        loader.dispose()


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
        self.constructor = yaml.SafeLoader("")  # only its scalar constructors are used

    def build(self, node: yaml.Node, path: Path_, depth: int, stack: tuple[int, ...]) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            raise _Limit(Diagnostic(
                "E005", "error",
                f"document expands to more than {MAX_NODES} nodes (aliases are followed)",
                self.lines.span(node),
                "YAML aliases (*name) may not multiply the document; write the values out"))
        if depth > MAX_DEPTH:
            raise _Limit(Diagnostic("E005", "error", "YAML nesting is too deep",
                                    self.lines.span(node),
                                    f"mission files nest at most {MAX_DEPTH} levels"))
        if id(node) in stack:
            raise _Limit(Diagnostic("E005", "error", "recursive YAML alias",
                                    self.lines.span(node),
                                    "an alias may not refer to a node that contains it"))
        span = self.lines.span(node)
        # The first place a path is seen wins: an alias must not move its anchor's position.
        self.source.values.setdefault(path, span)
        if node.tag not in _CORE_TAGS:
            hint = "mission files use plain YAML values; remove the tag"
            if node.tag.startswith("!") and not node.tag.startswith("!!"):
                hint = ("'!' starts a YAML tag; to negate a guard write not (for example "
                        f"when: not {node.tag[1:] or '...'}), or quote the value")
            self.diags.append(Diagnostic(
                "E007", "error", f"YAML tag {_short_tag(node.tag)} is not allowed", span, hint))
            return None
        if isinstance(node, yaml.ScalarNode):
            if isinstance(node.style, str) and node.style:
                self.source.styles.setdefault(path, node.style)
            if node.tag == "tag:yaml.org,2002:timestamp":
                return node.value
            try:
                return self.constructor.construct_object(node, deep=True)
            except (yaml.YAMLError, ValueError, OverflowError):
                return node.value
        inner = (*stack, id(node))
        if isinstance(node, yaml.SequenceNode):
            return [self.build(item, (*path, i), depth + 1, inner)
                    for i, item in enumerate(node.value)]
        assert isinstance(node, yaml.MappingNode)
        out: dict[Any, Any] = {}
        key_spans: dict[Any, Span] = {}
        merged: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                self._merge(value_node, path, depth, inner, merged)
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
            out[key] = self.build(value_node, (*path, key), depth + 1, inner)
        for k, v in merged.items():
            out.setdefault(k, v)
        return out

    def _merge(self, node: yaml.Node, path: Path_, depth: int, stack: tuple[int, ...],
               into: dict[Any, Any]) -> None:
        sources = node.value if isinstance(node, yaml.SequenceNode) else [node]
        for src in sources:
            value = self.build(src, (*path, "\0merge"), depth + 1, stack)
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


def iter_paths(data: Any, path: Path_ = ()) -> Iterator[tuple[Path_, Any]]:
    """Every (path, value) pair of a plain-data tree, depth first."""
    yield path, data
    if isinstance(data, dict):
        for k, v in data.items():
            yield from iter_paths(v, (*path, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from iter_paths(v, (*path, i))
