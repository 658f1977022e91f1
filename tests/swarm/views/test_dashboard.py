"""The dashboard's rendering, without a terminal."""

from __future__ import annotations

from rich.console import Console

from swarm.views.dashboard import (
    TABLE_ROWS,
    PaceMeter,
    RobotRow,
    Snapshot,
    plain_line,
    render,
)


def _snapshot() -> Snapshot:
    return Snapshot(
        run="r1",
        sim_s=12.5,
        duration_s=30.0,
        real_time_factor=2.5,
        steps_per_s=500.0,
        robots=[
            RobotRow(1, True, "end", True, 0.79, 0.071, 400.0, 0),
            RobotRow(2, False, "non-end", False, 1.2, 0.5, 0.0, 3),
        ],
    )


def test_render_fits_80_columns_and_shows_every_robot() -> None:
    console = Console(width=80, record=True, color_system=None)
    console.print(render(_snapshot()))
    text = console.export_text()
    assert "12.5 / 30 s" in text and "2.50x real time" in text and "500 steps/s" in text
    assert "R1" in text and "end" in text and "seen" in text and "0.79" in text
    assert "R2" in text and "down" in text and "hidden" in text
    assert max(len(line) for line in text.splitlines()) <= 80


def test_plain_line_for_logs() -> None:
    line = plain_line(_snapshot())
    assert line == ("t=12.5/30s 2.50x 500 steps/s robots up 1/2 seeing TARGET 1 missed 3")


def test_the_header_and_table_fit_80_columns_for_a_large_long_run() -> None:
    robots = [
        RobotRow(i, i % 2 == 0, "non-end", False, 123.45, 1.234, 1200.0, 99999)
        for i in range(1, 129)
    ]
    snap = Snapshot("r1", 1234.5, 3600.0, 123.45, 45678.0, robots)
    console = Console(width=80, record=True, color_system=None)
    console.print(render(snap, rows=len(robots)))  # every row, not the summary
    lines = console.export_text().splitlines()
    assert max(map(len, lines)) <= 80
    assert lines[0].startswith("t 1234.5 / 3600 s") and "45678 steps/s" in lines[0]
    assert lines[1].split() == [
        "robot",
        "alive",
        "role",
        "TARGET",
        "dist",
        "(m)",
        "|v~|",
        "(m/s)",
        "msg/s",
        "missed",
    ]
    assert "…" not in "\n".join(lines) and "R128" in lines[-1]


def test_a_view_attached_mid_run_reports_no_pace_until_it_has_measured_one() -> None:
    pace = PaceMeter(window_s=0.5)
    pace.observe(wall_s=100.0, step=4000, sim_s=20.0)  # 20 s into the run when it attached
    assert (pace.steps_per_s, pace.real_time_factor) == (0.0, 0.0)
    pace.observe(wall_s=100.2, step=4040, sim_s=20.2)  # too soon: no figure yet
    assert (pace.steps_per_s, pace.real_time_factor) == (0.0, 0.0)
    pace.observe(wall_s=101.0, step=4200, sim_s=21.0)
    assert pace.steps_per_s == 200.0 and pace.real_time_factor == 1.0


def test_a_large_troop_is_summarised_with_the_robots_that_need_looking_at() -> None:
    robots = [
        RobotRow(i, i not in (7, 200), "non-end", True, 0.5 + i / 100, 0.1, 347.0, 0)
        for i in range(1, 257)
    ]
    robots[8].missed_commands = 3  # R9
    console = Console(width=80, record=True, color_system=None)
    console.print(render(Snapshot("r1", 12.5, 60.0, 0.3, 60.0, robots)))
    lines = console.export_text().splitlines()
    assert max(map(len, lines)) <= 80 and len(lines) <= 20
    text = "\n".join(lines)
    assert "256 robots: 254 up, 2 down" in text and "missed commands 3" in text
    assert "dist to TARGET (m): min 0.51, median 1.79, max 3.06" in text
    listed = [line.split()[0] for line in lines if line.startswith("R")]
    assert listed[:3] == ["R200", "R7", "R9"]  # down first, then missed, then the farthest
    assert listed[3:] == ["R256", "R255", "R254", "R253", "R252"]
    assert "... and 248 more robots" in text
    every = render(Snapshot("r1", 12.5, 60.0, 0.3, 60.0, robots[:TABLE_ROWS]))
    console = Console(width=80, record=True, color_system=None)
    console.print(every)
    assert sum(line.startswith("R") for line in console.export_text().splitlines()) == TABLE_ROWS
