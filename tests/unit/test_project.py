"""The project keeps its promises: docs current, README and CI agree, layers hold, lint clean."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from alligatr import docgen
from alligatr.mission.codes import CODES

ROOT = Path(__file__).parents[2]


def test_generated_docs_are_current():
    assert docgen.stale_pages(ROOT / "docs") == [], "run: python -m alligatr.docgen"


def test_every_code_the_source_emits_is_documented_and_every_documented_code_is_used():
    source = "\n".join(p.read_text() for p in (ROOT / "alligatr").rglob("*.py")
                       if p.name != "codes.py")
    used = set(re.findall(r'"([EW]\d{3})"', source))
    assert used - set(CODES) == set()
    assert set(CODES) - used == set()


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```sh\n(.*?)\n```", readme, re.S)
    [test_command] = [b for b in blocks if "pytest" in b]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_command in ci


def test_the_mission_layer_loads_without_heavy_dependencies():
    code = ("import sys; from alligatr.validation import validate_path; "
            "r = validate_path('missions/alligatr.yaml'); assert r.mission is not None; "
            "heavy = {'cv2', 'numpy', 'scipy', 'pymavlink', 'transitions', 'graphviz'}; "
            "print(sorted(heavy & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.skipif(shutil.which("ruff") is None, reason="ruff is in the test extra")
def test_ruff_is_clean():
    out = subprocess.run(["ruff", "check", "--quiet", "."], cwd=ROOT, capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.skipif(shutil.which("mypy") is None, reason="mypy is in the test extra")
def test_mypy_strict_is_clean():
    out = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_the_readme_shows_what_validate_prints_for_the_example():
    readme = (ROOT / "README.md").read_text()
    [shown] = re.findall(r"```\n\$ (alligatr-fsm validate .*?)\n(.*?)```", readme, re.S)
    command, expected = shown
    out = subprocess.run([sys.executable, "-m", "alligatr.cli", *command.split()[1:]], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 1
    assert out.stdout == expected


LAYERS = {
    # package -> modules it must never import (docs/architecture.md)
    "alligatr/mission": {"alligatr.registry", "alligatr.validation", "alligatr.motions",
                         "alligatr.graph", "alligatr.cli", "alligatr.api", "alligatr.safety",
                         "alligatr.docgen", "numpy", "cv2", "scipy", "pymavlink", "transitions",
                         "graphviz"},
    "alligatr/errors.py": {"alligatr", "yaml", "jsonschema", "numpy"},  # imports nothing
    "alligatr/units.py": {"alligatr.mission", "yaml", "jsonschema", "numpy"},
    "alligatr/geometry.py": {"alligatr.mission", "yaml", "jsonschema"},
}


def _imports(path: Path) -> set[str]:
    import ast

    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


@pytest.mark.parametrize("where", sorted(LAYERS))
def test_lower_layers_never_import_higher_ones(where):
    target = ROOT / where
    files = sorted(target.rglob("*.py")) if target.is_dir() else [target]
    bad = [f"{f.relative_to(ROOT)} imports {name}" for f in files for name in _imports(f)
           for banned in LAYERS[where] if name == banned or name.startswith(banned + ".")]
    assert bad == []
