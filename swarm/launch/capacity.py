"""Whether this machine can hold a run's processes, judged before any of them starts.

Every robot is its own Python process, so memory runs out long before anything else: one
``-n`` too large would start processes until the kernel kills some. What one more process
takes from the machine is its own memory (anonymous pages, shared memory and page tables in
/proc/<pid>/status: ``swarm bench``'s ``robot_own_mb_mean``), not its resident memory (VmRSS):
18-20 MB of a robot's 31-33 MB resident are pages of libzenoh, libpython and the other
libraries it maps from files, which the kernel holds once however many processes map them.
Judged by VmRSS (42.5 MB a robot, as this check was), this machine looked full at about 420
robots.

The figures are measured on this project's 2-core test host with every robot up: runs behind
the local router at n = 32, 64 and 128, and peer meshes of 8, 16 and 32, with the run's TLS
and without.
"""

from __future__ import annotations

from pathlib import Path

from swarm.errors import LaunchError

ROBOT_MB = 14.0
"""A robot process that is a client of one router: 12.6 MB of its own at n = 32, 64 and 128,
with TLS or without, 12.8 MB with the kernel stacks of its 8 threads; 14 MB leaves 10 % for
what the kernel holds for it that no counter shows (its task, socket and mapping
structures). A run's own memory, all processes, grows by 12.7 MB a robot from n = 32 to 128:
the world, the recorder and the router take no measurable share of it."""
MESH_MB_PER_ROBOT = 0.3
"""A peer of a mesh holds a link, and Zenoh a thread, for every other process: with TLS its
own memory is 14.7 MB at n = 8, 16.7 at 16 and 21.2 at 32 (31.6 threads), 0.3 MB more a robot
with the kernel stacks."""
OTHER_PARTS_MB = 400.0
"""The world, the recorder, the local router and swarm up itself: 197 MB of their own at
n = 64 with TLS (49, 40, 59 and 50 MB), and, once, the pages of every library the run's
processes map, 189 MB in the page cache (fincore: foxglove 34 MB, libzenoh 26, OpenBLAS 21,
two of Zenoh's shared-memory segments 16 each, cryptography 14, zstandard 10, numpy 10,
libpython 9, ...)."""
USABLE_SHARE = 0.8
"""The share of the available memory a run may take: the rest is the page cache the recorder
writes through, and what every other program on the host needs meanwhile."""
MEMINFO = Path("/proc/meminfo")


def memory_needed_mb(n: int, *, mesh: bool) -> float:
    """What ``n`` robot processes and the run's other parts take, in MB."""
    per_robot_mb = ROBOT_MB + (MESH_MB_PER_ROBOT * n if mesh else 0.0)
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
