"""What the recorder writes for each received sample; no Zenoh here, so it is testable alone.

Ground truth comes only from the world. A ``world/step`` frame that decodes and passes
:class:`~recorder.verify.WorldGate` (the run's robot count, steps moving forward,
t = step x dt, TARGET in place, no robot moved further than its wheels take it) is unpacked:
its ground truth goes to ``world/state``, each observation to ``robot/<i>/obs`` and each
command to ``robot/<i>/cmd``, byte for byte as they crossed the bus. World events that fit the
run go to ``world/event`` and fault reports to ``faults``. Everything else heard under the
run's keys (a put on ``world/state``, which the world never publishes; a forged or undecodable
frame; an event out of sequence) goes unchanged to ``unverified/<key>``, counted per reason;
the counts end up in the ``unverified`` metadata record when the file is finished.

``log_time`` is the receive wall time (of the frame, for what it carried) and ``publish_time``
the sender's ``wall_ns`` when the payload has a usable one, else ``log_time``. Every payload is
peeked for its ``wall_ns`` (about 1.7 us); ``world/state`` is decoded in full instead, which
also feeds the ``/scene`` downsampling.
"""

from __future__ import annotations

import logging

import swarm
from recorder.verify import WorldGate
from swarm.bus.process import RateLimitedLog
from swarm.errors import MessageError
from swarm.foxglove import scene_schema
from swarm.foxglove.scene import encode_scene, scene_update
from swarm.logs.writer import McapLog, valid_time_ns
from swarm.protocol import keys
from swarm.protocol.messages import (
    WorldState,
    WorldStep,
    decode_world_event,
    decode_world_state,
    decode_world_step,
    peek_wall_ns,
)
from swarm.protocol.scenario import Scenario

RAW_ENCODING = "msgpack"  # MCAP's registered message encoding for MessagePack
SCENE_TOPIC = "/scene"
SCENE_PERIOD_S = 0.05  # at most 20 scene updates per simulated second
_SCENE_EPS_S = 1e-9
_SEQUENCE_MOD = 2**32
_Offered = tuple[WorldStep, WorldState, bytes, int]
"""A frame offered to the gate: decoded, its state decoded, its bytes, its receive time."""
UNVERIFIED_METADATA = "unverified"
"""The metadata record of a finished file: samples kept on ``unverified/...``, per reason."""


class SceneSampler:
    """Lets through at most one world state per ``period_s`` of simulated time."""

    def __init__(self, period_s: float = SCENE_PERIOD_S) -> None:
        self.period_s = period_s
        self._last: float | None = None

    def due(self, t_s: float) -> bool:
        """Whether ``t_s`` gets a scene update; time going backwards starts over."""
        last = self._last
        if last is None or t_s < last or t_s >= last + self.period_s - _SCENE_EPS_S:
            self._last = t_s
            return True
        return False


class _Topic:
    __slots__ = ("bytes", "channel_id", "messages")

    def __init__(self, channel_id: int) -> None:
        self.channel_id = channel_id
        self.messages = 0
        self.bytes = 0


def scenario_metadata(scenario: Scenario) -> dict[str, str]:
    """The MCAP metadata record ``scenario``: the scenario in both of its text forms."""
    return {"name": scenario.name, "toml": scenario.to_toml(), "json": scenario.to_json()}


def run_metadata(run: str, started_wall_ns: int) -> dict[str, str]:
    """The MCAP metadata record ``run`` (MCAP metadata values are strings)."""
    return {
        "run": run,
        "swarm_version": swarm.__version__,
        "started_wall_ns": str(started_wall_ns),
    }


class Recording:
    """Writes samples of one run to a :class:`McapLog`; single-threaded (the main thread).

    Creating it writes the ``scenario`` and ``run`` metadata records and registers ``/scene``.
    """

    def __init__(
        self,
        mcap: McapLog,
        run: str,
        scenario: Scenario,
        logger: logging.Logger,
        started_wall_ns: int,
    ) -> None:
        self.mcap = mcap
        self.scenario = scenario
        self.topics: dict[str, _Topic] = {}
        self.scene_updates = 0
        self.bad_world_states = 0
        """World states that could not be drawn in ``/scene`` (their bytes are kept)."""
        self.unverified: dict[str, int] = {}
        """Samples written to ``unverified/...`` instead of the run's channels, per reason."""
        self.run = run
        self._world_state_key = keys.world_state(run)
        self._world_step_key = keys.world_step(run)
        self._world_event_key = keys.world_event(run)
        self._faults_key = keys.faults(run)
        self._gate: WorldGate[_Offered] = WorldGate(scenario)
        self._sampler = SceneSampler()
        self._bad_input = RateLimitedLog(logger)
        mcap.add_metadata("scenario", scenario_metadata(scenario))
        mcap.add_metadata("run", run_metadata(run, started_wall_ns))
        schema_id = mcap.add_schema(
            scene_schema.SCHEMA_NAME, scene_schema.SCHEMA_ENCODING, scene_schema.schema_bytes()
        )
        self._scene_channel = mcap.add_channel(
            SCENE_TOPIC, scene_schema.MESSAGE_ENCODING, schema_id
        )

    # -- per sample ------------------------------------------------------------------------

    def add(self, key: str, payload: bytes, recv_ns: int) -> None:
        """Record one received sample; never raises on bad input (OSError from disk does)."""
        if not valid_time_ns(recv_ns):
            recv_ns = 0
        if key == self._world_step_key:
            self._unpack_step(payload, recv_ns)
        elif key == self._world_event_key:
            self._world_event(payload, recv_ns)
        elif key == self._faults_key:
            self._write(key, payload, recv_ns)
        else:
            self._reject(key, payload, recv_ns, "not a key the world publishes on")

    def _unpack_step(self, payload: bytes, recv_ns: int) -> None:
        try:
            frame = decode_world_step(payload)
            state = decode_world_state(frame.state)
        except MessageError as exc:
            self._reject(self._world_step_key, payload, recv_ns, f"undecodable step frame ({exc})")
            return
        self._record_frames(self._gate.frame(frame, state, (frame, state, payload, recv_ns)))

    def _record_frames(self, decided: list[tuple[_Offered, str | None]]) -> None:
        for (frame, state, payload, recv_ns), reason in decided:
            if reason is not None:
                self._reject(self._world_step_key, payload, recv_ns, reason)
                continue
            self._world_state(frame.state, state, recv_ns)
            for robot_id, obs in frame.observations:
                self._write(keys.robot_obs(self.run, robot_id), obs, recv_ns)
            for robot_id, command in frame.commands:
                self._write(keys.robot_cmd(self.run, robot_id), command, recv_ns)

    def _world_event(self, payload: bytes, recv_ns: int) -> None:
        try:
            reason = self._gate.event(decode_world_event(payload))
        except MessageError as exc:
            reason = f"undecodable event ({exc})"
        if reason is None:
            self._write(self._world_event_key, payload, recv_ns)
        else:
            self._reject(self._world_event_key, payload, recv_ns, reason)

    def _reject(self, key: str, payload: bytes, recv_ns: int, reason: str) -> None:
        """Keep a sample that is not the world's own on ``unverified/<key>``, counted."""
        # the decoder's detail after "(" varies per payload: count by the phrase before it
        kind = reason.split(" (", 1)[0]
        self.unverified[kind] = self.unverified.get(kind, 0) + 1
        self._bad_input.warning(
            f"{keys.relative(self.run, key)}: {reason}; kept on unverified/ "
            f"({sum(self.unverified.values())} so far)"
        )
        self._write(keys.unverified(self.run, key), payload, recv_ns)

    def _write(self, key: str, payload: bytes, recv_ns: int, publish_ns: int | None = None) -> None:
        """One record on the channel of ``key``; ``publish_ns`` None: peeked from the payload."""
        topic = self.topics.get(key)
        if topic is None:
            topic = self.topics[key] = _Topic(self.mcap.add_channel(key, RAW_ENCODING))
        if publish_ns is None:
            sent = peek_wall_ns(payload)
            publish_ns = sent if sent is not None and valid_time_ns(sent) else recv_ns
        self.mcap.write(
            topic.channel_id, recv_ns, publish_ns, payload, topic.messages % _SEQUENCE_MOD
        )
        topic.messages += 1
        topic.bytes += len(payload)

    def _world_state(self, payload: bytes, state: WorldState, recv_ns: int) -> None:
        """The ground truth of an accepted frame, and ``/scene`` when due."""
        publish_ns = state.wall_ns if valid_time_ns(state.wall_ns) else recv_ns
        self._write(self._world_state_key, payload, recv_ns, publish_ns)
        if not self._sampler.due(state.t_s):
            return
        try:
            data = encode_scene(scene_update(state, self.scenario))
        except (ValueError, TypeError, OverflowError) as exc:
            self.bad_world_states += 1
            self._bad_input.warning(f"world/state at t={state.t_s}: no scene: {exc}")
            return
        self.mcap.write(
            self._scene_channel, recv_ns, publish_ns, data, self.scene_updates % _SEQUENCE_MOD
        )
        self.scene_updates += 1

    # -- totals ----------------------------------------------------------------------------

    @property
    def messages(self) -> int:
        return sum(t.messages for t in self.topics.values())

    @property
    def payload_bytes(self) -> int:
        return sum(t.bytes for t in self.topics.values())

    def finish(self) -> None:
        """Record the frames still held, write the ``unverified`` counts as metadata (if any)
        and finish the file."""
        self._record_frames(self._gate.finish())
        if self.unverified:
            self.mcap.add_metadata(
                UNVERIFIED_METADATA, {k: str(v) for k, v in self.unverified.items()}
            )
        self.mcap.finish()

    def counts(self) -> dict[str, int]:
        """Messages recorded per key expression (``/scene`` not included)."""
        return {key: t.messages for key, t in self.topics.items()}

    def summary(self) -> str:
        """One line for the exit log."""
        return (
            f"{self.messages} messages, {self.payload_bytes} payload bytes, "
            f"{len(self.topics)} topics, {self.scene_updates} scene updates, "
            f"{self.bad_world_states} bad world states, "
            f"{sum(self.unverified.values())} unverified"
        )
