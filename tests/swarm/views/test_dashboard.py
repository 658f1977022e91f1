"""The dashboard's rendering, without a terminal."""

from __future__ import annotations

from rich.console import Console

from swarm.views.dashboard import RobotRow, Snapshot, plain_line, render


def _snapshot() -> Snapshot:
    return Snapshot(
        run="r1",
        sim_s=12.5,
        duration_s=30.0,
        wall_s=5.0,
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
