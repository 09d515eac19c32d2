"""The Python examples in the docs run, and do what their text says."""

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[2]


def _python_blocks(page: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "docs" / page).read_text(), re.S)


def test_the_observer_example_counts_what_each_camera_saw_in_each_phase() -> None:
    example = _python_blocks("plugins.md")[-1]  # the observers section, the last
    out = subprocess.run([sys.executable, "-c", example], cwd=ROOT, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    success, _, counts = out.stdout.strip().partition(" ")
    assert success == "True"
    seen = ast.literal_eval(counts)
    # fine data is the downward (secondary) camera's, over each target for 30 s at 30 Hz
    assert seen["fine/secondary"] >= 2 * 30 * 30
    assert "takeoff/primary" not in seen  # nothing in view from the pad
