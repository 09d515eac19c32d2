"""Fixtures of the integration tests."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True)
def _restore_pymavlink_globals() -> Iterator[None]:
    # A pymavlink client that hears MAVLink 2 switches the whole process to it (it sets
    # MAVLINK20 and the dialect module); undo that so each test starts from the same client.
    # Tests that never load pymavlink have nothing to restore.
    env = os.environ.get("MAVLINK20")
    mavutil = sys.modules.get("pymavlink.mavutil")
    saved = None if mavutil is None else (mavutil.mavlink, mavutil.current_dialect)
    yield
    if env is None:
        os.environ.pop("MAVLINK20", None)
    else:
        os.environ["MAVLINK20"] = env
    mavutil = sys.modules.get("pymavlink.mavutil")
    if mavutil is not None and saved is not None:
        mavutil.mavlink, mavutil.current_dialect = saved
