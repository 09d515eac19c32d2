"""What a name in a mission file may be, and what to say of one that is not.

Phases, targets and sensors are named by their mapping keys, the mission and its safety rules
by a value. Every name is a lower-case ASCII word (:data:`NAME_PATTERN`): a guard reads a
target's name as Python reads an identifier (``rgv_b.in_view``, where ``rgv.b`` would be a
field of ``rgv``), and a name must read the same unquoted wherever YAML puts it (a phase
called ``on`` would be named as ``to: on``, which YAML reads as true).
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Collection

import yaml

NAME_PATTERN = "^[a-z][a-z0-9_]*$"
NAME_RULE = "a lower-case letter, then lower-case letters, digits and _"
# The words that pass NAME_PATTERN but that YAML reads as something else when they stand
# unquoted as a value (true and false are guard words, reserved as names already: E200).
YAML_WORDS = ("null", "yes", "no", "on", "off")

_NAME = re.compile(r"[a-z][a-z0-9_]*\Z")
_RESOLVER = yaml.resolver.Resolver()
_WHAT_YAML_READS = {
    "tag:yaml.org,2002:int": "a number",
    "tag:yaml.org,2002:float": "a number",
    "tag:yaml.org,2002:timestamp": "a date",
}


def is_name(text: str) -> bool:
    """Whether ``text`` is a name (``$`` in :data:`NAME_PATTERN` never takes a final line break)."""
    return _NAME.match(text) is not None and text not in YAML_WORDS


def name_problem(text: str) -> str:
    """What keeps ``text`` from being a name, as the end of a sentence that names it.

    ``"rgv.b"`` gives ``"holds '.'"``, so a message reads "target name 'rgv.b' holds '.'".
    """
    if not text:
        return "is empty"
    # What YAML would make of it as a plain value: the resolver the loader itself uses.
    tag = _RESOLVER.resolve(yaml.ScalarNode, text, (True, False))  # type: ignore[no-untyped-call]
    if tag == "tag:yaml.org,2002:bool":
        truth = "true" if text.lower() in ("yes", "on", "true") else "false"
        return (f"is YAML's {truth}: written unquoted as a value, it would be a boolean, "
                "not a name")
    if tag == "tag:yaml.org,2002:null":
        return "is YAML's null (nothing), not a name"
    if tag in _WHAT_YAML_READS:
        return f"is {_WHAT_YAML_READS[tag]}, not a name: names start with a letter"
    if not text[0].isalpha():
        return f"starts with {text[0]!r}: names start with a letter"
    for ch in text:
        if "A" <= ch <= "Z":
            return "has upper-case letters: names are lower case"
        if not ("a" <= ch <= "z" or "0" <= ch <= "9" or ch == "_"):
            if ch == " ":
                return "holds a space"
            if ch in ".-":
                reads = "a field of what comes before it" if ch == "." else "a minus"
                return f"holds {ch!r}, which a guard reads as {reads}"
            if ch.isalpha():
                return f"holds {ch!r}, which is not an ASCII letter"
            return f"holds {ch!r}"
    return "is not a name"  # a text that passes the pattern and is not a YAML word


def suggest_name(text: str, kind: str, taken: Collection[str] = ()) -> str | None:
    """A name close to ``text`` for a ``kind`` (``"phase"``), not one of ``taken``; None if none.

    Accents are dropped (``café`` is ``cafe``), upper case lowered and every run of other
    characters becomes ``_`` (``rgv.b`` and ``rgv b`` are ``rgv_b``). A text with no ASCII
    letter or digit (``~``, ``поиск``) has no suggestion: it would be a guess.
    """
    plain = "".join(c for c in unicodedata.normalize("NFKD", text)
                    if not unicodedata.combining(c))
    name = re.sub(r"[^a-z0-9]+", "_", plain.lower()).strip("_")
    if not name:
        return None
    if not name[0].isalpha():
        name = f"{kind}_{name}"
    if name in (*YAML_WORDS, "true", "false"):
        name = f"{name}_{kind}"
    found, n = name, 2
    while found in taken:
        found, n = f"{name}_{n}", n + 1
    return found


def name_hint(text: str, kind: str, example: str, taken: Collection[str] = (), *,
              named_elsewhere: bool = True) -> str:
    """How to fix ``text``: a suggested spelling (or ``example``) and the rule for names."""
    suggestion = suggest_name(text, kind, taken)
    where = ", here and wherever it is named" if named_elsewhere else ""
    if suggestion is None:
        return (f"rename it{where}, such as {suggest_name(example, kind, taken)}: a name is "
                f"{NAME_RULE}")
    return f"rename it {suggestion}{where}: a name is {NAME_RULE}"
