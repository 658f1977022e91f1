"""world.intake without a bus: every forged or broken command is rejected and counted."""

from __future__ import annotations

import math

import msgpack
import pytest

from swarm.protocol.limits import MAX_COMMAND_BYTES
from swarm.protocol.messages import Command, first_seq
from world.intake import MAX_SENDERS, OTHER_SENDERS, CommandScreen, Rejection

KEY3 = "swarm/r/robot/3/cmd"


def _screen(sent_step: int = 10) -> CommandScreen:
    screen = CommandScreen(8, wheel_radius_m=0.02)
    for robot_id in range(1, 9):
        screen.rejoin(robot_id, 0)
    screen.sent({i: set(range(sent_step + 1)) for i in range(1, 9)})
    return screen


def _payload(seq: int, step: int, phi1: float = 1.0, phi2: float = -1.0) -> bytes:
    return Command(seq=seq, step=step, t_s=0.0, phi1_dot=phi1, phi2_dot=phi2).encode()


def _take(screen: CommandScreen, key: str, payload: bytes) -> Rejection | Command:
    verdict = screen.read(key, payload)
    if isinstance(verdict, Rejection):
        return verdict
    robot_id, command = verdict
    return screen.admit(robot_id, command) or command


def _kind(outcome: Rejection | Command) -> str:
    return outcome.kind if isinstance(outcome, Rejection) else "accepted"


def test_a_real_senders_commands_are_accepted():
    screen = _screen()
    assert [_kind(_take(screen, KEY3, _payload(s, s - 1))) for s in range(1, 11)] == [
        "accepted"
    ] * 10
    assert all(count == 0 for count in screen.counts().values())


def test_a_huge_seq_is_rejected_and_does_not_poison_the_mark():
    screen = _screen()
    assert _kind(_take(screen, KEY3, _payload(1, 0))) == "accepted"
    assert _kind(_take(screen, KEY3, _payload(2**62, 1))) == "seq_jump"
    assert _kind(_take(screen, KEY3, _payload(2, 1))) == "accepted"  # the real one still is
    assert screen.rejected[("seq_jump", "robot/3")] == 1
    assert screen.counts()["seq_jump_commands"] == 1


def test_the_jump_a_robot_can_make_grows_with_the_steps_it_answered():
    screen = _screen()
    assert _kind(_take(screen, KEY3, _payload(1, 0))) == "accepted"
    # 4 steps later: at most 4 fresh answers and a watchdog stop each, plus one: 9
    assert _kind(_take(screen, KEY3, _payload(11, 4))) == "seq_jump"
    assert _kind(_take(screen, KEY3, _payload(10, 4))) == "accepted"


def test_a_repeated_or_older_seq_is_rejected():
    screen = _screen()
    _take(screen, KEY3, _payload(5, 3))
    assert _kind(_take(screen, KEY3, _payload(5, 3))) == "old_seq"
    assert _kind(_take(screen, KEY3, _payload(4, 4))) == "old_seq"


def test_a_step_not_yet_sent_is_rejected():
    screen = _screen(sent_step=10)
    assert _kind(_take(screen, KEY3, _payload(1, 11))) == "future_step"
    assert _kind(_take(screen, KEY3, _payload(1, 10**9))) == "future_step"


@pytest.mark.parametrize("phi", [1e300, -2e5, math.inf, math.nan])
def test_wheel_speeds_out_of_range_or_not_finite_are_rejected(phi):
    screen = _screen()
    assert _kind(_take(screen, KEY3, _payload(1, 0, phi1=phi))) in ("out_of_range", "malformed")
    assert _kind(_take(screen, KEY3, _payload(1, 0, phi2=phi))) in ("out_of_range", "malformed")
    assert _kind(_take(screen, KEY3, _payload(1, 0, 3091.0, -3091.0))) == "accepted"


@pytest.mark.parametrize(
    "segment", ["18446744073709551616", "\u0663", "03", "0", "9", "99", "-1", "x"]
)
def test_keys_not_naming_a_robot_of_the_run_are_rejected(segment):
    screen = _screen()
    outcome = _take(screen, f"swarm/r/robot/{segment}/cmd", _payload(1, 0))
    assert _kind(outcome) == "bad_key"
    assert screen.counts()["bad_key_commands"] == 1


def test_an_oversized_payload_is_rejected_before_it_is_decoded():
    screen = _screen()
    outcome = _take(screen, KEY3, b"\x00" * (MAX_COMMAND_BYTES + 1))
    assert isinstance(outcome, Rejection) and outcome.kind == "oversized"
    assert str(MAX_COMMAND_BYTES + 1) in outcome.detail


def test_garbage_is_malformed():
    screen = _screen()
    assert _kind(_take(screen, KEY3, b"\xc1")) == "malformed"
    assert _kind(_take(screen, KEY3, msgpack.packb({"v": 99}))) == "malformed"
    assert screen.counts()["malformed_commands"] == 2


def test_a_rejoined_robot_counts_afresh_from_the_step_it_joined():
    screen = _screen(sent_step=500)
    _take(screen, KEY3, _payload(400, 300))
    screen.rejoin(3, 450)
    screen.sent({3: {450}})
    assert _kind(_take(screen, KEY3, _payload(1, 450))) == "accepted"


def test_the_same_robot_back_over_a_healed_link_goes_on_from_its_mark():
    screen = _screen(sent_step=2000)
    assert _kind(_take(screen, KEY3, _payload(1500, 1400))) == "accepted"
    screen.rejoin(3, 1900)
    screen.sent({3: {1900}})
    assert _kind(_take(screen, KEY3, _payload(1501, 1900))) == "accepted"
    assert _kind(_take(screen, KEY3, _payload(1, 1901))) == "old_seq"  # decided: no going back


def test_a_forged_jump_after_a_rejoin_is_still_rejected():
    screen = _screen(sent_step=2000)
    _take(screen, KEY3, _payload(1500, 1400))
    screen.rejoin(3, 1900)
    assert _kind(_take(screen, KEY3, _payload(2**62, 1900))) == "seq_jump"
    assert _kind(_take(screen, KEY3, _payload(1, 1900))) == "accepted"  # a restarted robot


def test_senders_are_counted_one_by_one_up_to_a_limit():
    screen = _screen()
    for k in range(MAX_SENDERS + 10):
        _take(screen, f"swarm/r/robot/x{k}/cmd", b"")
    senders = {sender for _, sender in screen.rejected}
    assert len(senders) == MAX_SENDERS + 1 and OTHER_SENDERS in senders
    assert screen.counts()["bad_key_commands"] == MAX_SENDERS + 10


def test_every_count_the_screen_keeps_is_declared_in_the_protocol():
    from swarm.protocol.messages import Count

    assert set(_screen().counts()) <= {str(c) for c in Count}


def test_the_next_incarnations_first_command_starts_a_fresh_mark_unseen_by_the_world():
    screen = _screen(sent_step=500)
    assert _kind(_take(screen, KEY3, _payload(400, 300))) == "accepted"
    # restarted before the world saw its token go: no rejoin, yet seq counts afresh
    assert _kind(_take(screen, KEY3, _payload(first_seq(1) + 1, 301))) == "accepted"
    assert _kind(_take(screen, KEY3, _payload(401, 302))) == "old_seq"  # the predecessor's
    assert _kind(_take(screen, KEY3, _payload(first_seq(3) + 1, 303))) == "seq_jump"
    screen.rejoin(3, 450)  # seen to go and come back: the incarnation is kept
    screen.sent({3: {450}})
    assert _kind(_take(screen, KEY3, _payload(first_seq(2) + 1, 450))) == "accepted"
