"""The only YAML reader: plain data plus the line and column of every key and value.

PyYAML's constructors throw positions away, so this package composes the node graph with the
safe loader and builds the data itself. On the way it refuses what a mission file has no use
for and what an attacker would try: duplicate keys (both places are reported), tags beyond
YAML's core schema (``!!python/object`` and friends), aliases that expand past a small bound
(the "billion laughs"), recursive aliases and files larger than :data:`MAX_FILE_BYTES`.

Modules:

- ``files``: :func:`read_file`, a mission file's text, bounded and UTF-8.
- ``compose``: the node graph, composed by PyYAML over libyaml's parser where they agree.
- ``document``: :func:`parse`, the node graph built into plain data, checked and located.
- ``positions``: :class:`SourceMap` and :class:`Lines`, where each part stands in the file.
- ``scalars``: a scalar's characters followed through its source, as PyYAML scans them.
"""

from alligatr.mission.yamlsrc.compose import MAX_DEPTH
from alligatr.mission.yamlsrc.document import MAX_NODES, Document, parse
from alligatr.mission.yamlsrc.files import MAX_FILE_BYTES, read_file
from alligatr.mission.yamlsrc.positions import Lines, Path_, SourceMap, iter_paths

__all__ = [
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_NODES",
    "Document",
    "Lines",
    "Path_",
    "SourceMap",
    "iter_paths",
    "parse",
    "read_file",
]
