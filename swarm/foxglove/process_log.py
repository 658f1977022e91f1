"""A process's log line as a ``foxglove.Log`` for the recording's ``/log``: pure, no I/O."""

from __future__ import annotations

from foxglove.messages import Log, LogLevel, Timestamp

from swarm.protocol.messages import LogLine

LOG_SCHEMA = Log.get_schema()
_LEVELS = {
    "DEBUG": LogLevel.Debug,
    "INFO": LogLevel.Info,
    "WARNING": LogLevel.Warning,
    "ERROR": LogLevel.Error,
    "CRITICAL": LogLevel.Fatal,
}
_NS = 1_000_000_000


def log_message(line: LogLine, process: str, stamp_ns: int) -> bytes:
    """``line`` of ``process`` (its identity: ``world``, ``robot3``) stamped ``stamp_ns``
    (wall time, ns), encoded; a line after dropped ones says how many."""
    text = line.message
    if line.dropped:
        text += f" ({line.dropped} lines dropped before this one)"
    sec = min(stamp_ns // _NS, 2**32 - 1)
    return Log(
        timestamp=Timestamp(sec=sec, nsec=stamp_ns % _NS),
        level=_LEVELS.get(line.level, LogLevel.Unknown),
        message=text,
        name=process,
        file=line.file,
        line=line.line,
    ).encode()
