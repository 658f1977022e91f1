"""One MCAP home: finished or not, the parts of a run, damaged chunks left out."""

from __future__ import annotations

import shutil
from pathlib import Path

from mcap.reader import make_reader

from swarm.logs.mcapfile import McapRecords, has_footer, part_path, run_files
from swarm.logs.runlog import read_run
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
