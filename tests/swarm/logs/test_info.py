"""logs.info.run_info: what an MCAP holds, also cut short, and one line for what is not MCAP."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm.errors import LogError
from swarm.foxglove.scene import SCENE_SCHEMA
from swarm.logs.info import run_info
from swarm.logs.mcapfile import MAGIC
from tests.swarm.runlog_fixture import RUN_ID, FixtureRun, cut_file


def test_describes_a_recorded_run(fig7_run: FixtureRun) -> None:
    info = run_info(fig7_run.path)
    assert info["scenario"] == "fig7"
    assert info["run"] == RUN_ID
    assert info["swarm_version"]
    assert info["metadata"] == ["run", "scenario"]
    assert info["complete"] and not info["truncated"] and info["cut"] == ""
    assert info["duration_s"] == pytest.approx(fig7_run.steps * fig7_run.scenario.dt_s)
    assert info["bytes"] == fig7_run.path.stat().st_size
    assert "swarm tests" in info["library"]
    counts = {c["topic"]: c["messages"] for c in info["channels"]}
    assert counts == fig7_run.counts
    assert info["messages"] == sum(fig7_run.counts.values())
    assert [c["topic"] for c in info["channels"]] == sorted(counts)
    by_topic = {c["topic"]: c for c in info["channels"]}
    scene = by_topic["/scene"]
    assert (scene["message_encoding"], scene["schema"], scene["schema_encoding"]) == (
        "protobuf",
        SCENE_SCHEMA.name,
        "protobuf",
    )
    state = by_topic["/world/state"]
    assert (state["message_encoding"], state["schema"], state["schema_encoding"]) == (
        "msgpack",
        "",
        "",
    )
    json.dumps(info)  # JSON-ready


@pytest.mark.parametrize("fraction", [0.02, 0.25, 0.5, 0.6, 0.8, 0.999])
def test_a_file_cut_short_is_described_up_to_its_cut(
    fig7_run: FixtureRun, tmp_path: Path, fraction: float
) -> None:
    cut = cut_file(fig7_run.path, tmp_path / "cut.mcap", fraction)
    info = run_info(cut)
    assert info["truncated"] and not info["complete"]
    assert info["cut"]
    assert "\n" not in info["cut"]
    assert info["scenario"] == "fig7"  # the metadata comes first in the file
    total = sum(fig7_run.counts.values())
    # a cut in the summary section (at the very end) loses no message
    assert info["messages"] < total if fraction <= 0.8 else info["messages"] <= total
    for channel in info["channels"]:
        assert channel["messages"] <= fig7_run.counts[channel["topic"]]
    if fraction >= 0.25:
        assert info["messages"] > 0
        assert 0 < info["duration_s"] <= fig7_run.steps * fig7_run.scenario.dt_s


def test_only_the_magic(tmp_path: Path) -> None:
    path = tmp_path / "magic.mcap"
    path.write_bytes(MAGIC + b"0\r\n")
    info = run_info(path)
    assert info["truncated"]
    assert info["messages"] == 0
    assert info["duration_s"] == 0.0
    assert info["channels"] == []
    assert info["scenario"] is None and info["run"] is None


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (b"this is a text file, not a log\n", "not an MCAP file"),
        (b"", "not an MCAP file"),
        (b"\x89MCA", "not an MCAP file"),
    ],
)
def test_not_mcap_is_one_line(tmp_path: Path, content: bytes, why: str) -> None:
    path = tmp_path / "run.mcap"
    path.write_bytes(content)
    with pytest.raises(LogError) as caught:
        run_info(path)
    assert str(caught.value) == f"{path}: {why}"


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"no such file$"):
        run_info(tmp_path / "nothing.mcap")
    with pytest.raises(LogError, match=r"cannot open") as caught:
        run_info(tmp_path)
    assert "\n" not in str(caught.value)


def test_the_summary_says_what_a_full_read_says(fig7_run: FixtureRun) -> None:
    """A complete file is described from its summary; the streaming pass agrees exactly."""
    from swarm.logs import info

    from_summary = info._from_summary(fig7_run.path)
    assert from_summary is not None
    assert from_summary == info._from_records(fig7_run.path)


def test_a_garbled_summary_falls_back_to_the_streaming_pass(
    fig7_run: FixtureRun, tmp_path: Path
) -> None:
    data = bytearray(fig7_run.path.read_bytes())
    # the footer's summary_start offset (8 bytes after the footer opcode and its length)
    footer = len(data) - len(MAGIC) - 3 - 8 - 8 - 4 - 9
    data[footer + 9 : footer + 17] = (len(data) * 7).to_bytes(8, "little")
    garbled = tmp_path / "garbled.mcap"
    garbled.write_bytes(bytes(data))
    described = run_info(garbled)
    assert {c["topic"]: c["messages"] for c in described["channels"]} == fig7_run.counts


def test_swarm_info_prints_a_table_and_json_on_request(fig7_run: FixtureRun) -> None:
    from typer.testing import CliRunner

    from swarm.cli import app

    table = CliRunner().invoke(app, ["info", str(fig7_run.path)])
    assert table.exit_code == 0, table.output
    assert "Duration:" in table.output and "Start:" in table.output
    state = next(line for line in table.output.splitlines() if "/world/state" in line)
    assert f"count {fig7_run.counts['/world/state']:>7}" in state
    assert "Hz | msgpack" in state
    as_json = CliRunner().invoke(app, ["info", "--json", str(fig7_run.path)])
    assert as_json.exit_code == 0
    assert json.loads(as_json.stdout) == json.loads(json.dumps(run_info(fig7_run.path)))
