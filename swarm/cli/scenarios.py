"""Scenarios: ``scenarios`` (the built-in ones) and ``formation design`` (a new shape)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swarm.cli.common import Command, fail, stdout

app = typer.Typer(rich_markup_mode=None)


@app.command(cls=Command, short_help="List the built-in scenarios, or print one as TOML.")
def scenarios(
    show: Annotated[
        str | None, typer.Option(metavar="NAME", help="Print this scenario as TOML.")
    ] = None,
) -> None:
    """List the built-in scenarios (or print one as a TOML file to start from)."""
    from swarm.errors import SwarmError
    from swarm.protocol.scenario import BUILTIN, commented_toml, load_scenario

    if show is not None:
        try:
            text = commented_toml(load_scenario(show))
            stdout().print(text, markup=False, highlight=False, soft_wrap=True, end="")
        except SwarmError as exc:
            raise fail(str(exc)) from None
        return
    # No borders and the description last, taking what width is left: fits 80 columns.
    from rich import box
    from rich.table import Table

    table = Table(box=box.SIMPLE_HEAD, pad_edge=False, show_edge=False, collapse_padding=True)
    for column in ("name", "n", "heading", "formation", "TARGET (m)", "obst."):
        table.add_column(column, no_wrap=True)
    table.add_column("description")
    for s in BUILTIN.values():
        target = f"({s.target.x:g}, {s.target.y:g})"  # its velocity is in the description
        table.add_row(
            s.name,
            str(s.n),
            s.control.heading,
            s.control.formation,
            target,
            str(len(s.obstacles)),
            s.description,
        )
    stdout().print(table)


formation_app = typer.Typer(
    rich_markup_mode=None,
    help="Formation vectors for a wanted shape (eq. 23).",
    short_help="Formation vectors for a wanted shape (eq. 23)",
    no_args_is_help=True,
)


@formation_app.command(
    "design", cls=Command, short_help="Formation vectors for SHAPE, as a scenario."
)
def formation_design(
    shape: Annotated[
        str,
        typer.Argument(
            metavar="SHAPE|FILE",
            help="line, arc, triangle, circle, or a file of "
            "relative positions (CSV x,y or TOML positions).",
        ),
    ],
    out: Annotated[
        Path, typer.Option("--out", "-o", metavar="FILE.toml", help="Scenario TOML to write.")
    ],
    n: Annotated[int, typer.Option("-n", metavar="N", help="Robots (built-in shapes).")] = 8,
    size: Annotated[
        float | None,
        typer.Option(
            metavar="M",
            help="The shape's size in m (radius, length or side; default keeps 0.4 m clearance).",
        ),
    ] = None,
    base: Annotated[
        str, typer.Option(metavar="NAME", help="Scenario to take TARGET, gains and start from.")
    ] = "fig7",
    name: Annotated[
        str | None, typer.Option(metavar="NAME", help="Name of the new scenario.")
    ] = None,
) -> None:
    """Compute fixed formation vectors for SHAPE, write a scenario using them, and print
    where eq. (24) places the troop relative to TARGET."""
    from swarm.analysis.formation import (
        SHAPE_SIZE_PARAMETER,
        builtin_shape,
        design_scenario,
        load_shape_file,
    )
    from swarm.errors import SwarmError
    from swarm.protocol.scenario import load_scenario

    try:
        if shape in SHAPE_SIZE_PARAMETER:
            sizes = {SHAPE_SIZE_PARAMETER[shape]: size} if size is not None else {}
            wanted = builtin_shape(shape, n, **sizes)
        else:
            wanted = load_shape_file(shape)
        scenario, predicted = design_scenario(
            wanted, load_scenario(base), name or f"{Path(shape).stem}-{len(wanted)}"
        )
        out.write_text(scenario.to_toml(), encoding="utf-8")
    except (SwarmError, OSError) as exc:
        raise fail(str(exc)) from None
    from rich.table import Table

    table = Table(
        "robot",
        "wanted x, y (m)",
        "eq. (24) x, y (m)",
        "d x, y (static)",
        title=f"{scenario.name}: troop placement relative to TARGET",
    )
    for i, (w, p, d) in enumerate(
        zip(wanted, predicted, scenario.control.fixed_formation_vectors, strict=True)
    ):
        table.add_row(
            f"R{i + 1}",
            f"{w[0]:+.3f}, {w[1]:+.3f}",
            f"{p[0]:+.3f}, {p[1]:+.3f}",
            f"{d[0]:+.3f}, {d[1]:+.3f}",
        )
    stdout().print(table)
    stdout().print(f"wrote {out}; run it with: swarm up --scenario {out}")
