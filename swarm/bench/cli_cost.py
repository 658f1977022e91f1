"""What ``swarm --help`` costs: CPU seconds of a child process (user + system, from
``resource.getrusage``), against what Python and typer cost by themselves.

Run ``python -m swarm.bench.cli_cost`` or ``swarm bench --cli``."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from collections.abc import Sequence

HEAVY_MODULES = ("numpy", "zenoh", "rich", "pydantic", "swarm.launch", "swarm.analysis")
"""Modules ``swarm --help`` must not import: each costs tens of milliseconds of CPU."""

SWARM_CLI = "import sys; from swarm.cli import app; sys.argv = ['swarm', *sys.argv[1:]]; app()"
"""``python -c SWARM_CLI ARGS...`` runs ``swarm ARGS...`` in a child of this Python."""


def child_cpu_s(argv: Sequence[str], repeats: int = 5) -> float:
    """The least CPU time (s) ``argv`` took over ``repeats`` runs (the least is the one the
    least disturbed by other load on the machine)."""
    best = float("inf")
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        used = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        best = min(best, used)
    return round(best, 4)


def cli_cost(repeats: int = 5, python: str = sys.executable) -> dict[str, float]:
    """CPU seconds of: Python doing nothing, importing typer, importing swarm.cli,
    ``swarm --help`` and ``swarm up --help`` (a command's own help also builds its options)."""
    runs = {
        "python_cpu_s": [python, "-c", "pass"],
        "import_typer_cpu_s": [python, "-c", "import typer"],
        "import_swarm_cli_cpu_s": [python, "-c", "import swarm.cli"],
        "swarm_help_cpu_s": [python, "-c", SWARM_CLI, "--help"],
        "swarm_up_help_cpu_s": [python, "-c", SWARM_CLI, "up", "--help"],
    }
    return {name: child_cpu_s(argv, repeats) for name, argv in runs.items()}


if __name__ == "__main__":
    sys.stdout.write(json.dumps(cli_cost(), indent=2) + "\n")
