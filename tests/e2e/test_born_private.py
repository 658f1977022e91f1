"""What a run writes is the user's own from its first moment: the run's folder, its process
logs, its secrets and its recording, under a umask of 0 that would leave anything made with a
default mode open to every local user."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.e2e.helpers import swarm_up
from tests.file_modes import born_private, loose, modes

PUBLIC = ("scenario.toml",)
"""What a run's folder may hold that follows the umask: the scenario it ran (its certificates
too, in ``secrets/``). Nothing in it is secret; the folder (0700) keeps it to the user."""


@pytest.mark.parametrize("bus", ["secured", "insecure"])
def test_a_run_s_folder_logs_secrets_and_recording_are_born_private(
    tmp_path: Path, run_id: str, bus: str
) -> None:
    flags = ["--insecure"] if bus == "insecure" else []
    with born_private() as opened:
        code, output, record = swarm_up(tmp_path, run_id, "-n", "2", "--duration", "0.5", *flags)
    assert code == 0, output
    assert opened == []  # no chmod of the run's process found a file or folder open
    run_dir = tmp_path / "runs" / run_id
    found = modes(run_dir)
    assert found["."] == 0o700
    assert found["logs"] == 0o700
    logs = {p: m for p, m in found.items() if p.startswith("logs/")}
    assert set(logs) >= {"logs/world.log", "logs/recorder.log", "logs/robot1.log"}
    assert logs == dict.fromkeys(logs, 0o600)
    if bus == "secured":
        assert found["secrets"] == 0o700
        keys = {p: m for p, m in found.items() if p.endswith((".key", ".json"))}
        assert "secrets/robot1.key" in keys
        assert keys == dict.fromkeys(keys, 0o600)
    else:
        assert "secrets" not in found
    left_open = loose(found)
    assert all(p in PUBLIC or p.endswith(".pem") for p in left_open), left_open
    # the recording holds everything the bus carried (every process's log lines too)
    assert modes(record)["."] == 0o600
