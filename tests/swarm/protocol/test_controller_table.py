"""A scenario's [controller] table and --controller: which law each robot runs, checked."""

from __future__ import annotations

import math

import pytest

from swarm.errors import ScenarioError
from swarm.protocol.controller import FAILURE_LINE, Setup, failure_line
from swarm.protocol.scenario import (
    BUILTIN,
    BUILTIN_LAW,
    Law,
    commented_toml,
    scenario_from_dict,
    scenario_from_toml,
)

FIG7 = BUILTIN["fig7"]


def _with_table(table: dict[str, object]) -> dict[str, object]:
    return {**FIG7.to_dict(), "controller": table}


def test_without_a_table_every_robot_runs_the_paper_law_and_the_file_says_nothing_new():
    assert all(FIG7.controller.for_robot(i) == Law(BUILTIN_LAW, {}) for i in range(1, 9))
    assert "controller" not in FIG7.to_dict()  # a fig7 run's scenario.toml is as before


def test_a_table_names_the_class_its_params_and_per_robot_overrides():
    scenario = scenario_from_dict(
        _with_table(
            {
                "class": "my_laws.greedy:GoToTarget",
                "params": {"speed_mps": 0.5, "name": "a", "on": True, "gains": [1, 2.5]},
                "robots": {
                    "3": {"params": {"speed_mps": 0.2}},
                    "5": {"class": "my_laws.other:Law"},
                },
            }
        ),
        "mem",
    )
    table = scenario.controller
    assert table.for_robot(1) == Law(
        "my_laws.greedy:GoToTarget", {"speed_mps": 0.5, "name": "a", "on": True, "gains": [1, 2.5]}
    )
    assert table.for_robot(3).class_path == "my_laws.greedy:GoToTarget"
    assert table.for_robot(3).params["speed_mps"] == 0.2
    assert table.for_robot(3).params["name"] == "a"
    assert table.for_robot(5).class_path == "my_laws.other:Law"
    assert scenario_from_toml(scenario.to_toml(), "again") == scenario
    assert scenario_from_toml(commented_toml(scenario), "commented") == scenario
    assert Setup.from_scenario(scenario, 3).params["speed_mps"] == 0.2


@pytest.mark.parametrize(
    "table, field",
    [
        ({"class": "no_colon"}, "controller.class"),
        ({"class": "a b:C"}, "controller.class"),
        ({"class": 3}, "controller.class"),
        ({"clas": "a:B"}, "controller.clas"),
        ({"params": 3}, "controller.params"),
        ({"params": {"gain": math.nan}}, "controller.params.gain"),
        ({"params": {"gain": {"deep": 1}}}, "controller.params.gain"),
        ({"params": {"gains": [1.0, math.inf]}}, "controller.params.gains"),
        ({"robots": {"9": {}}}, "controller.robots.9"),
        ({"robots": {"one": {}}}, "controller.robots.one"),
        ({"robots": {"2": {"class": ":x"}}}, "controller.robots.2.class"),
        ({"robots": {"2": {"gain": 1}}}, "controller.robots.2.gain"),
    ],
)
def test_a_bad_table_is_one_line_naming_the_field(table, field):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(_with_table(table), "my.toml")
    message = str(info.value)
    assert message.startswith(f"my.toml: {field}: ") and "\n" not in message, message


def test_with_law_for_every_robot_or_one_keeps_the_params():
    base = scenario_from_dict(_with_table({"params": {"tau_chain": 5.0}}), "mem")
    every = base.with_law("pkg.mod:Law")
    assert every.controller.for_robot(4) == Law("pkg.mod:Law", {"tau_chain": 5.0})
    one = every.with_law("pkg.other:Law", 2)
    assert one.controller.for_robot(2) == Law("pkg.other:Law", {"tau_chain": 5.0})
    assert one.controller.for_robot(1).class_path == "pkg.mod:Law"


@pytest.mark.parametrize(
    "class_path, robot, message",
    [("nope", None, "not a module:Class"), ("a:B", 9, "no robot 9"), ("a:B", 0, "no robot 0")],
)
def test_with_law_refuses_a_bad_path_or_robot(class_path, robot, message):
    with pytest.raises(ScenarioError, match=message) as info:
        FIG7.with_law(class_path, robot)
    assert str(info.value).startswith("--controller ")


def test_a_law_is_told_its_own_formation_vector_only():
    fig14 = BUILTIN["fig14"]
    setup = Setup.from_scenario(fig14, 2)
    assert setup.formation_vector_static == fig14.control.fixed_formation_vectors[1]
    assert setup.control.fixed_formation_vectors == ()
    assert (setup.robot_id, setup.n, setup.dt_s) == (2, 8, 0.005)
    with pytest.raises(ValueError):
        Setup.from_scenario(fig14, 9)


def test_a_failure_is_one_line_a_log_reader_finds():
    line = failure_line(3, "a.b:C", "raised at step 4: ValueError: x")
    assert line == "robot 3: controller a.b:C failed: raised at step 4: ValueError: x; " + (
        "the robot holds still"
    )
    found = FAILURE_LINE.search(f"2026-12-16 10:00:00,000 robot3 ERROR {line}")
    assert found is not None and found.group() == line
