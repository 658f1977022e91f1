"""The world's step bytes are held fixed: every observation sent and every ground-truth state
of the paper's scenarios, of a 256-robot line and of a crowd of 300 (the case the sensing
grid is for), digested over many steps under seeded wheel speeds. The digests were taken
from the all-pairs sensing the grid replaced, so a change to the sensing or the encoding that
moves one bit of one message fails here."""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np
import pytest

import world.sim
from swarm.protocol import keys
from swarm.protocol.scenario import BUILTIN, RobotStart, Scenario
from world.stepping import WorldRules

GOLDEN_SHA256 = {
    # fig8, fig9, fig10 and fig14 differ from fig7 only in the robots' law: the same world
    "fig7": "c685657df54b52e12b6b5d7538d3fa5ae8bedab5e14a88736a018510f5715041",
    "fig11": "000c010e0e95ae55d33b04989623a1dbb12ff05329927af9e87251ab43bf0d51",
    "fig12": "0ff490a94a180499d22a25b9ff3a21a8e32c7571bedbb760acc3b92d242c3045",
    "fig13": "bbb419c55ef1cad1c02d0c3b764a0748f82b30f6a3cab890a5af178e2d45adaf",
    "line256": "3febe27d900179d7db5f0e86324f77a24ae1fb0e31aafccb5758e21fbea032fe",
    "crowd300": "846de23051e112884e0a39578a4cd2db20a1ec68ccc6ab012cbbb4cccd13dc62",
}


def _crowd(n: int, side_m: float, seed: int) -> Scenario:
    """n robots at random in a square of ``side_m`` beside fig13's two obstacles: about
    fifteen others in range of each."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, side_m, size=(n, 2))
    theta = rng.uniform(-math.pi, math.pi, size=n)
    robots = tuple(
        RobotStart(float(x), float(y), float(t)) for (x, y), t in zip(xy, theta, strict=True)
    )
    return dataclasses.replace(BUILTIN["fig13"], robots=robots)


def _scenario(name: str) -> tuple[Scenario, int]:
    if name == "line256":
        return BUILTIN["fig7"].with_n(256), 100
    if name == "crowd300":
        return _crowd(300, 4.5, seed=3), 60
    return BUILTIN[name], 400


def step_digest(scenario: Scenario, steps: int, seed: int) -> str:
    """sha256 over each step's ground truth and every (robot, observation) sent, the wheels
    set at random between steps."""
    rules = WorldRules(scenario, realtime=False)
    rules.update_live({keys.alive_robot(i) for i in rules.robots})
    rng = np.random.default_rng(seed)
    digest = hashlib.sha256()
    for _ in range(steps):
        digest.update(rules.ground_truth())
        for robot_id, payload in rules.send_observations(float(rules.sim.step)).observations:
            digest.update(robot_id.to_bytes(4, "little") + payload)
        for robot_id, (left, right) in enumerate(rng.uniform(-30.0, 30.0, (scenario.n, 2)), 1):
            rules.sim.set_wheels(robot_id, float(left), float(right))
        rules.sim.integrate()
    return digest.hexdigest()


@pytest.mark.parametrize("name", sorted(GOLDEN_SHA256))
def test_the_step_bytes_are_the_all_pairs_world_s(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(world.sim, "wall_ns", lambda: 0)
    scenario, steps = _scenario(name)
    assert step_digest(scenario, steps, seed=11) == GOLDEN_SHA256[name]
