"""world.sim.WorldSim without I/O: observations, integration, TARGET motion."""

from __future__ import annotations

import math

import pytest

from swarm.protocol.scenario import BUILTIN
from world.sim import WorldSim


def test_fig7_initial_observations():
    sim = WorldSim(BUILTIN["fig7"])
    observations = sim.observations()
    assert len(observations) == 8
    assert [len(o.neighbors) for o in observations] == [1, 2, 2, 2, 2, 2, 2, 1]
    assert all(o.target is not None for o in observations)
    assert all(o.obstacles == [] for o in observations)
    assert all(
        (o.seq, o.step, o.t_s, o.encoders_rad) == (1, 0, 0.0, (0.0, 0.0)) for o in observations
    )
    r1 = observations[0]
    # R1 at (1.25, 5) heading -pi/2 (c = 0, s = -1): local = (c x + s y, -s x + c y) = (-y, x)
    # R2 static (0.5, 0) -> local (0, 0.5); TARGET static (1.75, -3) -> local (3, 1.75)
    assert r1.neighbors[0] == pytest.approx((0.0, 0.5), abs=1e-12)
    assert r1.target == pytest.approx((3.0, 1.75), abs=1e-12)
    # R2: neighbours R1 (-0.5, 0) -> (0, -0.5) and R3 (0.5, 0) -> (0, 0.5), in chain order
    assert observations[1].neighbors == [
        pytest.approx((0.0, -0.5), abs=1e-12),
        pytest.approx((0.0, 0.5), abs=1e-12),
    ]
    # others: the robot two places away, exactly 1.0 m (the default sensing range)
    assert [len(o.others) for o in observations] == [1, 1, 2, 2, 2, 2, 1, 1]
    assert r1.others[0] == pytest.approx((0.0, 1.0), abs=1e-12)


def test_integrate_advances_step_and_time():
    sim = WorldSim(BUILTIN["fig7"])
    # phi1 = phi2 = 25: v = 0.01*50 = 0.5 m/s along -y
    sim.set_wheels(1, 25.0, 25.0)
    sim.integrate()
    assert sim.step == 1
    assert sim.t_s == pytest.approx(0.005)
    assert sim.state[0, :3] == pytest.approx([1.25, 5.0 - 0.0025, -math.pi / 2], abs=1e-12)
    # robots without wheel speeds stay put
    assert sim.state[1, :2] == pytest.approx([1.75, 5.0])
    obs = sim.observations()
    assert (obs[0].seq, obs[0].step, obs[0].t_s) == (2, 1, pytest.approx(0.005))
    assert obs[0].encoders_rad == pytest.approx((0.125, 0.125))
    sim.integrate()
    assert sim.step == 2 and sim.t_s == pytest.approx(0.01)


def test_fig11_target_moves():
    sim = WorldSim(BUILTIN["fig11"])
    assert sim.target() == pytest.approx([4.5, 3.2])
    for _ in range(200):
        sim.integrate()
    # 1 s at (-0.1, -0.05) m/s
    assert sim.target() == pytest.approx([4.4, 3.15])


def test_fig12_r1_r2_start_with_target_hidden():
    seen = [o.target is not None for o in WorldSim(BUILTIN["fig12"]).observations()]
    assert seen == [False, False, True, True, True, True, True, True]


def test_world_state_is_ground_truth():
    sim = WorldSim(BUILTIN["fig7"])
    sim.set_wheels(3, 1.0, 2.0)
    ws = sim.world_state(seq=7, live={1, 3}, held_commands=2)
    assert (ws.seq, ws.step, ws.held_commands) == (7, 0, 2)
    assert [r.id for r in ws.robots] == list(range(1, 9))
    assert [r.live for r in ws.robots] == [True, False, True] + [False] * 5
    r3 = ws.robots[2]
    assert (r3.x, r3.y, r3.phi1_dot, r3.phi2_dot) == (2.25, 5.0, 1.0, 2.0)
    assert ws.target == (3.0, 2.0)
