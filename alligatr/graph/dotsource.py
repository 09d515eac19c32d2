"""DOT written, and Graphviz's ``dot`` run, by alligatr itself: the fallback of the DOT backend.

When the ``graphviz`` Python package cannot be imported, :mod:`alligatr.graph.dot` uses
:class:`Digraph` instead of ``graphviz.Digraph`` and :func:`pipe` instead of
``graphviz.Source.pipe``. Both do only what :func:`~alligatr.graph.dot.to_dot` and
:func:`~alligatr.graph.dot.render` ask of the package, to the same output byte for byte (the
package's quoting and attribute order, graphviz 0.20 and later): a diagram, and its source
digest, do not depend on whether the package is installed. tests/unit/test_graph.py holds the
two writers to each other.
"""

from __future__ import annotations

import contextlib
import re
import subprocess
import sys
from collections.abc import Iterator

from alligatr.errors import GraphvizMissing

# The DOT language's identifiers that need no quotes, and its keywords, which do
# (https://www.graphviz.org/doc/info/lang.html), as the graphviz package tells them.
_HTML_STRING = re.compile(r"<.*>$", re.DOTALL)
_ID = re.compile(r"([a-zA-Z_][a-zA-Z0-9_]*|-?(\.[0-9]+|[0-9]+(\.[0-9]*)?))$")
_KEYWORDS = {"node", "edge", "graph", "digraph", "subgraph", "strict"}
_QUOTE = re.compile(r'(?P<escaped_backslashes>(?:\\{2})*)\\?(?P<literal_quote>")')


def quote(identifier: str) -> str:
    """``identifier`` as a DOT ID, quoted where the DOT language needs it.

    An ID that may stand bare, or an HTML string (``<...>``), is kept as it is; anything else
    (a keyword too) goes in double quotes, its unescaped quotes escaped.
    """
    if _HTML_STRING.match(identifier):
        return identifier
    if not _ID.match(identifier) or identifier.lower() in _KEYWORDS:
        escaped = _QUOTE.sub(r"\g<escaped_backslashes>\\\g<literal_quote>", identifier)
        return f'"{escaped}"'
    return identifier


def _quote_edge(identifier: str) -> str:
    # An edge's end may name a port and a compass point: node:port:compass.
    node, _, rest = identifier.partition(":")
    parts = [quote(node)]
    if rest:
        port, _, compass = rest.partition(":")
        parts.append(quote(port))
        if compass:
            parts.append(compass)
    return ":".join(parts)


def _a_list(label: str | None, attrs: dict[str, str]) -> str:
    # The label first, then the attributes sorted by name, as the package writes them.
    items = [f"label={quote(label)}"] if label is not None else []
    items += [f"{quote(k)}={quote(v)}" for k, v in sorted(attrs.items())]
    return " ".join(items)


def _attr_list(label: str | None, attrs: dict[str, str]) -> str:
    content = _a_list(label, attrs)
    return f" [{content}]" if content else ""


class Digraph:
    """A directed graph's DOT source, statement by statement (``graphviz.Digraph``'s subset).

    Args:
        name: The graph's name, written after ``digraph`` (or ``subgraph``).
        comment: A ``//`` comment written as the first line.
    """

    def __init__(self, name: str | None = None, comment: str | None = None) -> None:
        self.name = name
        self.comment = comment
        self.body: list[str] = []

    def attr(self, kw: str | None = None, **attrs: str) -> None:
        """Set attributes of the graph (``kw`` None), or of its nodes or edges from here on."""
        if not attrs:
            return
        if kw is None:
            self.body.append(f"\t{_a_list(None, attrs)}\n")
        else:
            self.body.append(f"\t{kw}{_attr_list(None, attrs)}\n")

    def node(self, name: str, label: str | None = None, **attrs: str) -> None:
        """Add a node (or, without a label and attributes, name one: in a subgraph's rank)."""
        self.body.append(f"\t{quote(name)}{_attr_list(label, attrs)}\n")

    def edge(self, tail_name: str, head_name: str, label: str | None = None,
             **attrs: str) -> None:
        """Add an edge from ``tail_name`` to ``head_name``."""
        self.body.append(f"\t{_quote_edge(tail_name)} -> {_quote_edge(head_name)}"
                         f"{_attr_list(label, attrs)}\n")

    @contextlib.contextmanager
    def subgraph(self, name: str | None = None) -> Iterator[Digraph]:
        """A subgraph to fill in the ``with`` block; added, indented, when the block ends."""
        sub = Digraph(name)
        yield sub
        self.body += [f"\t{line}" for line in sub._lines(subgraph=True)]

    def _lines(self, *, subgraph: bool = False) -> Iterator[str]:
        if self.comment:
            yield f"// {self.comment}\n"
        keyword = "subgraph " if subgraph and self.name else "" if subgraph else "digraph "
        yield f"{keyword}{quote(self.name) + ' ' if self.name else ''}{{\n"
        yield from self.body
        yield "}\n"

    @property
    def source(self) -> str:
        """The DOT source."""
        return "".join(self._lines())


def missing_message(fmt: str) -> str:
    """What :class:`GraphvizMissing` says when ``dot`` is needed for ``fmt`` and absent."""
    return f"rendering {fmt.upper()} needs Graphviz's dot, which is not installed"


def pipe(dot: str, fmt: str) -> bytes:
    """``dot -Kdot -T<fmt>`` of the DOT source, as ``graphviz.Source.pipe`` runs it.

    What ``dot`` writes on standard error (its warnings) goes to ours, as the package passes
    it on.

    Raises:
        GraphvizMissing: ``dot`` is not on the PATH.
        RuntimeError: ``dot`` failed (its message is included).
    """
    try:
        done = subprocess.run(["dot", "-Kdot", f"-T{fmt}"], input=dot.encode("utf-8"),
                              capture_output=True, check=False)
    except FileNotFoundError as exc:
        raise GraphvizMissing(missing_message(fmt)) from exc
    if done.stderr:
        sys.stderr.write(done.stderr.decode(getattr(sys.stderr, "encoding", None)
                                            or sys.getdefaultencoding()))
        sys.stderr.flush()
    if done.returncode != 0:
        raise RuntimeError(f"dot failed: {done.stderr!r}")
    return done.stdout
