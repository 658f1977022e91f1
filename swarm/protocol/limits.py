"""What a real sender of this protocol never exceeds; anything beyond is rejected and counted.

Each bound is far above what a run of the law produces (measured figures beside each), so a
real message never meets it, and far below what breaks a receiver.
"""

from __future__ import annotations

# Largest payload accepted per message kind (bytes). A command with its telemetry is about
# 270 bytes; an observation grows with the robots and obstacles in range (270 bytes at n = 8,
# about 1.5 kB when 63 others are in range).
MAX_COMMAND_BYTES = 4 * 1024
MAX_OBSERVATION_BYTES = 1024 * 1024
# A supervisor's report of a process event it carried out is about 200 bytes.
MAX_FAULT_REPORT_BYTES = 64 * 1024

# Fastest wheel rim a command may ask for, |phi_dot| * wheel radius (m/s). The law has no
# saturation: fig7's first steps ask for up to 3,091 rad/s, 62 m/s at the rim.
MAX_WHEEL_RIM_SPEED_MPS = 1000.0

# How far (simulated seconds) a robot lets an observation's step move from the last one it
# used before it calls it far (a forgery, or a world restarted under it): longer than the
# longest fault delay (60 s) and any partition a plan of a test holds.
OBSERVATION_STEP_WINDOW_S = 60.0
# Consecutive far observations, each a few steps after the one before, that make a robot
# take the new stream as the world's: a single forged packet never re-anchors it.
OBSERVATION_RESYNC_COUNT = 3
