"""swarm export --ros2: the messages' conventions, what is left out and counted, and bad input
(each a one-line error, nothing written). A real run's export is tests/e2e/test_ros2_export.py."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer as McapWriter
from typer.testing import CliRunner

from swarm.cli import app
from swarm.foxglove.export import export_foxglove
from swarm.protocol.messages import RobotPose, WorldState
from swarm.protocol.scenario import load_scenario
from swarm.ros2 import export_ros2
from swarm.ros2.messages import MAX_TIME_NS, markers, time_ns, wheel_twist
from tests.swarm.ros2.readback import read_bag, stamp_ns
from tests.swarm.runlog_fixture import FixtureRun
from world.kinematics import hilare_rates

RUNNER = CliRunner()


def test_wheel_one_is_the_right_wheel_as_in_the_kinematics() -> None:
    body = load_scenario("fig7").body
    rng = np.random.default_rng(7)
    for phi1_dot, phi2_dot in rng.uniform(-50.0, 50.0, size=(20, 2)):
        theta = float(rng.uniform(-math.pi, math.pi))
        rates = hilare_rates(
            np.array([[0.0, 0.0, theta, 0.0, 0.0]]),
            np.array([[phi1_dot, phi2_dot]]),
            body.wheel_radius_m,
            body.half_wheelbase_m,
        )[0]
        twist = wheel_twist(body, phi1_dot, phi2_dot)
        # v along the heading, ω the heading's rate: the world's own eq. (5)
        assert twist.linear.x * math.cos(theta) == pytest.approx(rates[0], abs=1e-12)
        assert twist.linear.x * math.sin(theta) == pytest.approx(rates[1], abs=1e-12)
        assert twist.angular.z == pytest.approx(rates[2], abs=1e-12)
    assert wheel_twist(body, 2.0, 1.0).angular.z > 0.0  # right wheel faster: counter-clockwise


def test_markers_draw_each_obstacle_where_the_scenario_puts_it() -> None:
    scenario = load_scenario("fig13")
    robots = [RobotPose(i, 0.5 * i, 1.0, 0.1 * i, 0.0, 0.0, i != 3) for i in range(1, 9)]
    state = WorldState(7, 6, 0.03, robots, (3.0, 5.0), (0.0, 0.0), 0)
    drawn = markers(state, time_ns(state.t_s), scenario).markers
    obstacles = [m for m in drawn if m.ns == "obstacles"]
    assert [m.id for m in obstacles] == [1, 2]
    for marker, obstacle in zip(obstacles, scenario.obstacles, strict=True):
        assert (marker.pose.position.x, marker.pose.position.y) == (obstacle.x, obstacle.y)
        assert marker.scale.x == marker.scale.y == 2.0 * obstacle.radius_m
        assert marker.header.frame_id == "world" and not marker.frame_locked
    bodies = {m.id: m for m in drawn if m.ns == "robots"}
    assert bodies[3].color.a < bodies[2].color.a  # robot 3 lost its liveliness token
    assert all(stamp_ns(m.header.stamp) == 30_000_000 for m in drawn)


def test_simulated_time_is_clamped_to_what_a_stamp_holds() -> None:
    assert time_ns(0.005) == 5_000_000
    assert time_ns(-1.0) == time_ns(float("nan")) == 0
    assert time_ns(1e12) == MAX_TIME_NS == (2**31 - 1) * 10**9 + 999_999_999


def test_a_malformed_command_is_left_out_and_counted(fig7_run: FixtureRun, tmp_path: Path) -> None:
    out = tmp_path / "bag"
    exported = export_ros2([fig7_run.path], out)
    assert exported.skipped == {"malformed cmd messages": 1}
    steps = fig7_run.steps
    assert exported.counts["/clock"] == exported.counts["/robot_8/odom"] == steps + 1
    assert exported.counts["/robot_1/cmd_vel"] == fig7_run.counts["/robot/1/cmd"] - 1
    assert exported.counts["/robot_2/wheel_cmd"] == fig7_run.counts["/robot/2/cmd"]
    assert exported.counts["/rosout"] == 2  # the started and finished events
    assert read_bag(out).counts() == exported.counts
    result = RUNNER.invoke(app, ["export", str(fig7_run.path), "--ros2", str(tmp_path / "b2")])
    assert result.exit_code == 0, result.output
    assert result.stderr == "left out 1 malformed cmd messages\n"


def _refused(args: list[str], out: Path) -> str:
    """Run ``swarm export ...``: it must fail with one line, leaving nothing behind."""
    before = sorted(out.parent.iterdir()) if out.parent.exists() else []
    result = RUNNER.invoke(app, ["export", *args])
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    if out.parent.exists():
        assert sorted(out.parent.iterdir()) == before  # no bag, no staging folder
    return lines[0]


def _non_swarm_mcap(path: Path) -> Path:
    with path.open("wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile="", library="a robot that is not swarm")
        schema = writer.register_schema("Odom", "jsonschema", b"{}")
        channel = writer.register_channel("/odom", "json", schema)
        writer.add_message(channel, log_time=1, publish_time=1, data=b"{}")
        writer.finish()
    return path


def test_bad_input_is_one_line_and_writes_nothing(fig7_run: FixtureRun, tmp_path: Path) -> None:
    out = tmp_path / "out" / "bag"
    out.parent.mkdir()
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n")
    line = _refused([str(text), "--ros2", str(out)], out)
    assert line == f"error: {text}: not an MCAP file"
    line = _refused([str(tmp_path / "missing.mcap"), "--ros2", str(out)], out)
    assert line == f"error: {tmp_path / 'missing.mcap'}: no such file"
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 40)
    line = _refused([str(garbage), "--ros2", str(out)], out)
    assert line == f"error: {garbage}: no scenario metadata (not a swarm run log?)"
    other = _non_swarm_mcap(tmp_path / "other.mcap")
    line = _refused([str(other), "--ros2", str(out)], out)
    assert line == f"error: {other}: no scenario metadata (not a swarm run log?)"
    # a Foxglove export has the run's metadata, but its world states are JSON now
    foxglove = tmp_path / "foxglove.mcap"
    export_foxglove([fig7_run.path], foxglove)
    line = _refused([str(foxglove), "--ros2", str(out)], out)
    states = fig7_run.steps + 1
    assert line == (
        f"error: {foxglove}: no world/state messages of the run's robots "
        f"({states} malformed state messages skipped)"
    )
    assert not out.exists()


def test_the_output_is_checked_before_anything_is_written(
    fig7_run: FixtureRun, tmp_path: Path
) -> None:
    run = str(fig7_run.path)
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "holiday.jpg").write_bytes(b"\xff\xd8")
    for force in ([], ["--force"]):
        line = _refused([run, "--ros2", str(folder), *force], folder)
        assert f"{folder}: exists" in line
    assert (folder / "holiday.jpg").read_bytes() == b"\xff\xd8"
    nowhere = tmp_path / "no" / "such" / "bag"
    line = _refused([run, "--ros2", str(nowhere)], tmp_path / "no" / "x")
    assert line.startswith(f"error: {nowhere}: cannot write: ")
    assert _refused([run], tmp_path / "x") == (
        "error: export: give one of --foxglove OUT.mcap or --ros2 OUT"
    )
    both = [run, "--ros2", str(tmp_path / "b"), "--foxglove", str(tmp_path / "f.mcap")]
    assert _refused(both, tmp_path / "x").startswith("error: export: give one of")
    inside = tmp_path / "bagged"
    inside.mkdir()
    (inside / "metadata.yaml").write_text("")
    copy = inside / "run.mcap"
    copy.write_bytes(fig7_run.path.read_bytes())
    line = _refused([str(copy), "--ros2", str(inside), "--force"], inside)
    assert line == f"error: {inside}: holds the input {copy}; write the bag somewhere else"


def test_without_the_ros2_extra_it_says_how_to_install_it(
    fig7_run: FixtureRun, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for name in [m for m in sys.modules if m.split(".")[0] == "rosbags"] + ["rosbags"]:
        monkeypatch.setitem(sys.modules, name, None)  # as if rosbags were not installed
    monkeypatch.delitem(sys.modules, "swarm.ros2.bag", raising=False)
    out = tmp_path / "bag"
    line = _refused([str(fig7_run.path), "--ros2", str(out)], out)
    assert line == "error: swarm export --ros2 needs the ros2 extra: pip install 'swarm[ros2]'"
