"""``-n`` is judged against the memory this machine has before anything starts."""

from __future__ import annotations

import re
import socket
from pathlib import Path

import pytest
from typer.testing import CliRunner

from swarm.cli import app
from swarm.errors import LaunchError
from swarm.launch.capacity import (
    ROBOT_MB,
    USABLE_SHARE,
    check_memory,
    mem_available_mb,
    memory_needed_mb,
)


def test_the_need_grows_with_n_and_a_mesh_costs_more_per_robot() -> None:
    assert memory_needed_mb(64, mesh=False) > memory_needed_mb(8, mesh=False)
    assert memory_needed_mb(32, mesh=True) > memory_needed_mb(32, mesh=False)
    assert memory_needed_mb(500, mesh=False) >= 500 * ROBOT_MB


def test_a_robot_is_judged_by_its_own_memory_not_by_the_library_pages_it_shares() -> None:
    # A robot's resident memory is about 31 MB, 18 MB of which are libzenoh's and libpython's
    # pages, held once for every process: judged by that, 420 robots filled this host.
    usable_mb = 23_611 * USABLE_SHARE  # this host's MemAvailable, idle
    assert memory_needed_mb(700, mesh=False) <= usable_mb


def test_a_run_that_fits_passes_and_one_that_does_not_is_refused_with_the_figures() -> None:
    check_memory(8, mesh=True, available_mb=4_000.0)
    with pytest.raises(LaunchError) as refused:
        check_memory(5000, mesh=False, available_mb=23 * 1024.0)
    text = str(refused.value)
    assert "\n" not in text
    assert "-n 5000" in text and f"{ROBOT_MB:g} MB" in text and "23.0 GB" in text
    assert "--no-memory-check" in text


def test_this_machine_reports_what_it_has() -> None:
    available = mem_available_mb()
    assert available is None or available > 0


def test_n_5000_is_refused_on_this_machine_with_the_figure_it_was_judged_by(
    tmp_path: Path,
) -> None:
    available = mem_available_mb()
    assert available is not None, "a Linux host has /proc/meminfo"
    runs = tmp_path / "runs"
    result = CliRunner().invoke(app, ["up", "-n", "5000", "--quiet", "--runs-dir", str(runs)])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line]
    assert len(lines) == 1, result.output
    assert "-n 5000" in lines[0] and f"{ROBOT_MB:g} MB measured" in lines[0]
    judged = re.search(r"has ([0-9.]+) GB available", lines[0])
    assert judged, lines[0]
    # MemAvailable moves while other programs run: the figure is this machine's, give or take
    assert abs(float(judged.group(1)) - available / 1024) < 1.0
    assert not runs.exists()  # nothing started


def test_the_override_lets_a_refused_n_through_the_check() -> None:
    # Nothing starts: a later check (the Foxglove port is taken) refuses the run instead.
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = str(taken.getsockname()[1])
        result = CliRunner().invoke(
            app,
            ["up", "-n", "5000", "--no-memory-check", "--foxglove", "--foxglove-port", port, "-q"],
        )
    assert result.exit_code == 2
    assert "memory" not in result.output and port in result.output
