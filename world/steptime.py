"""The world's step without I/O, timed: what one lockstep step costs the world at each n.

``python -m world.steptime 8 64 256 1024`` prints JSON, one row per n: CPU ms per step of
taking the ground truth, building and encoding every robot's observation and integrating
(``WorldRules``, as the world runs them, with every robot live and standing still on
fig7's start line stretched to n), and the same per robot. ``swarm bench --scale`` runs it
as a child process (swarm never imports the world).
"""

from __future__ import annotations

import json
import sys
import time

from swarm.protocol import keys
from swarm.protocol.messages import Observation, WorldState
from swarm.protocol.scenario import load_scenario
from swarm.protocol.wire import prepare
from world.stepping import WorldRules

ROUNDS = 3
"""Timed rounds at each n; the least is reported (the one least disturbed by other load)."""


def step_cpu_s(n: int, steps: int) -> float:
    """The least CPU seconds per step over ``ROUNDS`` rounds of ``steps`` steps."""
    rules = WorldRules(load_scenario("fig7").with_n(n), realtime=False)
    rules.update_live({keys.alive_robot(i) for i in rules.robots})
    best = float("inf")
    for _ in range(ROUNDS):
        started = time.process_time()
        for _ in range(steps):
            rules.ground_truth()
            rules.send_observations(float(rules.sim.step))
            rules.sim.integrate()
        best = min(best, (time.process_time() - started) / steps)
    return best


def main(argv: list[str]) -> int:
    sizes = [int(arg) for arg in argv if arg.isdigit()]
    if not sizes or len(sizes) != len(argv) or min(sizes) < 2:
        sys.stderr.write("usage: python -m world.steptime N [N ...] (robot counts, each >= 2)\n")
        return 2
    prepare(Observation, WorldState)
    rows = []
    for n in sizes:
        cpu_s = step_cpu_s(n, steps=max(20, 8000 // n))
        rows.append(
            {
                "n": n,
                "cpu_ms_per_step": round(cpu_s * 1e3, 4),
                "cpu_us_per_robot": round(cpu_s * 1e6 / n, 2),
            }
        )
    sys.stdout.write(json.dumps(rows) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
