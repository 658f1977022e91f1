"""The MCAP file of a run: chunked, zstd-compressed, and flushed often enough to survive SIGKILL.

Only one thread may use a :class:`McapLog` (the mcap Writer is not thread-safe); the recorder's
main thread is that thread.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, Any

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from swarm.private import open_private

CHUNK_SIZE = 64 * 1024
MAX_TIME_NS = 2**64 - 1  # MCAP times are uint64 nanoseconds


def close_chunk_and_flush(writer: Any, stream: IO[bytes]) -> None:
    """Write the chunk in progress (if it holds any message) to ``stream`` and flush ``stream``.

    Messages sit in the writer's in-memory chunk until the chunk is closed, which the Writer
    does by itself only when the chunk outgrows ``chunk_size``: at a low message rate that can
    take minutes, all of which a SIGKILL would lose. Closing the chunk on a timer bounds that
    loss. Releases of mcap that have the public ``Writer.flush()`` (1.6.0 does) get it used;
    for those that do not, the only way is the name-mangled private ``Writer.__finalize_chunk``
    (``_Writer__finalize_chunk``), which writes the chunk and its message indexes. If neither
    exists, only chunks the Writer already closed reach the file (a SIGKILL then loses at most
    one chunk, ``chunk_size`` bytes).

    Flushing hands the bytes to the kernel, which keeps them across a crash of this process; it
    does not fsync (a power cut is out of scope).
    """
    public_flush = getattr(writer, "flush", None)
    if callable(public_flush):
        public_flush()
        return
    finalize = getattr(writer, "_Writer__finalize_chunk", None)
    if callable(finalize):
        finalize()
    stream.flush()


class McapLog:
    """One MCAP file being written: schemas, channels, messages, metadata, periodic flushes."""

    def __init__(self, path: str, *, library: str, chunk_size: int = CHUNK_SIZE) -> None:
        """Create ``path`` (in place of any earlier file) and write the MCAP header; raises
        OSError if it can't. The file is the user's alone (0600, from its first byte): it holds
        everything the run's bus carried, each process's log lines too, which a secured run
        keeps from other local users on the bus itself; to share it is to chmod it."""
        self.path = path
        self._stream: IO[bytes] = open_private(Path(path), "wb")
        self._writer = Writer(
            self._stream,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD,
        )
        self._writer.start(profile="", library=f"{library}; {LIBRARY_IDENTIFIER}")
        self._finished = False

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def add_attachment(
        self, create_time_ns: int, log_time_ns: int, name: str, media_type: str, data: bytes
    ) -> None:
        self._writer.add_attachment(create_time_ns, log_time_ns, name, media_type, data)

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id: int = self._writer.register_schema(name, encoding, data)
        return schema_id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int = 0) -> int:
        """A new channel on ``topic``; schema id 0 means schemaless."""
        channel_id: int = self._writer.register_channel(topic, message_encoding, schema_id)
        return channel_id

    def write(
        self,
        channel_id: int,
        log_time_ns: int,
        publish_time_ns: int,
        data: bytes,
        sequence: int = 0,
    ) -> None:
        """One message; both times must be in [0, 2**64) (see :func:`valid_time_ns`)."""
        self._writer.add_message(channel_id, log_time_ns, data, publish_time_ns, sequence)

    def flush(self) -> None:
        """Close the current chunk and flush the file (see :func:`close_chunk_and_flush`)."""
        close_chunk_and_flush(self._writer, self._stream)

    def close(self) -> None:
        """Close the file as it is, without the summary (for a file about to be thrown away)."""
        self._finished = True
        self._stream.close()

    def finish(self) -> None:
        """Write the last chunk and the summary (statistics, indexes), then close the file."""
        if self._finished:
            return
        self._finished = True
        try:
            self._writer.finish()
        finally:
            self._stream.close()


def valid_time_ns(value: int) -> bool:
    """Whether ``value`` fits an MCAP timestamp (the Writer would raise on anything else)."""
    return 0 <= value <= MAX_TIME_NS
