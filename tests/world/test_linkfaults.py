"""world.linkfaults: the seeded per-link decisions that carry a fault plan out."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.protocol.faults import FaultPlan, FaultPlanError, plan_from_dict
from tests.swarm.protocol.test_faults import FULL_TOML
from world.linkfaults import PASS, LinkFaults

SLOT = 0.005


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


def test_negative_seed_is_rejected_or_usable():
    """A seed the parser accepts must work for the decision streams it seeds."""
    try:
        plan = plan_from_dict({"seed": -1, "rules": [{"on": "**", "drop": 0.5}]}, "x")
    except FaultPlanError as exc:
        assert "seed" in str(exc)
        return
    assert plan.seed is not None
    _link(plan, seed=plan.seed).decide(0.0)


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
