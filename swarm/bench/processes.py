"""The bench's own processes: children it starts, their CPU time and memory, and CPU hogs that
load the machine for the loaded-machine figures."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from swarm.launch.children import Child, child_env

_TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")

_HOG = """
import os
parent = os.getppid()
while os.getppid() == parent:  # an orphaned hog ends itself
    for _ in range(100_000):
        pass
"""
"""A busy loop in pure Python that ends once its parent (the bench) is gone, killed or not."""


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process, all its threads (0 if it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) * _TICK_S


OWN_MEMORY = ("RssAnon", "RssShmem", "VmPTE")
"""What in /proc/<pid>/status is a process's own memory: what one more robot takes from the
machine. The rest of its RSS (RssFile) is the libraries it maps from files (libzenoh,
libpython), whose pages the kernel holds once for every process of the run."""


def process_memory_mb(pid: int) -> tuple[float, float] | None:
    """A live process's resident memory (VmRSS) and its own (:data:`OWN_MEMORY`), MB; None
    once it is gone (or a zombie, which has no memory left)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    kb = {}
    for line in status.splitlines():
        name, _, value = line.partition(":")
        if name == "VmRSS" or name in OWN_MEMORY:
            kb[name] = int(value.split()[0])
    if "VmRSS" not in kb:
        return None
    return kb["VmRSS"] / 1024, sum(kb.get(name, 0) for name in OWN_MEMORY) / 1024


def start_child(
    name: str, argv: list[str], log_path: Path | None = None, env: dict[str, str] | None = None
) -> Child:
    """``argv`` started in its own process group (stop it with stop_children), with ``env``
    added to this process's environment."""
    child = Child(name, argv, log_path or Path(os.devnull))
    child.start(child_env(env))
    return child


@contextmanager
def cpu_hogs(count: int) -> Iterator[list[int]]:
    """``count`` busy-looping processes for the duration of the block (their pids), killed
    when it ends, on error too."""
    hogs: list[subprocess.Popen[bytes]] = []
    try:
        for _ in range(count):
            hogs.append(subprocess.Popen([sys.executable, "-c", _HOG], start_new_session=True))
        yield [hog.pid for hog in hogs]
    finally:
        for hog in hogs:
            hog.kill()
        for hog in hogs:
            hog.wait()
