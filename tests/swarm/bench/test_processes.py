"""What the bench reads of a process: its memory, resident and its own."""

from __future__ import annotations

import os
import subprocess
import sys

from swarm.bench.processes import process_memory_mb


def test_a_process_s_own_memory_is_part_of_its_resident_memory() -> None:
    memory = process_memory_mb(os.getpid())
    assert memory is not None
    rss_mb, own_mb = memory
    # this interpreter maps libpython and its extension modules from files: pages it shares
    assert 0 < own_mb < rss_mb


def test_a_process_that_is_gone_has_no_memory_figure() -> None:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    assert process_memory_mb(child.pid) is None
