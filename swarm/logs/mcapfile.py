"""Streaming every record of one MCAP file, also one whose writer was killed.

A recorder killed mid-run leaves a file without summary or footer, most likely cut inside a
record. :class:`McapRecords` reads it front to back with mcap's stream reader and ends the
iteration at the cut instead of raising, setting ``truncated`` (and ``cut``, why it ended), so
whatever was written before the cut is still read. Chunks are opened one by one, so bytes
damaged inside one chunk cost that chunk only (it is listed in ``skipped``), and so does a
chunk whose record header is damaged in a file whose summary indexes it.

Every MCAP read and write of the project goes through this package: this module reads, and
knows how a run's parts are named; :mod:`swarm.logs.writer` writes.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, ChunkIndex, Footer, McapRecord, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk, get_chunk_data_stream

from swarm.errors import LogError

MAGIC = b"\x89MCAP"
FILE_MAGIC = b"\x89MCAP0\r\n"
"""The 8 bytes that open an MCAP file and, after its footer, close it."""
_FOOTER_RECORD = b"\x02" + (20).to_bytes(8, "little")
"""A footer record's opcode and length; its 20 bytes and the closing magic follow."""
RECORD_SIZE_LIMIT = 1 << 30

# What a stream cut short or damaged raises in mcap's reader: a missing record or field
# (EndOfFile is an McapError; EOFError for good measure), a fixed-size field cut in half
# (struct.error), a chunk whose zstd frame does not decompress (ZstdError), a garbled length or
# opcode, or a chunk whose content fails its CRC (ValueError, CRCValidationError).
TRUNCATION_ERRORS: tuple[type[BaseException], ...] = (
    McapError,
    EOFError,
    ValueError,
    struct.error,
    zstandard.ZstdError,
)


def check_mcap(path: Path) -> None:
    """Raise LogError (one line) unless ``path`` is a readable file that starts like an MCAP."""
    if not path.exists():
        raise LogError(f"{path}: no such file")
    try:
        with path.open("rb") as stream:
            head = stream.read(len(MAGIC))
    except OSError as exc:
        raise LogError(f"{path}: cannot open: {exc.strerror}") from None
    if head != MAGIC:
        raise LogError(f"{path}: not an MCAP file")


def has_footer(path: Path) -> bool:
    """Whether ``path`` ends with a footer record and the closing magic, as an MCAP file its
    writer finished does (one read of its last bytes; False for a missing file)."""
    return _footer(path) is not None


def _footer(path: Path) -> tuple[int, int, int] | None:
    """(the footer's offset, summary_start, summary_crc) of a finished ``path``, else None."""
    tail_size = len(_FOOTER_RECORD) + 20 + len(FILE_MAGIC)
    try:
        with path.open("rb") as stream:
            footer_at = stream.seek(0, 2) - tail_size
            if footer_at < len(FILE_MAGIC):
                return None
            stream.seek(footer_at)
            tail = stream.read(tail_size)
    except OSError:
        return None
    if not (tail.startswith(_FOOTER_RECORD) and tail.endswith(FILE_MAGIC)):
        return None
    summary_start, _, summary_crc = struct.unpack_from("<QQI", tail, len(_FOOTER_RECORD))
    return footer_at, summary_start, summary_crc


def summary_intact(path: Path) -> bool:
    """Whether the summary section of a finished ``path`` (and its footer) matches the CRC
    the footer gives; True if its writer wrote none (0), False for a file without footer.
    mcap's reader does not check it: a byte flipped in the statistics would change a count."""
    footer = _footer(path)
    if footer is None:
        return False
    footer_at, summary_start, summary_crc = footer
    if summary_crc == 0:
        return True
    start = summary_start or footer_at  # no summary: the CRC covers the footer alone
    if not len(FILE_MAGIC) <= start <= footer_at:
        return False
    # from the summary's first byte to the footer's summary_crc field, excluded
    end = footer_at + len(_FOOTER_RECORD) + 16
    try:
        with path.open("rb") as stream:
            stream.seek(start)
            covered = stream.read(end - start)
    except OSError:
        return False
    return zlib.crc32(covered) == summary_crc


def part_path(record_path: Path, part: int) -> Path:
    """Where a restarted recorder writes: ``run.mcap``, then ``run.part2.mcap``, ..."""
    if part == 1:
        return record_path
    return record_path.with_name(f"{record_path.stem}.part{part}{record_path.suffix}")


def run_parts(path: Path) -> list[Path]:
    """``run.mcap`` and the parts a restarted recorder wrote beside it (``run.part2.mcap``...)."""
    parts = [path]
    while (part := part_path(path, len(parts) + 1)).exists():
        parts.append(part)
    return parts


def run_files(paths: str | Path | Sequence[str | Path]) -> list[Path]:
    """The files of one run: a single path (alone or in a list) brings the parts a restarted
    recorder wrote beside it; several paths are taken as given, in order."""
    if isinstance(paths, (str, Path)):
        return run_parts(Path(paths))
    if len(paths) == 1:
        return run_parts(Path(paths[0]))
    return [Path(p) for p in paths]


def checked_run_files(paths: str | Path | Sequence[str | Path]) -> list[Path]:
    """:func:`run_files`, each checked by :func:`check_mcap`; LogError (one line) when none is
    given or one is not a readable MCAP file."""
    files = run_files(paths)
    if not files:
        raise LogError("no input file")
    for path in files:
        check_mcap(path)
    return files


def _describe(exc: BaseException) -> str:
    name = "struct.error" if isinstance(exc, struct.error) else type(exc).__name__
    text = str(exc)
    return f"{name}: {text}" if text else name


class McapRecords:
    """Every record of ``path`` in file order (chunks opened); iterate once.

    While it iterates, ``channels`` and ``schemas`` hold the channel and schema records passed
    so far by id (the first of each id): a message's channel is looked up there.
    After the iteration ``complete`` says whether the footer was reached, ``truncated`` the
    opposite, and ``cut`` why the stream ended early (empty when it did not). A chunk whose
    content does not decompress or check (its bytes damaged in place) is left out and listed
    in ``skipped`` as (its byte offset, one line naming file and offset); the records after
    it are still read. So is a chunk the summary indexes where none was read (its opcode
    damaged: mcap's reader passes over a record of an unknown kind without a word); that
    one is listed only once the summary is read, at the end of the iteration.
    """

    def __init__(self, path: Path) -> None:
        check_mcap(path)
        self.path = path
        self.complete = False
        self.cut = ""
        self.skipped: list[tuple[int, str]] = []
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}

    @property
    def truncated(self) -> bool:
        return not self.complete

    def __iter__(self) -> Iterator[McapRecord]:
        return self._read(self._open_chunk)

    def check(self) -> None:
        """Read the file through as an iteration does, each chunk decompressed and its CRC
        checked but not broken up into records: ``complete``, ``cut`` and ``skipped`` are then
        what an iteration would find, at a fraction of its cost."""
        for _ in self._read(self._check_chunk):
            pass

    def _read(self, open_chunk: Callable[[Chunk, int], list[McapRecord]]) -> Iterator[McapRecord]:
        read_chunks: set[int] = set()
        try:
            with self.path.open("rb") as stream:
                reader = StreamReader(stream, emit_chunks=True, record_size_limit=RECORD_SIZE_LIMIT)
                try:
                    record_start = len(FILE_MAGIC)
                    for record in reader.records:
                        if isinstance(record, Chunk):
                            read_chunks.add(record_start)
                            for inner in open_chunk(record, record_start):
                                self._index(inner)
                                yield inner
                        else:
                            self._unread(record, read_chunks)
                            self.complete = self.complete or isinstance(record, Footer)
                            self._index(record)
                            yield record
                        record_start = stream.tell()
                except TRUNCATION_ERRORS as exc:
                    self.complete = False
                    self.cut = _describe(exc)
                else:
                    if not self.complete:
                        self.cut = "no footer"
        except OSError as exc:
            raise LogError(f"{self.path}: cannot read: {exc.strerror}") from None

    def _index(self, record: McapRecord) -> None:
        if isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
        elif isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)

    def _unread(self, record: McapRecord, read_chunks: set[int]) -> None:
        if isinstance(record, ChunkIndex) and record.chunk_start_offset not in read_chunks:
            self._skip(record.chunk_start_offset, "its record header is not a chunk's")

    def _open_chunk(self, chunk: Chunk, offset: int) -> list[McapRecord]:
        try:
            return breakup_chunk(chunk, validate_crc=True)
        except TRUNCATION_ERRORS as exc:
            self._skip(offset, _describe(exc))
            return []

    def _check_chunk(self, chunk: Chunk, offset: int) -> list[McapRecord]:
        if chunk.uncompressed_crc == 0:  # no CRC written: only its records can tell
            self._open_chunk(chunk, offset)
            return []
        try:
            get_chunk_data_stream(chunk, validate_crc=True)
        except TRUNCATION_ERRORS as exc:
            self._skip(offset, _describe(exc))
        return []

    def _skip(self, offset: int, why: str) -> None:
        line = f"{self.path}: chunk at byte {offset} is damaged ({why}): skipped"
        self.skipped.append((offset, line))

    def losses(self) -> list[str]:
        """After the iteration: one line per damaged chunk skipped, and one if the file was
        cut short."""
        lines = [line for _, line in self.skipped]
        if self.truncated:
            lines.append(f"{self.path}: cut short ({self.cut}); read up to the cut")
        return lines

    def messages(self) -> Iterator[tuple[str, Message]]:
        """Every message with its channel's topic (``?`` for a channel not yet seen); the
        other records are only read through."""
        for record in self:
            if isinstance(record, Message):
                channel = self.channels.get(record.channel_id)
                yield ("?" if channel is None else channel.topic), record
