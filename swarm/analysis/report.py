"""A run's analysis report for people: the summary lines, a Markdown page, a terminal table."""

from __future__ import annotations

from typing import Any

from rich.table import Table

from swarm.analysis.absences import absence_lines
from swarm.analysis.check import convergence_line, surprise_lines


def _arc_line(report: dict[str, Any]) -> str:
    """The final arc against eq. (20)'s; for a plug-in law, that the paper's predictions (eq.
    20's arc, det M^) say nothing of it."""
    predicted = report["predicted"]
    if predicted is not None:
        return f"error against eq. (20): {predicted['max_error_m']} m"
    return (
        f"law: {', '.join(report['law']['classes'])}, not the paper's: the paper's predictions "
        "of the final arc and of the headings are not applicable"
    )


def summary_lines(report: dict[str, Any]) -> list[str]:
    paper = report.get("paper")
    lines = [
        _arc_line(report),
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


def _columns(report: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """The table's columns after ``robot``: each heading with the positions it shows."""
    final, predicted, paper = report["final"], report["predicted"], report.get("paper")
    columns = [("final x, y (m)", final["relative_positions"])]
    if predicted is not None:
        columns.append(("eq. (20) x, y (m)", predicted["relative_positions"]))
    columns.append(("d x, y (static)", final["formation_vectors"]))
    if isinstance(paper, dict):
        columns.append(("paper x, y (m)", paper["relative_positions"]))
    return columns


def markdown_report(report: dict[str, Any]) -> str:
    columns = _columns(report)
    head = ["robot", *(title for title, _ in columns)]
    rows = [
        f"## {report['scenario']}, run {report['run']}",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for name in report["final"]["relative_positions"]:
        cells = [name, *(_pair(positions[name]) for _, positions in columns)]
        rows.append("| " + " | ".join(cells) + " |")
    rows.append("")
    rows += [f"- {line}" for line in summary_lines(report)]
    return "\n".join(rows) + "\n"


def report_table(report: dict[str, Any]) -> Table:
    columns = _columns(report)
    table = Table(
        "robot",
        *(title for title, _ in columns),
        title=f"{report['scenario']} run {report['run']}: relative to TARGET",
    )
    for name in report["final"]["relative_positions"]:
        table.add_row(name, *(_pair(positions[name]) for _, positions in columns))
    return table


def _pair(value: object) -> str:
    assert isinstance(value, list)
    return f"{value[0]:+.3f}, {value[1]:+.3f}"
