"""``swarm up --controller``: one law for all robots or one robot's own, one-line errors; and
the robots' reports of a failed law picked out of their logs."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from swarm.cli import app
from swarm.cli.run import robot_law_failures, with_laws
from swarm.protocol.controller import failure_line
from swarm.protocol.scenario import BUILTIN, BUILTIN_LAW

RUNNER = CliRunner()


def test_one_law_for_all_then_each_robot_its_own_whatever_the_order():
    scenario = with_laws(BUILTIN["fig7"], ["3=pkg.b:Other", "pkg.a:Law", " 5 = pkg.c:Third "])
    laws = [scenario.controller.for_robot(i).class_path for i in range(1, 9)]
    assert (
        laws == ["pkg.a:Law"] * 2 + ["pkg.b:Other", "pkg.a:Law", "pkg.c:Third"] + ["pkg.a:Law"] * 3
    )
    assert with_laws(BUILTIN["fig7"], []).controller.for_robot(1).class_path == BUILTIN_LAW


@pytest.mark.parametrize(
    "flags, message",
    [
        (["nope"], "--controller 'nope': 'nope' is not a module:Class path"),
        (["9=a:B"], "--controller '9=a:B': no robot 9 (the scenario has 1..8)"),
        (["x=a:B"], "--controller 'x=a:B': 'x' is not a robot id"),
        (["a:B", "c:D"], "--controller: a:B and c:D: give one law for every robot"),
    ],
)
def test_a_bad_controller_flag_is_one_line_before_anything_starts(flags, message):
    args = [arg for flag in flags for arg in ("--controller", flag)]
    result = RUNNER.invoke(app, ["up", "--quiet", *args])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: {message}"), result.output


def test_law_failures_are_found_once_each_in_robot_order(tmp_path: Path):
    def logged(robot: int, why: str) -> str:
        line = failure_line(robot, "a.b:C", why)
        return f"2026-12-16 10:00:00,000 robot{robot} ERROR {line}\n"

    (tmp_path / "robot10.log").write_text(logged(10, "x"), encoding="utf-8")
    (tmp_path / "robot2.log").write_text(
        "starting\n" + logged(2, "y") + logged(2, "y"), encoding="utf-8"
    )
    (tmp_path / "world.log").write_text(logged(3, "not a robot's log"), encoding="utf-8")
    assert robot_law_failures(tmp_path) == [
        failure_line(2, "a.b:C", "y"),
        failure_line(10, "a.b:C", "x"),
    ]
    assert robot_law_failures(tmp_path / "missing") == []
