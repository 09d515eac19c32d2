"""Shared fixtures."""

import os
import shutil

import pytest


@pytest.fixture(scope="session")
def graphviz_dot() -> str:
    """The path of Graphviz's dot. Tests that render skip without it, except in CI, where
    ``ALLIGATR_REQUIRE_GRAPHVIZ=1`` (set by .ci/run) makes its absence a failure."""
    path = shutil.which("dot")
    if path is None:
        if os.environ.get("ALLIGATR_REQUIRE_GRAPHVIZ"):
            pytest.fail("Graphviz's dot is not installed, but ALLIGATR_REQUIRE_GRAPHVIZ is set")
        pytest.skip("Graphviz's dot is not installed (apt-get install graphviz)")
    return path


@pytest.fixture(autouse=True, scope="session")
def _flights_elsewhere(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Every run a test makes records its flight under a temporary directory, not flights/.

    Set in the environment, so that runs in subprocesses inherit it.
    """
    os.environ["ALLIGATR_FLIGHTS"] = str(tmp_path_factory.mktemp("flights"))
