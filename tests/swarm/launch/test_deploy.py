from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

from swarm.bus.session import BusConfig, BusError, read_credentials
from swarm.launch.deploy import (
    access_control,
    identities,
    write_mtls_profile,
    write_run_secrets,
    write_usrpwd_profile,
)

DEPLOY = Path(__file__).parents[3] / "deploy"
EXAMPLE_RUN = "lab-fig7"
"""The run of deploy/inventory.example.toml, which the committed router configs admit."""


@pytest.mark.parametrize(
    ("name", "subject_kind"),
    [("router-usrpwd.json5", "usernames"), ("router-mtls.json5", "cert_common_names")],
)
def test_the_committed_router_configs_are_what_swarm_deploy_writes(
    name: str, subject_kind: str
) -> None:
    committed = json.loads((DEPLOY / name).read_text())
    assert committed["access_control"] == access_control(8, subject_kind, EXAMPLE_RUN)
    zenoh.Config.from_file(str(DEPLOY / name))  # Zenoh itself accepts it


def test_the_client_example_is_a_zenoh_config() -> None:
    config = zenoh.Config.from_file(str(DEPLOY / "client.json5"))
    assert json.loads(config.get_json("transport/link/tx/lease")) == 1500


def test_the_usrpwd_profile_has_one_private_password_per_identity(tmp_path: Path) -> None:
    credentials, router = write_usrpwd_profile(tmp_path, 3, ["tcp/0.0.0.0:7447"], "r1")
    users = read_credentials(str(credentials))
    assert sorted(users) == sorted(identities(3))
    assert len(set(users.values())) == len(users)
    assert stat.S_IMODE(credentials.stat().st_mode) == 0o600
    config = json.loads(router.read_text())
    assert config["transport"]["auth"]["usrpwd"]["dictionary_file"] == str(credentials)


def test_the_mtls_profile_signs_every_identity_with_its_ca(tmp_path: Path) -> None:
    write_mtls_profile(tmp_path, 2, ["tls/0.0.0.0:7447"], ["10.0.0.1", "router.lab"], "r1")
    tls = tmp_path / "tls"
    ca = x509.load_pem_x509_certificate((tls / "ca.pem").read_bytes())
    for who in ["router", *identities(2)]:
        cert = x509.load_pem_x509_certificate((tls / f"{who}.pem").read_bytes())
        cert.verify_directly_issued_by(ca)
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == who
        assert stat.S_IMODE((tls / f"{who}.key").stat().st_mode) == 0o600
    router = x509.load_pem_x509_certificate((tls / "router.pem").read_bytes())
    names = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert [str(ip) for ip in names.get_values_for_type(x509.IPAddress)] == ["10.0.0.1"]
    assert names.get_values_for_type(x509.DNSName) == ["router.lab"]


def test_a_broken_credentials_file_names_its_line(tmp_path: Path) -> None:
    path = tmp_path / "credentials"
    path.write_text("# comment\nworld:pw\nrobot1\n")
    with pytest.raises(BusError, match=r"credentials:3: expected user:password"):
        read_credentials(str(path))


def test_a_secured_session_without_its_own_line_is_refused_before_dialling(
    tmp_path: Path,
) -> None:
    path = tmp_path / "credentials"
    path.write_text("world:pw\n")
    config = BusConfig(mode="client", credentials_file=str(path), identity="robot3")
    with pytest.raises(BusError, match="no line for user 'robot3'"):
        config.zenoh_config()


def test_every_rule_names_one_run_only() -> None:
    control = access_control(3, "usernames", "r1")
    for rule in control["rules"]:
        if rule["id"] == "discover":  # asking which runs are up: the answers are r1's only
            assert rule["messages"] == ["liveliness_query"]
            continue
        assert all(k.startswith("swarm/r1/") for k in rule["key_exprs"]), rule
    with pytest.raises(ValueError, match="run id"):
        access_control(3, "usernames", "*")


def test_the_ca_key_stays_out_of_the_folder_hosts_get(tmp_path: Path) -> None:
    written = write_mtls_profile(tmp_path, 1, ["tls/0.0.0.0:7447"], ["10.0.0.1"], "r1")
    assert not (tmp_path / "tls" / "ca.key").exists()
    assert tmp_path / "ca.key" in written
    assert stat.S_IMODE((tmp_path / "ca.key").stat().st_mode) == 0o600


def test_a_run_s_own_secrets_name_loopback_and_keep_no_ca_key(tmp_path: Path) -> None:
    secrets = write_run_secrets(tmp_path / "secrets", 2, "r1")
    assert stat.S_IMODE(secrets.tls_dir.stat().st_mode) == 0o700
    assert not list(secrets.tls_dir.glob("ca.key"))
    ca = x509.load_pem_x509_certificate((secrets.tls_dir / "ca.pem").read_bytes())
    for who in ["router", *identities(2)]:
        cert = x509.load_pem_x509_certificate((secrets.tls_dir / f"{who}.pem").read_bytes())
        cert.verify_directly_issued_by(ca)
        names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert [str(ip) for ip in names.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]
    assert json.loads(secrets.acl_file.read_text()) == access_control(2, "cert_common_names", "r1")


def test_each_identity_may_put_its_log_lines_on_its_own_log_key_only() -> None:
    acl = access_control(3, "usernames", "r1")
    rules = {rule["id"]: rule for rule in acl["rules"]}
    for policy in acl["policies"]:
        for rule_id in policy["rules"]:
            rule = rules[rule_id]
            if "put" in rule["messages"] and any("/log/" in k for k in rule["key_exprs"]):
                (who,) = policy["subjects"]
                assert rule["key_exprs"] == [f"swarm/r1/log/{who}"], rule
    log_rules = [r for r in acl["rules"] if r["id"].endswith("_logs")]
    assert sorted(r["id"] for r in log_rules) == sorted(f"{who}_logs" for who in identities(3))


SECRET_SUFFIXES = (".key", ".json")
"""In a profile: private keys, and a run's access control (``acl.json``)."""


def _secret(name: str) -> bool:
    return name == "credentials" or name.endswith(SECRET_SUFFIXES)


@pytest.mark.parametrize(
    "args",
    [
        ["usrpwd", "-n", "2"],
        ["mtls", "-n", "2", "--router-name", "10.0.0.1"],
    ],
)
def test_swarm_deploy_writes_every_secret_born_private(tmp_path: Path, args: list[str]) -> None:
    """Under umask 0 a secret written with open()'s default mode is 0666 until its chmod,
    and a folder 0777: every folder of the profile is 0700 and every secret 0600 from its
    first moment, and no chmod ever found one open. The certificates and router.json5 are
    public (each host gets a copy) and follow the umask; their folder keeps them to the user."""
    from typer.testing import CliRunner

    from swarm.cli import app
    from tests.file_modes import born_private, modes

    out = tmp_path / "profile"
    with born_private() as opened:
        done = CliRunner().invoke(app, ["deploy", *args, "--out", str(out), "--run", "r1"])
    assert done.exit_code == 0, done.output
    assert opened == []
    found = modes(out)
    folders = {p for p in found if (out / p).is_dir()}
    assert folders == ({".", "tls"} if args[0] == "mtls" else {"."})
    secrets = {p for p in found if p not in folders and _secret(Path(p).name)}
    assert "credentials" in secrets if args[0] == "usrpwd" else "ca.key" in secrets
    assert {p: found[p] for p in folders} == dict.fromkeys(folders, 0o700)
    assert {p: found[p] for p in secrets} == dict.fromkeys(secrets, 0o600)
    public = set(found) - folders - secrets
    assert public and all(p.endswith((".pem", ".json5")) for p in public), public
    assert {p: found[p] for p in public} == dict.fromkeys(public, 0o666)


def test_a_profile_folder_of_ours_left_open_is_closed(tmp_path: Path) -> None:
    out = tmp_path / "profile"
    out.mkdir(mode=0o755)
    out.chmod(0o755)
    write_usrpwd_profile(out, 1, ["tcp/0.0.0.0:7447"], "r1")
    assert stat.S_IMODE(out.stat().st_mode) == 0o700


def test_a_secret_written_again_is_a_new_file(tmp_path: Path) -> None:
    """A descriptor someone opened on an earlier ``credentials`` (when it was still
    readable) sees none of the passwords written after it."""
    out = tmp_path / "profile"
    (credentials,) = write_usrpwd_profile(out, 1, ["tcp/0.0.0.0:7447"], "r1")[:1]
    credentials.chmod(0o644)
    with credentials.open() as held:
        before = held.read()
        write_usrpwd_profile(out, 1, ["tcp/0.0.0.0:7447"], "r1")
        held.seek(0)
        assert held.read() == before
    assert credentials.read_text() != before
    assert stat.S_IMODE(credentials.stat().st_mode) == 0o600


def test_a_run_s_secrets_are_born_private(tmp_path: Path) -> None:
    from tests.file_modes import born_private, modes

    with born_private() as opened:
        write_run_secrets(tmp_path / "run" / "secrets", 2, "r1")
    assert opened == []
    found = modes(tmp_path / "run" / "secrets")
    assert found["."] == 0o700
    secrets = {p for p in found if _secret(p)}
    assert {"robot1.key", "router.key", "acl.json"} <= secrets
    assert {p: found[p] for p in secrets} == dict.fromkeys(secrets, 0o600)


def test_a_folder_of_other_things_open_to_others_is_refused_not_closed(tmp_path: Path) -> None:
    """``--out .`` (or a home, or ``/``) is not closed under the files it holds."""
    from swarm.launch.deploy import DeployError

    out = tmp_path / "project"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    out.chmod(0o755)
    with pytest.raises(DeployError, match=r"open to others \(0755\) and holds 'notes.txt'"):
        write_mtls_profile(out, 1, ["tls/0.0.0.0:7447"], ["10.0.0.1"], "r1")
    assert stat.S_IMODE(out.stat().st_mode) == 0o755
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
