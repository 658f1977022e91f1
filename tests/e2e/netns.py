"""Hosts for multi-host tests: Linux network namespaces joined by veth links, made and removed
by the test itself (root only). Nothing is added to the caller's own namespace: each veth is
created inside one namespace with its peer in the other.

    with Hosts(["a", "b", "c"], links=[("a", "b"), ("a", "c")]) as hosts:
        hosts.address("b", "a")     # a's address on its link to b
        hosts.popen("b", [...])     # a process "on" host b
        hosts.link_down("a", "c")   # cut c off; link_up heals it
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import uuid
from collections.abc import Sequence
from types import TracebackType

SKIP_REASON = (
    "needs root and iproute2 to create network namespaces (the multi-host tests make three "
    "namespaces joined by veth links)"
)


def can_make_namespaces() -> bool:
    return os.geteuid() == 0 and shutil.which("ip") is not None


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


class Hosts:
    def __init__(self, names: Sequence[str], links: Sequence[tuple[str, str]]) -> None:
        tag = uuid.uuid4().hex[:6]
        self.namespaces = {name: f"sw{tag}{name}" for name in names}
        self.links = list(links)
        self._addresses: dict[tuple[str, str], str] = {}
        self._devices: dict[tuple[str, str], str] = {}
        self.processes: list[subprocess.Popen[bytes]] = []

    def __enter__(self) -> Hosts:
        try:
            for ns in self.namespaces.values():
                _ip("netns", "add", ns)
                _ip("-n", ns, "link", "set", "lo", "up")
            for k, (left, right) in enumerate(self.links, start=1):
                a_dev, b_dev = f"v{k}{left}{right}", f"v{k}{right}{left}"
                a_ns, b_ns = self.namespaces[left], self.namespaces[right]
                _ip(
                    "-n",
                    a_ns,
                    "link",
                    "add",
                    a_dev,
                    "type",
                    "veth",
                    "peer",
                    "name",
                    b_dev,
                    "netns",
                    b_ns,
                )
                for ns, dev, host, other, octet in (
                    (a_ns, a_dev, left, right, 1),
                    (b_ns, b_dev, right, left, 2),
                ):
                    address = f"10.77.{k}.{octet}"
                    _ip("-n", ns, "addr", "add", f"{address}/24", "dev", dev)
                    _ip("-n", ns, "link", "set", dev, "up")
                    self._addresses[(host, other)] = address
                    self._devices[(host, other)] = dev
        except BaseException:
            self.close()
            raise
        return self

    def address(self, host: str, towards: str) -> str:
        """``host``'s address on its link to ``towards``."""
        return self._addresses[(host, towards)]

    def popen(self, host: str, argv: Sequence[str], log: str) -> subprocess.Popen[bytes]:
        with open(log, "wb") as out:
            process = subprocess.Popen(
                ["ip", "netns", "exec", self.namespaces[host], *argv],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        self.processes.append(process)
        return process

    def link_down(self, host: str, towards: str) -> None:
        _ip("-n", self.namespaces[host], "link", "set", self._devices[(host, towards)], "down")

    def link_up(self, host: str, towards: str) -> None:
        _ip("-n", self.namespaces[host], "link", "set", self._devices[(host, towards)], "up")

    def close(self) -> None:
        for process in self.processes:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGTERM)
        for process in self.processes:
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        for ns in self.namespaces.values():
            pids = subprocess.run(
                ["ip", "netns", "pids", ns], capture_output=True, text=True, check=False
            ).stdout.split()
            for pid in pids:
                with contextlib.suppress(ProcessLookupError, ValueError):
                    os.kill(int(pid), signal.SIGKILL)
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, check=False)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
