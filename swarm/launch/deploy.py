"""Security profiles: for a swarm split over hosts (``swarm deploy usrpwd|mtls``), the router's
Zenoh config with authentication and access control, and the secrets every process signs in
with; for a run on one host (``swarm up``'s default), per-run certificates and the access
control every process enforces on its own links.

Every process has an identity: ``world``, ``recorder``, ``supervisor`` (each host's
``swarm up``), ``viewer`` (``swarm ls/echo/view``) and ``robot<i>``. Every identity may
listen to the run; the router lets each say only what its role says, and denies the rest:

- the world publishes ``world/**``, ``faults``, every ``robot/*/obs`` and serves ``scenario``;
- robot i publishes only ``robot/i/cmd`` (its commands carry its telemetry);
- a supervisor publishes only ``faults``;
- the recorder and the viewer publish nothing;
- each holds only its own liveliness token (``alive/<role>``);
- who says ``world/step``, ``world/event`` or ``faults`` also keeps them for a recorder that
  missed them: heartbeat, cache and token on ``<key>/@adv/pub/**``.

Every rule names one run's keys (``swarm/<run>/...``): an identity of one run can neither
say nor hear anything in another run on the same router.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import secrets
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from swarm.errors import SwarmError
from swarm.private import private_dir, write_private
from swarm.protocol import keys

CERT_DAYS = 825


class DeployError(SwarmError):
    """A security profile could not be written."""


def identities(n: int) -> list[str]:
    return [
        "world",
        "recorder",
        "supervisor",
        "viewer",
        *(keys.robot_identity(i) for i in range(1, n + 1)),
    ]


def _rule(rule_id: str, flow: str, messages: list[str], key_exprs: list[str]) -> dict[str, Any]:
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": key_exprs,
    }


KEEPING = ["put", "declare_queryable", "liveliness_token"]
"""What a publisher that keeps its samples for a subscriber that missed them says beside
them: a heartbeat (put), its cache (queryable) and its token."""


def _kept(run: str, key: str) -> str:
    """Where a recoverable publisher of ``key`` says those (``swarm.bus.session``)."""
    return f"{run}/{key}/@adv/pub/**"


def access_control(n: int, subject_kind: str, run_id: str) -> dict[str, Any]:
    """Zenoh's ``access_control`` section for run ``run_id`` with n robots; ``subject_kind``
    is ``usernames`` (usrpwd) or ``cert_common_names`` (mutual TLS).

    Listening is open to every identity (subscribe, query, and the router telling a
    publisher who listens); what a process may *say* (put, liveliness token, queryable) is
    limited to its own keys."""
    run = keys.run_prefix(keys.check_run_id(run_id))
    # A key's ``@adv/...`` chunks (Zenoh's recovery of missed samples: a publisher's cache,
    # its heartbeat and token) are matched by no wildcard: named on their own.
    listened = [f"{run}/**", f"{run}/**/@adv/**"]
    rules = [
        _rule(
            "listen_in",
            "ingress",
            ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query",
             "reply"],
            listened,
        ),
        _rule(
            "listen_out",
            "egress",
            ["put", "delete", "reply", "query", "declare_subscriber", "declare_queryable",
             "liveliness_token", "liveliness_query"],
            listened,
        ),
        # ``swarm ls`` asks for every run's tokens; the answers it gets back are only this
        # run's (listen_out), so it learns nothing of other runs on the router.
        _rule("discover", "ingress", ["liveliness_query"], [keys.alive_all("*")]),
        _rule(
            "world_says",
            "ingress",
            ["put", "declare_queryable"],
            [f"{run}/world/**", f"{run}/faults", f"{run}/robot/*/obs", f"{run}/scenario"],
        ),
        _rule("supervisor_says", "ingress", ["put"], [f"{run}/faults"]),
        # what the recording needs, kept by who said it for a recorder that missed it
        _rule("world_keeps", "ingress", KEEPING, [_kept(run, "world/step"),
              _kept(run, "world/event"), _kept(run, "faults")]),
        _rule("supervisor_keeps", "ingress", KEEPING, [_kept(run, "faults")]),
    ]  # fmt: skip
    policies = [
        {
            "id": "everyone",
            "rules": ["listen_in", "listen_out", "discover"],
            "subjects": identities(n),
        },
        {"id": "world", "rules": ["world_says", "world_keeps"], "subjects": ["world"]},
        {
            "id": "supervisor",
            "rules": ["supervisor_says", "supervisor_keeps"],
            "subjects": ["supervisor"],
        },
    ]
    tokens = {role: f"{run}/alive/{role}" for role in ("world", "recorder", "supervisor")}
    tokens |= {keys.robot_identity(i): f"{run}/alive/robot/{i}" for i in range(1, n + 1)}
    for who, token_key in tokens.items():
        rules.append(_rule(f"{who}_token", "ingress", ["liveliness_token"], [token_key]))
        policies.append({"id": f"{who}_token", "rules": [f"{who}_token"], "subjects": [who]})
    for who in identities(n):
        rules.append(_rule(f"{who}_logs", "ingress", ["put"], [keys.log(run_id, who)]))
        policies.append({"id": f"{who}_logs", "rules": [f"{who}_logs"], "subjects": [who]})
    for i in range(1, n + 1):
        robot = keys.robot_identity(i)
        rules.append(_rule(f"{robot}_says", "ingress", ["put"], [f"{run}/robot/{i}/cmd"]))
        policies.append({"id": f"{robot}_says", "rules": [f"{robot}_says"], "subjects": [robot]})
    subjects = [{"id": who, subject_kind: [who]} for who in identities(n)]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _write(path: Path, text: str, private: bool = False) -> None:
    """A secret is born 0600 (write_private); a certificate or a router config is public and
    follows the umask. Either is written into a folder the profile made private first."""
    if private:
        write_private(path, text)
    else:
        path.write_text(text, encoding="utf-8")


PROFILE_FILES = frozenset({"credentials", "router.json5", "ca.key", "tls"})
"""What a profile folder holds (either kind's)."""


def _profile_dir(out: Path) -> Path:
    """``out`` made private (its secrets are 0600 whatever the folder, its certificates and
    router config are not). A folder of the user's that is open to others is closed only if
    it is empty or holds a profile already: one holding other things (``--out .``, a home,
    ``/``) is refused, not closed under them."""
    if out.is_dir():
        mode = stat.S_IMODE(out.stat().st_mode)
        others = sorted(p.name for p in out.iterdir() if p.name not in PROFILE_FILES)
        if mode & 0o077 and others:
            raise DeployError(
                f"--out {out}: open to others ({mode:04o}) and holds {others[0]!r}, not a "
                f"profile; give a folder of its own (made 0700), or chmod 700 {out} first"
            )
    return private_dir(out)


def write_usrpwd_profile(
    out: Path, n: int, listen: list[str], run_id: str, installed_at: Path | None = None
) -> list[Path]:
    """``credentials`` (one random password per identity) and ``router.json5`` for run
    ``run_id``, whose paths point into ``installed_at`` (where the folder will live on the
    router host; default: ``out`` itself)."""
    home = installed_at or out.resolve()
    _profile_dir(out)
    credentials = out / "credentials"
    lines = [f"{who}:{secrets.token_urlsafe(18)}" for who in identities(n)]
    _write(credentials, "# user:password, one line per process identity\n" + "\n".join(lines)
           + "\n", private=True)  # fmt: skip
    config = {
        "mode": "router",
        "listen": {"endpoints": listen},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"dictionary_file": str(home / "credentials")}}},
        "access_control": access_control(n, "usernames", run_id),
    }
    router = out / "router.json5"
    _write(router, json.dumps(config, indent=2) + "\n")
    return [credentials, router]


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _key_pem(key: ec.EllipticCurvePrivateKey) -> str:
    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    ).decode()


def _certificate(
    subject: str,
    key: ec.EllipticCurvePrivateKey,
    issuer: x509.Name,
    signer: ec.EllipticCurvePrivateKey,
    *,
    ca: bool = False,
    names: list[str] | None = None,
) -> x509.Certificate:
    now = datetime.datetime.now(datetime.UTC)
    builder = (
        x509.CertificateBuilder()
        .subject_name(_name(subject))
        .issuer_name(issuer)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=CERT_DAYS))
        .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True)
    )
    if names:
        alt: list[x509.GeneralName] = []
        for name in names:
            try:
                alt.append(x509.IPAddress(ipaddress.ip_address(name)))
            except ValueError:
                alt.append(x509.DNSName(name))
        builder = builder.add_extension(x509.SubjectAlternativeName(alt), critical=False)
    return builder.sign(signer, hashes.SHA256())


class _Authority:
    """A certificate authority in memory: it signs, and its key is written only if asked."""

    def __init__(self, name: str) -> None:
        self.key = ec.generate_private_key(ec.SECP256R1())
        self.name = _name(name)
        self.certificate = _certificate(name, self.key, self.name, self.key, ca=True)

    def issue(self, tls: Path, who: str, names: list[str] | None) -> Path:
        """``tls/<who>.pem`` signed by this CA, and its private ``tls/<who>.key``."""
        key = ec.generate_private_key(ec.SECP256R1())
        cert = _certificate(who, key, self.name, self.key, names=names)
        _write(tls / f"{who}.pem", cert.public_bytes(serialization.Encoding.PEM).decode())
        _write(tls / f"{who}.key", _key_pem(key), private=True)
        return tls / f"{who}.pem"

    def write_certificate(self, path: Path) -> Path:
        _write(path, self.certificate.public_bytes(serialization.Encoding.PEM).decode())
        return path


def write_mtls_profile(
    out: Path,
    n: int,
    listen: list[str],
    router_names: list[str],
    run_id: str,
    installed_at: Path | None = None,
) -> list[Path]:
    """``tls/ca.pem``, ``tls/<identity>.pem|.key`` for every identity and the router (whose
    certificate names ``router_names``: the addresses clients dial), ``router.json5`` for run
    ``run_id`` (paths into ``installed_at``, as for the usrpwd profile), and ``ca.key``
    beside ``tls/``, not in it: ``tls/`` is what hosts get copies of, the CA key signs new
    identities and stays with whoever makes them."""
    home = installed_at or out.resolve()
    if not router_names:
        raise DeployError("--router-name: give the router's address or DNS name (as dialled)")
    tls = private_dir(_profile_dir(out) / "tls")
    authority = _Authority("swarm CA")
    written = [authority.write_certificate(tls / "ca.pem")]
    _write(out / "ca.key", _key_pem(authority.key), private=True)
    for who in ["router", *identities(n)]:
        written.append(authority.issue(tls, who, router_names if who == "router" else None))
    config = {
        "mode": "router",
        "listen": {"endpoints": listen},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {
                "tls": {
                    "root_ca_certificate": str(home / "tls" / "ca.pem"),
                    "listen_certificate": str(home / "tls" / "router.pem"),
                    "listen_private_key": str(home / "tls" / "router.key"),
                    "enable_mtls": True,
                }
            }
        },
        "access_control": access_control(n, "cert_common_names", run_id),
    }
    router = out / "router.json5"
    _write(router, json.dumps(config, indent=2) + "\n")
    return [*written, out / "ca.key", router]


LOOPBACK_NAMES = ["127.0.0.1"]
"""What every certificate of a one-host run names: each process listens on loopback, and a
peer dialling another checks that the certificate names the address it dialled."""


@dataclass(frozen=True)
class RunSecrets:
    """A one-host run's secrets (``swarm up``'s default): a folder only the user can open,
    with the run's own CA certificate, a certificate and key per identity (``router`` too),
    and ``acl.json``, the access control each process enforces on its links."""

    tls_dir: Path
    acl_file: Path


def write_run_secrets(folder: Path, n: int, run_id: str) -> RunSecrets:
    """Mutual TLS rather than user-password sign-in: a password proves who dialled to the
    one who answered, never the other way round, so in a peer mesh (where either side of a
    link may have dialled) half the links would carry messages from an unknown sender. A
    certificate names both ends. The CA's key is never written: a new identity for this run
    cannot be made once this returns, and another run's certificates are refused."""
    private_dir(folder)
    authority = _Authority(f"swarm run {run_id}")
    authority.write_certificate(folder / "ca.pem")
    for who in ["router", *identities(n)]:
        authority.issue(folder, who, LOOPBACK_NAMES)
    return RunSecrets(tls_dir=folder, acl_file=write_acl(folder, n, run_id, "cert_common_names"))


def write_acl(folder: Path, n: int, run_id: str, subject_kind: str) -> Path:
    """``folder/acl.json``: the run's access control, for a session's ``--acl``."""
    acl_file = private_dir(folder) / "acl.json"
    _write(acl_file, json.dumps(access_control(n, subject_kind, run_id)) + "\n", private=True)
    return acl_file
