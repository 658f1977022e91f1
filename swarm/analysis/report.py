"""A run's analysis report for people: the summary lines, a Markdown page, a terminal table."""

from __future__ import annotations

from typing import Any

from rich.table import Table

from swarm.analysis.absences import absence_lines
from swarm.analysis.check import convergence_line, surprise_lines


def summary_lines(report: dict[str, Any]) -> list[str]:
    predicted, paper = report["predicted"], report.get("paper")
    lines = [
        f"error against eq. (20): {predicted['max_error_m']} m",
        convergence_line(report),
        *absence_lines(report["absences"]),
        f"min pair distance: {report['min_pair_distance_m']} m "
        f"(R{report['min_pair']['robots'][0]}-R{report['min_pair']['robots'][1]} "
        f"at {report['min_pair']['t_s']} s)",
        f"missed (held) commands: {report['missed_commands']}",
    ]
    if isinstance(paper, dict):
        lines.insert(
            1,
            f"error against the paper (eq. 27): {paper['max_error_m']} m raw, "
            f"{paper['max_error_rotated_m']} m after rotating "
            f"{paper['rotation_deg']} deg about TARGET",
        )
    if report.get("cannot_converge"):
        lines.append(f"det M^ near zero (cannot converge): {', '.join(report['cannot_converge'])}")
    if "min_obstacle_distance_m" in report:
        lines.append(
            f"min obstacle distance: {report['min_obstacle_distance_m']} m "
            f"at {report['min_obstacle_t_s']} s"
        )
    if "moving_target" in report:
        moving = report["moving_target"]
        lines.append(
            f"chasing a moving TARGET: troop offset {moving['troop_offset_m']} m = the arc's "
            f"static offset {moving['static_offset_m']} m (eq. 20) + a lag of "
            f"{moving['lag_m']} m ({moving['lag_per_speed_s']} s x its speed behind it)"
        )
    if report.get("faults_injected"):
        lines.append(f"faults injected: {report['faults_injected']}")
    if report.get("truncated"):
        lines.append("log truncated (its writer was killed): read up to the cut")
    lines += report.get("skipped_chunks", [])
    return lines + surprise_lines(report)


def markdown_report(report: dict[str, Any]) -> str:
    paper = report.get("paper")
    head = ["robot", "final x, y (m)", "eq. (20) x, y (m)", "d x, y (static)"]
    if isinstance(paper, dict):
        head.append("paper x, y (m)")
    rows = [
        f"## {report['scenario']}, run {report['run']}",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for name, pos in report["final"]["relative_positions"].items():
        cells = [
            name,
            _pair(pos),
            _pair(report["predicted"]["relative_positions"][name]),
            _pair(report["final"]["formation_vectors"][name]),
        ]
        if isinstance(paper, dict):
            cells.append(_pair(paper["relative_positions"][name]))
        rows.append("| " + " | ".join(cells) + " |")
    rows.append("")
    rows += [f"- {line}" for line in summary_lines(report)]
    return "\n".join(rows) + "\n"


def report_table(report: dict[str, Any]) -> Table:
    final = report["final"]
    predicted = report["predicted"]
    paper = report.get("paper")
    table = Table(
        "robot",
        "final x, y (m)",
        "eq. (20) x, y (m)",
        "d x, y (static)",
        *(["paper x, y (m)"] if isinstance(paper, dict) else []),
        title=f"{report['scenario']} run {report['run']}: relative to TARGET",
    )
    for name, pos in final["relative_positions"].items():
        row = [
            name,
            _pair(pos),
            _pair(predicted["relative_positions"][name]),
            _pair(final["formation_vectors"][name]),
        ]
        if isinstance(paper, dict):
            row.append(_pair(paper["relative_positions"][name]))
        table.add_row(*row)
    return table


def _pair(value: object) -> str:
    assert isinstance(value, list)
    return f"{value[0]:+.3f}, {value[1]:+.3f}"
