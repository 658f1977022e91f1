"""Batches of runs: ``sweep`` and ``experiment`` (outcome against any parameter) and ``bench``
(the runtime's speed)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from swarm.cli.common import Command, fail, floats, stderr, stdout

if TYPE_CHECKING:
    from collections.abc import Callable

    from swarm.sweep import Experiment, Row

app = typer.Typer(rich_markup_mode=None)

Jobs = Annotated[
    int | None,
    typer.Option(
        "--jobs", "-j", metavar="N", help="Cells run at once (default: half the cores, at least 1)."
    ),
]
Json = Annotated[bool, typer.Option("--json", help="Print JSON on stdout, no progress bar.")]


def _split(option: str, text: str) -> tuple[str, str]:
    field, sep, value = text.partition("=")
    if not sep or not field.strip() or not value.strip():
        raise fail(f"{option} {text!r}: expected FIELD=VALUE, e.g. control.tau_chain=2")
    return field.strip(), value


@app.command(cls=Command, short_help="Run a grid of settings across seeds (resumable).")
def sweep(
    scenario: Annotated[
        str,
        typer.Option(
            "--scenario", "-s", metavar="NAME|FILE", help="Built-in name or TOML file (every cell)."
        ),
    ] = "fig7",
    drops: Annotated[
        str | None,
        typer.Option(
            "--drop",
            metavar="P,...",
            help="Drop probabilities, comma-separated (default 0,0.2,0.4,0.6 without --grid).",
        ),
    ] = None,
    delays: Annotated[
        str | None,
        typer.Option(
            "--delay",
            metavar="MS,...",
            help="Delays in ms, comma-separated (default 0,50,100,150 without --grid).",
        ),
    ] = None,
    grid: Annotated[
        list[str] | None,
        typer.Option(
            "--grid",
            metavar="FIELD=V1,V2",
            help="Vary any scenario field (control.tau_chain, n, body.sensing_range_m...) or "
            "fault setting; repeat for more.",
        ),
    ] = None,
    fixed: Annotated[
        list[str] | None,
        typer.Option("--set", metavar="FIELD=VALUE", help="Set a field in every cell; repeat."),
    ] = None,
    seeds: Annotated[str, typer.Option(metavar="N,...", help="Seeds, comma-separated.")] = "1,2",
    on: Annotated[str, typer.Option(metavar="KEYS", help="Keys the faults act on.")] = "robot/**",
    duration: Annotated[
        float | None, typer.Option(metavar="S", help="Simulated seconds per run.")
    ] = None,
    runs_dir: Annotated[
        Path,
        typer.Option(metavar="DIR", help="The sweep's folder: a folder per cell, results.csv."),
    ] = Path("runs/sweep"),
    jobs: Jobs = None,
    as_json: Json = False,
) -> None:
    """Run a grid (drop rate x delay by default, or any fields with --grid) across seeds;
    print the outcome of each setting. Run it again to resume: done cells are kept."""
    from swarm.protocol.scenario import parse_value, parse_values
    from swarm.sweep import sweep_experiment

    axes: dict[str, list[Any]] = {}
    if drops is not None or not grid:
        axes["drop"] = floats(drops or "0,0.2,0.4,0.6", "--drop")
    if delays is not None or not grid:
        axes["delay_ms"] = floats(delays or "0,50,100,150", "--delay")
    for text in grid or []:
        field, values = _split("--grid", text)
        axes[field] = parse_values(values)
    settings = dict(_split("--set", text) for text in fixed or [])
    set_values = {k: parse_value(v) for k, v in settings.items()}
    if duration is not None:
        set_values["duration_s"] = duration
    seed_list = [int(v) for v in floats(seeds, "--seeds")]
    experiment = _or_fail(
        lambda: sweep_experiment(scenario, axes, seed_list, fixed=set_values, on=on)
    )
    _run(experiment, runs_dir, jobs, as_json, summary_json=True)


@app.command(cls=Command, short_help="Run an experiment file: a grid or cells (resumable).")
def experiment(
    file: Annotated[Path, typer.Argument(metavar="FILE.toml", help="The experiment file.")],
    runs_dir: Annotated[
        Path,
        typer.Option(metavar="DIR", help="Where the experiment's folder (named after it) goes."),
    ] = Path("runs"),
    jobs: Jobs = None,
    as_json: Json = False,
) -> None:
    """Run an experiment file: a grid or a list of cells over any scenario field, fault
    setting, n and seed (README: Experiments). Run it again to resume."""
    from swarm.sweep import load_experiment

    chosen = _or_fail(lambda: load_experiment(file))
    _run(chosen, runs_dir / chosen.name, jobs, as_json, summary_json=False)


def _or_fail(build: Any) -> Any:
    from swarm.errors import SwarmError

    try:
        return build()
    except SwarmError as exc:
        raise fail(str(exc)) from None


def _run(
    experiment: Experiment, folder: Path, jobs: int | None, as_json: bool, summary_json: bool
) -> None:
    """Run with a progress bar on stderr; print the summary (or JSON), exit 130 if interrupted."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskID,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from swarm.sweep import default_jobs, run_experiment, setting_columns, summarize, summary_table

    progress = Progress(
        TextColumn("cells"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
        console=stderr(),
        disable=as_json,
    )
    task: list[TaskID] = []

    def on_progress(done: float, total: int) -> None:
        if not task:  # cells already on disk are not counted in the speed estimate
            task.append(progress.add_task("cells", total=total, completed=int(done)))
        progress.update(task[0], completed=done)

    def on_row(row: Row) -> None:
        state = f"failed: {row['failed']}" if row["failed"] else row["outcome"]
        if not as_json:
            progress.console.print(f"{row['cell']}: {state}", highlight=False, markup=False)

    with progress:
        outcome = _or_fail(
            lambda: run_experiment(
                experiment,
                folder,
                jobs=jobs if jobs is not None else default_jobs(),
                on_progress=on_progress,
                on_row=on_row,
            )
        )
    if outcome.interrupted:
        where = f" (in {outcome.results[0]})" if outcome.results else ""
        raise fail(
            f"interrupted: {len(outcome.rows)} of {outcome.total} cells done{where}; "
            "run the same command again to resume",
            130,
        )
    group_by = setting_columns(experiment)
    summary = summarize(outcome.rows, group_by)
    if as_json:
        data = summary if summary_json else outcome.rows
        sys.stdout.write(json.dumps(data, indent=2) + "\n")
        return
    title = f"{experiment.scenario}, faults on {experiment.on}: {outcome.total} runs"
    stdout().print(summary_table(summary, group_by, title))
    stderr().print(
        f"{outcome.ran} run now, {outcome.total - outcome.ran} found done; results: "
        + ", ".join(map(str, outcome.results)),
        highlight=False,
    )


@app.command(cls=Command, short_help="Measure the runtime's speed on this machine.")
def bench(
    sizes: Annotated[
        str | None,
        typer.Option(
            metavar="N,...",
            help="Robot counts, comma-separated [default: 8,16,32,64; with --scale 8,128,256].",
            show_default=False,
        ),
    ] = None,
    sim_s: Annotated[
        float, typer.Option(metavar="S", help="Simulated seconds per lockstep run.")
    ] = 3.0,
    realtime_s: Annotated[
        float, typer.Option(metavar="S", help="Seconds of the real-time run.")
    ] = 10.0,
    recorder_messages: Annotated[
        int, typer.Option(metavar="N", help="Messages for the recorder alone.")
    ] = 100_000,
    as_json: Annotated[
        bool, typer.Option("--json", help="The figures as JSON on stdout, no progress lines.")
    ] = False,
    insecure: Annotated[
        bool, typer.Option("--insecure", help="Runs on the open bus (swarm up --insecure).")
    ] = False,
    cli: Annotated[
        bool,
        typer.Option("--cli", help="Only the CPU seconds of swarm --help (and its parts)."),
    ] = False,
    floor_s: Annotated[
        float, typer.Option(metavar="S", help="Wall seconds of the bare floor at each n.")
    ] = 2.0,
    no_load: Annotated[
        bool,
        typer.Option("--no-load", help="Skip the run beside two CPU hogs (loaded machine)."),
    ] = False,
    scale: Annotated[
        bool,
        typer.Option(
            "--scale",
            help="Only how costs grow with n: the world's step at n = 8, 64, 256, 1024, "
            "lockstep runs and swarm analyze at --sizes.",
        ),
    ] = False,
) -> None:
    """Measure the runtime on this machine: Zenoh round trip, lockstep steps/s by n against a
    bare lockstep's floor, CPU per step per process, start and stop times, the same run on a
    loaded machine, real-time latency, recorder throughput, memory per robot."""
    if cli:
        from swarm.bench.cli_cost import cli_cost

        sys.stdout.write(json.dumps(cli_cost(), indent=2) + "\n")
        return
    say = None if as_json else lambda line: stderr().print(line)
    if scale:
        _bench_scale(sizes or "8,128,256", sim_s, not insecure, as_json, say)
        return
    from swarm.bench.measure import run_bench
    from swarm.bench.report import bench_report

    n_list = [int(v) for v in floats(sizes or "8,16,32,64", "--sizes")]
    result = run_bench(
        n_list,
        sim_s,
        realtime_s,
        recorder_messages,
        report=say,
        secure=not insecure,
        floor_s=floor_s,
        load=not no_load,
    )
    if as_json:
        sys.stdout.write(json.dumps(result, indent=2) + "\n")
        return
    for renderable in bench_report(result):
        stdout().print(renderable)


def _bench_scale(
    sizes: str, sim_s: float, secure: bool, as_json: bool, say: Callable[[str], None] | None
) -> None:
    from swarm.bench.report import scale_report
    from swarm.bench.scale import run_scale_bench

    n_list = [int(v) for v in floats(sizes, "--sizes")]
    result = run_scale_bench(run_sizes=n_list, sim_s=sim_s, secure=secure, report=say)
    if as_json:
        sys.stdout.write(json.dumps(result, indent=2) + "\n")
        return
    for renderable in scale_report(result):
        stdout().print(renderable)
