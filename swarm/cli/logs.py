"""Commands over recorded runs: ``analyze``, ``plot``, ``export`` and ``info``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from swarm.cli.common import console, fail

app = typer.Typer()


@app.command("analyze")
def analyze_cmd(
    paths: Annotated[
        list[Path], typer.Argument(help="The run's MCAP file (or its parts, in order).")
    ],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable report.")] = False,
    markdown: Annotated[bool, typer.Option("--markdown", help="The report as Markdown.")] = False,
) -> None:
    """Check a recorded run against the paper: final formation, eq. (20), collisions."""
    from swarm.analysis.check import analyze
    from swarm.analysis.report import markdown_report, report_table, summary_lines
    from swarm.errors import SwarmError
    from swarm.logs.runlog import read_run

    try:
        report = analyze(read_run(paths))
    except SwarmError as exc:
        raise fail(str(exc)) from None
    if as_json:
        sys.stdout.write(json.dumps(report, indent=2) + "\n")
        return
    if markdown:
        sys.stdout.write(markdown_report(report))
        return
    console.print(report_table(report))
    for line in summary_lines(report):
        console.print(line, highlight=False)


@app.command()
def plot(
    paths: Annotated[list[Path], typer.Argument(help="The run's MCAP file (or its parts).")],
    out_dir: Annotated[
        Path, typer.Option("--out-dir", "-o", help="Folder for the figures.")
    ] = Path("."),
    formats: Annotated[str, typer.Option(help="Comma-separated: png, svg.")] = "png,svg",
) -> None:
    """Draw the run like the paper's figures: trajectories, final formation, time series."""
    from swarm.analysis.plot import plot_run
    from swarm.errors import SwarmError
    from swarm.logs.runlog import read_run

    try:
        written = plot_run(read_run(paths), out_dir, tuple(f for f in formats.split(",") if f))
    except SwarmError as exc:
        raise fail(str(exc)) from None
    for path in written:
        console.print(f"wrote {path}")


@app.command()
def export(
    paths: Annotated[list[Path], typer.Argument(help="The run's MCAP file (or its parts).")],
    foxglove: Annotated[
        Path,
        typer.Option(
            "--foxglove", help="MCAP file to write, every channel as JSON with a JSON schema."
        ),
    ],
) -> None:
    """Rewrite a run for Foxglove, which decodes JSON but not msgpack."""
    from swarm.errors import SwarmError
    from swarm.foxglove.export import export_foxglove

    try:
        counts = export_foxglove(paths, foxglove)
    except SwarmError as exc:
        raise fail(str(exc)) from None
    console.print(f"wrote {foxglove}: {sum(counts.values())} messages on {len(counts)} channels")


@app.command()
def info(path: Annotated[Path, typer.Argument(help="An MCAP file.")]) -> None:
    """What an MCAP holds: scenario, run, duration, channels and message counts."""
    from swarm.errors import SwarmError
    from swarm.logs.info import run_info

    try:
        about = run_info(path)
    except SwarmError as exc:
        raise fail(str(exc)) from None
    console.print_json(json.dumps(about, default=str))
