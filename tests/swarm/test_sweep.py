"""swarm.sweep: an experiment's cells, their names and scenarios, the results table and what
counts as done; the CLI's one-line errors before anything starts."""

from __future__ import annotations

import csv
import tomllib
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from swarm.cli import app
from swarm.errors import ExperimentError, ScenarioError
from swarm.protocol.faults import FaultPlanError
from swarm.protocol.scenario import BUILTIN
from swarm.sweep import (
    DIVERGED_M,
    Experiment,
    cell_name,
    experiment_from_dict,
    failed_row,
    grid_cells,
    load_experiment,
    plan_cells,
    result_row,
    run_outcome,
    short_names,
    store_row,
    stored_row,
    summarize,
    summary_table,
    sweep_experiment,
    write_results,
)
from tests.swarm.runlog_fixture import FixtureRun

RUNNER = CliRunner()

GAINS = """
name = "gains"
scenario = "fig7"
seeds = [1, 2]
[set]
duration_s = 4.0
[grid]
control.tau_chain = [2.0, 4.0]
n = [6, 8]
"""


def test_grid_is_every_combination_seed_fastest() -> None:
    cells = grid_cells({"a": [1, 2], "b": ["x"]}, [7, 8])
    assert cells == [
        {"a": 1, "b": "x", "seed": 7},
        {"a": 1, "b": "x", "seed": 8},
        {"a": 2, "b": "x", "seed": 7},
        {"a": 2, "b": "x", "seed": 8},
    ]


def test_experiment_file_with_a_grid(tmp_path: Path) -> None:
    path = tmp_path / "gains.toml"
    path.write_text(GAINS)
    experiment = load_experiment(path)
    assert experiment.name == "gains"
    assert experiment.fixed == {"duration_s": 4.0}
    assert experiment.fields == ["control.tau_chain", "n", "seed"]
    assert len(experiment.cells) == 8
    cells = plan_cells(experiment)
    assert [c.name for c in cells[:2]] == ["tau_chain=2,n=6,seed=1", "tau_chain=2,n=6,seed=2"]
    last = cells[-1].scenario
    assert (last.control.tau_chain, last.n, last.duration_s, last.faults.seed) == (4, 8, 4, 2)


def test_experiment_file_with_cells_faults_and_a_scenario_beside_it(tmp_path: Path) -> None:
    (tmp_path / "mine.toml").write_text(BUILTIN["fig7"].to_toml())
    path = tmp_path / "loss.toml"
    path.write_text(
        'scenario = "mine.toml"\non = "robot/*/cmd"\n'
        "[[cells]]\ndrop = 0.2\ndelay_ms = 50\n[[cells]]\nbody.sensing_range_m = 2.0\n"
    )
    experiment = load_experiment(path)
    assert experiment.name == "loss"
    lossy, far = plan_cells(experiment)
    assert lossy.name == "drop=0.2,delay_ms=50,seed=1"
    (rule,) = lossy.scenario.faults.rules
    assert (rule.on, rule.drop, rule.delay_s) == ("robot/*/cmd", 0.2, 0.05)
    assert far.name == "sensing_range_m=2,seed=1"
    assert far.scenario.body.sensing_range_m == 2.0 and not far.scenario.faults.rules
    assert lossy.fingerprint != far.fingerprint


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("seeds = [1]", r"give either \[grid\] or \[\[cells\]\]"),
        ("[grid]\nn = []", r"grid\.n: expected a non-empty list"),
        ("seeds = []\n[grid]\nn = [6]", r"seeds: expected a non-empty list"),
        ("colour = 1\n[grid]\nn = [6]", r"x\.toml: colour: unknown field"),
    ],
)
def test_bad_experiment_file_names_the_field(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "x.toml"
    path.write_text(text)
    with pytest.raises(ExperimentError, match=message):
        load_experiment(path)


@pytest.mark.parametrize(
    ("grid", "error", "message"),
    [
        ({"control.tau_chian": [1.0]}, ScenarioError, r"^cell control\.tau_chian=1,seed=1: "),
        ({"n": [6], "drop": [1.5]}, FaultPlanError, r"rules\[0\]\.drop: must be between"),
        ({"n": [6, 6]}, ExperimentError, r"cell n=6,seed=1 is listed twice"),
    ],
)
def test_a_bad_cell_fails_before_anything_runs(grid, error, message) -> None:
    with pytest.raises(error, match=message):
        plan_cells(sweep_experiment("fig7", grid, [1]))


def test_short_names_only_where_unique() -> None:
    names = short_names(["control.tau_chain", "body.radius_m", "obstacles.0.radius_m", "seed"])
    assert names == {
        "control.tau_chain": "tau_chain",
        "body.radius_m": "body.radius_m",
        "obstacles.0.radius_m": "obstacles.0.radius_m",
        "seed": "seed",
    }
    assert cell_name({"heading": "osc/x", "seed": 1}, {"heading": "heading", "seed": "seed"}) == (
        "heading=osc_x,seed=1"
    )


def test_results_table_and_what_counts_as_done(tmp_path: Path) -> None:
    experiment = sweep_experiment("fig7", {"n": [6, 8]}, [1])
    six, eight = plan_cells(experiment)
    names = short_names(experiment.fields)
    ok = {**failed_row(six, names, ""), "converged": True, "outcome": "converged"}
    store_row(tmp_path, six, ok)
    store_row(tmp_path, eight, failed_row(eight, names, "robot 3 exited with signal SIGKILL"))
    assert stored_row(tmp_path, six) == ok
    assert stored_row(tmp_path, eight) is None  # a failed cell is run again
    other = plan_cells(sweep_experiment("fig7", {"n": [6]}, [1], fixed={"duration_s": 4}))[0]
    assert other.name == six.name and stored_row(tmp_path, other) is None  # other settings

    written = write_results(tmp_path, [ok])
    assert written[0] == tmp_path / "results.csv"
    with (tmp_path / "results.csv").open() as f:
        (row,) = list(csv.DictReader(f))
    assert row["cell"] == "n=6,seed=1" and row["n"] == "6" and row["converged"] == "True"


def test_summary_groups_seeds_of_a_setting() -> None:
    experiment = sweep_experiment("fig7", {"n": [6]}, [1, 2])
    names = short_names(experiment.fields)
    a, b = (failed_row(c, names, "") for c in plan_cells(experiment))
    rows = [
        {**a, "converged": True, "outcome": "converged", "eq20_error_m": 0.02},
        {**b, "outcome": "diverged", "paper_error_m": 1.5, "min_pair_distance_m": 0.3},
    ]
    (summary,) = summarize(rows, ["n"])
    assert summary == {
        "n": 6,
        "runs": 2,
        "converged": 1,
        "mean_error_m": 0.76,
        "max_error_m": 1.5,
        "min_pair_m": 0.3,
        "diverged": 1,
        "unsettled": 0,
        "too_short": 0,
        "failed": 0,
    }


def _one_error_line(output: str) -> str:
    lines = [line for line in output.strip().splitlines() if line.strip()]
    assert len(lines) == 1, output
    assert lines[0].startswith("error: ")
    return lines[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["sweep", "--grid", "n"], "expected FIELD=VALUE"),
        (["sweep", "--grid", "control.tau_chian=1,2"], "control.tau_chian: unknown field"),
        (["sweep", "--set", "duration_s=-1"], "duration_s: must be > 0"),
        (["sweep", "--jobs", "0"], "--jobs 0: must be at least 1"),
        (["sweep", "--drop", "x"], "--drop 'x': expected comma-separated numbers"),
        (["experiment", "missing.toml"], "missing.toml: cannot read"),
    ],
)
def test_cli_errors_are_one_line_and_start_nothing(
    tmp_path: Path, args: list[str], message: str
) -> None:
    result = RUNNER.invoke(app, [*args, "--runs-dir", str(tmp_path / "runs")])
    assert result.exit_code == 2
    assert message in _one_error_line(result.output)
    assert not (tmp_path / "runs").exists()


def test_the_docstring_example_is_a_valid_experiment() -> None:
    import swarm.sweep

    doc = swarm.sweep.__doc__ or ""
    example = doc.split("FILE.toml``):", 1)[1].split("or, instead", 1)[0]
    text = "\n".join(line[4:] for line in example.splitlines())
    experiment = experiment_from_dict(tomllib.loads(text), "doc", "doc")
    assert isinstance(experiment, Experiment) and len(plan_cells(experiment)) == 8


def test_the_readme_example_is_a_valid_experiment() -> None:
    readme = (Path(__file__).parents[2] / "README.md").read_text()
    text = readme.split("# gains.toml\n", 1)[1].split("```", 1)[0]
    experiment = experiment_from_dict(tomllib.loads(text), "README", "x")
    assert experiment.name == "gains" and len(plan_cells(experiment)) == 8


def test_a_run_too_short_to_judge_is_not_called_diverged(fig7_run: FixtureRun) -> None:
    """fig7 for 2 s: 1.8 m from the paper's arc, but its heading period is 2.5 s, and the
    judgement needs two (one to average over, one to watch the drift)."""
    from io import StringIO

    from rich.console import Console

    from swarm.analysis.check import analyze
    from swarm.logs.runlog import read_run

    experiment = sweep_experiment("fig7", {"n": [8]}, [1])
    (cell,) = plan_cells(experiment)
    names = short_names(experiment.fields)
    report = analyze(read_run([fig7_run.path]))
    assert report["paper"]["max_error_rotated_m"] > DIVERGED_M  # what made it "diverged"
    row = result_row(cell, names, report, "fig7.mcap")
    assert row["outcome"] == "too short to judge"
    (summary,) = summarize([row], ["n"])
    assert summary["diverged"] == 0 and summary["too_short"] == 1
    shown = StringIO()
    Console(file=shown, width=120).print(summary_table([summary], ["n"], "t"))
    (line,) = [text for text in shown.getvalue().splitlines() if text.startswith("8 ")]
    assert "diverged" not in line and "too short" in line, shown.getvalue()


@pytest.mark.parametrize(
    ("judgement", "outcome"),
    [
        ({"converged": True, "shape_settled": True}, "converged"),
        ({"converged": False, "shape_settled": False}, "unsettled"),
        ({"converged": False, "shape_settled": True, "error_m": 1.5}, "diverged"),
        ({"converged": False, "shape_settled": True, "error_m": 0.1}, "not converged"),
        ({"converged": False, "shape_settled": False, "duration_s": 4.9}, "too short to judge"),
    ],
)
def test_each_outcome_of_a_run(judgement: dict[str, Any], outcome: str) -> None:
    error_m = judgement.pop("error_m", 0.1)
    report = {
        "duration_s": judgement.pop("duration_s", 30.0),
        "averaging_period_s": 2.5,
        "predicted": {"max_error_m": error_m},
        **judgement,
    }
    assert run_outcome(report) == outcome


def test_a_settled_plug_in_law_is_never_called_diverged() -> None:
    report = {"duration_s": 30.0, "averaging_period_s": 2.5, "predicted": None}
    assert run_outcome({**report, "converged": False, "shape_settled": True}) == "not converged"


def test_two_sweeps_parquet_files_share_one_schema_whatever_their_outcomes(
    tmp_path: Path,
) -> None:
    pa = pytest.importorskip("pyarrow")
    parquet = pytest.importorskip("pyarrow.parquet")
    experiment = sweep_experiment("fig7", {"drop": [0, 0.2], "control.heading": ["ccw", "cw"]}, [1])
    cells = plan_cells(experiment)
    names = short_names(experiment.fields)
    failed = [failed_row(c, names, "robot 3 exited with signal SIGKILL") for c in cells]
    settled = {
        "converged": True,
        "outcome": "converged",
        "convergence_time_s": 12.5,
        "eq20_error_m": 0.01,
        "min_pair_distance_m": 0.4,
        "held_commands": 0,
        "faults_injected": 3,
        "wall_s": 20.0,
        "mcap": "x.mcap",
        "run": "r",
        "failed": "",
    }
    ok = [{**row, **settled} for row in failed]
    write_results(tmp_path / "a", failed, cells)
    write_results(tmp_path / "b", ok[:1], cells)  # one cell done, of drop 0 and heading ccw
    a, b = (parquet.read_table(tmp_path / f / "results.parquet") for f in ("a", "b"))
    assert a.schema.equals(b.schema, check_metadata=True), (a.schema, b.schema)
    assert pa.concat_tables([a, b]).num_rows == 5
    types = {field.name: str(field.type) for field in a.schema}
    assert types["drop"] == "double" and types["heading"] == "string"
    assert types["converged"] == "bool" and types["eq20_error_m"] == "double"
    assert types["failed"] == "string" and types["held_commands"] == "int64"
    assert a.schema.field("wall_s").metadata == {b"unit": b"s"}
