"""docs/foxglove-layout.json is what swarm.foxglove.layout writes, and names only topics a
recording has."""

from __future__ import annotations

import json
from pathlib import Path

from mcap.records import Channel

from swarm.foxglove.layout import layout_json, layout_path, layout_topics, write_layout
from swarm.logs.mcapfile import McapRecords
from swarm.logs.names import LOG_TOPIC, SCENE_TOPIC, TF_TOPIC, plot_topic
from tests.swarm.runlog_fixture import FixtureRun

LAYOUT = Path(__file__).resolve().parents[3] / "docs" / "foxglove-layout.json"


def test_the_committed_layout_is_what_the_code_writes() -> None:
    assert LAYOUT.read_text() == layout_json()


def test_the_layout_shows_the_scene_every_robots_distance_and_speed_and_the_log() -> None:
    config = json.loads(LAYOUT.read_text())
    plots = [p for p in config["configById"].values() if "paths" in p]
    fields = {path["value"].split(".", 1)[1] for plot in plots for path in plot["paths"]}
    assert fields == {"distance_to_target_m", "v_desired_mps"}
    assert layout_topics(config) == {SCENE_TOPIC, TF_TOPIC, LOG_TOPIC} | {
        plot_topic(i) for i in range(1, 9)
    }


def test_the_layout_names_only_topics_a_recording_has(fig7_run: FixtureRun) -> None:
    recorded = {r.topic for r in McapRecords(fig7_run.path) if isinstance(r, Channel)}
    assert layout_topics(json.loads(LAYOUT.read_text())) <= recorded


def test_a_layout_is_written_for_any_n_beside_its_recording(tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    assert layout_path(run) == tmp_path / "run.layout.json"
    assert layout_path(tmp_path / "run.part3.mcap") == tmp_path / "run.layout.json"
    written = write_layout(run, 256)
    assert written == layout_path(run) and written.read_text() == layout_json(256)
    config = json.loads(written.read_text())
    assert layout_topics(config) == {SCENE_TOPIC, TF_TOPIC, LOG_TOPIC} | {
        plot_topic(i) for i in range(1, 257)
    }
    assert not list(tmp_path.glob("*.partial"))


def test_export_writes_the_layout_for_the_runs_n_beside_its_output(
    fig7_run: FixtureRun, tmp_path: Path
) -> None:
    from typer.testing import CliRunner

    from swarm.cli import app

    out = tmp_path / "foxglove.mcap"
    result = CliRunner().invoke(app, ["export", str(fig7_run.path), "--foxglove", str(out)])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "foxglove.layout.json").read_text() == layout_json(fig7_run.scenario.n)
    assert "foxglove.layout.json" in result.stdout
