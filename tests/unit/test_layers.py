"""The layers docs/architecture.md draws are the layers the code has.

The picture in docs/architecture.md (the block after ``<!-- layers -->``) is the one
statement of the layers: each line a layer, from the top down, with its modules. These tests
read it and hold the code to it, so the picture cannot rot: a module in no layer, or an
import upwards, fails here.
"""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
PACKAGE = ROOT / "alligatr"

#: Third-party packages a layer must never import, on top of the layers' order: the mission
#: layer stays light so that `validate` and `graph` never load hardware or vision code.
HEAVY = {"numpy", "cv2", "scipy", "pymavlink", "transitions", "graphviz"}
BANNED = {
    "alligatr.mission": HEAVY,
    "alligatr.errors": {"yaml", "jsonschema", "numpy"},  # imports nothing at all
    "alligatr.units": {"yaml", "jsonschema", "numpy"},
    "alligatr.geometry": {"yaml", "jsonschema"},
    "alligatr.api": HEAVY - {"numpy"},
}


def layers() -> list[tuple[str, list[str]]]:
    """The picture's layers, from the top: (name, module prefixes)."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    block = re.search(r"<!-- layers -->\n```text\n(.*?)```", text, re.S)
    assert block, "docs/architecture.md has no layers picture"
    out = []
    for line in block.group(1).splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        name, _, modules = line.strip().partition(" ")
        out.append((name, [m.strip(",") for m in modules.split()]))
    return out


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str, table: list[tuple[str, list[str]]]) -> int | None:
    """The index of the layer whose longest prefix names ``module``."""
    best: tuple[int, int] | None = None
    for i, (_, prefixes) in enumerate(table):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and (best is None
                                                                  or len(p) > best[1]):
                best = (i, len(p))
    return None if best is None else best[0]


def runtime_imports(path: Path) -> set[str]:
    """Every module ``path`` imports when it runs: type-checking-only imports left out."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    typing_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                   and "TYPE_CHECKING" in ast.unparse(node.test)
                   for stmt in node.body for n in ast.walk(stmt)}
    names: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # `from alligatr.x import y` imports the module alligatr.x.y when there is one,
            # else a name of alligatr.x
            for a in node.names:
                full = f"{node.module}.{a.name}"
                names.add(full if _is_module(full) else node.module)
    return names


def _is_module(name: str) -> bool:
    path = ROOT / name.replace(".", "/")
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


SOURCES = sorted(PACKAGE.rglob("*.py"))


def test_the_picture_names_only_modules_that_exist():
    modules = {module_name(p) for p in SOURCES}
    missing = [p for _, prefixes in layers() for p in prefixes
               if not any(m == p or m.startswith(p + ".") for m in modules)]
    assert missing == []


def test_every_module_is_in_one_layer():
    table = layers()
    assert [module_name(p) for p in SOURCES if layer_of(module_name(p), table) is None] == []


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_a_module_imports_only_its_layer_and_those_below(path):
    table = layers()
    here = layer_of(module_name(path), table)
    assert here is not None
    upward = []
    for name in sorted(runtime_imports(path)):
        if not name.startswith("alligatr"):
            continue
        there = layer_of(name, table)
        if there is not None and there < here:
            upward.append(f"{name} ({table[there][0]}, above {table[here][0]})")
    assert upward == []


@pytest.mark.parametrize("where", sorted(BANNED))
def test_light_layers_never_import_heavy_packages(where):
    files = [p for p in SOURCES
             if module_name(p) == where or module_name(p).startswith(where + ".")]
    assert files
    bad = [f"{module_name(f)} imports {name}" for f in files for name in runtime_imports(f)
           for banned in BANNED[where] if name == banned or name.startswith(banned + ".")]
    assert bad == []


def test_the_layer_check_catches_an_import_upwards(tmp_path):
    # The check must be able to fail: a mission module importing the run loop is caught.
    table = layers()
    source = tmp_path / "probe.py"
    source.write_text("def f():\n    from alligatr.run.loop import Run\n")
    names = runtime_imports(source)
    assert "alligatr.run.loop" in names
    assert layer_of("alligatr.run.loop", table) < layer_of("alligatr.mission.model", table)
