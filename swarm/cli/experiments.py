"""Batches of runs: ``sweep`` (outcome against faults) and ``bench`` (the runtime's speed)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from swarm.cli.common import console, err, fail, floats

if TYPE_CHECKING:
    from swarm.sweep import Cell

app = typer.Typer()


@app.command()
def sweep(
    scenario: Annotated[str, typer.Option("--scenario", "-s")] = "fig7",
    drops: Annotated[
        str, typer.Option("--drop", help="Drop probabilities, comma-separated.")
    ] = "0,0.2,0.4,0.6",
    delays: Annotated[
        str, typer.Option("--delay", help="Delays in ms, comma-separated.")
    ] = "0,50,100,150",
    seeds: Annotated[str, typer.Option(help="Seeds, comma-separated.")] = "1,2",
    on: Annotated[str, typer.Option(help="Keys the faults act on.")] = "robot/**",
    duration: Annotated[float | None, typer.Option(help="Simulated seconds per run.")] = None,
    runs_dir: Annotated[Path, typer.Option(help="Where run folders go.")] = Path("runs/sweep"),
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Run a grid of drop rate x delay across seeds; print the outcome of each setting."""
    from swarm.errors import SwarmError
    from swarm.sweep import run_sweep, summarize, sweep_table

    seed_list = [int(v) for v in floats(seeds, "--seeds")]

    def progress(cell: Cell) -> None:
        if not as_json:
            state = "failed" if cell.failed else ("converged" if cell.converged else "no")
            err.print(
                f"drop {cell.drop:g} delay {cell.delay_ms:g} ms seed {cell.seed}: {state}, "
                f"error {cell.error_m} m, closest pair {cell.min_pair_m} m",
                highlight=False,
            )

    try:
        cells = run_sweep(
            scenario,
            floats(drops, "--drop"),
            floats(delays, "--delay"),
            seed_list,
            on=on,
            duration_s=duration,
            workdir=runs_dir,
            on_cell=progress,
        )
    except SwarmError as exc:
        raise fail(str(exc)) from None
    rows = summarize(cells)
    if as_json:
        sys.stdout.write(json.dumps(rows, indent=2) + "\n")
        return
    console.print(sweep_table(rows, scenario, on))


@app.command()
def bench(
    sizes: Annotated[str, typer.Option(help="Robot counts, comma-separated.")] = "8,16,32,64",
    sim_s: Annotated[float, typer.Option(help="Simulated seconds per lockstep run.")] = 3.0,
    realtime_s: Annotated[float, typer.Option(help="Seconds of the real-time run.")] = 10.0,
    recorder_messages: Annotated[
        int, typer.Option(help="Messages for the recorder alone.")
    ] = 100_000,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Measure the runtime on this machine: Zenoh round trip, lockstep steps/s by n, real-time
    latency, recorder throughput, memory per robot."""
    from swarm.bench.measure import run_bench
    from swarm.bench.report import bench_report

    n_list = [int(v) for v in floats(sizes, "--sizes")]
    result = run_bench(
        n_list,
        sim_s,
        realtime_s,
        recorder_messages,
        report=None if as_json else lambda line: err.print(line),
    )
    if as_json:
        sys.stdout.write(json.dumps(result, indent=2) + "\n")
        return
    for renderable in bench_report(result):
        console.print(renderable)
