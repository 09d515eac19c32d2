"""The only YAML reader: plain data plus the line and column of every key and value.

PyYAML's constructors throw positions away, so this module composes the node graph with the
safe loader and builds the data itself. On the way it refuses what a mission file has no use
for and what an attacker would try: duplicate keys (both places are reported), tags beyond
YAML's core schema (``!!python/object`` and friends), aliases that expand past a small bound
(the "billion laughs"), recursive aliases and files larger than :data:`MAX_FILE_BYTES`.
"""

from __future__ import annotations

import bisect
import os
import re
import stat
from collections.abc import Callable, Iterator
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

# Plain words PyYAML reads as booleans (YAML 1.1), with the spelling that says so.
_WORD_BOOLEANS = {"yes": "true", "on": "true", "no": "false", "off": "false"}


class _DepthLimited(yaml.composer.Composer):
    """A composer refusing a node nested deeper than :data:`MAX_DEPTH` as it composes.

    PyYAML composes recursively, so a few hundred brackets would end in a RecursionError with
    no place to report; the depth is counted as the builder counts it (the top node is 0).
    """

    depth = -1

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        self.depth += 1
        try:
            # A mapping's plain key stands at its value's level without deepening anything.
            is_key = isinstance(parent, yaml.MappingNode) and index is None
            parser: Any = self  # the parser the loader mixes this composer with
            if self.depth > MAX_DEPTH and not (is_key and parser.check_event(yaml.ScalarEvent)):
                event = parser.peek_event()
                raise _TooDeep(event.start_mark.index)
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1


class _PyYAML(_DepthLimited, yaml.SafeLoader):
    """PyYAML's safe loader, composing no deeper than :data:`MAX_DEPTH`."""


# What libyaml reads otherwise than PyYAML, in the text (see _compose_all): a tab, a byte
# order mark, a comment right after a block scalar's indicators (`>-#`).
_LIBYAML_DIFFERS = re.compile(r"[\t\ufeff]|[|>][-+0-9]*#")

_Loader = Callable[[str], Any]  # a composing loader of one text (check_node, get_node, ...)


def _libyaml() -> _Loader | None:
    """PyYAML's composer and resolver over libyaml's parser; None without libyaml."""
    try:
        from yaml._yaml import CParser
    except ImportError:
        return None

    class LibyamlLoader(_DepthLimited, CParser, yaml.resolver.Resolver):
        def __init__(self, stream: str) -> None:
            CParser.__init__(self, stream)
            yaml.composer.Composer.__init__(self)
            yaml.resolver.Resolver.__init__(self)

    return LibyamlLoader


_LIBYAML = _libyaml()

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
    also records its style, so the guard compiler can map a character of the text to a column:
    :meth:`char_span` does so exactly, from the document's ``text``, the value's index range
    in it (``ranges``) and what PyYAML read there (``scalars``).
    """

    file: str
    values: dict[Path_, Span] = field(default_factory=dict)
    keys: dict[Path_, Span] = field(default_factory=dict)
    styles: dict[Path_, str] = field(default_factory=dict)
    text: str = ""
    # The [start, end) character indices in ``text`` of the node at each path, as PyYAML
    # marks them (a node with an anchor or a tag starts at it).
    ranges: dict[Path_, tuple[int, int]] = field(default_factory=dict)
    # Per scalar: the value PyYAML scanned (before any conversion to a number or a boolean),
    # its style ("" for plain) and the start index of the collection holding it (-1 at the
    # top), which sets a block scalar's indentation.
    scalars: dict[Path_, tuple[str, str, int]] = field(default_factory=dict)
    _mapped: dict[Path_, tuple[list[int], int] | None] = field(
        default_factory=dict, init=False, repr=False, compare=False)
    _lines: Lines | None = field(default=None, init=False, repr=False, compare=False)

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

    def char_span(self, path: Path_, offset: int) -> Span:
        """The file position of character ``offset`` of the scalar value at ``path``.

        ``offset`` counts characters of the value as PyYAML constructed it: after folding line
        breaks, stripping a block scalar's indentation and decoding escapes. A character that
        an escape produced stands at the escape's backslash; a space or line break that
        folding produced stands at the line break it replaced. An offset at or past the end
        is the place just after the value (a quoted scalar's closing quote). Where the
        scalar's text cannot be followed (no text, not a scalar), the answer is the value's
        start, as for a negative offset.
        """
        p = tuple(path)
        base = self.value(p)
        start = Span(base.file, base.line, base.col)
        mapped = self._map(p)
        if mapped is None or offset < 0:
            return start
        indices, after = mapped
        index = indices[offset] if offset < len(indices) else after
        if self._lines is None:
            self._lines = Lines(self.file, self.text)
        return self._lines.at(index)

    def char_indices(self, path: Path_) -> list[int] | None:
        """The index in ``text`` of each character of the scalar value at ``path``.

        None when the scalar's text cannot be followed exactly (see :meth:`char_span`).
        """
        mapped = self._map(tuple(path))
        return None if mapped is None else list(mapped[0])

    def _map(self, path: Path_) -> tuple[list[int], int] | None:
        if path not in self._mapped:
            self._mapped[path] = self._follow(path)
        return self._mapped[path]

    def _follow(self, path: Path_) -> tuple[list[int], int] | None:
        if path not in self.scalars or path not in self.ranges or not self.text:
            return None
        value, style, parent = self.scalars[path]
        start, end = self.ranges[path]
        # Most guards are written on one line as they read, with no escape or doubled quote:
        # then each character stands where it is read (the scanner's steps are followed only
        # where that is not so).
        quoted = 1 if style in ("'", '"') else 0
        if (style in ("", "'", '"') and end - start == len(value) + 2 * quoted
                and self.text.startswith(value, start + quoted)
                and (not quoted or self.text[start] == style == self.text[end - 1])
                and not any(b in value for b in _BREAKS)):
            return list(range(start + quoted, end - quoted)), end - quoted
        try:
            chars, after = _scalar_chars(self.text, start, end, style, parent)
        except (IndexError, ValueError):
            return None
        if "".join(c for c, _ in chars) != value:
            return None
        return [i for _, i in chars], after


@dataclass
class Document:
    """A parsed mission file: its data, its source map and the problems found reading it."""

    data: Any
    source: SourceMap
    diagnostics: list[Diagnostic]


class _Limit(Exception):
    def __init__(self, diagnostic: Diagnostic) -> None:
        self.diagnostic = diagnostic


class _TooDeep(Exception):
    """A node nested past MAX_DEPTH, at this index of the text."""

    def __init__(self, index: int) -> None:
        self.index = index


def _too_deep(span: Span) -> Diagnostic:
    return Diagnostic("E005", "error", f"YAML nesting is too deep: this value is at level "
                      f"{MAX_DEPTH + 1}", span, f"mission files nest at most {MAX_DEPTH} levels")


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


def _kind(mode: int) -> str:
    """What a file that is not a regular one is, for a message ("" for a regular file)."""
    for test, kind in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return ""


def _read_bounded(name: str, limit: int) -> bytes:
    """At most ``limit`` bytes of whatever ``name`` is; never blocks on a FIFO nobody writes."""
    fd = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)  # open did not wait for a writer; reads wait for data
        chunks, got = [], 0
        while got < limit:
            chunk = os.read(fd, min(1 << 16, limit - got))
            if not chunk:
                break
            chunks.append(chunk)
            got += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


def read_file(path: str | Path) -> tuple[str | None, list[Diagnostic]]:
    """Read a mission file's text, refusing what is too large, missing or not UTF-8.

    At most :data:`MAX_FILE_BYTES` and one more are read from anything (a symbolic link to
    ``/dev/zero``, a pipe), whatever its size says; a FIFO that nobody writes reads as empty.
    """
    name = str(path)
    if not name:
        return None, [Diagnostic("E001", "error", "the path is empty", Span("<empty path>", 1, 1),
                                 "name a mission file, such as missions/alligatr.yaml")]
    p = Path(path)
    try:
        mode = p.stat().st_mode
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
    if stat.S_ISDIR(mode):
        return None, [
            Diagnostic("E001", "error", f"{name} is a directory", Span(name, 1, 1),
                       f"name the mission files inside it, such as {name.rstrip('/')}/*.yaml")
        ]
    kind = _kind(mode)
    try:
        raw = _read_bounded(name, MAX_FILE_BYTES + 1)
    except OSError as exc:
        return None, [
            Diagnostic("E001", "error", f"cannot read {name}: {exc.strerror or exc}",
                       Span(name, 1, 1), "check the file's permissions")
        ]
    if kind and not raw:
        return None, [Diagnostic("E001", "error", f"{name} is {kind} and nothing was written to "
                                 "it", Span(name, 1, 1), "give the mission file itself")]
    if len(raw) > MAX_FILE_BYTES:
        what = f"{name} is {kind} and gave" if kind else "file is"
        return None, [
            Diagnostic(
                "E002",
                "error",
                f"{what} more than {MAX_FILE_BYTES} bytes; mission files are limited to "
                f"{MAX_FILE_BYTES} bytes",
                Span(name, 1, 1),
                "a mission this large is almost certainly not a mission file",
            )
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
    source = SourceMap(file, text=text)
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
    except _TooDeep as deep:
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


def _compose_all(text: str) -> list[yaml.Node]:
    """The documents of ``text`` as PyYAML composes them, with libyaml's speed where it can.

    PyYAML's own scanner is Python and reads a mebibyte in about two seconds; libyaml (when
    PyYAML was built with it) scans the same in a tenth of that. Its events are composed by
    PyYAML's composer, so anchors, aliases and recursion are treated alike. libyaml reads a
    few things otherwise than PyYAML: tabs as separators, a byte order mark, a comment right
    after a block scalar's indicators, a ``?`` in a flow collection's scalar (which PyYAML
    refuses), the place of an empty value (``{use: , ...}``). A text with any of these, and
    any text libyaml refuses, is read by PyYAML alone: every message and every position stays
    PyYAML's (tests/unit/test_yamlsrc.py holds the two to that on edited missions).
    """
    if _LIBYAML is not None and not _LIBYAML_DIFFERS.search(text):
        try:
            nodes = _compose_with(_LIBYAML, text)
        except (yaml.YAMLError, RecursionError):
            pass  # PyYAML says what is wrong, in its own words
        else:
            if not any(_read_otherwise(node) for node in nodes):
                return nodes
    return _compose_with(_PyYAML, text)


def _compose_with(loader_class: _Loader, text: str) -> list[yaml.Node]:
    loader = loader_class(text)
    nodes: list[yaml.Node] = []
    try:
        while loader.check_node():
            node = loader.get_node()
            if node is not None:
                nodes.append(node)
    finally:
        loader.dispose()
    return nodes


def _read_otherwise(root: yaml.Node) -> bool:
    """Whether libyaml may have read the graph otherwise than PyYAML would.

    It places an empty plain scalar (a value left out) elsewhere, and takes a ``?`` inside a
    flow collection's plain scalar, which PyYAML refuses.
    """
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]  # with: inside a flow collection
    seen = set()
    while stack:
        node, in_flow = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.ScalarNode):
            if not node.style and (node.value == "" or (in_flow and "?" in node.value)):
                return True
        elif isinstance(node, yaml.SequenceNode):
            flow = in_flow or bool(node.flow_style)
            stack += ((item, flow) for item in node.value)
        elif isinstance(node, yaml.MappingNode):
            flow = in_flow or bool(node.flow_style)
            for key, value in node.value:
                stack += ((key, flow), (value, flow))
    return False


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


# --- following a scalar's characters through its source ------------------------------------
#
# These mirror PyYAML's scanner (``yaml.scanner.Scanner.scan_plain``, ``scan_flow_scalar``
# and ``scan_block_scalar``) step for step, but keep the source index of every character
# they produce. ``SourceMap.char_span`` trusts the result only if it reproduces the value
# PyYAML scanned, so a rule followed wrongly costs precision, never a wrong position.

_BREAKS = "\r\n\x85\u2028\u2029"
_END = "\0"  # what PyYAML's reader returns past the end of the text
_LINE_END = _END + _BREAKS
_ESCAPES = yaml.scanner.Scanner.ESCAPE_REPLACEMENTS
_ESCAPE_CODES = yaml.scanner.Scanner.ESCAPE_CODES
_HEX = frozenset("0123456789ABCDEFabcdef")

_Chars = list[tuple[str, int]]


class _Cursor:
    """A read position in the text, with the column as PyYAML's reader counts it."""

    def __init__(self, text: str, index: int) -> None:
        self.text = text
        self.i = index
        # (The rarer breaks are looked for only on the line: the text may be a mebibyte.)
        line_start = max(text.rfind("\n", 0, index), text.rfind("\r", 0, index)) + 1
        line_start = max(line_start, *(text.rfind(c, line_start, index) + 1
                                       for c in "\x85\u2028\u2029"))
        self.column = sum(1 for c in text[line_start:index] if c != "\ufeff")

    def peek(self, ahead: int = 0) -> str:
        j = self.i + ahead
        return self.text[j] if j < len(self.text) else _END

    def at_break(self) -> bool:
        return self.peek() in _BREAKS

    def forward(self, count: int = 1) -> None:
        for _ in range(count):
            if self.i >= len(self.text):
                raise IndexError("past the end of the text")
            ch = self.text[self.i]
            self.i += 1
            if ch in "\n\x85\u2028\u2029" or (ch == "\r" and self.peek() != "\n"):
                self.column = 0
            elif ch != "\ufeff":
                self.column += 1

    def line_break(self) -> tuple[str, int]:
        """Consume one line break: what it reads as ("" if none) and where it stands."""
        at = self.i
        ch = self.peek()
        if ch in "\r\n\x85":
            self.forward(2 if self.text.startswith("\r\n", at) else 1)
            return "\n", at
        if ch in "\u2028\u2029":
            self.forward()
            return ch, at
        return "", at


def _scalar_chars(text: str, start: int, end: int, style: str, parent: int
                  ) -> tuple[_Chars, int]:
    """Each character of the scalar node spanning [start, end) with its index in ``text``.

    Returns the characters and the index just after the value (where an error at its end
    stands). ``parent`` is the start index of the enclosing collection, -1 at the top.

    Raises:
        ValueError: The text is not a scalar of ``style`` as PyYAML reads one.
        IndexError: The scalar runs past the end of the text.
    """
    cur = _Cursor(text, _skip_properties(text, start))
    out: _Chars = []
    if style in ("'", '"'):
        return out, _flow_chars(cur, style == '"', out)
    if style in ("|", ">"):
        return out, _block_chars(cur, style == ">", _indent_of(text, parent), out)
    if style:
        raise ValueError(f"unknown scalar style {style!r}")
    while cur.i < end:
        if cur.peek() == " " or cur.at_break():
            _fold(cur, " ", out)
        else:
            out.append((cur.peek(), cur.i))
            cur.forward()
    return out, end


def _skip_properties(text: str, index: int) -> int:
    """The index of the node itself, past any anchor (&name) and tag (!tag) before it."""
    cur = _Cursor(text, index)
    while cur.peek() in "&!":
        while cur.peek() not in " \t" + _LINE_END:
            cur.forward()
        while True:
            if cur.peek() in " \t":
                cur.forward()
            elif cur.peek() == "#":
                while cur.peek() not in _LINE_END:
                    cur.forward()
            elif cur.at_break():
                cur.line_break()
            else:
                break
    return cur.i


def _indent_of(text: str, parent: int) -> int:
    """The scanner's indentation inside the block collection starting at ``parent``."""
    if parent < 0:
        return -1
    return _Cursor(text, _skip_properties(text, parent)).column


def _fold(cur: _Cursor, blanks: str, out: _Chars) -> None:
    """Blanks and line breaks between two runs of text.

    As ``scan_plain_spaces`` and ``scan_flow_scalar_spaces``: blanks inside a line stay; a line
    break and the next line's indentation fold to one space, or to the empty lines' breaks if
    there are any.
    """
    first = cur.i
    while cur.peek() in blanks:
        cur.forward()
    if not cur.at_break():
        out.extend((cur.text[k], k) for k in range(first, cur.i))
        return
    line_break = cur.line_break()
    breaks = _breaks(cur, blanks)
    if line_break[0] != "\n":
        out.append(line_break)
    elif not breaks:
        out.append((" ", line_break[1]))
    out.extend(breaks)


def _breaks(cur: _Cursor, blanks: str) -> _Chars:
    """Empty lines after a line break: each reads as its break, indentation dropped."""
    found: _Chars = []
    while True:
        while cur.peek() in blanks:
            cur.forward()
        if not cur.at_break():
            return found
        found.append(cur.line_break())


def _flow_chars(cur: _Cursor, double: bool, out: _Chars) -> int:
    quote = cur.peek()
    if quote != ('"' if double else "'"):
        raise ValueError("not a quoted scalar")
    cur.forward()
    while True:
        ch = cur.peek()
        if ch == _END:
            raise ValueError("unterminated quoted scalar")
        if not double and ch == "'" and cur.peek(1) == "'":
            out.append(("'", cur.i))
            cur.forward(2)
        elif ch == quote:
            return cur.i
        elif ch in " \t" or cur.at_break():
            _fold(cur, " \t", out)
        elif double and ch == "\\":
            _escape(cur, out)
        else:
            out.append((ch, cur.i))
            cur.forward()


def _escape(cur: _Cursor, out: _Chars) -> None:
    at = cur.i
    cur.forward()
    ch = cur.peek()
    if ch in _ESCAPES:
        out.append((_ESCAPES[ch], at))
        cur.forward()
    elif ch in _ESCAPE_CODES:
        cur.forward()
        digits = cur.text[cur.i:cur.i + _ESCAPE_CODES[ch]]
        if len(digits) != _ESCAPE_CODES[ch] or not set(digits) <= _HEX:
            raise ValueError("bad escape")
        out.append((chr(int(digits, 16)), at))
        cur.forward(len(digits))
    elif cur.at_break():  # an escaped line break joins the lines
        cur.line_break()
        out.extend(_breaks(cur, " \t"))
    else:
        raise ValueError("unknown escape")


def _block_chars(cur: _Cursor, folded: bool, parent_indent: int, out: _Chars) -> int:
    if cur.peek() not in "|>":
        raise ValueError("not a block scalar")
    cur.forward()
    chomping: bool | None = None
    increment: int | None = None
    for _ in range(2):
        ch = cur.peek()
        if ch in "+-" and chomping is None:
            chomping = ch == "+"
            cur.forward()
        elif ch in "123456789" and increment is None:
            increment = int(ch)
            cur.forward()
    while cur.peek() == " ":
        cur.forward()
    if cur.peek() == "#":
        while cur.peek() not in _LINE_END:
            cur.forward()
    cur.line_break()
    min_indent = max(parent_indent + 1, 1)
    if increment is None:
        breaks: _Chars = []
        widest = 0
        while cur.peek() == " " or cur.at_break():
            if cur.peek() == " ":
                cur.forward()
                widest = max(widest, cur.column)
            else:
                breaks.append(cur.line_break())
        indent = max(min_indent, widest)
    else:
        indent = min_indent + increment - 1
        breaks = _block_breaks(cur, indent)
    line_break = ("", cur.i)
    while cur.column == indent and cur.peek() != _END:
        out.extend(breaks)
        leading_non_space = cur.peek() not in " \t"
        while cur.peek() not in _LINE_END:
            out.append((cur.peek(), cur.i))
            cur.forward()
        line_break = cur.line_break()
        breaks = _block_breaks(cur, indent)
        if cur.column != indent or cur.peek() == _END:
            break
        if folded and line_break[0] == "\n" and leading_non_space and cur.peek() not in " \t":
            if not breaks:
                out.append((" ", line_break[1]))
        elif line_break[0]:
            out.append(line_break)
    after = out[-1][1] + 1 if out else cur.i
    if chomping is not False and line_break[0]:
        out.append(line_break)
    if chomping is True:
        out.extend(breaks)
    return after


def _block_breaks(cur: _Cursor, indent: int) -> _Chars:
    """Empty lines inside a block scalar (``scan_block_scalar_breaks``)."""
    found: _Chars = []
    while cur.column < indent and cur.peek() == " ":
        cur.forward()
    while cur.at_break():
        found.append(cur.line_break())
        while cur.column < indent and cur.peek() == " ":
            cur.forward()
    return found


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
