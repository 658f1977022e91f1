"""Process log lines: what a process sends (rate-limited) and what the recorder makes of
them on /log (foxglove.Log, decoded from the file's own schema)."""

from __future__ import annotations

import logging
from pathlib import Path

from recorder.recording import Recording
from swarm.bus.process import TokenBucket
from swarm.foxglove.process_log import LOG_SCHEMA
from swarm.logs.names import LOG_TOPIC
from swarm.logs.writer import McapLog
from swarm.protocol import keys
from swarm.protocol.messages import LogLine, decode_log_line
from swarm.protocol.scenario import BUILTIN
from tests.foxglove_decode import decoder
from tests.recorder.recorder_testlib import read_finished

RUN = "logs-run"
T0 = 1_700_000_000_000_000_000


def _line(message: str, *, level: str = "WARNING", dropped: int = 0) -> LogLine:
    return LogLine(
        seq=1, step=0, t_s=0.0, level=level, message=message, file="/x/world/node.py",
        line=76, dropped=dropped, wall_ns=T0,
    )  # fmt: skip


def test_a_log_line_round_trips() -> None:
    line = _line("robot 3 lost its liveliness token")
    assert decode_log_line(line.encode()) == line


def test_the_recorder_writes_each_line_on_log_named_by_its_key(tmp_path: Path) -> None:
    path = tmp_path / "logs.mcap"
    recording = Recording(
        McapLog(str(path), library="test"), RUN, BUILTIN["fig13"], logging.getLogger("t"), 1
    )
    recording.add(keys.log(RUN, "robot3"), _line("stopping the wheels").encode(), T0 + 5)
    recording.add(keys.log(RUN, "world"), _line("paused", dropped=4).encode(), T0 + 6)
    recording.add(keys.log(RUN, "world"), b"\xc1 not msgpack", T0 + 7)  # counted, dropped
    recording.add(keys.log(RUN, "robot3") + "/deeper", _line("x").encode(), T0 + 8)
    recording.finish()

    assert (recording.log_lines, recording.bad_log_lines) == (2, 1)
    rec = read_finished(path)
    decode = decoder(LOG_SCHEMA.name, LOG_SCHEMA.encoding, LOG_SCHEMA.data)
    logs = [decode(m.data) for m in rec.on(LOG_TOPIC)]
    assert [(entry["name"], entry["level"]) for entry in logs] == [
        ("robot3", "WARNING"),
        ("world", "WARNING"),
    ]
    assert logs[0]["message"] == "stopping the wheels"
    assert logs[1]["message"] == "paused (4 lines dropped before this one)"
    assert (logs[0]["file"], logs[0]["line"]) == ("/x/world/node.py", 76)
    assert [m.log_time for m in rec.on(LOG_TOPIC)] == [T0 + 5, T0 + 6]
    # a key below log/<identity> is not a process's: kept aside as any stray key is
    assert recording.unverified == {"not a key the world publishes on": 1}


def test_the_token_bucket_allows_a_burst_then_the_rate() -> None:
    bucket = TokenBucket(rate_per_s=10.0, burst=3)
    assert [bucket.take(0.0) for _ in range(4)] == [True, True, True, False]
    assert not bucket.take(0.05)
    assert bucket.take(0.1)  # one token back after 1/rate
    assert [bucket.take(100.0) for _ in range(4)] == [True, True, True, False]  # capped
