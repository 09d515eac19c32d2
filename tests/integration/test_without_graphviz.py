"""The diagram and graph-command tests once more, in a run of their own without Graphviz.

A child ``python -m pytest`` runs them with Graphviz's ``dot`` off the PATH and the ``graphviz``
Python package unimportable: a ``sitecustomize`` on PYTHONPATH blocks it, in the child and in
every Python process the tests start (``python -m alligatr.cli``, ``alligatr.docgen``). They
must pass, and skip exactly where what is missing is needed: the tests that take the
``graphviz_dot`` fixture (tests/conftest.py), and those that compare the fallback with the
graphviz package. A small plugin (``-p``) writes each test's outcome for the parent to read.

The child runs without ``ALLIGATR_REQUIRE_GRAPHVIZ``: .ci/run sets it so that a missing ``dot``
fails CI instead of skipping, and that guarantee stays with every other test; here ``dot`` is
missing on purpose.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
TESTS = ["tests/unit/test_graph.py", "tests/integration/test_graph_cli.py",
         "tests/unit/test_files.py::test_graph_refuses_to_draw_over_its_own_mission",
         "tests/integration/test_cli_output.py::"
         "test_a_success_piped_to_head_exits_0_and_says_nothing[graph]"]
TIMEOUT_S = 600
DOT_SKIP = "Graphviz's dot is not installed"
PACKAGE_SKIP = "compares with the graphviz package"
# Tests that must pass here, as the point of the run: what works without Graphviz.
MUST_PASS = [
    "test_dot_output_works_without_dot", "test_mermaid_output_works_without_dot",
    "test_rendering_without_dot_exits_1_with_one_line_on_installing_graphviz[.svg]",
    "test_the_committed_docs_and_diagrams_are_current",
    "test_without_the_graphviz_package_a_warning_is_logged_once",
    "test_without_the_graphviz_package_or_dot_render_raises_graphviz_missing",
    "test_render_without_dot_on_path_raises_graphviz_missing",
]

SITECUSTOMIZE = '''
"""Written by tests/integration/test_without_graphviz.py: as if graphviz were not installed."""

import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys


class _WithoutGraphviz(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname.partition(".")[0] == "graphviz":
            raise ModuleNotFoundError(f"No module named {fullname!r}", name=fullname)
        return None


sys.meta_path.insert(0, _WithoutGraphviz())

# This file shadows the environment's own sitecustomize, if it has one: run that one too.
_here = os.path.dirname(os.path.abspath(__file__))
_spec = importlib.machinery.PathFinder.find_spec(
    "sitecustomize", [p for p in sys.path if os.path.abspath(p or ".") != _here])
if _spec is not None and _spec.loader is not None:
    _spec.loader.exec_module(importlib.util.module_from_spec(_spec))
'''

REPORT_PLUGIN = '''
"""A pytest plugin: each test's outcome, and whether it takes graphviz_dot, as JSON."""

import json
import os

NEEDS_DOT = {}
OUTCOMES = {}


def pytest_collection_modifyitems(items):
    for item in items:
        NEEDS_DOT[item.nodeid] = "graphviz_dot" in item.fixturenames


def pytest_runtest_logreport(report):
    outcome, reason = OUTCOMES.get(report.nodeid, ("passed", ""))
    if report.failed:
        outcome, reason = "failed", report.when
    elif report.skipped and outcome == "passed":
        longrepr = report.longrepr
        outcome = "skipped"
        reason = longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)
    OUTCOMES[report.nodeid] = (outcome, reason)


def pytest_sessionfinish(session):
    with open(os.environ["ALLIGATR_WITHOUT_GRAPHVIZ_REPORT"], "w", encoding="utf-8") as f:
        json.dump({"needs_dot": NEEDS_DOT, "outcomes": OUTCOMES}, f)
'''


def _path_without_dot(tmp_path: Path) -> str:
    """PATH with no folder holding ``dot``, plus one holding only the console script."""
    keep = [p for p in os.environ.get("PATH", "").split(os.pathsep)
            if p and shutil.which("dot", path=p) is None]
    script = shutil.which("alligatr-fsm")
    if script is not None:  # (its folder may hold dot too: /usr/bin, /usr/local/bin)
        scripts = tmp_path / "bin"
        scripts.mkdir()
        (scripts / Path(script).name).symlink_to(script)
        keep.insert(0, str(scripts))
    return os.pathsep.join(keep)


@pytest.fixture(scope="module")
def environment(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    tmp_path = tmp_path_factory.mktemp("without_graphviz")
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(textwrap.dedent(SITECUSTOMIZE), encoding="utf-8")
    (site / "without_graphviz_report.py").write_text(textwrap.dedent(REPORT_PLUGIN),
                                                     encoding="utf-8")
    env = {**os.environ, "PATH": _path_without_dot(tmp_path),
           "PYTHONPATH": os.pathsep.join(
               [str(site), *filter(None, [os.environ.get("PYTHONPATH")])]),
           "ALLIGATR_WITHOUT_GRAPHVIZ_REPORT": str(tmp_path / "report.json")}
    env.pop("ALLIGATR_REQUIRE_GRAPHVIZ", None)
    return env


@pytest.fixture(scope="module")
def child(environment: dict[str, str]) -> tuple[subprocess.CompletedProcess[str], Any]:
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider", "-p",
         "without_graphviz_report", *TESTS], cwd=ROOT, env=environment, capture_output=True,
        text=True, timeout=TIMEOUT_S, check=False)
    report = json.loads(Path(environment["ALLIGATR_WITHOUT_GRAPHVIZ_REPORT"]).read_text("utf-8"))
    return done, report


def test_the_environment_has_neither_dot_nor_the_graphviz_package(
        environment: dict[str, str]) -> None:
    assert shutil.which("dot", path=environment["PATH"]) is None
    done = subprocess.run([sys.executable, "-c", "import graphviz"], env=environment,
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 1
    assert "ModuleNotFoundError: No module named 'graphviz'" in done.stderr
    done = subprocess.run([sys.executable, "-c", "import alligatr, yaml, jsonschema"],
                          env=environment, capture_output=True, text=True, timeout=60,
                          check=False)
    assert (done.returncode, done.stderr) == (0, "")  # nothing else is blocked


def test_the_diagram_and_graph_command_tests_pass_without_graphviz(
        child: tuple[subprocess.CompletedProcess[str], Any]) -> None:
    done, report = child
    failed = {k: v for k, v in report["outcomes"].items() if v[0] == "failed"}

    assert failed == {}, done.stdout[-6000:] + done.stderr[-2000:]
    assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-2000:]
    assert set(report["outcomes"]) == set(report["needs_dot"])  # every test ran


def test_they_skip_exactly_where_dot_or_the_graphviz_package_is_needed(
        child: tuple[subprocess.CompletedProcess[str], Any]) -> None:
    _, report = child
    outcomes, needs_dot = report["outcomes"], report["needs_dot"]
    skipped = {k: reason for k, (outcome, reason) in outcomes.items() if outcome == "skipped"}

    for test, needs in needs_dot.items():
        if needs:
            assert test in skipped, (test, outcomes[test])
            assert DOT_SKIP in skipped[test], (test, skipped[test])
        elif test in skipped:
            assert PACKAGE_SKIP in skipped[test], (test, skipped[test])
    assert any(PACKAGE_SKIP in reason for reason in skipped.values())
    passed = {test.rpartition("::")[2] for test, (outcome, _) in outcomes.items()
              if outcome == "passed"}
    assert set(MUST_PASS) <= passed
