"""A grid of fault settings across seeds: how the law's outcome degrades with loss and delay."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.table import Table

from swarm.errors import SwarmError
from swarm.protocol.faults import plan_from_dict
from swarm.protocol.scenario import load_scenario
from swarm.testing import RunFailed, run_scenario

DIVERGED_M = 1.0
"""A run whose final arc is this far (m) from the paper's has not captured TARGET at all."""


@dataclass(frozen=True)
class Cell:
    drop: float
    delay_ms: float
    seed: int
    converged: bool
    error_m: float | None
    min_pair_m: float | None
    wall_s: float
    failed: str = ""


def sweep_plan(drop: float, delay_ms: float, on: str) -> dict[str, Any]:
    rule: dict[str, Any] = {"on": on}
    if drop:
        rule["drop"] = drop
    if delay_ms:
        rule["delay_ms"] = delay_ms
    return {"rules": [rule]} if len(rule) > 1 else {}


def run_sweep(
    scenario: str,
    drops: Sequence[float],
    delays_ms: Sequence[float],
    seeds: Sequence[int],
    *,
    on: str = "robot/**",
    duration_s: float | None = None,
    workdir: Path,
    on_cell: Callable[[Cell], None] | None = None,
) -> list[Cell]:
    load_scenario(scenario)  # a bad name fails before the first run
    for drop, delay in itertools.product(drops, delays_ms):
        plan_from_dict(sweep_plan(drop, delay, on), "sweep")
    cells = []
    for drop, delay, seed in itertools.product(drops, delays_ms, seeds):
        try:
            report = run_scenario(
                scenario,
                faults=sweep_plan(drop, delay, on),
                seed=seed,
                duration_s=duration_s,
                workdir=workdir,
            )
            paper = report.get("paper", {})
            cell = Cell(
                drop,
                delay,
                seed,
                bool(report["converged"]),
                paper.get("max_error_rotated_m", report["predicted"]["max_error_m"]),
                report["min_pair_distance_m"],
                report["wall_s"],
            )
        except (RunFailed, SwarmError) as exc:
            cell = Cell(drop, delay, seed, False, None, None, math.nan, failed=str(exc))
        cells.append(cell)
        if on_cell:
            on_cell(cell)
    return cells


def summarize(cells: list[Cell]) -> list[dict[str, Any]]:
    """One row per (drop, delay): how many seeds converged, mean and worst error, closest pair."""
    rows = []
    keyed = sorted({(c.drop, c.delay_ms) for c in cells})
    for drop, delay in keyed:
        group = [c for c in cells if (c.drop, c.delay_ms) == (drop, delay)]
        errors = [c.error_m for c in group if c.error_m is not None]
        pairs = [c.min_pair_m for c in group if c.min_pair_m is not None]
        rows.append(
            {
                "drop": drop,
                "delay_ms": delay,
                "runs": len(group),
                "converged": sum(c.converged for c in group),
                "mean_error_m": round(float(np.mean(errors)), 4) if errors else None,
                "max_error_m": round(float(np.max(errors)), 4) if errors else None,
                "min_pair_m": round(float(np.min(pairs)), 4) if pairs else None,
                "diverged": sum(c.error_m is not None and c.error_m > DIVERGED_M for c in group),
                "failed": sum(bool(c.failed) for c in group),
            }
        )
    return rows


def sweep_table(rows: list[dict[str, Any]], scenario: str, on: str) -> Table:
    """The summary rows as a terminal table (errors after the best rotation about TARGET)."""
    table = Table(
        "drop",
        "delay each way (ms)",
        "converged",
        "diverged",
        "mean error (m)",
        "worst error (m)",
        "closest pair (m)",
        title=f"{scenario}: outcome against loss and delay on {on} "
        "(error after the best rotation about TARGET)",
    )

    def error(value: float | None) -> str:
        return "-" if value is None else (f"{value:.4f}" if value <= DIVERGED_M else "diverged")

    for row in rows:
        table.add_row(
            f"{row['drop']:g}",
            f"{row['delay_ms']:g}",
            f"{row['converged']}/{row['runs']}",
            f"{row['diverged']}/{row['runs']}",
            error(row["mean_error_m"]),
            error(row["max_error_m"]),
            str(row["min_pair_m"]),
        )
    return table
