"""logs.play: a recording regrouped into steps, one robot's track, and the command diff."""

from __future__ import annotations

from swarm.logs.play import (
    Recorded,
    batches,
    diff_commands,
    recorded_messages,
    recording_about,
    robot_track,
    with_run,
)
from swarm.protocol.messages import Command, decode_world_step
from tests.swarm.runlog_fixture import RUN_ID, FixtureRun


def test_each_state_goes_out_with_its_frame_rebuilt(fig7_run: FixtureRun) -> None:
    messages = list(recorded_messages(fig7_run.path))
    assert all(m.key.startswith(f"swarm/{RUN_ID}/") for m in messages)  # not /scene
    steps = list(batches(messages))
    assert [m for b in steps for m in b.messages] == messages  # nothing lost, nothing moved
    framed = [b for b in steps if b.frame is not None]
    assert len(framed) == fig7_run.counts["/world/state"]
    for batch in framed:
        assert batch.frame is not None
        frame = decode_world_step(batch.frame.payload)
        assert frame.state == batch.messages[0].payload
        carried = {(i, p) for i, p in frame.observations + frame.commands}
        assert carried == {(int(m.key.split("/")[3]), m.payload) for m in batch.messages[1:]}
    assert recording_about(fig7_run.path).run == RUN_ID


def test_a_lone_message_and_a_state_that_does_not_decode() -> None:
    state = Recorded("swarm/r/world/state", 5, b"junk")
    event = Recorded("swarm/r/world/event", 5, b"e")
    out = list(batches([state, event]))
    assert [(b.messages, b.frame) for b in out] == [([state], None), ([event], None)]


def test_the_run_id_moves_and_the_diff_counts_what_differs() -> None:
    assert with_run("swarm/old/robot/1/cmd", "old", "new") == "swarm/new/robot/1/cmd"

    def command(step: int, phi1: float) -> Command:
        return Command(step + 1, step, step * 0.01, phi1, 0.0)

    recorded = {0: command(0, 1.0), 1: command(1, 2.0), 2: command(2, 3.0)}
    assert diff_commands(recorded, dict(recorded)).differing == 0
    replayed = {0: command(0, 1.0), 1: command(1, 2.5)}
    diff = diff_commands(recorded, replayed)
    assert (diff.compared, diff.differing) == (3, 2)
    assert diff.first is not None and diff.first.startswith("step 1: recorded (2, 0)")


def test_one_robots_track(fig7_run: FixtureRun) -> None:
    track = robot_track(recorded_messages(fig7_run.path), 2)
    assert len(track.observations) == fig7_run.counts["/robot/2/obs"]
    assert track.commands and all(c.step == s for s, c in track.commands.items())


def test_one_robots_channels_alone_make_the_same_track(fig7_run: FixtureRun) -> None:
    only = list(recorded_messages(fig7_run.path, robots=(2,)))
    assert only and all(m.key.split("/")[2:4] == ["robot", "2"] for m in only)
    assert robot_track(only, 2) == robot_track(recorded_messages(fig7_run.path), 2)
