"""A run's child processes. Every child runs in its own session (process group) with
SWARM_PARENT_PID set, so it gets SIGTERM if its supervisor dies, and is killed with its group
when the run stops.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from swarm.bus.process import PARENT_PID_ENV
from swarm.private import open_private

STOP_GRACE_S = 5.0


@dataclass
class Child:
    name: str
    argv: list[str]
    log_path: Path
    process: subprocess.Popen[bytes] | None = None
    expected_exit: bool = False
    starts: int = 0

    def start(self, env: dict[str, str], pass_fds: tuple[int, ...] = ()) -> None:
        self.starts += 1
        self.expected_exit = False
        with _stop_signals_held(), open_private(self.log_path, "ab") as log:
            self.process = subprocess.Popen(
                self.argv,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                env=env,
                pass_fds=pass_fds,
            )

    @property
    def pid(self) -> int:
        return self.process.pid if self.process else -1

    def poll(self) -> int | None:
        return self.process.poll() if self.process else None

    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def signal_group(self, signum: int) -> None:
        if self.process is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signum)

    def log_tail(self, lines: int = 5) -> str:
        try:
            text = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return "\n".join(text[-lines:])


@contextlib.contextmanager
def _stop_signals_held() -> Iterator[None]:
    """Ctrl-C or SIGTERM while a child is being spawned waits until it is: a Popen cut short
    by KeyboardInterrupt leaves a process that no one knows of, and so no one stops."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    previous = {signum: signal.signal(signum, lambda n, _: caught.append(n)) for signum in held}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if caught:
        signal.raise_signal(caught[0])  # now to the handler it was meant for


def child_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a child that must not outlive this process (see bind_to_parent)."""
    env = dict(os.environ)
    env[PARENT_PID_ENV] = str(os.getpid())
    env.update(extra or {})
    return env


def stop_children(children: list[Child], grace_s: float = STOP_GRACE_S) -> list[Child]:
    """SIGTERM each child's group, give them ``grace_s`` together, then SIGKILL the groups
    still there; returns the children that were still running at the deadline."""
    for c in children:
        c.expected_exit = True
        c.signal_group(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    killed = []
    for c in children:
        if c.process is None:
            continue
        if not wait_exit(c.process, max(0.0, deadline - time.monotonic())):
            killed.append(c)
        c.signal_group(signal.SIGKILL)
        c.process.wait()
    return killed


def wait_exit(process: subprocess.Popen[bytes], timeout_s: float) -> bool:
    """Whether ``process`` exits within ``timeout_s`` (then it is reaped). Woken by its exit
    through a pidfd where there is one: Popen.wait with a timeout sleeps and looks again,
    up to 50 ms late for each child (a stop of 64 robots waits for the sum of those)."""
    try:
        pidfd = os.pidfd_open(process.pid)
    except (AttributeError, OSError):  # no pidfd here, or already reaped
        pidfd = None
    try:
        if pidfd is not None and process.returncode is None:
            select.select([pidfd], [], [], timeout_s)
        process.wait(0.0 if pidfd is not None else timeout_s)
    except subprocess.TimeoutExpired:
        return False
    finally:
        if pidfd is not None:
            os.close(pidfd)
    return True


def child_role(child: Child) -> str:
    return child.name.replace(" ", "/")


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"code {code}"
