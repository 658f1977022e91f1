"""swarm.protocol.faults: parsing and validating fault plans, and the seeded per-link decisions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.errors import SwarmError
from swarm.protocol.faults import (
    PASS,
    Burst,
    FaultPlan,
    FaultPlanError,
    LinkFaults,
    Partition,
    ProcessEvent,
    Rule,
    load_plan,
    parse_duration_s,
    plan_from_dict,
)

SLOT = 0.005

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


def _link(plan: FaultPlan, robot: int = 1, kind: str = "obs", seed: int = 0) -> LinkFaults:
    return LinkFaults(plan, robot, kind, seed, SLOT)


def _decisions(link: LinkFaults, count: int, dt: float = 0.01):
    return [link.decide(k * dt) for k in range(count)]


def _dropped(decisions) -> np.ndarray:
    return np.array([d.dropped for d in decisions])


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


def test_negative_seed_is_rejected_or_usable():
    """A seed the parser accepts must work for the decision streams it seeds."""
    try:
        plan = plan_from_dict({"seed": -1, "rules": [{"on": "**", "drop": 0.5}]}, "x")
    except FaultPlanError as exc:
        assert "seed" in str(exc)
        return
    assert plan.seed is not None
    _link(plan, seed=plan.seed).decide(0.0)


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


# -- decisions -------------------------------------------------------------------------------


def test_empty_plan_passes_everything():
    link = _link(FaultPlan(), seed=3)
    assert link.idle
    for d in _decisions(link, 200):
        assert d == PASS
        assert not d.dropped
        assert d.delays_s == (0.0,)


def test_rule_with_no_effect_passes_with_zero_delay():
    link = _link(_plan())
    assert not link.idle
    for d in _decisions(link, 200):
        assert d.delays_s == (0.0,) and not d.reasons


def test_drop_one_drops_all_and_zero_none():
    all_dropped = _decisions(_link(_plan(drop=1.0)), 1000)
    assert all(d.dropped and d.reasons == ("drop",) and d.delays_s == () for d in all_dropped)
    none_dropped = _decisions(_link(_plan(drop=0.0)), 1000)
    assert not any(d.dropped for d in none_dropped)


@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_drop_rate(seed):
    lost = _dropped(_decisions(_link(_plan(drop=0.2), seed=seed), 20000))
    assert lost.mean() == pytest.approx(0.2, abs=0.015)


def test_same_seed_same_decisions():
    import tomllib

    plan = plan_from_dict(tomllib.loads(FULL_TOML), "x")
    for robot, kind in [(1, "obs"), (2, "obs"), (3, "cmd")]:
        a = _decisions(_link(plan, robot, kind, seed=42), 3000)
        b = _decisions(_link(plan, robot, kind, seed=42), 3000)
        assert a == b


def test_different_seed_or_robot_or_kind_differs():
    plan = _plan(drop=0.5, delay_ms=20.0, jitter_ms=10.0)
    base = _decisions(_link(plan, 1, "obs", seed=42), 500)
    assert base != _decisions(_link(plan, 1, "obs", seed=43), 500)
    assert base != _decisions(_link(plan, 2, "obs", seed=42), 500)
    assert base != _decisions(_link(plan, 1, "cmd", seed=42), 500)


def test_obs_rule_does_not_affect_cmd():
    plan = _plan(on="robot/*/obs", drop=1.0)
    assert all(d.dropped for d in _decisions(_link(plan, 3, "obs"), 100))
    cmd = _link(plan, 3, "cmd")
    assert all(d == PASS for d in _decisions(cmd, 100))


def test_cmd_rule_does_not_affect_obs():
    plan = _plan(on="robot/*/cmd", drop=1.0)
    assert all(d.dropped for d in _decisions(_link(plan, 1, "cmd"), 100))
    assert all(d == PASS for d in _decisions(_link(plan, 1, "obs"), 100))


def test_on_robot_number_affects_only_that_robot():
    plan = _plan(on="robot/2/*", drop=1.0)
    for kind in ("obs", "cmd"):
        assert all(d.dropped for d in _decisions(_link(plan, 2, kind), 50))
        assert all(d == PASS for d in _decisions(_link(plan, 12, kind), 50))
        assert all(d == PASS for d in _decisions(_link(plan, 1, kind), 50))


def test_robots_list_affects_only_those_robots():
    plan = _plan(on="robot/*/obs", robots=[2], drop=1.0)
    assert all(d.dropped for d in _decisions(_link(plan, 2), 100))
    for robot in (1, 3, 8):
        assert all(d == PASS for d in _decisions(_link(plan, robot), 100))


@pytest.mark.parametrize("on", ["**", "robot/**"])
def test_wildcards_affect_every_link(on):
    plan = _plan(on=on, drop=1.0)
    for robot in (1, 5):
        for kind in ("obs", "cmd"):
            assert _link(plan, robot, kind).decide(0.0).dropped


def test_window_respected():
    plan = _plan(drop=1.0, from_s=2.0, until_s=5.0)
    link = _link(plan)
    for t in (0.0, 1.0, 1.999):
        assert link.decide(t) == PASS
    for t in (2.0, 3.0, 4.999):
        assert link.decide(t).dropped
    for t in (5.0, 6.0, 100.0):
        assert link.decide(t) == PASS


def test_open_ended_window():
    link = _link(_plan(drop=1.0, from_s=3.0))
    assert link.decide(2.9) == PASS
    assert link.decide(1e6).dropped


def test_delay_and_jitter():
    decisions = _decisions(_link(_plan(delay_ms=50.0, jitter_ms=10.0), seed=5), 5000)
    delays = np.array([d.delays_s[0] for d in decisions])
    assert all(len(d.delays_s) == 1 and d.reasons == ("delay",) for d in decisions)
    assert delays.min() >= 0.04 - 1e-12
    assert delays.max() <= 0.06 + 1e-12
    assert delays.mean() == pytest.approx(0.05, abs=0.0005)
    # Spread over the whole interval, not a constant.
    assert delays.min() < 0.041 and delays.max() > 0.059


def test_delay_without_jitter_is_constant():
    decisions = _decisions(_link(_plan(delay_ms=50.0)), 100)
    assert len({d.delays_s for d in decisions}) == 1
    assert decisions[0].delays_s == (pytest.approx(0.05),)


def test_jitter_larger_than_delay_never_negative():
    decisions = _decisions(_link(_plan(delay_ms=5.0, jitter_ms=20.0)), 2000)
    assert min(d.delays_s[0] for d in decisions) >= 0.0


def test_duplicate():
    decisions = _decisions(_link(_plan(duplicate=1.0, delay_ms=10.0)), 100)
    for d in decisions:
        assert d.delays_s == (pytest.approx(0.01), pytest.approx(0.01))
        assert "duplicate" in d.reasons
    assert all(len(d.delays_s) == 1 for d in _decisions(_link(_plan(duplicate=0.0)), 100))


def test_duplicate_rate():
    decisions = _decisions(_link(_plan(duplicate=0.3), seed=2), 10000)
    rate = np.mean([len(d.delays_s) == 2 for d in decisions])
    assert rate == pytest.approx(0.3, abs=0.02)


def test_reorder_adds_one_slot():
    decisions = _decisions(_link(_plan(reorder=1.0)), 100)
    assert all(d.delays_s == (SLOT,) and d.reasons == ("reorder",) for d in decisions)
    decisions = _decisions(_link(_plan(reorder=1.0, delay_ms=50.0)), 100)
    assert all(d.delays_s[0] == pytest.approx(0.05 + SLOT) for d in decisions)


def test_reorder_rate():
    decisions = _decisions(_link(_plan(reorder=0.25), seed=4), 10000)
    rate = np.mean([d.delays_s[0] == SLOT for d in decisions])
    assert rate == pytest.approx(0.25, abs=0.02)


def test_partition_drops_in_window_only():
    plan = plan_from_dict(
        {"partitions": [{"robots": [3, 4], "from_s": 10.0, "until_s": 15.0}]}, "x"
    )
    for robot in (3, 4):
        for kind in ("obs", "cmd"):
            link = _link(plan, robot, kind)
            assert not link.idle
            assert link.decide(9.99) == PASS
            for t in (10.0, 12.0, 14.99):
                d = link.decide(t)
                assert d.dropped and d.reasons == ("partition",)
            assert link.decide(15.0) == PASS
    other = _link(plan, 2)
    assert all(other.decide(t) == PASS for t in (9.0, 10.0, 12.0, 15.0))


def test_partition_beats_rules():
    plan = plan_from_dict(
        {"rules": [{"on": "**", "delay_ms": 10.0}], "partitions": [{"robots": [1]}]}, "x"
    )
    d = _link(plan, 1).decide(0.0)
    assert d.dropped and d.reasons == ("partition",)
    assert _link(plan, 2).decide(0.0).delays_s == (pytest.approx(0.01),)


def _runs(lost: np.ndarray) -> list[int]:
    runs, current = [], 0
    for x in lost:
        if x:
            current += 1
        elif current:
            runs.append(current)
            current = 0
    if current:
        runs.append(current)
    return runs


@pytest.mark.parametrize("seed", [0, 7])
def test_gilbert_elliott_burst(seed):
    p_enter, p_exit = 0.1, 0.5
    plan = _plan(burst={"p_enter": p_enter, "p_exit": p_exit, "loss_bad": 1.0, "loss_good": 0.0})
    decisions = _decisions(_link(plan, seed=seed), 40000)
    lost = _dropped(decisions)
    assert all(d.reasons == ("burst",) for d in decisions if d.dropped)
    assert lost.mean() == pytest.approx(p_enter / (p_enter + p_exit), abs=0.015)
    runs = _runs(lost)
    assert np.mean(runs) == pytest.approx(1.0 / p_exit, abs=0.15)
    # Bursty: a lost message is followed by another loss far more often than independent
    # loss at the same rate would give (P(loss | loss) = 1 - p_exit = 0.5 vs ~0.167).
    after_loss = lost[1:][lost[:-1]]
    assert after_loss.mean() == pytest.approx(1.0 - p_exit, abs=0.03)


def test_independent_drop_is_not_bursty():
    lost = _dropped(_decisions(_link(_plan(drop=1 / 6), seed=1), 40000))
    assert np.mean(_runs(lost)) == pytest.approx(1.2, abs=0.1)


def test_burst_loss_good_and_bad_rates():
    # Never leaves the good state: loss is loss_good.
    lost = _dropped(
        _decisions(_link(_plan(burst={"p_enter": 0.0, "loss_good": 0.3}), seed=3), 10000)
    )
    assert lost.mean() == pytest.approx(0.3, abs=0.02)
    # Enters at once and never leaves: loss is loss_bad.
    lost = _dropped(
        _decisions(
            _link(_plan(burst={"p_enter": 1.0, "p_exit": 0.0, "loss_bad": 0.6}), seed=3), 10000
        )
    )
    assert lost.mean() == pytest.approx(0.6, abs=0.02)


def test_burst_state_is_per_link():
    plan = _plan(burst={"p_enter": 0.1, "p_exit": 0.5})
    a, b = _link(plan, 1), _link(plan, 1)
    seq_a = [a.decide(0.0).dropped for _ in range(500)]
    # Interleaving another link does not disturb a's stream.
    other = _link(plan, 2)
    seq_b = []
    for _ in range(500):
        other.decide(0.0)
        seq_b.append(b.decide(0.0).dropped)
    assert seq_a == seq_b


def test_draws_stay_aligned_across_rules():
    """faults.py: "A fixed number of draws per rule and message keeps the streams aligned":
    a later rule's decision for message k must not depend on whether an earlier rule
    dropped an earlier message."""
    later = {"on": "**", "delay_ms": 50.0, "jitter_ms": 10.0}
    quiet = plan_from_dict({"rules": [{"on": "**", "drop": 0.0}, later]}, "x")
    lossy = plan_from_dict({"rules": [{"on": "**", "drop": 0.3}, later]}, "x")
    a = _decisions(_link(quiet, seed=11), 300)
    b = _decisions(_link(lossy, seed=11), 300)
    assert any(d.dropped for d in b)
    for da, db in zip(a, b, strict=True):
        if not db.dropped:
            assert db.delays_s == da.delays_s
