"""``swarm bench``'s result for people: the lockstep table and the one-line figures."""

from __future__ import annotations

from typing import Any

from rich.console import RenderableType
from rich.table import Table


def bench_report(result: dict[str, Any]) -> list[RenderableType]:
    """What ``swarm bench`` prints, in order."""
    rtt = result["round_trip_ms"]
    lines: list[RenderableType] = []
    lines.append(
        f"{result['cpu_count']} CPUs; zenoh round trip p50 {rtt['p50']} ms, "
        f"p99 {rtt['p99']} ms ({rtt['payload_bytes']} B)"
    )
    table = Table(
        "n", "topology", "recorder", "steps/s", "ms/step", "x round trip", "ms/step/robot",
        "robot RSS (MB)", "not recorded", "CPU ms/step: world, robots, recorder, router",
    )  # fmt: skip
    for row in [*result["lockstep"], *result["other_topology"]]:
        cpu = row["cpu_ms_per_step"] or {}
        table.add_row(
            str(row["n"]),
            row["topology"],
            "on" if row["recorder"] else "off",
            f"{row['steps_per_s']:.0f}",
            f"{row['ms_per_step']:.3f}",
            f"{row['ms_per_step_over_round_trip']:.1f}",
            f"{row['ms_per_step_per_robot']:.4f}",
            str(row["robot_rss_mb_max"]),
            "-" if row["recorder_lost"] is None else str(row["recorder_lost"]),
            ", ".join(f"{cpu.get(k, 0):.2f}" for k in ("world", "robots", "recorder", "router")),
        )
    lines.append(table)
    rt = result["realtime"]
    lines.append(
        f"real time n={rt['n']} at {rt['rate_hz']} Hz: obs->cmd latency "
        f"{rt['obs_to_cmd_latency_ms']} ms, missed {rt['missed_periods']} of "
        f"{rt['periods']} periods ({rt['missed_share']:.3%})"
    )
    rec = result["recorder"]
    lines.append(
        f"recorder alone: {rec['record_rate_per_cpu_s']} messages recorded per CPU second, "
        f"{rec['lost']} lost of {rec['published']} (in world steps of "
        f"{rec['robots_per_step']} robots)"
    )
    return lines
