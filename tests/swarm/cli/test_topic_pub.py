"""swarm topic pub refuses up front what it cannot publish: a message the run's access control
drops for the identity it signs in as, and a malformed message (naming the fields it needs).
Neither reaches the bus: the endpoint here has no one behind it."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from swarm.cli import app
from swarm.launch.deploy import write_acl

RUNNER = CliRunner()
NOWHERE = ["--connect", "tcp/127.0.0.1:9", "--run", "r1"]
COMMAND = (
    '{"v": 2, "seq": 1, "step": 0, "t_s": 0.0, "phi1_dot": 1.0, "phi2_dot": 1.0, "wall_ns": 1}'
)


def _one_line(output: str) -> str:
    lines = [line for line in output.splitlines() if line.strip()]
    assert len(lines) == 1, output
    return lines[0]


def test_a_message_the_access_control_drops_is_refused_naming_identity_and_key(
    tmp_path: Path,
) -> None:
    acl = write_acl(tmp_path, 2, "r1", "cert_common_names")
    result = RUNNER.invoke(
        app, ["topic", "pub", "robot/1/cmd", COMMAND, *NOWHERE, "--tls", str(tmp_path)]
    )
    assert result.exit_code == 2, result.output
    line = _one_line(result.output)
    assert line.startswith("error: ") and "published" not in line
    assert "'viewer'" in line and "swarm/r1/robot/1/cmd" in line and str(acl) in line, line
    assert "--as robot1" in line, line


def test_the_identity_the_access_control_lets_publish_gets_past_the_check(
    tmp_path: Path,
) -> None:
    write_acl(tmp_path, 2, "r1", "cert_common_names")
    args = ["topic", "pub", "robot/1/cmd", COMMAND, *NOWHERE, "--tls", str(tmp_path)]
    result = RUNNER.invoke(app, [*args, "--as", "robot1"])
    assert result.exit_code == 2 and "access control" not in result.output, result.output
    assert "ca.pem" in result.output  # past the check, it went to sign in


def test_a_malformed_message_names_the_fields_it_needs() -> None:
    result = RUNNER.invoke(app, ["topic", "pub", "robot/1/cmd", "{}", *NOWHERE])
    assert result.exit_code == 2, result.output
    line = _one_line(result.output)
    assert "format version None, expected 2" in line, line
    assert "Command needs v (2), seq, step, t_s, wall_ns, phi1_dot, phi2_dot" in line, line
    assert "(optional: telemetry)" in line, line
