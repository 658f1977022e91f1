"""``swarm bench``'s printed report fits 80 columns and says latency in words, not a dict."""

from __future__ import annotations

from typing import Any

from rich.console import Console

from swarm.bench.report import bench_report, latency_text


def _row(n: int, topology: str, recorder: bool) -> dict[str, Any]:
    return {
        "n": n,
        "topology": topology,
        "recorder": recorder,
        "steps_per_s": 1234.5,
        "ms_per_step": 12.3456,
        "ms_per_step_over_round_trip": 101.25,
        "ms_per_step_per_robot": 0.19290,
        "robot_rss_mb_max": 44.1,
        "robot_own_mb_max": 13.2,
        "recorder_lost": 0 if recorder else None,
        "cpu_ms_per_step": {"world": 1.25, "robots": 20.5, "recorder": 0.75, "router": 3.5},
        "cpu_ms_per_step_total": 26.125,
        "cpu_ms_per_step_robot": {"mean": 2.5625, "max": 2.875},
        "start_to_first_step_s": 4.375,
        "last_step_to_exit_s": None,
    }


def _floor(n: int, topology: str) -> dict[str, Any]:
    return {
        "n": n,
        "topology": topology,
        "steps_per_s": 2468.5,
        "ms_per_step": 0.4051,
        "cpu_ms_per_step": {"world": 0.625, "robots": 1.5, "router": 0.0},
        "cpu_ms_per_step_total": 2.125,
        "runtime_over_floor": {"steps_per_s": 0.5, "cpu_ms_per_step_total": 12.29},
    }


RESULT: dict[str, Any] = {
    "cpu_count": 2,
    "round_trip_ms": {"p50": 0.121, "p99": 0.452, "payload_bytes": 512},
    "lockstep": [_row(n, "mesh" if n < 48 else "router", r) for n in (8, 64) for r in (1, 0)],
    "other_topology": [_row(8, "router", True), _row(64, "mesh", True)],
    "floor": [_floor(8, "mesh"), _floor(64, "router")],
    "load": {
        "n": 8,
        "hogs": 2,
        "quiet": {"steps_per_s": 150.0, "cpu_ms_per_step_total": 7.5},
        "loaded": {"steps_per_s": 75.0, "cpu_ms_per_step_total": 15.25},
        "cpu_loaded_over_quiet": 2.033,
    },
    "realtime": {
        "n": 8,
        "rate_hz": 200.0,
        "obs_to_cmd_latency_ms": {"p50": 0.812, "p99": 3.25},
        "missed_periods": 3,
        "periods": 2000,
        "missed_share": 0.0015,
    },
    "recorder": {
        "record_rate_per_cpu_s": 41234,
        "lost": 0,
        "published": 100000,
        "robots_per_step": 64,
    },
}


def test_the_bench_report_fits_80_columns_without_cutting_a_cell() -> None:
    console = Console(width=80, record=True, color_system=None)
    for renderable in bench_report(RESULT):
        console.print(renderable)
    text = console.export_text()
    assert max(map(len, text.splitlines())) <= 80, text
    assert "…" not in text, text  # no column squeezed into an ellipsis
    figures = ("1234", "12.346", "101.2", "0.1929", "44.1/13.2", "20.50", "41234")
    figures += ("26.12", "2.88", "4.38", "2468", "0.405", "2.12", "12.29", "15.25", "x2.03")
    for figure in figures:
        assert figure in text, figure
    assert "{" not in text and "p50 0.812 ms, p99 3.25 ms" in text.replace("\n", " ")


def test_latency_without_samples_is_a_dash() -> None:
    assert latency_text(None) == "-"


def test_the_report_without_the_loaded_run_or_the_floor_leaves_them_out() -> None:
    result = {key: value for key, value in RESULT.items() if key not in ("load", "floor")}
    console = Console(width=80, record=True, color_system=None)
    for renderable in bench_report(result):
        console.print(renderable)
    text = console.export_text()
    assert "hogs" not in text and "bare floor" not in text
