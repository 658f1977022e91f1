"""One MCAP home: finished or not, the parts of a run, damaged chunks left out."""

from __future__ import annotations

import shutil
from pathlib import Path

from mcap.reader import make_reader

from swarm.logs.mcapfile import McapMessages, McapRecords, has_footer, part_path, run_files
from swarm.logs.runlog import read_run
from swarm.logs.writer import McapLog
from tests.swarm.runlog_fixture import FixtureRun


def test_a_finished_file_has_its_footer_and_a_cut_one_does_not(
    fig7_run: FixtureRun, tmp_path: Path
) -> None:
    assert has_footer(fig7_run.path)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(fig7_run.path.read_bytes()[:-100])
    assert not has_footer(cut)
    assert not has_footer(tmp_path / "missing.mcap")


def test_a_single_path_brings_its_parts_and_several_are_taken_as_given(tmp_path: Path) -> None:
    first = tmp_path / "r.mcap"
    for k in (1, 2, 3):
        part_path(first, k).write_bytes(b"")
    assert run_files(first) == run_files([first]) == [first, *(part_path(first, k) for k in (2, 3))]
    assert run_files([part_path(first, 3), first]) == [part_path(first, 3), first]


def test_a_damaged_chunk_is_skipped_with_its_offset_and_the_rest_is_read(
    fig7_run: FixtureRun, tmp_path: Path
) -> None:
    damaged = tmp_path / "damaged.mcap"
    shutil.copy(fig7_run.path, damaged)
    with damaged.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    chunk = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[1]
    with damaged.open("r+b") as stream:
        stream.seek(chunk.chunk_start_offset + chunk.chunk_length // 2)
        stream.write(b"\x00" * 48)
    records = McapRecords(damaged)
    whole = sum(1 for _ in McapRecords(fig7_run.path).messages())
    read = sum(1 for _ in records.messages())
    assert 0 < read < whole
    assert records.complete  # read on to the footer
    assert [offset for offset, _ in records.skipped] == [chunk.chunk_start_offset]
    assert f"byte {chunk.chunk_start_offset}" in records.skipped[0][1]
    log = read_run(damaged)
    assert log.skipped_chunks == records.skipped


def _two_phase_file(path: Path) -> list[tuple[str, bytes]]:
    """An MCAP of small chunks: channel a's messages first, then channel b's, so that no
    chunk holds both; returns (topic, payload) in file order."""
    mcap = McapLog(str(path), library="tests", chunk_size=256)
    written = []
    for topic in ("/a", "/b"):
        channel = mcap.add_channel(topic, "msgpack")
        for k in range(40):
            payload = f"{topic}-{k}".encode() * 4
            mcap.write(channel, 1000 + k, 1000 + k, payload)
            written.append((topic, payload))
    mcap.add_metadata("run", {"run": "r"})
    mcap.finish()
    return written


def test_a_finished_file_is_read_by_its_summary_and_a_cut_one_streamed(tmp_path: Path) -> None:
    path = tmp_path / "two.mcap"
    written = _two_phase_file(path)
    source = McapMessages(path)
    read = [(source.channels[m[0]].topic, m[4]) for m in source]
    assert read == written and source.indexed and source.complete
    assert source.metadata == {"run": {"run": "r"}}
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    streamed = McapMessages(cut)
    prefix = [(streamed.channels[m[0]].topic, m[4]) for m in streamed]
    assert not streamed.indexed and streamed.truncated
    assert 0 < len(prefix) < len(written) and prefix == written[: len(prefix)]


def test_chunks_without_a_wanted_channel_are_not_opened(tmp_path: Path) -> None:
    path = tmp_path / "two.mcap"
    written = _two_phase_file(path)
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    a_id = next(c.id for c in summary.channels.values() if c.topic == "/a")
    only_a = [c for c in summary.chunk_indexes if set(c.message_index_offsets) == {a_id}]
    assert len(only_a) > 2
    with path.open("r+b") as stream:  # damage a chunk of /a alone: reading /b never sees it
        stream.seek(only_a[1].chunk_start_offset + only_a[1].chunk_length // 2)
        stream.write(b"\xff" * 16)
    source = McapMessages(path, lambda channel: channel.topic == "/b")
    assert [m[4] for m in source] == [p for t, p in written if t == "/b"]
    assert source.skipped == []
    everything = McapMessages(path)
    assert len(list(everything)) < len(written)
    assert [offset for offset, _ in everything.skipped] == [only_a[1].chunk_start_offset]


def test_a_summary_that_fails_its_crc_is_not_trusted(tmp_path: Path) -> None:
    path = tmp_path / "two.mcap"
    written = _two_phase_file(path)
    data = bytearray(path.read_bytes())
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    index = summary.chunk_indexes[0]
    # point the first chunk index past the end of the file: only the CRC can tell
    at = bytes(data).rindex(index.chunk_start_offset.to_bytes(8, "little"))
    data[at : at + 8] = (len(data) * 3).to_bytes(8, "little")
    path.write_bytes(bytes(data))
    source = McapMessages(path)
    assert [(source.channels[m[0]].topic, m[4]) for m in source] == written
    assert not source.indexed and source.complete
