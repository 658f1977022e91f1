"""``swarm bench --scale``'s arithmetic and its report (the runs: tests/e2e/test_bench.py)."""

from __future__ import annotations

from rich.console import Console

from swarm.bench.report import scale_report
from swarm.bench.scale import growth_per_robot

RESULT = {
    "cpu_count": 2,
    "python": "3.11.7",
    "load_average_1m": {"start": 0.31, "end": 4.12},
    "sim_s": 1.0,
    "secure": True,
    "world_step": [
        {"n": 8, "cpu_ms_per_step": 0.3104, "cpu_us_per_robot": 38.8},
        {"n": 64, "cpu_ms_per_step": 0.9312, "cpu_us_per_robot": 14.55},
        {"n": 1024, "cpu_ms_per_step": 10.35, "cpu_us_per_robot": 10.11},
    ],
    "world_step_growth_per_robot": {"from_n": 64, "ratio": 0.7},
    "lockstep": [
        {
            "n": 8, "steps": 200, "steps_per_s": 201.3, "cpu_ms_per_step_total": 4.21,
            "cpu_ms_per_step_robot": {"mean": 0.311, "max": 0.402}, "robot_rss_mb_mean": 31.4,
            "start_to_first_step_s": 1.62, "recorder_lost": 0,
        },
        {
            "n": 256, "steps": 200, "steps_per_s": 7.9, "cpu_ms_per_step_total": 251.5,
            "cpu_ms_per_step_robot": None, "robot_rss_mb_mean": None,
            "start_to_first_step_s": None, "recorder_lost": 3,
        },
    ],
    "robot_cpu_per_step_largest_over_smallest_n": None,
    "analysis": [
        {"n": 8, "robot_states": 1608, "mcap_mb": 0.41, "cpu_s": 0.93,
         "robot_states_per_cpu_s": 1729},
    ],
}  # fmt: skip


def test_growth_per_robot_is_the_largest_n_s_cost_per_robot_over_the_smallest_s() -> None:
    rows = [{"n": 64, "ms": 1.28}, {"n": 1024, "ms": 20.48}, {"n": 256, "ms": None}]
    assert growth_per_robot(rows, lambda r: r["ms"]) == 1.0
    assert growth_per_robot(rows[:1], lambda r: r["ms"]) is None


def test_the_scale_report_fits_80_columns_and_shows_a_missing_figure_as_a_dash() -> None:
    console = Console(width=80, record=True, color_system=None)
    for renderable in scale_report(RESULT):
        console.print(renderable)
    text = console.export_text()
    assert max(map(len, text.splitlines())) <= 80, text
    assert "…" not in text, text
    for figure in ("10.350", "10.1", "0.70x", "201.3", "251.50", "0.311", "31.4", "1729"):
        assert figure in text, figure
    assert "largest n over smallest: -\n" in text
