"""``swarm bench``'s result for people: two tables and the one-line figures, in 80 columns."""

from __future__ import annotations

from typing import Any

from rich import box
from rich.console import RenderableType
from rich.table import Table

_CPU_PARTS = ("world", "robots", "recorder", "router")
_FLOOR_PARTS = ("world", "robots", "router")


def _narrow_table(title: str, *columns: str, text_columns: tuple[int, ...] = (1, 2)) -> Table:
    """A borderless table whose columns never wrap: numbers right-aligned, text (the
    ``text_columns``) left."""
    table = Table(
        title=title,
        title_justify="left",
        box=box.SIMPLE_HEAD,
        show_edge=False,
        pad_edge=False,
        collapse_padding=True,
    )
    for k, column in enumerate(columns):
        table.add_column(column, no_wrap=True, justify="left" if k in text_columns else "right")
    return table


def _setting(row: dict[str, Any]) -> tuple[str, str, str]:
    return str(row["n"]), row["topology"], "on" if row["recorder"] else "off"


def _figure(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def _times(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}x"


def _per_robot_max(row: dict[str, Any]) -> str:
    per_robot = row.get("cpu_ms_per_step_robot")
    return _figure(per_robot["max"] if per_robot else None, ".2f")


def _floor_table(floors: list[dict[str, Any]]) -> Table:
    """The bare floor at each n, and the runtime (recorder on) over it."""
    table = _narrow_table(
        "bare floor (no sim, no recorder): CPU ms per step; runtime over floor",
        "n", "topology", "steps/s", "ms/step", *_FLOOR_PARTS, "total", "x rate", "x CPU",
    )  # fmt: skip
    for row in floors:
        parts = row["cpu_ms_per_step"]
        over = row["runtime_over_floor"]
        table.add_row(
            str(row["n"]),
            row["topology"],
            f"{row['steps_per_s']:.0f}",
            f"{row['ms_per_step']:.3f}",
            *(f"{parts[k]:.2f}" for k in _FLOOR_PARTS),
            f"{row['cpu_ms_per_step_total']:.2f}",
            _figure(over["steps_per_s"], ".2f"),
            _figure(over["cpu_ms_per_step_total"], ".2f"),
        )
    return table


def _load_line(load: dict[str, Any]) -> str:
    quiet, loaded = load["quiet"], load["loaded"]
    return (
        f"beside {load['hogs']} CPU hogs (n={load['n']}, recorder on): "
        f"{_figure(loaded['cpu_ms_per_step_total'], '.2f')} CPU ms/step against "
        f"{_figure(quiet['cpu_ms_per_step_total'], '.2f')} quiet "
        f"(x{_figure(load['cpu_loaded_over_quiet'], '.2f')}); "
        f"{loaded['steps_per_s']:.0f} steps/s against {quiet['steps_per_s']:.0f}"
    )


def latency_text(percentiles: dict[str, float] | None) -> str:
    """``p50 0.41 ms, p99 1.2 ms`` (``-`` when nothing was measured), not a Python dict."""
    if not percentiles:
        return "-"
    return ", ".join(f"{name} {value:g} ms" for name, value in percentiles.items())


def bench_report(result: dict[str, Any]) -> list[RenderableType]:
    """What ``swarm bench`` prints, in order."""
    rtt = result["round_trip_ms"]
    lines: list[RenderableType] = [
        f"{result['cpu_count']} CPUs; zenoh round trip p50 {rtt['p50']} ms, "
        f"p99 {rtt['p99']} ms ({rtt['payload_bytes']} B)"
    ]
    rows = [*result["lockstep"], *result["other_topology"]]
    speed = _narrow_table(
        "lockstep",
        "n", "topology", "recorder", "steps/s", "ms/step", "x RTT", "ms/robot", "MB RSS/own",
        "lost",
    )  # fmt: skip
    cpu = _narrow_table(
        "CPU ms per step", "n", "topology", "recorder", *_CPU_PARTS, "total", "max/robot"
    )
    start_stop = _narrow_table(
        "start and stop (s)", "n", "topology", "recorder", "swarm up to step 1", "last step to exit"
    )
    for row in rows:
        speed.add_row(
            *_setting(row),
            f"{row['steps_per_s']:.0f}",
            f"{row['ms_per_step']:.3f}",
            f"{row['ms_per_step_over_round_trip']:.1f}",
            f"{row['ms_per_step_per_robot']:.4f}",
            f"{row['robot_rss_mb_max']}/{_figure(row.get('robot_own_mb_max'), '.1f')}",
            "-" if row["recorder_lost"] is None else str(row["recorder_lost"]),
        )
        per_part = row["cpu_ms_per_step"] or {}
        cpu.add_row(
            *_setting(row),
            *(f"{per_part.get(k, 0):.2f}" for k in _CPU_PARTS),
            _figure(row.get("cpu_ms_per_step_total"), ".2f"),
            _per_robot_max(row),
        )
        start_stop.add_row(
            *_setting(row),
            _figure(row.get("start_to_first_step_s"), ".2f"),
            _figure(row.get("last_step_to_exit_s"), ".2f"),
        )
    lines += [speed, cpu, start_stop]
    if result.get("floor"):
        lines.append(_floor_table(result["floor"]))
    if result.get("load"):
        lines.append(_load_line(result["load"]))
    rt = result["realtime"]
    lines.append(
        f"real time n={rt['n']} at {rt['rate_hz']} Hz: obs->cmd latency "
        f"{latency_text(rt['obs_to_cmd_latency_ms'])}; missed {rt['missed_periods']} of "
        f"{rt['periods']} periods ({rt['missed_share']:.3%})"
    )
    rec = result["recorder"]
    lines.append(
        f"recorder alone: {rec['record_rate_per_cpu_s']} messages recorded per CPU second, "
        f"{rec['lost']} lost of {rec['published']} (in world steps of "
        f"{rec['robots_per_step']} robots)"
    )
    return lines


def scale_report(result: dict[str, Any]) -> list[RenderableType]:
    """What ``swarm bench --scale`` prints: the world's step, the runs and the analysis by n."""
    world = _narrow_table(
        "the world's step without I/O (CPU)", "n", "ms/step", "µs/robot", text_columns=()
    )
    for row in result["world_step"]:
        world.add_row(
            str(row["n"]), f"{row['cpu_ms_per_step']:.3f}", f"{row['cpu_us_per_robot']:.1f}"
        )
    growth = result["world_step_growth_per_robot"]
    runs = _narrow_table(
        "lockstep, recorder on",
        "n", "steps/s", "CPU ms/step", "ms/robot mean", "RSS MB mean", "to step 1 s", "lost",
        text_columns=(),
    )  # fmt: skip
    for row in result["lockstep"]:
        per_robot = row.get("cpu_ms_per_step_robot")
        runs.add_row(
            str(row["n"]),
            f"{row['steps_per_s']:.1f}",
            _figure(row.get("cpu_ms_per_step_total"), ".2f"),
            _figure(per_robot["mean"] if per_robot else None, ".3f"),
            _figure(row.get("robot_rss_mb_mean"), ".1f"),
            _figure(row.get("start_to_first_step_s"), ".1f"),
            "-" if row["recorder_lost"] is None else str(row["recorder_lost"]),
        )
    analysis = _narrow_table(
        "swarm analyze",
        "n", "robot-states", "MCAP MB", "CPU s", "robot-states/CPU s",
        text_columns=(),
    )  # fmt: skip
    for row in result["analysis"]:
        analysis.add_row(
            str(row["n"]),
            str(row["robot_states"]),
            f"{row['mcap_mb']:.1f}",
            f"{row['cpu_s']:.2f}",
            _figure(row.get("robot_states_per_cpu_s"), ".0f"),
        )
    load = result["load_average_1m"]
    return [
        world,
        f"per robot, n = {growth['from_n']} to the largest: {_times(growth['ratio'])}",
        runs,
        "robot CPU per step, largest n over smallest: "
        + _times(result["robot_cpu_per_step_largest_over_smallest_n"]),
        analysis,
        f"{result['cpu_count']} CPUs; load average {load['start']} at the start, "
        f"{load['end']} at the end",
    ]
