"""``swarm bench`` end to end at a small size: every figure is there, nothing went unrecorded.

Only the shape and the loss counts are checked; the speed is what the bench reports, never
something a test asserts.
"""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from swarm.bench.floor import measure_floor
from swarm.cli import app


def test_bench_json_has_every_figure_and_loses_nothing() -> None:
    result = CliRunner().invoke(
        app,
        ["bench", "--sizes", "8", "--sim-s", "0.5", "--realtime-s", "1",
         "--recorder-messages", "2000", "--floor-s", "0.5", "--json"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["cpu_count"] >= 1
    assert 0 < out["round_trip_ms"]["p50"] <= out["round_trip_ms"]["p99"]
    rows = out["lockstep"] + out["other_topology"]
    assert [(r["n"], r["recorder"], r["topology"]) for r in rows] == [
        (8, True, "mesh"),
        (8, False, "mesh"),
        (8, True, "router"),
    ]
    for row in rows:
        assert row["steps"] == 100 and row["steps_per_s"] > 0
        assert row["robot_rss_mb_max"] > 0
        assert set(row["cpu_ms_per_step"]) == {
            "world",
            "robots",
            "recorder",
            "router",
            "supervisor",
        }
        assert row["recorder_lost"] == (0 if row["recorder"] else None)
        assert row["cpu_ms_per_step_total"] > 0
        assert set(row["cpu_ms_per_step_robot"]) == {"mean", "max"}
        assert row["start_to_first_step_s"] > 0 and row["last_step_to_exit_s"] > 0
    [floor] = out["floor"]
    assert (floor["n"], floor["topology"], floor["secure"]) == (8, "mesh", True)
    assert floor["steps_per_s"] > 0 and floor["cpu_ms_per_step_total"] > 0
    assert floor["runtime_over_floor"]["steps_per_s"] > 0
    load = out["load"]
    assert (load["n"], load["hogs"]) == (8, 2)
    assert load["quiet"]["steps_per_s"] > 0 and load["loaded"]["steps_per_s"] > 0
    assert load["cpu_loaded_over_quiet"] > 0
    assert set(out["load_average_1m"]) == {"start", "end"}
    assert out["realtime"]["periods"] == 200
    assert out["realtime"]["obs_to_cmd_latency_ms"] is not None
    recorder = out["recorder"]
    assert recorder["lost"] == 0 and recorder["recorded"] == recorder["published"] > 0
    assert recorder["record_rate_per_cpu_s"] > 0


def test_the_bare_floor_steps_and_leaves_no_process(run_id: str, tmp_path: Path) -> None:
    floor = measure_floor(2, tmp_path, secure=True, seconds=0.5, run=run_id)
    assert (floor["n"], floor["topology"]) == (2, "mesh")
    assert floor["steps"] > 0 and floor["steps_per_s"] > 0 and floor["ms_per_step"] > 0
    assert set(floor["cpu_ms_per_step"]) == {"world", "robots", "router"}
    assert floor["cpu_ms_per_step_total"] > 0
    assert set(floor["cpu_ms_per_step_robot"]) == {"mean", "max"}


def test_bench_scale_json_has_every_figure_at_each_n() -> None:
    result = CliRunner().invoke(
        app, ["bench", "--scale", "--sizes", "4,8", "--sim-s", "0.5", "--insecure", "--json"]
    )
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert [row["n"] for row in out["world_step"]] == [8, 64, 256, 1024]
    assert all(row["cpu_ms_per_step"] > 0 for row in out["world_step"])
    assert out["world_step_growth_per_robot"]["from_n"] == 64
    assert out["world_step_growth_per_robot"]["ratio"] > 0
    assert [row["n"] for row in out["lockstep"]] == [4, 8]
    for row in out["lockstep"]:
        assert row["steps"] == 100 and row["recorder_lost"] == 0
        assert row["robot_rss_mb_mean"] > 0 and row["start_to_first_step_s"] > 0
    assert out["robot_cpu_per_step_largest_over_smallest_n"] > 0
    assert [(row["n"], row["robot_states"]) for row in out["analysis"]] == [(4, 404), (8, 808)]
    assert all(row["robot_states_per_cpu_s"] > 0 for row in out["analysis"])
