"""``swarm sweep`` over a gain and n as real processes: interrupted, resumed, and its table
checked against each cell's own ``swarm analyze --json``."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarm.logs.frames import results_frame
from tests.conftest import kill_run, wait_until_gone
from tests.e2e.helpers import analyze_json

SWEEP = [
    "sweep",
    "--grid",
    "control.tau_chain=2,4",
    "--grid",
    "n=6,8",
    "--seeds",
    "1",
    "--duration",
    "3",
    "--jobs",
    "2",
]
CELLS = {
    "tau_chain=2,n=6,seed=1",
    "tau_chain=2,n=8,seed=1",
    "tau_chain=4,n=6,seed=1",
    "tau_chain=4,n=8,seed=1",
}


def swarm_process(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", "from swarm.cli import app; app()", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def same(cell: object, reported: object) -> bool:
    """A value of results.csv (read by pandas: an empty cell is NaN) against the report's."""
    if reported is None:
        return isinstance(cell, float) and math.isnan(cell)
    return cell == reported


def runs_of(folder: Path) -> list[str]:
    """Run ids of every cell's run so far (each cell keeps its children's logs in runs/<id>)."""
    return [p.name for p in folder.glob("*/runs/*") if p.is_dir()]


@pytest.fixture
def folder(tmp_path: Path) -> Iterator[Path]:
    """The sweep's folder; no process of any of its runs may outlive the test."""
    where = tmp_path / "sweep"
    yield where
    orphans = {run: wait_until_gone(run) for run in runs_of(where)}
    for run in orphans:
        kill_run(run)
    assert not any(orphans.values()), f"processes outlived the sweep: {orphans}"


def stop(process: subprocess.Popen[str]) -> tuple[str, str]:
    try:
        return process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()


def test_sweep_interrupted_and_resumed_matches_analyze(folder: Path) -> None:
    first = swarm_process(*SWEEP, "--runs-dir", str(folder))
    try:
        deadline = time.monotonic() + 240
        while not list(folder.glob("*/result.json")) and first.poll() is None:
            assert time.monotonic() < deadline, "no cell finished"
            time.sleep(0.2)
        first.send_signal(signal.SIGTERM)  # what a batch scheduler sends; Ctrl-C does the same
    finally:
        _, errors = stop(first)
    assert first.returncode == 130, errors
    assert "interrupted:" in errors and "run the same command again to resume" in errors
    done_before = {p.parent.name: json.loads(p.read_text()) for p in folder.glob("*/result.json")}
    assert 1 <= len(done_before) < 4, "the sweep was interrupted after its first cell"
    partial = results_frame(folder)
    assert set(partial.cell) == set(done_before)
    for run in runs_of(folder):
        assert not wait_until_gone(run), f"run {run} outlived the interrupted sweep"

    second = swarm_process(*SWEEP, "--runs-dir", str(folder))
    _, errors = stop(second)
    assert second.returncode == 0, errors
    assert f"{4 - len(done_before)} run now, {len(done_before)} found done" in errors
    assert "4/4" in errors  # the progress bar's done/total

    # a cell done before the interruption was not run again
    for name, stored in done_before.items():
        assert json.loads((folder / name / "result.json").read_text()) == stored

    results = results_frame(folder)
    assert len(results) == 4
    assert set(results.cell) == CELLS
    for row in results.itertuples():
        assert row.cell == f"tau_chain={row.tau_chain:g},n={row.n},seed={row.seed}"
        report = analyze_json(folder / row.mcap)
        assert report["run"] == row.run
        assert report["n"] == row.n
        assert bool(row.converged) == report["converged"]
        assert same(row.convergence_time_s, report["convergence_time_s"])
        assert same(row.eq20_error_m, report["predicted"]["max_error_m"])
        paper = report.get("paper", {}).get("max_error_rotated_m")
        assert (paper is None) == (row.n != 8)  # the paper's arc is for its 8 robots
        assert same(row.paper_error_m, paper)
        assert same(row.min_pair_distance_m, report["min_pair_distance_m"])
        assert row.held_commands == report["missed_commands"]
        assert row.faults_injected == 0 == len(report["faults_injected"])
        assert row.wall_s > 0


def test_experiment_file_with_a_fault_cell(tmp_path: Path) -> None:
    """``swarm experiment FILE.toml --json``: a list of cells, one with loss on the commands."""
    path = tmp_path / "loss.toml"
    path.write_text(
        'scenario = "fig7"\non = "robot/*/cmd"\nseeds = [3]\n[set]\nduration_s = 2.0\n'
        "[[cells]]\ndrop = 0.0\n[[cells]]\ndrop = 0.3\n"
    )
    folder = tmp_path / "runs" / "loss"
    process = swarm_process("experiment", str(path), "--runs-dir", str(tmp_path / "runs"), "--json")
    try:
        out, errors = stop(process)
        assert process.returncode == 0, errors
        assert errors == ""  # --json: no progress bar, no lines
        clean, lossy = json.loads(out)
        assert (clean["cell"], lossy["cell"]) == ("drop=0,seed=3", "drop=0.3,seed=3")
        assert clean["faults_injected"] == 0
        report = analyze_json(folder / lossy["mcap"])
        dropped = report["faults_injected"]["drop"]["cmd"]
        assert lossy["faults_injected"] == dropped > 0
        table = results_frame(folder).cell.tolist()
        assert table == [clean["cell"], lossy["cell"]]
        if importlib.util.find_spec("pyarrow") is not None:
            assert results_frame(folder / "results.parquet").cell.tolist() == table
        else:
            assert not (folder / "results.parquet").exists()
    finally:
        for run in runs_of(folder):
            kill_run(run)
