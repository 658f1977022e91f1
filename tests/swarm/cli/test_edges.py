"""Rough edges of the CLI: what a run says it recorded, --record onto a file, help texts."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from swarm.cli import app
from swarm.cli.run import recording_lines
from tests.swarm.runlog_fixture import FixtureRun

RUNNER = CliRunner()


def test_record_onto_an_existing_file_is_refused_without_force(tmp_path: Path) -> None:
    kept = tmp_path / "kept.mcap"
    kept.write_bytes(b"an earlier run")
    runs = tmp_path / "runs"
    result = RUNNER.invoke(app, ["up", "--record", str(kept), "--runs-dir", str(runs), "-q"])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: --record ")
    assert str(kept) in lines[0] and "--force" in lines[0]
    assert kept.read_bytes() == b"an earlier run" and not runs.exists()


def test_force_lets_record_onto_an_existing_file(tmp_path: Path) -> None:
    kept = tmp_path / "kept.mcap"
    kept.write_bytes(b"an earlier run")
    args = ["up", "--record", str(kept), "--force", "--restart", "sometimes", "-q"]
    result = RUNNER.invoke(app, [*args, "--runs-dir", str(tmp_path / "runs")])
    assert result.exit_code == 2 and "--restart" in result.output  # past the --record check
    assert "--record" not in result.output


def test_a_run_stopped_before_the_recorder_opened_its_file_says_so(tmp_path: Path) -> None:
    never = tmp_path / "cc.mcap"
    lines = recording_lines([never], interrupted=True)
    assert not any(line.startswith("recorded to") for line in lines)
    assert not any("log finished" in line for line in lines)
    assert any(line.startswith("nothing recorded to") and str(never) in line for line in lines)


def test_a_run_stopped_after_it_recorded_names_its_file(tmp_path: Path) -> None:
    written = tmp_path / "cc.mcap"
    written.write_bytes(b"\x89MCAP0\r\n")
    assert recording_lines([written], interrupted=True) == [
        f"recorded to {written}",
        "interrupted: children stopped, log finished",
    ]
    assert recording_lines([], interrupted=True) == ["interrupted: children stopped"]


def _every_command() -> list[tuple[str, ...]]:
    import typer

    def walk(command: Any, path: tuple[str, ...]) -> list[tuple[str, ...]]:
        found = [path]
        for name, sub in sorted(getattr(command, "commands", {}).items()):
            found += walk(sub, (*path, name))
        return found

    return walk(typer.main.get_command(app), ())


@pytest.mark.parametrize("command", _every_command(), ids=" ".join)
def test_help_texts_are_clean_at_80_columns(command: tuple[str, ...]) -> None:
    result = RUNNER.invoke(app, [*command, "--help"], env={"COLUMNS": "80"})
    assert result.exit_code == 0, result.output
    text = result.output
    assert max(map(len, text.splitlines())) <= 80, text
    assert not re.search(r"<\w[\w\[\] ]*>|\{\w+\}", text), text  # typer's <int>, {paths}
    assert "  ." not in text and " ," not in text, text  # words lost to markup
    listed = re.findall(r"^  [a-z]+ {2,}(.*)$", text.split("Commands:")[-1], re.MULTILINE)
    if "Commands:" in text:  # one-line summaries, never cut after "eq."
        assert listed and not any(s.endswith((" eq.", "(eq.", "...")) for s in listed), text


def test_working_shows_progress_after_a_while_on_a_terminal_and_never_when_quiet(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import io
    import time

    from rich.console import Console

    from swarm.cli import common
    from swarm.cli.common import working

    def terminal(into: io.StringIO) -> Console:
        return Console(file=into, force_terminal=True, width=100)

    quick = io.StringIO()
    with working("reading run.mcap", console=terminal(quick)) as work:
        work.done(1, 2)
    assert "reading" not in quick.getvalue()  # work quicker than SHOW_AFTER_S draws nothing
    monkeypatch.setattr(common, "SHOW_AFTER_S", 0.05)
    shown = io.StringIO()
    with working("reading run.mcap", console=terminal(shown)) as work:
        work.done(50, 200)
        time.sleep(0.4)
        work("checking against the theory")
        time.sleep(0.4)
    text = shown.getvalue()
    assert "reading run.mcap" in text and "25%" in text
    assert "checking against the theory" in text
    hidden = io.StringIO()
    with working("reading", quiet=True, console=terminal(hidden)) as work:
        work.done(1, 2)
        time.sleep(0.2)
    assert hidden.getvalue() == ""


def test_analyze_and_info_json_carry_no_progress(fig7_run: FixtureRun) -> None:
    for command in (["analyze", "--json"], ["info", "--json"]):
        result = RUNNER.invoke(app, [*command, str(fig7_run.path)])
        assert result.exit_code == 0, result.output
        json.loads(result.stdout)
        assert result.stderr == ""


def test_the_router_config_flag_has_one_name() -> None:
    from tests.swarm.cli.test_readme import command_of, flags_of

    for line in ("swarm up", "swarm router"):
        flags = flags_of(command_of(line)[0])
        assert "--router-config" in flags and "--zenoh-config" not in flags, line


def test_every_option_says_what_it_does() -> None:
    import typer

    def undocumented(command: Any, path: str) -> list[str]:
        found = [
            f"{path} {param.opts[0]}"
            for param in command.params
            if not getattr(param, "help", None) and param.name != "help"
        ]
        for name, sub in getattr(command, "commands", {}).items():
            found += undocumented(sub, f"{path} {name}")
        return found

    assert undocumented(typer.main.get_command(app), "swarm") == []


def test_plot_without_matplotlib_names_the_extra_to_install(
    fig7_run: FixtureRun, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    result = RUNNER.invoke(app, ["plot", str(fig7_run.path), "-o", str(tmp_path)])
    assert result.exit_code == 2, result.output
    assert "pip install 'swarm[plot]'" in result.stderr, result.stderr


def test_an_error_is_shown_as_written_never_read_as_markup(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from swarm.cli.common import fail

    hint = "needs [data] and [parquet]: pip install 'swarm[data]'"
    fail(hint)
    assert capsys.readouterr().err == f"error: {hint}\n"


def test_a_ctrl_c_held_while_the_command_starts_is_raised_when_it_runs() -> None:
    import signal

    from swarm import entry

    before = signal.getsignal(signal.SIGINT)
    try:
        entry.hold()
        signal.raise_signal(signal.SIGINT)  # remembered: no KeyboardInterrupt here
        with pytest.raises(KeyboardInterrupt):
            entry.release()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        entry.release()  # nothing held: nothing happens
    finally:
        signal.signal(signal.SIGINT, before)


@pytest.mark.parametrize("command", _every_command()[1:], ids=" ".join)
def test_every_command_raises_a_held_ctrl_c_and_answers_it(command: tuple[str, ...]) -> None:
    import typer

    from swarm.cli.common import Command

    found: Any = typer.main.get_command(app)
    for name in command:
        found = found.commands[name]
    assert isinstance(found, Command) or hasattr(found, "commands"), command


def test_the_installed_command_holds_ctrl_c_from_its_first_line() -> None:
    from importlib.metadata import entry_points

    (script,) = entry_points(group="console_scripts", name="swarm")
    assert script.value == "swarm.entry:main", "reinstall: pip install -e ."


GO_TO_TARGET = "robot_agent.examples.go_to_target:GoToTarget"


def test_analyze_of_a_plug_in_law_claims_nothing_of_the_paper_s_law(tmp_path: Path) -> None:
    from swarm.protocol.scenario import BUILTIN, with_overrides
    from tests.swarm.runlog_fixture import write_run_log

    scenario = with_overrides(BUILTIN["fig7"], {"n": 3, "controller.class": GO_TO_TARGET})
    run = write_run_log(tmp_path / "greedy.mcap", scenario, 600)
    shown = RUNNER.invoke(app, ["analyze", str(run.path)], env={"COLUMNS": "200"})
    assert shown.exit_code == 0, shown.output
    text = shown.stdout
    assert "eq. (20)" not in text and "eq. 27" not in text and "det M" not in text, text
    assert f"law: {GO_TO_TARGET}" in text and "not applicable" in text, text
    report = json.loads(RUNNER.invoke(app, ["analyze", "--json", str(run.path)]).stdout)
    assert report["law"] == {"paper": False, "classes": [GO_TO_TARGET]}
    assert report["predicted"] is None and "paper" not in report
    assert "det_m_hat" not in report and "cannot_converge" not in report
    markdown = RUNNER.invoke(app, ["analyze", "--markdown", str(run.path)]).stdout
    assert "eq. (20)" not in markdown and "not applicable" in markdown, markdown


def test_analyze_of_the_paper_s_law_says_so(fig7_run: FixtureRun) -> None:
    report = json.loads(RUNNER.invoke(app, ["analyze", "--json", str(fig7_run.path)]).stdout)
    assert report["law"] == {"paper": True, "classes": ["robot_agent.yamaguchi:Yamaguchi"]}
    assert report["predicted"]["max_error_m"] > 0 and "det_m_hat" in report


@pytest.mark.parametrize("command", _every_command(), ids=" ".join)
def test_every_usage_line_is_clean(command: tuple[str, ...]) -> None:
    result = RUNNER.invoke(app, [*command, "--help"], env={"COLUMNS": "80"})
    (usage,) = [line for line in result.output.splitlines() if line.startswith("Usage:")]
    assert "...." not in usage, usage  # typer adds "..." to a metavar that already has it
