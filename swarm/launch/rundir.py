"""Where a run on this machine can be reached: ``runs/<id>/bus.json`` and ``runs/latest``.

``swarm up`` writes the bus endpoint its processes dial into the run's folder while the run is
up (and removes it at the end), and points ``runs/latest`` at the folder, so that ``swarm
topic``, ``echo``, ``ls``, ``view`` and ``play`` find a run without the user copying a random
port. :func:`find_run` is the one lookup every tool goes through.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

from swarm.errors import LaunchError
from swarm.protocol import keys

BUS_FILE = "bus.json"
SECRETS_DIR = "secrets"
LATEST = "latest"
DEFAULT_RUNS_DIR = Path("runs")


@dataclass(frozen=True)
class RunBus:
    """A run that is up on this machine, and the endpoints that reach its bus."""

    run: str
    connect: tuple[str, ...]
    run_dir: Path

    @property
    def tls_dir(self) -> Path | None:
        """The run's own certificates (``swarm up``'s secured default), if it has them: a
        tool on this machine signs in with the run's ``viewer`` identity."""
        secrets = self.run_dir / SECRETS_DIR
        return secrets if (secrets / "ca.pem").is_file() else None


def write_run_bus(run_dir: Path, run: str, connect: tuple[str, ...]) -> Path:
    """Record how to reach ``run`` in its folder and make ``runs/latest`` point at it."""
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / BUS_FILE
    temporary = path.with_suffix(".tmp")
    temporary.write_text(
        json.dumps({"run": run, "connect": list(connect), "pid": os.getpid()}) + "\n",
        encoding="utf-8",
    )
    temporary.replace(path)
    latest = run_dir.parent / LATEST
    pointer = run_dir.parent / f".{LATEST}.{os.getpid()}"
    with contextlib.suppress(FileNotFoundError):
        pointer.unlink()
    try:
        pointer.symlink_to(run_dir.name)
        pointer.replace(latest)  # atomic: a reader sees the old run or the new one
    except OSError:
        with contextlib.suppress(FileNotFoundError):
            pointer.unlink()
    return path


def remove_run_bus(run_dir: Path) -> None:
    """The run is over: its endpoint no longer answers."""
    with contextlib.suppress(FileNotFoundError):
        (run_dir / BUS_FILE).unlink()


def _not_up(run: str | None, runs_dir: Path) -> str:
    if run is not None:
        return f"run {run!r} is not up on this machine (no {runs_dir / run / BUS_FILE})"
    latest = runs_dir / LATEST
    if latest.exists():
        return f"the latest run ({latest.resolve().name}) is not up on this machine"
    return f"no run was started under {runs_dir}/ on this machine"


def find_run(run: str | None = None, runs_dir: Path = DEFAULT_RUNS_DIR) -> RunBus:
    """The run ``run`` (default: the latest started under ``runs_dir``) if it is up on this
    machine; a one-line LaunchError otherwise."""
    if run is not None:
        try:
            keys.check_run_id(run)
        except ValueError as exc:
            raise LaunchError(str(exc)) from None
    run_dir = runs_dir / (run if run is not None else LATEST)
    path = run_dir / BUS_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LaunchError(
            f"{_not_up(run, runs_dir)}; give --connect ENDPOINT for a bus elsewhere"
        ) from None
    except (OSError, ValueError) as exc:
        raise LaunchError(f"{path}: unreadable ({exc})") from None
    endpoints = data.get("connect") if isinstance(data, dict) else None
    found = data.get("run") if isinstance(data, dict) else None
    if (
        not isinstance(found, str)
        or not isinstance(endpoints, list)
        or not endpoints
        or not all(isinstance(e, str) for e in endpoints)
    ):
        raise LaunchError(f"{path}: expected {{'run': ID, 'connect': [ENDPOINT, ...]}}")
    return RunBus(run=found, connect=tuple(endpoints), run_dir=run_dir.resolve())
