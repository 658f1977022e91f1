"""Streaming every record of one MCAP file, also one whose writer was killed.

A recorder killed mid-run leaves a file without summary or footer, most likely cut inside a
record. :class:`McapRecords` reads it front to back with mcap's stream reader and ends the
iteration at the cut instead of raising, setting ``truncated`` (and ``cut``, why it ended), so
whatever was written before the cut is still read.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, McapRecord, Message
from mcap.stream_reader import StreamReader

from swarm.errors import LogError

MAGIC = b"\x89MCAP"
RECORD_SIZE_LIMIT = 1 << 30

# What a stream cut short raises in mcap's reader: a missing record or field (EndOfFile is an
# McapError; EOFError for good measure), a fixed-size field cut in half (struct.error), a chunk
# cut inside its zstd frame (ZstdError) or a garbled length or opcode (ValueError).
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


def _describe(exc: BaseException) -> str:
    name = "struct.error" if isinstance(exc, struct.error) else type(exc).__name__
    text = str(exc)
    return f"{name}: {text}" if text else name


class McapRecords:
    """Every record of ``path`` in file order (chunks opened); iterate once.

    After the iteration ``complete`` says whether the footer was reached, ``truncated`` the
    opposite, and ``cut`` why the stream ended early (empty when it did not).
    """

    def __init__(self, path: Path) -> None:
        check_mcap(path)
        self.path = path
        self.complete = False
        self.cut = ""

    @property
    def truncated(self) -> bool:
        return not self.complete

    def __iter__(self) -> Iterator[McapRecord]:
        try:
            with self.path.open("rb") as stream:
                reader = StreamReader(stream, record_size_limit=RECORD_SIZE_LIMIT)
                try:
                    for record in reader.records:
                        if isinstance(record, Footer):
                            self.complete = True
                        yield record
                except TRUNCATION_ERRORS as exc:
                    self.complete = False
                    self.cut = _describe(exc)
                else:
                    if not self.complete:
                        self.cut = "no footer"
        except OSError as exc:
            raise LogError(f"{self.path}: cannot read: {exc.strerror}") from None

    def messages(self) -> Iterator[tuple[str, Message]]:
        """Every message with its channel's topic (``?`` for a channel not yet seen); the
        other records are only read through."""
        topics: dict[int, str] = {}
        for record in self:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                yield topics.get(record.channel_id, "?"), record
