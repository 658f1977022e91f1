"""``swarm deploy usrpwd|mtls``: security profiles for a swarm split over hosts."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swarm.cli.common import console, fail

deploy_app = typer.Typer(
    help="Security profiles for a swarm split over hosts: router config and secrets.",
    no_args_is_help=True,
)

_N_HELP = "Robots the access control allows (robot1..robotN)."


def _print_profile(written: list[Path], how: str) -> None:
    for path in written:
        console.print(f"wrote {path}", highlight=False)
    console.print(how, highlight=False, soft_wrap=True)


_INSTALLED_HELP = "Where the folder will live on the router host [--out]."


@deploy_app.command("usrpwd")
def deploy_usrpwd(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write.")],
    n: Annotated[int, typer.Option("-n", help=_N_HELP, min=1)] = 8,
    listen: Annotated[list[str], typer.Option(help="Router endpoints [tcp/0.0.0.0:7447].")] = [],  # noqa: B006
    installed_at: Annotated[Path | None, typer.Option(help=_INSTALLED_HELP)] = None,
) -> None:
    """User-password sign-in (one random password per process identity) and access control."""
    from swarm.launch.deploy import write_usrpwd_profile

    written = write_usrpwd_profile(out, n, listen or ["tcp/0.0.0.0:7447"], installed_at)
    _print_profile(
        written,
        f"router: swarm up --router --router-config {out}/router.json5 ...; every host: "
        f"swarm up ... --credentials {out}/credentials (copy each host only its own lines)",
    )


@deploy_app.command("mtls")
def deploy_mtls(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write.")],
    router_name: Annotated[
        list[str],
        typer.Option(help="Address or DNS name clients dial the router by (repeatable)."),
    ],
    n: Annotated[int, typer.Option("-n", help=_N_HELP, min=1)] = 8,
    listen: Annotated[list[str], typer.Option(help="Router endpoints [tls/0.0.0.0:7447].")] = [],  # noqa: B006
    installed_at: Annotated[Path | None, typer.Option(help=_INSTALLED_HELP)] = None,
) -> None:
    """Mutual TLS: a CA, a certificate per process identity and the router, access control."""
    from swarm.errors import SwarmError
    from swarm.launch.deploy import write_mtls_profile

    try:
        written = write_mtls_profile(
            out, n, listen or ["tls/0.0.0.0:7447"], router_name, installed_at
        )
    except SwarmError as exc:
        raise fail(str(exc)) from None
    _print_profile(
        written,
        f"router: swarm up --router --router-config {out}/router.json5 ...; every host: "
        f"swarm up ... --connect tls/ROUTER:7447 --tls {out}/tls (copy each host only "
        "ca.pem and its own identities' .pem/.key; keep ca.key offline)",
    )
