"""The CLI in-process (typer's CliRunner): listings, designs and one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from swarm import __version__
from swarm.analysis.theory import predicted_relative_positions
from swarm.cli import app
from swarm.protocol.scenario import load_scenario

RUNNER = CliRunner()


def _one_error_line(output: str) -> str:
    lines = [line for line in output.strip().splitlines() if line.strip()]
    assert len(lines) == 1, output
    assert lines[0].startswith("error: ")
    return lines[0]


def test_version() -> None:
    result = RUNNER.invoke(app, ["--version"])
    assert result.exit_code == 0 and __version__ in result.output


def test_scenarios_lists_the_eight_figures() -> None:
    result = RUNNER.invoke(app, ["scenarios"])
    assert result.exit_code == 0
    for k in range(7, 15):
        assert f"fig{k}" in result.output


def test_scenarios_show_prints_a_loadable_file(tmp_path: Path) -> None:
    result = RUNNER.invoke(app, ["scenarios", "--show", "fig12"])
    assert result.exit_code == 0
    path = tmp_path / "mine.toml"
    path.write_text(result.stdout)
    assert load_scenario(str(path)) == load_scenario("fig12")


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('name = "x"\n[target]\nx = 1\ny = 2\n[control]\ntua_chain = 4\n', "control.tua_chain"),
        ('name = "x"\n[target]\nx = "far"\ny = 2\n', "target.x"),
        (
            'name = "x"\n[target]\nx = 1\ny = 2\n[[obstacles]]\nx = 0\ny = 0\nradius_m = -1\n',
            "obstacles[0].radius_m",
        ),
        ('name = "x"\n[target\n', "not valid TOML"),
    ],
)
def test_bad_scenario_file_is_one_line_naming_the_field(
    tmp_path: Path, text: str, field: str
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    result = RUNNER.invoke(
        app, ["up", "--scenario", str(path), "--runs-dir", str(tmp_path / "runs")]
    )
    assert result.exit_code == 2
    assert field in _one_error_line(result.output)
    assert not (tmp_path / "runs").exists()


def test_other_n_on_fixed_vectors_is_refused(tmp_path: Path) -> None:
    result = RUNNER.invoke(
        app, ["up", "-n", "5", "--scenario", "fig14", "--runs-dir", str(tmp_path / "runs")]
    )
    assert result.exit_code == 2
    assert "fixed formation vectors" in _one_error_line(result.output)


def test_analyze_and_info_refuse_what_is_not_an_mcap(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    for command in (
        ["analyze", str(text)],
        ["info", str(text)],
        ["analyze", str(tmp_path / "missing.mcap")],
    ):
        result = RUNNER.invoke(app, command)
        assert result.exit_code == 2
        _one_error_line(result.output)


def test_formation_design_writes_a_scenario_that_eq20_puts_on_the_shape(tmp_path: Path) -> None:
    out = tmp_path / "line.toml"
    result = RUNNER.invoke(app, ["formation", "design", "line", "-n", "8", "-o", str(out)])
    assert result.exit_code == 0, result.output
    scenario = load_scenario(str(out))
    assert scenario.control.formation == "fixed" and scenario.n == 8
    d = np.array(scenario.control.fixed_formation_vectors)
    placed = predicted_relative_positions(
        d, scenario.control.tau_chain, scenario.control.tau_target
    )
    # a line: all on one horizontal, evenly spaced
    assert np.ptp(placed[:, 1]) < 1e-9
    assert np.allclose(np.diff(placed[:, 0]), np.diff(placed[:, 0])[0])


def test_formation_design_unknown_shape(tmp_path: Path) -> None:
    result = RUNNER.invoke(app, ["formation", "design", "hexagon", "-o", str(tmp_path / "x")])
    assert result.exit_code == 2
    _one_error_line(result.output)


def test_play_and_topic_refuse_bad_input_in_one_line(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    runs = str(tmp_path / "runs")
    for command in (
        ["play", str(text)],
        ["play", str(text), "--robot", "1"],
        ["play", str(tmp_path / "missing.mcap")],
        ["topic", "pub", "robot/1/cmd", "{not json", "--runs-dir", runs],
        ["topic", "hz", "world/state", "--window", "1", "--runs-dir", runs],
        ["topic", "list", "--run", "bad/id", "--runs-dir", runs],
        ["topic", "echo", "robot/1/cmd", "--run", "nosuch", "--runs-dir", runs],
    ):
        result = RUNNER.invoke(app, command)
        assert result.exit_code == 2, (command, result.output)
        _one_error_line(result.output)


def test_play_refuses_a_recording_without_its_run(tmp_path: Path) -> None:
    """An MCAP that is not a swarm recording (no run or scenario metadata)."""
    from mcap.writer import Writer

    other = tmp_path / "other.mcap"
    with other.open("wb") as stream:
        writer = Writer(stream)
        writer.start()
        writer.finish()
    result = RUNNER.invoke(app, ["play", str(other), "--rate", "0"])
    assert result.exit_code == 2
    assert "no run or scenario metadata" in _one_error_line(result.output)
