"""``swarm scenarios`` at 80 columns and ``scenarios --show`` as a file to read (subprocesses,
so the terminal width is the one the command sees)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from swarm.protocol.scenario import BUILTIN, load_scenario


def swarm(*args: str, columns: int = 80) -> str:
    result = subprocess.run(
        [sys.executable, "-c", "from swarm.cli import app; app()", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "COLUMNS": str(columns)},
        check=True,
    )
    return result.stdout


def test_scenarios_fit_80_columns_two_lines_a_scenario() -> None:
    lines = swarm("scenarios").splitlines()
    assert max(len(line) for line in lines) <= 80
    for name in BUILTIN:
        assert any(line.startswith(f"{name} ") for line in lines)
    assert len(lines) <= 2 + 3 * len(BUILTIN)  # header, rule, at most 3 lines each


def test_scenarios_show_is_commented_toml_one_robot_per_line(tmp_path: Path) -> None:
    text = swarm("scenarios", "--show", "fig12", columns=60)
    path = tmp_path / "mine.toml"
    path.write_text(text)
    assert load_scenario(str(path)) == BUILTIN["fig12"]
    lines = text.splitlines()
    starts = [line for line in lines if line.startswith("    [") and "# R" in line]
    assert len(starts) == 8  # one robot per line, not wrapped at 60 columns
    assert any(line.startswith("dt_s = 0.005") and "# simulation step, s" in line for line in lines)
