"""``swarm deploy usrpwd|mtls``: security profiles for a swarm split over hosts."""

from __future__ import annotations

import stat
from collections.abc import Callable
from pathlib import Path
from typing import Annotated

import typer

from swarm.cli.common import Command, fail, stdout

deploy_app = typer.Typer(
    rich_markup_mode=None,
    help="Security profiles for a swarm split over hosts: router config and secrets.",
    short_help="Router config and secrets for a swarm split over hosts.",
    no_args_is_help=True,
)

_N_HELP = "Robots the access control allows (robot1..robotN)."


def _write_profile(out: Path, write: Callable[[], list[Path]], how: str) -> None:
    """Run ``write``, one line for what it could not do; say what it wrote, and if ``out``
    was a folder of the user's open to others, that it is now closed (secrets go in it)."""
    from swarm.errors import SwarmError

    was_open = out.is_dir() and stat.S_IMODE(out.stat().st_mode) & 0o077
    try:
        written = write()
    except (SwarmError, ValueError) as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(f"--out {out}: cannot write {exc.filename or out}: {exc.strerror}") from None
    if was_open:
        stdout().print(f"made {out} 0700: only you can open it", highlight=False)
    for path in written:
        stdout().print(f"wrote {path}", highlight=False)
    stdout().print(how, highlight=False, soft_wrap=True)


_OUT_HELP = "Folder to write (made 0700: the secrets in it are 0600)."
_INSTALLED_HELP = "Where the folder will live on the router host [--out]."
_RUN_HELP = "The one run the access control admits (every host's swarm up --run-id)."


@deploy_app.command("usrpwd", cls=Command, short_help="User-password sign-in and access control.")
def deploy_usrpwd(
    out: Annotated[Path, typer.Option("--out", "-o", metavar="DIR", help=_OUT_HELP)],
    run: Annotated[str, typer.Option("--run", metavar="ID", help=_RUN_HELP)],
    n: Annotated[int, typer.Option("-n", metavar="N", help=_N_HELP, min=1)] = 8,
    listen: Annotated[
        list[str], typer.Option(metavar="ENDPOINT", help="Router endpoints [tcp/0.0.0.0:7447].")
    ] = [],  # noqa: B006
    installed_at: Annotated[Path | None, typer.Option(metavar="DIR", help=_INSTALLED_HELP)] = None,
) -> None:
    """User-password sign-in (one random password per process identity) and access control."""
    from swarm.launch.deploy import write_usrpwd_profile

    _write_profile(
        out,
        lambda: write_usrpwd_profile(out, n, listen or ["tcp/0.0.0.0:7447"], run, installed_at),
        f"router: swarm up --router --router-config {out}/router.json5 ...; every host: "
        f"swarm up ... --credentials {out}/credentials (copy each host only its own lines)",
    )


@deploy_app.command("mtls", cls=Command, short_help="Mutual TLS: a CA, a certificate per identity.")
def deploy_mtls(
    out: Annotated[Path, typer.Option("--out", "-o", metavar="DIR", help=_OUT_HELP)],
    router_name: Annotated[
        list[str],
        typer.Option(
            metavar="HOST", help="Address or DNS name clients dial the router by (repeatable)."
        ),
    ],
    run: Annotated[str, typer.Option("--run", metavar="ID", help=_RUN_HELP)],
    n: Annotated[int, typer.Option("-n", metavar="N", help=_N_HELP, min=1)] = 8,
    listen: Annotated[
        list[str], typer.Option(metavar="ENDPOINT", help="Router endpoints [tls/0.0.0.0:7447].")
    ] = [],  # noqa: B006
    installed_at: Annotated[Path | None, typer.Option(metavar="DIR", help=_INSTALLED_HELP)] = None,
) -> None:
    """Mutual TLS: a CA, a certificate per process identity and the router, access control."""
    from swarm.launch.deploy import write_mtls_profile

    _write_profile(
        out,
        lambda: write_mtls_profile(
            out, n, listen or ["tls/0.0.0.0:7447"], router_name, run, installed_at
        ),
        f"router: swarm up --router --router-config {out}/router.json5 ...; every host: "
        f"swarm up ... --connect tls/ROUTER:7447 --tls {out}/tls (copy each host only "
        f"ca.pem and its own identities' .pem/.key; keep {out}/ca.key offline)",
    )
