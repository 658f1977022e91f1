"""A child of swarm up does not outlive it, even when it is SIGKILLed."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
import time

from swarm.launch.spec import free_tcp_port


def test_child_stops_when_its_supervisor_is_killed() -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    # A stand-in supervisor that starts one child the way swarm up does, then is SIGKILLed.
    parent_code = textwrap.dedent(f"""
        import os, subprocess, sys, time
        env = dict(os.environ, SWARM_PARENT_PID=str(os.getpid()))
        child = subprocess.Popen([sys.executable, "-m", "swarm.bench.echo_peer", "--run", "orphan",
                                  "--listen", "{endpoint}"], env=env, start_new_session=True)
        print(child.pid, flush=True)
        time.sleep(60)
    """)
    parent = subprocess.Popen(
        [sys.executable, "-c", parent_code],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    child_pid = 0
    try:
        assert parent.stdout is not None
        child_pid = int(parent.stdout.readline())
        time.sleep(1.5)  # the child is up and bound to its parent
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            try:
                os.kill(child_pid, 0)
            except ProcessLookupError:
                return
            # reap it if it became our zombie (it is not our child, so just look again)
            time.sleep(0.1)
        raise AssertionError(f"child {child_pid} outlived its parent")
    finally:
        for pid in (parent.pid, child_pid):
            if pid:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)


_DEATH_SIGNAL_AFTER_BINDING = """
import ctypes, os, sys, threading
if sys.argv[1] == "no-pidfd":
    def no_pidfd(pid):
        raise OSError("no pidfd here")
    os.pidfd_open = no_pidfd
os.environ["SWARM_PARENT_PID"] = str(os.getppid())
from swarm.bus.process import bind_to_parent
bind_to_parent(threading.Event())
signum = ctypes.c_int()
ctypes.CDLL(None).prctl(2, ctypes.byref(signum))  # PR_GET_PDEATHSIG
print(signum.value)
"""


def test_the_kernel_s_death_signal_is_asked_for_only_where_no_pidfd_watches_the_parent() -> None:
    def death_signal(pidfd: str) -> int:
        child = subprocess.run(
            [sys.executable, "-c", _DEATH_SIGNAL_AFTER_BINDING, pidfd],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert child.returncode == 0, child.stderr
        return int(child.stdout)

    assert death_signal("pidfd") == 0  # the watcher thread on the pidfd stops it
    assert death_signal("no-pidfd") == signal.SIGTERM
