"""What every swarm process does the same way: logging, stop signals, dying with its parent."""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys
import threading
import time

PARENT_PID_ENV = "SWARM_PARENT_PID"
_PR_SET_PDEATHSIG = 1


def setup_logging(name: str, level: str = "INFO") -> logging.Logger:
    logging.basicConfig(
        stream=sys.stderr,
        level=level,
        format=f"%(asctime)s {name} %(levelname)s %(message)s",
    )
    return logging.getLogger(name)


def stop_event() -> threading.Event:
    """An event set by SIGINT or SIGTERM, so the main loop can finish its work and exit."""
    event = threading.Event()

    def handle(signum: int, _frame: object) -> None:
        event.set()

    signal.signal(signal.SIGINT, handle)
    signal.signal(signal.SIGTERM, handle)
    return event


STOP_POLL_S = 0.1
"""How often a main thread that waits for its stop signal wakes to look at it."""


def wait_until_stopped(stop: threading.Event) -> None:
    """Block until ``stop`` is set, in short waits: the kernel may hand SIGTERM to one of
    Zenoh's threads, and then Python runs the handler (which sets ``stop``) only once the
    main thread wakes; an untimed wait there never does (a robot ignored SIGTERM so)."""
    while not stop.wait(STOP_POLL_S):
        pass


def bind_to_parent(stop: threading.Event) -> None:
    """When started by ``swarm up`` (which sets SWARM_PARENT_PID), stop when it dies, so no
    process of a run outlives its supervisor even after a SIGKILL: the kernel sends SIGTERM
    (PR_SET_PDEATHSIG), and a watcher thread sets ``stop`` if we are re-parented anyway (the
    death signal follows the parent *thread*, and can be missed in a race at start)."""
    parent = os.environ.get(PARENT_PID_ENV)
    if not parent:
        return
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)

    def watch() -> None:
        while os.getppid() == int(parent):
            time.sleep(0.5)
        stop.set()
        time.sleep(10.0)  # a clean shutdown has had its chance
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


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
