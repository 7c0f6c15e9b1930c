"""docs/library.md's script runs as written, and `import planner` stays light: the
public names are imported on first use."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "library.md"


def test_the_library_page_script_runs_as_written():
    (code,) = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=240)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    assert lines[1].startswith("reached ")
    assert "planner.params.gamma: Input should be a valid number (got '0.2')" in lines
    assert "mpc-fmcbf" in lines[2]


def test_import_planner_loads_nothing_until_a_name_is_used():
    code = ("import sys, planner; before = set(sys.modules); planner.load_scenario;"
            "print(sorted(m for m in before if m.startswith(('numpy', 'pydantic', "
            "'planner.')))); print('planner.contract.scenario' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60).stdout.splitlines()
    assert out == ["[]", "True"]
