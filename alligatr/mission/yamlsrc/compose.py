"""Composing YAML's node graph: PyYAML's composer, over libyaml's parser where it reads alike.

Both compose no deeper than :data:`MAX_DEPTH`; a text that libyaml may read otherwise than
PyYAML is composed by PyYAML alone, so every message and position is PyYAML's.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import yaml

MAX_DEPTH = 64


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
                raise TooDeep(event.start_mark.index)
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1


class _PyYAML(_DepthLimited, yaml.SafeLoader):
    """PyYAML's safe loader, composing no deeper than :data:`MAX_DEPTH`."""


# What libyaml reads otherwise than PyYAML, in the text (see compose_all): a tab, a byte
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


class TooDeep(Exception):
    """A node nested past MAX_DEPTH, at this index of the text."""

    def __init__(self, index: int) -> None:
        self.index = index


def compose_all(text: str) -> list[yaml.Node]:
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
