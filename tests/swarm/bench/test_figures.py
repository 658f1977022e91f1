"""The bench's arithmetic: CPU per step by process, ratios, start and stop times."""

from __future__ import annotations

import pytest

from swarm.bench.figures import against_floor, cpu_per_step_ms, ratio, start_stop_s


def test_cpu_per_step_sums_the_robots_and_adds_every_process_to_the_total() -> None:
    before = {"world": 1.0, "supervisor": 0.5, "robot/1": 2.0, "robot/2": 2.0}
    after = {"world": 1.2, "supervisor": 0.51, "robot/1": 2.1, "robot/2": 2.3}
    figures = cpu_per_step_ms(before, after, steps=100)
    assert figures["cpu_ms_per_step"] == {"world": 2.0, "supervisor": 0.1, "robots": 4.0}
    assert figures["cpu_ms_per_step_total"] == 6.1
    assert figures["cpu_ms_per_step_robot"] == {"mean": 2.0, "max": 3.0}


def test_cpu_per_step_without_robots_has_no_per_robot_figure() -> None:
    figures = cpu_per_step_ms({"world": 0.0}, {"world": 0.01}, steps=10)
    assert figures["cpu_ms_per_step"] == {"world": 1.0, "robots": 0}
    assert figures["cpu_ms_per_step_robot"] is None


def test_cpu_per_step_over_no_steps_does_not_divide_by_zero() -> None:
    assert (
        cpu_per_step_ms({"world": 0.0}, {"world": 0.002}, steps=0)["cpu_ms_per_step_total"] == 2.0
    )


@pytest.mark.parametrize(
    ("numerator", "denominator", "expected"),
    [(3.0, 4.0, 0.75), (None, 4.0, None), (3.0, None, None), (3.0, 0.0, None), (0.0, 2.0, 0.0)],
)
def test_a_ratio_is_none_when_a_figure_is_missing_or_the_divisor_is_not_positive(
    numerator: float | None, denominator: float | None, expected: float | None
) -> None:
    assert ratio(numerator, denominator) == expected


def test_start_and_stop_come_from_the_worlds_first_started_and_last_finished() -> None:
    s = 1_000_000_000
    events = [("started", 12 * s // 10), ("finished", 5 * s), ("finished", 6 * s)]
    assert start_stop_s(0, 6 * s + s // 4, events) == {
        "start_to_first_step_s": 1.2,
        "last_step_to_exit_s": 0.25,
    }


def test_start_and_stop_are_none_when_the_world_was_not_heard() -> None:
    assert start_stop_s(0, 10, []) == {"start_to_first_step_s": None, "last_step_to_exit_s": None}


def test_the_runtime_over_its_floor_is_a_rate_ratio_and_a_cpu_ratio() -> None:
    runtime = {"steps_per_s": 200.0, "cpu_ms_per_step_total": 7.5}
    floor = {"steps_per_s": 500.0, "cpu_ms_per_step_total": 3.0}
    assert against_floor(runtime, floor) == {"steps_per_s": 0.4, "cpu_ms_per_step_total": 2.5}
    runtime_unmeasured = {"steps_per_s": 200.0, "cpu_ms_per_step_total": None}
    assert against_floor(runtime_unmeasured, floor)["cpu_ms_per_step_total"] is None
