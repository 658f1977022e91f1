"""Nothing of a run is lost silently: a part killed at its stop deadline fails the run, a split
recording reads as one, a corrupt chunk costs only itself."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.records import Metadata

from swarm.logs.info import file_info, run_info
from swarm.logs.mcapfile import McapRecords
from swarm.logs.runlog import read_run
from swarm.logs.writer import McapLog
from tests.e2e.helpers import analyze_json, swarm_up, swarm_up_process
from tests.e2e.test_resilience import _pid_of


def _wait_for_line(path: Path, text: str, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        time.sleep(0.005)
    raise AssertionError(f"{path} never said {text!r}")


def test_a_recorder_killed_at_its_stop_deadline_fails_the_run(tmp_path: Path, run_id: str) -> None:
    up = swarm_up_process(tmp_path, run_id, "-n", "3", "--duration", "2")
    try:
        recorder = _pid_of(run_id, "-m recorder")
        # Frozen once the world is done: it still holds the run's last chunk and its summary
        # when swarm up asks it to stop, and cannot answer within the grace period.
        _wait_for_line(tmp_path / "runs" / run_id / "logs" / "world.log", "completed")
        os.kill(recorder, signal.SIGSTOP)
        _, errors = up.communicate(timeout=120)
    finally:
        if up.poll() is None:
            up.kill()
            up.communicate()
    assert up.returncode != 0, errors
    lines = errors.replace("\n", " ")
    assert "recorder" in lines and "killed" in lines, errors
    assert "unfinished" in lines and f"{run_id}.mcap" in lines, errors


def _merged(parts: list[Path], out: Path) -> Path:
    """The parts of one run written as one file, message by message (what an unsplit
    recorder would have written of the same messages)."""
    mcap = McapLog(str(out), library="test merge")
    channels: dict[str, int] = {}
    metadata: dict[str, dict[str, str]] = {}
    for part in parts:
        for record in McapRecords(part):
            if isinstance(record, Metadata):
                metadata.setdefault(record.name, dict(record.metadata))
    for name, data in metadata.items():
        mcap.add_metadata(name, data)
    for part in parts:
        for topic, message in McapRecords(part).messages():
            if topic not in channels:
                channels[topic] = mcap.add_channel(topic, "msgpack")
            mcap.write(channels[topic], message.log_time, message.publish_time, message.data)
    mcap.finish()
    return out


def _comparable(report: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in report.items() if k not in ("paths", "truncated", "skipped_chunks")}


def test_a_split_run_analyzes_as_one(tmp_path: Path, run_id: str) -> None:
    plan = tmp_path / "plan.toml"
    plan.write_text(
        '[[events]]\naction = "kill"\ntarget = "recorder"\nat_s = 2.0\n'
        '[[events]]\naction = "restart"\ntarget = "recorder"\nat_s = 2.0\n'
    )
    code, output, record = swarm_up(
        tmp_path, run_id, "-n", "4", "--duration", "5", "--faults", str(plan)
    )
    assert code == 0, output
    part2 = record.with_name(f"{record.stem}.part2.mcap")
    assert part2.exists()
    first_only = analyze_json(record)
    both = analyze_json(record, part2)
    unsplit = analyze_json(_merged([record, part2], tmp_path / "unsplit.mcap"))
    assert first_only["steps"] == both["steps"] > 0
    assert _comparable(first_only) == _comparable(both) == _comparable(unsplit)
    info = run_info(record)
    assert info["parts"] == [str(record), str(part2)]
    assert info["messages"] == file_info(record)["messages"] + file_info(part2)["messages"]


def test_a_corrupt_chunk_mid_file_loses_only_that_chunk(tmp_path: Path, run_id: str) -> None:
    code, output, record = swarm_up(tmp_path, run_id, "-n", "3", "--duration", "4")
    assert code == 0, output
    whole = read_run(record)
    with record.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 3
    bad = chunks[len(chunks) // 2]
    with record.open("r+b") as stream:
        stream.seek(bad.chunk_start_offset + bad.chunk_length // 2)
        stream.write(b"\xa5" * 48)

    damaged = read_run(record)
    assert [offset for offset, _ in damaged.skipped_chunks] == [bad.chunk_start_offset]
    assert not damaged.truncated
    lost = sorted(set(whole.steps.tolist()) - set(damaged.steps.tolist()))
    assert lost, "the corrupt chunk held world states"
    assert lost == list(range(lost[0], lost[-1] + 1))  # one stretch: that chunk's
    assert damaged.steps[-1] == whole.steps[-1]  # what follows the chunk is still read
    assert np.array_equal(damaged.poses[:, -1], whole.poses[:, -1])
    report = analyze_json(record)
    assert report["skipped_chunks"] and str(bad.chunk_start_offset) in report["skipped_chunks"][0]
