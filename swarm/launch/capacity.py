"""Whether this machine can hold a run's processes, judged before any of them starts.

Every robot is its own Python process, so memory runs out long before anything else: one
``-n`` too large would start processes until the kernel kills some. The figures are measured
resident memory (VmRSS) on this project's 2-core test host, ``swarm bench`` (docs/bench.json)
and a run at n = 64 sampled at half time.
"""

from __future__ import annotations

from pathlib import Path

from swarm.errors import LaunchError

ROBOT_RSS_MB = 42.5
"""A robot process that is a client of one router: 42.5 MB at n = 8 and at n = 64."""
MESH_RSS_MB_PER_ROBOT = 0.33
"""A peer of a mesh holds a link to every other process: 44.8 MB at n = 8, 63.2 MB at 64."""
OTHER_PARTS_MB = 260.0
"""The world (81 MB at n = 64), the recorder (46-70 MB), swarm up itself (65 MB) and the
local router (34 MB)."""
USABLE_SHARE = 0.8
"""The share of the available memory a run may take: the rest is the page cache the recorder
writes through, and what every other program on the host needs meanwhile."""
MEMINFO = Path("/proc/meminfo")


def memory_needed_mb(n: int, *, mesh: bool) -> float:
    """What ``n`` robot processes and the run's other parts take, in MB."""
    per_robot_mb = ROBOT_RSS_MB + (MESH_RSS_MB_PER_ROBOT * n if mesh else 0.0)
    return n * per_robot_mb + OTHER_PARTS_MB


def mem_available_mb(meminfo: Path = MEMINFO) -> float | None:
    """The kernel's MemAvailable in MB, or None where there is no /proc/meminfo."""
    try:
        text = meminfo.read_text(encoding="ascii")
    except OSError:
        return None
    for line in text.splitlines():
        name, _, value = line.partition(":")
        if name == "MemAvailable":
            return int(value.split()[0]) / 1024
    return None


def _gb(mb: float) -> str:
    return f"{mb / 1024:.1f} GB"


def check_memory(n: int, *, mesh: bool, available_mb: float | None) -> None:
    """Raise LaunchError (one line, with the figures it judged by) when ``n`` robots would
    take more than USABLE_SHARE of ``available_mb``; None (unknown) lets every n through."""
    if available_mb is None:
        return
    needed_mb = memory_needed_mb(n, mesh=mesh)
    usable_mb = available_mb * USABLE_SHARE
    if needed_mb <= usable_mb:
        return
    per_robot_mb = needed_mb - OTHER_PARTS_MB
    raise LaunchError(
        f"-n {n} needs about {_gb(needed_mb)} ({n} robot processes x "
        f"{per_robot_mb / n:g} MB measured each, plus {_gb(OTHER_PARTS_MB)} for the world, "
        f"recorder, router and swarm up) and this machine has {_gb(available_mb)} available, "
        f"of which a run may take {USABLE_SHARE:.0%} ({_gb(usable_mb)}): use a smaller -n, "
        "or --no-memory-check to start it anyway"
    )
