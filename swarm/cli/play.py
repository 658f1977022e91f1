"""``swarm play``: a recording back onto the bus, or one robot replayed against it."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from swarm.cli.common import Command, fail, stderr, stdout

app = typer.Typer(rich_markup_mode=None)


@app.command(cls=Command, short_help="Put a recording back onto the bus, or replay one robot.")
def play(
    path: Annotated[Path, typer.Argument(metavar="RUN.mcap", help="The run's MCAP file.")],
    rate: Annotated[
        float,
        typer.Option(
            metavar="X", help="Pace: 1 as recorded, 2 twice as fast, 0 as fast as possible."
        ),
    ] = 1.0,
    step: Annotated[
        bool, typer.Option("--step", help="Send one step per Enter on stdin (EOF stops).")
    ] = False,
    robot: Annotated[
        int | None,
        typer.Option(
            metavar="I",
            help="Replay robot I: feed a new robot process its recorded observations and diff "
            "its commands against the recorded ones (exit 1 if any differ).",
        ),
    ] = None,
    robot_scenario: Annotated[
        Path | None,
        typer.Option(
            metavar="FILE.toml",
            help="With --robot: the scenario TOML the robot gets (default: recorded).",
        ),
    ] = None,
    run_id: Annotated[
        str | None,
        typer.Option(metavar="ID", help="Play as this run id (default: the recorded one)."),
    ] = None,
    listen: Annotated[
        str,
        typer.Option(
            metavar="ENDPOINT", help="Where the played bus listens (tools --connect here)."
        ),
    ] = "tcp/127.0.0.1:0",  # :0 a free port, written to RUNS_DIR/RUN/bus.json
    wait_s: Annotated[
        float, typer.Option(metavar="S", help="Wait this long for a subscriber before sending.")
    ] = 2.0,
    runs_dir: Annotated[
        Path,
        typer.Option(metavar="DIR", help="Where to write RUNS_DIR/RUN/bus.json for the tools."),
    ] = Path("runs"),
) -> None:
    """Republish a recording onto the bus so that swarm view, swarm topic and Foxglove live
    see the old run as if it were running (it serves the run's scenario and holds its world's
    and robots' tokens); or, with --robot, check a robot's law against the recording."""
    from swarm.errors import SwarmError

    try:
        if robot is not None:
            _replay_robot(path, robot, robot_scenario, run_id)
            return
        _play(path, rate, step, run_id, listen, wait_s, runs_dir)
    except SwarmError as exc:
        raise fail(str(exc)) from None


def _replay_robot(path: Path, robot: int, scenario: Path | None, run_id: str | None) -> None:
    from swarm.launch.play import replay_robot

    replay = replay_robot(path, robot, run=run_id, scenario_file=scenario)
    diff = replay.diff
    stdout().print(
        f"robot {robot}: {replay.observations} observations fed, {diff.compared} commands "
        f"compared, {diff.differing} differ",
        highlight=False,
        soft_wrap=True,
    )
    if diff.first:
        stdout().print(f"first difference: {diff.first}", highlight=False, soft_wrap=True)
    if diff.differing:
        raise typer.Exit(1)


def _play(
    path: Path, rate: float, step: bool, run_id: str | None, listen: str, wait_s: float, runs: Path
) -> None:
    from swarm.bus.session import BusConfig
    from swarm.launch.play import play_recording
    from swarm.launch.rundir import remove_run_bus, write_run_bus
    from swarm.launch.spec import free_tcp_port

    if rate < 0:
        raise fail(f"--rate {rate:g}: expected 0 (as fast as possible) or more")
    if listen.endswith(":0"):  # a port of our choosing, so that bus.json can name it
        listen = f"{listen.removesuffix(':0')}:{free_tcp_port()}"
    written: list[Path] = []

    def started(run: str) -> None:
        written.append(runs / run)
        write_run_bus(runs / run, run, (listen,))
        stdout().print(f"playing {path} as run [bold]{run}[/] on {listen}", highlight=False)

    def next_step(steps: int) -> bool:
        if steps == 0:
            stderr().print("--step: Enter sends the next step, EOF (Ctrl-D) stops")
        return bool(sys.stdin.readline())

    try:
        result = play_recording(
            path,
            BusConfig(listen=(listen,)),
            run=run_id,
            rate=rate,
            next_step=next_step if step else None,
            wait_s=wait_s,
            on_started=started,
        )
    finally:
        for folder in written:
            remove_run_bus(folder)
    total = sum(result.published.values())
    stdout().print(
        f"played {result.steps} steps, {total} messages on {len(result.published)} keys"
        + (" (stopped)" if result.stopped else ""),
        highlight=False,
    )
