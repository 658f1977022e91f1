"""``swarm --help`` stays light: it imports none of the heavy modules, and the benchmark that
measures its CPU time runs (its figures are reported, not asserted: speed is for benchmarks)."""

from __future__ import annotations

import json
import subprocess
import sys

from typer.testing import CliRunner

from swarm.bench.cli_cost import HEAVY_MODULES, cli_cost
from swarm.cli import app

RUNNER = CliRunner()
_IMPORTED_BY_HELP = (
    "import sys\n"
    "from swarm.cli import app\n"
    "sys.argv = ['swarm', '--help']\n"
    "try:\n"
    "    app()\n"
    "except SystemExit:\n"
    "    pass\n"
    "print(' '.join(sys.modules))\n"
)


def test_swarm_help_imports_no_heavy_module() -> None:
    done = subprocess.run(
        [sys.executable, "-c", _IMPORTED_BY_HELP], capture_output=True, text=True, check=True
    )
    imported = set(done.stdout.split("\n")[-2].split())
    heavy = sorted(
        m for m in imported if any(m == h or m.startswith(f"{h}.") for h in HEAVY_MODULES)
    )
    assert not heavy, heavy


def test_the_cli_benchmark_reports_every_figure() -> None:
    figures = cli_cost(repeats=1)
    assert set(figures) == {
        "python_cpu_s",
        "import_typer_cpu_s",
        "import_swarm_cli_cpu_s",
        "swarm_help_cpu_s",
        "swarm_up_help_cpu_s",
    }
    assert all(value > 0 for value in figures.values())


def test_bench_cli_prints_the_figures_as_json() -> None:
    result = RUNNER.invoke(app, ["bench", "--cli"])
    assert result.exit_code == 0, result.output
    assert "swarm_help_cpu_s" in json.loads(result.stdout)
