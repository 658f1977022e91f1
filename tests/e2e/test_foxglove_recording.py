"""Issue 13's acceptance (items 1 and 2): a fresh fig7 recording opens in Foxglove as it is.

Read with the Python ``mcap`` reader and decoded only from the file's own schema records
(protobuf descriptors, JSON Schema), as a Foxglove client would: transforms for every robot
at every scene time, log lines from every process, a plottable channel per robot, no run id
in any topic, and the shipped layout naming only topics the file has."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import jsonschema
from mcap.reader import make_reader

from swarm.foxglove.layout import layout_topics
from swarm.logs.names import LOG_TOPIC, SCENE_TOPIC, TF_TOPIC, plot_topic
from tests.e2e.helpers import swarm_up
from tests.foxglove_decode import decoder

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json"
N = 8


def _decoded(path: Path) -> tuple[set[str], dict[str, list[dict[str, Any]]]]:
    """Every channel's topic, and every message of the Foxglove channels decoded."""
    decoders: dict[int, Any] = {}
    validators: dict[int, jsonschema.Draft202012Validator] = {}
    out: dict[str, list[dict[str, Any]]] = defaultdict(list)
    topics: set[str] = set()
    with path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic for c in summary.channels.values()}
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "msgpack":
                continue
            assert schema is not None, channel.topic
            if schema.id not in decoders:
                decoders[schema.id] = decoder(schema.name, schema.encoding, schema.data)
                if schema.encoding == "jsonschema":
                    checked = json.loads(schema.data)
                    jsonschema.Draft202012Validator.check_schema(checked)
                    validators[schema.id] = jsonschema.Draft202012Validator(checked)
            value = decoders[schema.id](message.data)
            if schema.id in validators:
                validators[schema.id].validate(value)
            out[channel.topic].append(value)
    return topics, out


def test_a_fig7_recording_has_transforms_logs_plots_and_stable_names(
    tmp_path: Path, run_id: str
) -> None:
    code, output, record = swarm_up(tmp_path, run_id, "-n", str(N), "--scenario", "fig7")
    assert code == 0, output
    topics, messages = _decoded(record)

    assert not [t for t in topics if run_id in t], "a topic carries the run id"
    assert {"/world/state", "/robot/1/cmd", "/robot/1/obs"} <= topics

    frames = {f"robot{i}" for i in range(1, N + 1)}
    transforms: dict[str, set[str]] = defaultdict(set)
    for message in messages[TF_TOPIC]:
        for transform in message["transforms"]:
            assert transform["parent_frame_id"] == "world"
            transforms[transform["timestamp"]].add(transform["child_frame_id"])
    scene_times = {e["timestamp"] for m in messages[SCENE_TOPIC] for e in m["entities"]}
    assert len(scene_times) > 100
    for stamp in scene_times:
        assert transforms[stamp] == frames, stamp
    robot_frames = {
        e["frame_id"] for m in messages[SCENE_TOPIC] for e in m["entities"] if "robot/" in e["id"]
    }
    assert robot_frames == frames

    names = {entry["name"] for entry in messages[LOG_TOPIC]}
    assert names >= {"world", "recorder"} | frames, names

    for i in range(1, N + 1):
        rows = messages[plot_topic(i)]
        assert len(rows) == len(messages[SCENE_TOPIC])
        assert all(isinstance(r["distance_to_target_m"], float) for r in rows)
        assert "v_desired_mps" in rows[-1] and rows[-1]["missed_commands"] == 0
        assert rows[-1]["distance_to_target_m"] < rows[0]["distance_to_target_m"]

    assert layout_topics(json.loads(LAYOUT.read_text())) <= topics


def test_the_recorder_writes_the_layout_for_its_runs_n_beside_the_recording(
    tmp_path: Path, run_id: str
) -> None:
    n = 12
    code, output, record = swarm_up(tmp_path, run_id, "-n", str(n), "--duration", "1")
    assert code == 0, output
    written = record.with_name(f"{record.stem}.layout.json")
    config = json.loads(written.read_text())
    plotted = {plot_topic(i) for i in range(1, n + 1)}
    assert layout_topics(config) == {SCENE_TOPIC, TF_TOPIC, LOG_TOPIC} | plotted
    with record.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert layout_topics(config) <= {c.topic for c in summary.channels.values()}
