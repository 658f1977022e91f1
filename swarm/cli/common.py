"""What every command shares: the consoles, one-line errors, and joining a running bus.

Heavy modules (zenoh, numpy, the launcher) are imported inside the commands that need them, so
that ``swarm --help`` stays quick."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console

if TYPE_CHECKING:
    import zenoh

console = Console()
err = Console(stderr=True)


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print ``error: message`` on stderr; raise the returned Exit to end with ``code``."""
    err.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def floats(text: str, what: str) -> list[float]:
    """Comma-separated numbers of option ``what``, or a one-line error."""
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise fail(f"{what} {text!r}: expected comma-separated numbers") from None


Connect = Annotated[list[str], typer.Option(help="Endpoint of the bus, e.g. tcp/127.0.0.1:7447.")]
ViewerCredentials = Annotated[
    Path | None, typer.Option("--credentials", help="user:password file: sign in as viewer.")
]
ViewerTls = Annotated[
    Path | None, typer.Option("--tls", help="Folder with ca.pem and viewer.pem/.key.")
]


def bus_session(
    connect: list[str], credentials: Path | None = None, tls: Path | None = None
) -> zenoh.Session:
    """A viewer's session on a running swarm's bus, or a one-line error."""
    from swarm.bus.session import BusConfig, open_session
    from swarm.errors import SwarmError

    if not connect:
        raise fail("give the bus to join with --connect tcp/HOST:PORT (swarm up prints it)")
    config = BusConfig(
        connect=tuple(connect),
        must_connect=True,
        credentials_file=str(credentials) if credentials else None,
        tls_dir=str(tls) if tls else None,
        identity="viewer",
    )
    try:
        return open_session(config)
    except SwarmError as exc:
        if config.secured:
            raise fail(str(exc)) from None
        raise fail(
            f"cannot reach the bus at {', '.join(connect)}: is a swarm running there "
            "(swarm up prints its bus endpoint)?"
        ) from None
