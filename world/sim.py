"""The simulated world without I/O: troop state, TARGET, obstacles, sensing and integration."""

from __future__ import annotations

import numpy as np

from swarm.protocol.messages import (
    Observation,
    Vec2,
    WorldState,
    decode_observation,
    decode_world_state,
    wall_ns,
)
from swarm.protocol.scenario import Scenario
from swarm.protocol.wire import encode_rows, encode_with_records
from world.kinematics import FloatArray, rkg_step
from world.sensing import sense


def _points(rows: FloatArray) -> list[Vec2]:
    """``rows`` (k x 2) as k (x, y) tuples, in one pass."""
    return list(zip(rows[:, 0].tolist(), rows[:, 1].tolist(), strict=True))


class WorldSim:
    """Robot i of the scenario is row i-1 of ``state`` = [x, y, theta, phi1, phi2]."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.state = np.array([[r.x, r.y, r.theta, 0.0, 0.0] for r in scenario.robots])
        self.wheels = np.zeros((scenario.n, 2))
        self.obstacles = np.array(
            [[o.x, o.y, o.radius_m] for o in scenario.obstacles], dtype=float
        ).reshape(-1, 3)
        self.step = 0

    @property
    def n(self) -> int:
        return self.scenario.n

    @property
    def t_s(self) -> float:
        return self.step * self.scenario.dt_s

    def target(self) -> FloatArray:
        tg = self.scenario.target
        return np.array([tg.x + tg.vx_mps * self.t_s, tg.y + tg.vy_mps * self.t_s])

    def encoded_observations(self) -> list[bytes]:
        """Every robot's observation now, encoded (index = robot id - 1); one a step, so
        seq = step + 1."""
        senses = sense(
            self.state[:, :2],
            self.state[:, 2],
            self.target(),
            self.obstacles,
            self.scenario.body.sensing_range_m,
        )
        # Every array made Python tuples at once and every message encoded from columns:
        # numpy indexing or a dataclass robot by robot cost more than the sensing itself.
        n, m = self.n, self.obstacles.shape[0]
        before = _points(senses.to_previous)  # robot i + 1 sees robot i
        after = _points(senses.to_next)  # robot i sees robot i + 1
        others = _points(senses.others)
        bounds = np.searchsorted(senses.other_rows, np.arange(n + 1)).tolist()
        obstacles = _points(senses.obstacles.reshape(-1, 2))
        targets = _points(senses.target)
        columns = (
            _points(self.state[:, 3:5]),
            [before[i - 1 : i] + after[i : i + 1] for i in range(n)],
            [others[bounds[i] : bounds[i + 1]] for i in range(n)],
            [obstacles[i * m : (i + 1) * m] for i in range(n)],
            [
                t if seen else None
                for t, seen in zip(targets, senses.target_visible.tolist(), strict=True)
            ],
        )
        header = (self.step + 1, self.step, self.t_s, wall_ns())
        return encode_rows(Observation, header, columns)

    def observations(self) -> list[Observation]:
        """:meth:`encoded_observations` decoded, as a robot reads them."""
        return [decode_observation(payload) for payload in self.encoded_observations()]

    def set_wheels(self, robot_id: int, phi1_dot: float, phi2_dot: float) -> None:
        self.wheels[robot_id - 1] = (phi1_dot, phi2_dot)

    def integrate(self) -> None:
        """Advance one step with the wheel speeds held constant over it."""
        body = self.scenario.body
        self.state = rkg_step(
            self.state, self.wheels, self.scenario.dt_s, body.wheel_radius_m, body.half_wheelbase_m
        )
        self.step += 1

    def encoded_world_state(self, seq: int, live: set[int], held_commands: int) -> bytes:
        """The ground truth now, encoded; its poses from columns (a dataclass per robot cost
        more than the rest of the step)."""
        tg = self.target()
        ids = list(range(1, self.n + 1))
        columns = (
            ids,
            *self.state[:, :3].T.tolist(),
            *self.wheels.T.tolist(),
            [robot_id in live for robot_id in ids],
        )
        fields = {
            "seq": seq,
            "step": self.step,
            "t_s": self.t_s,
            "wall_ns": wall_ns(),
            "target": (float(tg[0]), float(tg[1])),
            "target_velocity": (self.scenario.target.vx_mps, self.scenario.target.vy_mps),
            "held_commands": held_commands,
        }
        return encode_with_records(WorldState, fields, "robots", columns)

    def world_state(self, seq: int, live: set[int], held_commands: int) -> WorldState:
        """:meth:`encoded_world_state` decoded."""
        return decode_world_state(self.encoded_world_state(seq, live, held_commands))
