"""What every swarm process does the same way: logging, stop signals, dying with its parent."""

from __future__ import annotations

import logging
import os
import select
import signal
import sys
import threading
import time
from typing import NoReturn

PARENT_PID_ENV = "SWARM_PARENT_PID"
JOINED_FD_ENV = "SWARM_JOINED_FD"
"""A pipe's write end the process that started this one reads: see :func:`tell_joined`."""
_PR_SET_PDEATHSIG = 1


def setup_logging(name: str, level: str = "INFO") -> logging.Logger:
    logging.basicConfig(
        stream=sys.stderr,
        level=level,
        format=f"%(asctime)s {name} %(levelname)s %(message)s",
    )
    return logging.getLogger(name)


def stop_event() -> threading.Event:
    """An event set by SIGINT or SIGTERM, so the main loop can finish its work and exit.

    Set at once whichever thread the kernel hands the signal to: Python runs a handler only
    in the main thread, once it wakes, and one of Zenoh's threads may take the signal while
    the main thread sleeps (a robot once ignored SIGTERM so). The C-level handler writes the
    signal's number to a wakeup pipe from any thread, and a thread blocked reading that pipe
    sets the event: nothing has to wake up now and then to look."""
    event = threading.Event()

    def handle(signum: int, _frame: object) -> None:
        event.set()

    signal.signal(signal.SIGINT, handle)
    signal.signal(signal.SIGTERM, handle)
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)  # the C handler must never block on a full pipe
    signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    threading.Thread(
        target=_set_on_signal, args=(read_fd, event), name="stop-signals", daemon=True
    ).start()
    return event


def _set_on_signal(read_fd: int, event: threading.Event) -> None:
    stopping = {signal.SIGINT.value, signal.SIGTERM.value}
    while True:
        received = os.read(read_fd, 64)
        if not received:  # the write end closed: no signal can come this way any more
            return
        if any(signum in stopping for signum in received):
            event.set()


def wait_until_stopped(stop: threading.Event) -> None:
    """Block until ``stop`` is set (by a stop signal, see :func:`stop_event`, or by the
    parent's death), without waking before."""
    stop.wait()


PARENT_POLL_S = 0.5
"""Where a process cannot be watched through a pidfd: how often to look at its parent."""


def bind_to_parent(stop: threading.Event) -> None:
    """When started by ``swarm up`` (which sets SWARM_PARENT_PID), stop when it dies, so no
    process of a run outlives its supervisor even after a SIGKILL: a watcher thread blocked on
    a pidfd of the parent sets ``stop`` when it exits. Without a pidfd (Linux before 5.3) the
    kernel sends SIGTERM (PR_SET_PDEATHSIG) and the watcher looks for being re-parented (the
    death signal follows the parent *thread*, and can be missed in a race at start)."""
    parent = os.environ.get(PARENT_PID_ENV)
    if not parent:
        return
    parent_pid = int(parent)
    parent_fd = _pidfd(parent_pid)
    if parent_fd is None and sys.platform.startswith("linux"):
        _death_signal(signal.SIGTERM)

    def watch() -> None:
        if parent_fd is not None:
            # readable once the parent has exited; checked after opening, so a parent gone
            # before (its pid maybe reused since) is not waited for
            if os.getppid() == parent_pid:
                select.select([parent_fd], [], [])
        else:
            while os.getppid() == parent_pid:
                time.sleep(PARENT_POLL_S)
        stop.set()
        time.sleep(10.0)  # a clean shutdown has had its chance
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _death_signal(signum: int) -> None:
    """PR_SET_PDEATHSIG. ctypes is imported only here: it is 0.3-0.4 MB of every process's
    memory (its module, _ctypes and libffi), for a call that the pidfd makes needless."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0)


def tell_joined() -> None:
    """Tell whoever started this process with JOINED_FD_ENV set that its session is open: its
    pid and a newline, one write (atomic: a pipe several children share keeps each whole).
    ``swarm up`` starts a run's processes a few at a time by it (swarm.launch.pacing); the
    variable is taken out of the environment, so nothing this process starts inherits it."""
    fd = os.environ.pop(JOINED_FD_ENV, None)
    if fd is None:
        return
    try:
        os.write(int(fd), f"{os.getpid()}\n".encode("ascii"))
        os.close(int(fd))
    except (OSError, ValueError):
        pass  # the supervisor then counts this process as started when it sees it run on


def _pidfd(pid: int) -> int | None:
    """A file descriptor that becomes readable when ``pid`` exits (Linux 5.3+), else None."""
    try:
        return os.pidfd_open(pid)
    except (AttributeError, OSError):
        return None


def exit_process(code: int) -> NoReturn:
    """End a process whose work is done and whose session is closed, with ``code``, skipping
    the interpreter's teardown (its modules, objects and Zenoh's threads): 15-20 ms of CPU a
    process, which a run of 64 robots on 2 cores otherwise waits for at every stop."""
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


class RateLimitedLog:
    """Logs a recurring problem at most once per ``interval_s``, with how many were suppressed."""

    def __init__(self, logger: logging.Logger, interval_s: float = 1.0) -> None:
        self.logger = logger
        self.interval_s = interval_s
        self._last = 0.0
        self._suppressed = 0

    def warning(self, message: str) -> None:
        now = time.monotonic()
        if now - self._last < self.interval_s:
            self._suppressed += 1
            return
        extra = f" ({self._suppressed} more suppressed)" if self._suppressed else ""
        self.logger.warning("%s%s", message, extra)
        self._last = now
        self._suppressed = 0


class TokenBucket:
    """At most ``rate_per_s`` events a second on average, ``burst`` at once; pure (the caller
    passes the monotonic time)."""

    def __init__(self, rate_per_s: float, burst: int) -> None:
        self.rate_per_s = rate_per_s
        self.burst = burst
        self._tokens = float(burst)
        self._last_s: float | None = None

    def take(self, now_s: float) -> bool:
        """Whether an event at ``now_s`` is let through (and uses a token)."""
        if self._last_s is not None:
            self._tokens = min(self.burst, self._tokens + (now_s - self._last_s) * self.rate_per_s)
        self._last_s = now_s
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False
