"""The messages ``swarm bench`` sends, in the runtime's own encoding and at its sizes."""

from __future__ import annotations

from swarm.protocol.messages import Command, Observation, Telemetry, wall_ns

DT_S = 0.005
"""The step of the scenarios the bench runs (fig7), for the t_s its messages carry."""


def typical_observation(step: int = 1) -> bytes:
    """An observation the size the runtime sends at n = 8 (two neighbours, one other robot)."""
    return Observation(
        seq=step,
        step=step,
        t_s=step * DT_S,
        encoders_rad=(1.0, 2.0),
        neighbors=[(0.5, 0.1), (-0.5, 0.2)],
        others=[(1.0, 0.0)],
        obstacles=[],
        target=(0.1, -2.9),
        wall_ns=wall_ns(),
    ).encode()


def typical_command(step: int = 1, t_s: float = DT_S) -> bytes:
    """A command the size the runtime sends, its telemetry included, answering ``step``."""
    stamp = wall_ns()
    telemetry = Telemetry(
        seq=step,
        step=step,
        t_s=t_s,
        v_desired=(0.3, -0.2),
        formation=(-2.68, 1.34),
        role="non-end",
        target_seen=True,
        theta_odom_rad=-1.5,
        theta_dot_rad_s=2.5,
        wall_ns=stamp,
    )
    return Command(step, step, t_s, 12.5, -3.25, stamp, telemetry).encode()
