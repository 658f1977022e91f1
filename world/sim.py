"""The simulated world without I/O: troop state, TARGET, obstacles, sensing and integration."""

from __future__ import annotations

import numpy as np

from swarm.protocol.messages import Observation, RobotPose, Vec2, WorldState, wall_ns
from swarm.protocol.scenario import Scenario
from world.kinematics import FloatArray, rkg_step
from world.sensing import sense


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

    def observations(self) -> list[Observation]:
        """Every robot's observation now (index = robot id - 1); one a step, so seq = step + 1."""
        senses = sense(
            self.state[:, :2],
            self.state[:, 2],
            self.target(),
            self.obstacles,
            self.scenario.body.sensing_range_m,
        )
        # Every array made Python lists at once: numpy indexing robot by robot cost more than
        # the sensing itself.
        n = self.n
        seen = senses.robots
        index = np.arange(n)
        before = seen[index[1:], index[:-1]].tolist()  # robot i sees robot i - 1
        after = seen[index[:-1], index[1:]].tolist()  # robot i sees robot i + 1
        rows, cols = np.nonzero(senses.others_mask)  # row-major: by robot, then by id
        others: list[list[Vec2]] = [[] for _ in range(n)]
        for i, (x, y) in zip(rows.tolist(), seen[rows, cols].tolist(), strict=True):
            others[i].append((x, y))
        obstacles = senses.obstacles.tolist()
        targets = senses.target.tolist()
        visible = senses.target_visible.tolist()
        encoders = self.state[:, 3:5].tolist()
        stamp = wall_ns()
        out = []
        for i in range(n):
            neighbors = [(before[i - 1][0], before[i - 1][1])] if i > 0 else []
            if i < n - 1:
                neighbors.append((after[i][0], after[i][1]))
            out.append(
                Observation(
                    seq=self.step + 1,
                    step=self.step,
                    t_s=self.t_s,
                    encoders_rad=(encoders[i][0], encoders[i][1]),
                    neighbors=neighbors,
                    others=others[i],
                    obstacles=[(p[0], p[1]) for p in obstacles[i]],
                    target=(targets[i][0], targets[i][1]) if visible[i] else None,
                    wall_ns=stamp,
                )
            )
        return out

    def set_wheels(self, robot_id: int, phi1_dot: float, phi2_dot: float) -> None:
        self.wheels[robot_id - 1] = (phi1_dot, phi2_dot)

    def integrate(self) -> None:
        """Advance one step with the wheel speeds held constant over it."""
        body = self.scenario.body
        self.state = rkg_step(
            self.state, self.wheels, self.scenario.dt_s, body.wheel_radius_m, body.half_wheelbase_m
        )
        self.step += 1

    def world_state(self, seq: int, live: set[int], held_commands: int) -> WorldState:
        tg = self.target()
        rows = self.state.tolist()
        wheels = self.wheels.tolist()
        robots = [
            RobotPose(
                id=i + 1,
                x=rows[i][0],
                y=rows[i][1],
                theta=rows[i][2],
                phi1_dot=wheels[i][0],
                phi2_dot=wheels[i][1],
                live=(i + 1) in live,
            )
            for i in range(self.n)
        ]
        target_v = (self.scenario.target.vx_mps, self.scenario.target.vy_mps)
        return WorldState(
            seq=seq,
            step=self.step,
            t_s=self.t_s,
            robots=robots,
            target=(float(tg[0]), float(tg[1])),
            target_velocity=target_v,
            held_commands=held_commands,
            wall_ns=wall_ns(),
        )
