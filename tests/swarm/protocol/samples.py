"""One message of every kind (and the corner cases of some), shared by the message tests."""

from __future__ import annotations

from swarm.protocol.messages import (
    Command,
    FaultItem,
    FaultReport,
    Observation,
    RobotPose,
    Telemetry,
    WorldEvent,
    WorldState,
    WorldStep,
)

OBS = Observation(
    seq=3,
    step=2,
    t_s=0.01,
    encoders_rad=(1.5, -0.25),
    neighbors=[(0.0, 0.5), (0.1, -0.5)],
    others=[(1.0, 0.0)],
    obstacles=[(-1.2, 0.0), (2.0, 3.0)],
    target=(3.0, 1.75),
    wall_ns=123,
)
OBS_NO_TARGET = Observation(
    seq=1,
    step=0,
    t_s=0.0,
    encoders_rad=(0.0, 0.0),
    neighbors=[(0.0, 1.0)],
    others=[],
    obstacles=[],
    target=None,
    wall_ns=0,
)
CMD = Command(seq=9, step=8, t_s=0.04, phi1_dot=20.5, phi2_dot=-10.25, wall_ns=456)
# Python ints where floats are declared go on the wire as msgpack ints, as they always did.
CMD_INTS = Command(seq=1, step=0, t_s=0, phi1_dot=0, phi2_dot=-3, wall_ns=1_700_000_000_000_000_000)
TEL = Telemetry(
    seq=9,
    step=8,
    t_s=0.04,
    v_desired=(1.0, -2.0),
    formation=(-2.683, 1.342),
    role="end",
    target_seen=True,
    theta_odom_rad=-1.5,
    theta_dot_rad_s=2.5,
    rx_malformed=1,
    rx_stale=2,
    wall_ns=456,
)
CMD_TEL = Command(
    seq=9, step=8, t_s=0.04, phi1_dot=20.5, phi2_dot=-10.25, wall_ns=456, telemetry=TEL
)
STATE = WorldState(
    seq=5,
    step=4,
    t_s=0.02,
    robots=[
        RobotPose(1, 1.25, 5.0, -1.57, 1.0, 2.0, True),
        RobotPose(2, 1.75, 5.0, -1.57, 0.0, 0.0, False),
    ],
    target=(3.0, 2.0),
    target_velocity=(-0.1, -0.05),
    held_commands=1,
    wall_ns=111,
)
STEP = WorldStep(
    seq=5,
    step=4,
    t_s=0.02,
    state=STATE.encode(),
    observations=[(1, OBS.encode()), (2, OBS_NO_TARGET.encode())],
    commands=[(2, CMD_TEL.encode()), (1, b"\xc1 malformed, carried as heard")],
    wall_ns=333,
)
EVENT = WorldEvent(
    seq=2,
    step=10,
    t_s=0.05,
    kind="held_command",
    robot=3,
    detail="late",
    counts={"held_commands": 1, "malformed_commands": 0},
    wall_ns=222,
)
EVENT_END = WorldEvent(
    seq=9,
    step=800,
    t_s=4.0,
    kind="finished",
    robot=0,
    detail="completed 800 steps",
    counts={
        "held_commands": 0,
        "malformed_commands": 0,
        "stale_commands": 0,
        "duplicate_commands": 0,
        "missed_periods": 0,
        "steps": 800,
        "stepping_us": 6250000,
    },
    wall_ns=1_700_000_000_123_456_789,
)
FAULTS = FaultReport(
    seq=4,
    step=7,
    t_s=0.035,
    source="supervisor@hostB",
    items=[FaultItem("robot/1/obs", "delay", 0.05, "50 ms"), FaultItem("robot/4", "kill")],
    wall_ns=777,
)
