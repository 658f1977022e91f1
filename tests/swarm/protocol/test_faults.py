"""swarm.protocol.faults: parsing and validating fault plans (the decisions: tests/world)."""

from __future__ import annotations

import math

import pytest

from swarm.errors import SwarmError
from swarm.protocol.faults import (
    Burst,
    FaultPlan,
    FaultPlanError,
    Partition,
    ProcessEvent,
    Rule,
    load_plan,
    parse_duration_s,
    plan_from_dict,
)

FULL_TOML = """\
seed = 7
[[rules]]
on = "robot/*/obs"
robots = [1, 2]
from_s = 1.0
until_s = 30.0
drop = 0.2
burst = { p_enter = 0.05, p_exit = 0.5, loss_bad = 0.9, loss_good = 0.01 }
delay_ms = 50.0
jitter_ms = 10.0
duplicate = 0.05
reorder = 0.04

[[rules]]
on = "robot/3/cmd"

[[partitions]]
robots = [3, 4]
from_s = 10.0
until_s = 15.0

[[events]]
action = "kill"
target = "robot/4"
at_s = 5.0

[[events]]
action = "restart"
target = "recorder"
at_s = 6.5
"""


def _plan(**rule) -> FaultPlan:
    """A plan with one rule (on = "**" unless given)."""
    rule.setdefault("on", "**")
    return plan_from_dict({"rules": [rule]}, "test")


def _error(data: dict, source: str = "plan.toml") -> str:
    with pytest.raises(FaultPlanError) as info:
        plan_from_dict(data, source)
    message = str(info.value)
    assert "\n" not in message, message
    assert message.startswith(f"{source}: "), message
    return message


# -- parsing a full plan ---------------------------------------------------------------------


def test_full_plan_from_toml_file(tmp_path):
    path = tmp_path / "plan.toml"
    path.write_text(FULL_TOML, encoding="utf-8")
    plan = load_plan(path)
    assert plan.seed == 7
    assert not plan.empty
    assert len(plan.rules) == 2
    r = plan.rules[0]
    assert r.on == "robot/*/obs"
    assert r.robots == frozenset({1, 2})
    assert (r.from_s, r.until_s) == (1.0, 30.0)
    assert r.drop == 0.2
    assert r.burst == Burst(p_enter=0.05, p_exit=0.5, loss_bad=0.9, loss_good=0.01)
    assert r.delay_s == pytest.approx(0.05)
    assert r.jitter_s == pytest.approx(0.01)
    assert r.duplicate == 0.05
    assert r.reorder == 0.04
    # Defaults of an otherwise empty rule.
    r2 = plan.rules[1]
    assert r2 == Rule(on="robot/3/cmd")
    assert r2.robots is None and r2.from_s == 0.0 and math.isinf(r2.until_s)
    assert r2.burst is None and r2.drop == r2.duplicate == r2.reorder == 0.0
    assert plan.partitions == (Partition(frozenset({3, 4}), 10.0, 15.0),)
    assert plan.events == (
        ProcessEvent("kill", "robot/4", 5.0),
        ProcessEvent("restart", "recorder", 6.5),
    )


def test_plan_from_dict_matches_load_plan(tmp_path):
    import tomllib

    path = tmp_path / "plan.toml"
    path.write_text(FULL_TOML, encoding="utf-8")
    assert plan_from_dict(tomllib.loads(FULL_TOML), "x") == load_plan(path)


def test_faults_section_of_a_scenario_like_file_is_found(tmp_path):
    sections = FULL_TOML.replace("seed = 7\n", "").replace("[[", "[[faults.")
    text = 'name = "mine"\nn = 8\n[target]\nx = 3.0\ny = 2.0\n[faults]\nseed = 7\n' + sections
    path = tmp_path / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    own = tmp_path / "plan.toml"
    own.write_text(FULL_TOML, encoding="utf-8")
    assert load_plan(path) == load_plan(own)


def test_faults_section_errors_name_the_field(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text('name = "mine"\n[[faults.rules]]\non = "**"\ndorp = 0.2\n', encoding="utf-8")
    with pytest.raises(FaultPlanError) as info:
        load_plan(path)
    assert str(info.value) == f"{path}: rules[0].dorp: unknown field"


def test_empty_plan():
    plan = plan_from_dict({}, "x")
    assert plan.empty
    assert plan == FaultPlan()
    assert plan.seed is None


def test_to_dict_round_trips():
    import tomllib

    plan = plan_from_dict(tomllib.loads(FULL_TOML), "x")
    assert plan_from_dict(plan.to_dict(), "y") == plan


@pytest.mark.parametrize(
    "on",
    [
        "robot/*/obs",
        "robot/*/cmd",
        "robot/3/obs",
        "robot/12/cmd",
        "robot/*/*",
        "robot/5/*",
        "robot/**",
        "**",
    ],
)
def test_accepted_on_keys(on):
    assert _plan(on=on).rules[0].on == on


def test_events_all_targets_and_actions():
    plan = plan_from_dict(
        {
            "events": [
                {"action": "kill", "target": "world", "at_s": 0.0},
                {"action": "restart", "target": "recorder", "at_s": 1},
                {"action": "kill", "target": "robot/8", "at_s": 2.5},
            ]
        },
        "x",
    )
    assert [e.target for e in plan.events] == ["world", "recorder", "robot/8"]
    assert plan.events[1].at_s == 1.0


def test_merged_plan():
    a = plan_from_dict({"seed": 1, "rules": [{"on": "**", "drop": 0.1}]}, "a")
    b = plan_from_dict({"partitions": [{"robots": [2]}]}, "b")
    m = a.merged(b)
    assert m.rules == a.rules and m.partitions == b.partitions and m.seed == 1
    assert b.merged(a).seed == 1
    c = plan_from_dict({"seed": 9}, "c")
    assert a.merged(c).seed == 9


# -- errors: one line, naming the field ------------------------------------------------------


def test_fault_plan_error_is_a_swarm_error():
    assert issubclass(FaultPlanError, SwarmError)


def test_typo_in_rule_field():
    msg = _error({"rules": [{"on": "robot/*/obs", "dorp": 0.2}]})
    assert "rules[0].dorp: unknown field" in msg


def test_typo_in_second_rule_names_its_index():
    msg = _error({"rules": [{"on": "**"}, {"on": "**", "delay": 5}]})
    assert "rules[1].delay: unknown field" in msg


def test_typo_in_top_level_field():
    assert "seeed: unknown field" in _error({"seeed": 3})
    assert "partition: unknown field" in _error({"partition": [{"robots": [1]}]})


def test_typo_in_burst_partition_and_event():
    assert "rules[0].burst.penter: unknown field" in _error(
        {"rules": [{"on": "**", "burst": {"penter": 0.1}}]}
    )
    assert "partitions[0].robot: unknown field" in _error(
        {"partitions": [{"robots": [1], "robot": [2]}]}
    )
    assert "events[0].time: unknown field" in _error(
        {"events": [{"action": "kill", "target": "world", "at_s": 1.0, "time": 2}]}
    )


@pytest.mark.parametrize("name", ["drop", "duplicate", "reorder"])
@pytest.mark.parametrize("value", [-0.1, 1.5])
def test_probability_out_of_range(name, value):
    msg = _error({"rules": [{"on": "**", name: value}]})
    assert f"rules[0].{name}:" in msg
    assert "between 0 and 1" in msg


@pytest.mark.parametrize("name", ["p_enter", "p_exit", "loss_bad", "loss_good"])
@pytest.mark.parametrize("value", [-0.5, 2.0])
def test_burst_probability_out_of_range(name, value):
    msg = _error({"rules": [{"on": "**", "burst": {"p_enter": 0.1, name: value}}]})
    assert f"rules[0].burst.{name}:" in msg


def test_probability_nan_rejected():
    assert "rules[0].drop:" in _error({"rules": [{"on": "**", "drop": math.nan}]})


def test_probability_bounds_inclusive():
    assert _plan(drop=0.0).rules[0].drop == 0.0
    assert _plan(drop=1).rules[0].drop == 1.0


@pytest.mark.parametrize("name", ["delay_ms", "jitter_ms", "from_s", "until_s"])
def test_negative_times_rejected(name):
    assert f"rules[0].{name}:" in _error({"rules": [{"on": "**", name: -1.0}]})


@pytest.mark.parametrize("value", ["0.2", True, [0.2]])
def test_probability_wrong_type(value):
    assert "rules[0].drop: expected a number" in _error({"rules": [{"on": "**", "drop": value}]})


@pytest.mark.parametrize(
    "on",
    [
        "robot/*/cmdd",
        "robot/x/obs",
        "robot/*",
        "world/*/obs",
        "robot/1/obs/extra",
        "",
        "robot/-1/obs",
    ],
)
def test_unknown_on_key(on):
    msg = _error({"rules": [{"on": on}]})
    assert "rules[0].on:" in msg
    assert repr(on) in msg


def test_on_missing_or_not_a_string():
    assert "rules[0].on: missing" in _error({"rules": [{"drop": 0.1}]})
    assert "rules[0].on: expected a string" in _error({"rules": [{"on": 3}]})


def test_unknown_action():
    msg = _error({"events": [{"action": "pause", "target": "world", "at_s": 1.0}]})
    assert "events[0].action:" in msg and "'pause'" in msg


@pytest.mark.parametrize(
    "target", ["robot", "robot/x", "robots/1", "recorders", "world/1", "robot/1/obs"]
)
def test_bad_target(target):
    msg = _error({"events": [{"action": "kill", "target": target, "at_s": 1.0}]})
    assert "events[0].target:" in msg


def test_event_at_s_missing_or_negative():
    assert "events[0].at_s: missing" in _error({"events": [{"action": "kill", "target": "world"}]})
    assert "events[0].at_s:" in _error(
        {"events": [{"action": "kill", "target": "world", "at_s": -1.0}]}
    )


@pytest.mark.parametrize(
    "window", [{"from_s": 5.0, "until_s": 5.0}, {"from_s": 5.0, "until_s": 4.0}, {"until_s": 0.0}]
)
def test_until_not_after_from(window):
    assert "rules[0].until_s: must be after from_s" in _error({"rules": [{"on": "**", **window}]})
    assert "partitions[0].until_s: must be after from_s" in _error(
        {"partitions": [{"robots": [1], **window}]}
    )


@pytest.mark.parametrize("robots", [[], [1.5], ["1"], 3, [True]])
def test_bad_robot_lists(robots):
    assert "rules[0].robots:" in _error({"rules": [{"on": "**", "robots": robots}]})
    assert "partitions[0].robots:" in _error({"partitions": [{"robots": robots}]})


def test_partition_robots_required():
    assert "partitions[0].robots: missing" in _error({"partitions": [{"from_s": 1.0}]})


def test_seed_must_be_an_integer():
    assert "seed: expected an integer" in _error({"seed": 1.5})
    assert "seed: expected an integer" in _error({"seed": True})


def test_sections_of_the_wrong_shape():
    assert "rules: expected an array of tables" in _error({"rules": {"on": "**"}})
    assert "rules[0]: expected a table" in _error({"rules": [3]})
    assert "rules[0].burst: expected a table" in _error({"rules": [{"on": "**", "burst": 0.5}]})


def test_invalid_toml(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[[rules]]\non = "**"\ndrop = \n', encoding="utf-8")
    with pytest.raises(FaultPlanError) as info:
        load_plan(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message and "not valid TOML" in message


def test_missing_file(tmp_path):
    with pytest.raises(FaultPlanError, match="cannot read"):
        load_plan(tmp_path / "nope.toml")


def test_load_plan_error_names_the_file(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('[[rules]]\non = "**"\ndorp = 0.2\n', encoding="utf-8")
    with pytest.raises(FaultPlanError) as info:
        load_plan(path)
    assert str(info.value) == f"{path}: rules[0].dorp: unknown field"


# -- check_robots ----------------------------------------------------------------------------


def test_check_robots_accepts_known_robots():
    import tomllib

    plan = plan_from_dict(tomllib.loads(FULL_TOML), "x")
    plan.check_robots(8)
    plan.check_robots(4)
    _plan(on="robot/8/obs").check_robots(8)
    _plan(on="robot/**").check_robots(1)


def _check_fails(plan: FaultPlan, n: int, field: str) -> str:
    with pytest.raises(FaultPlanError) as info:
        plan.check_robots(n, source="run.toml")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("run.toml: ")
    assert field in message, message
    return message


def test_check_robots_rule_robots():
    msg = _check_fails(_plan(robots=[2, 9]), 8, "rules[0].robots")
    assert "9" in msg


def test_check_robots_rule_on():
    msg = _check_fails(_plan(on="robot/9/obs"), 8, "rules[0].on")
    assert "9" in msg
    _check_fails(_plan(on="robot/0/cmd"), 8, "rules[0].on")


def test_check_robots_partitions():
    plan = plan_from_dict({"partitions": [{"robots": [1]}, {"robots": [3, 12]}]}, "x")
    msg = _check_fails(plan, 8, "partitions[1].robots")
    assert "12" in msg
    _check_fails(plan_from_dict({"partitions": [{"robots": [0]}]}, "x"), 8, "partitions[0].robots")


def test_check_robots_events():
    plan = plan_from_dict({"events": [{"action": "kill", "target": "robot/9", "at_s": 1.0}]}, "x")
    _check_fails(plan, 8, "events[0].target")
    plan.check_robots(9)


def test_check_robots_ignores_process_targets():
    plan = plan_from_dict(
        {
            "events": [
                {"action": "kill", "target": "world", "at_s": 1.0},
                {"action": "kill", "target": "recorder", "at_s": 1.0},
            ]
        },
        "x",
    )
    plan.check_robots(1)


# -- parse_duration_s ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "seconds"),
    [
        ("50ms", 0.05),
        ("0.05s", 0.05),
        ("50", 0.05),
        ("2s", 2.0),
        ("0ms", 0.0),
        (".5s", 0.5),
        (" 50 ms ", 0.05),
        ("1.5", 0.0015),
    ],
)
def test_parse_duration(text, seconds):
    assert parse_duration_s(text) == pytest.approx(seconds)


@pytest.mark.parametrize("text", ["", "abc", "-5ms", "5 m", "ms", "5 sec", "1,5s", "5mss"])
def test_parse_duration_bad(text):
    with pytest.raises(FaultPlanError, match="expected a duration"):
        parse_duration_s(text)
