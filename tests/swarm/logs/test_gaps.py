"""The numbers a recording holds of a stream, and its gaps written and read back."""

from __future__ import annotations

import pytest

from swarm.logs.gaps import Tally, describe, format_ranges, parse_ranges, without


def test_a_tally_names_its_holes_and_what_lies_outside_what_it_saw() -> None:
    tally = Tally()
    for n in [3, 4, 9, 6, 4, 1, 12]:  # late ones fill their holes, repeats change nothing
        tally.see(n)
    assert tally.missing(0, 14) == [(0, 0), (2, 2), (5, 5), (7, 8), (10, 11), (13, 14)]
    assert tally.missing(None, None) == [(2, 2), (5, 5), (7, 8), (10, 11)]
    assert Tally().missing(0, 2) == [(0, 2)]
    assert Tally().missing(None, 2) == []


def test_ranges_are_written_and_read_back() -> None:
    ranges = without([(3, 9), (4, 5)], [6, 8, 8, 1, 12])
    assert ranges == [(3, 5), (7, 7), (9, 9)]
    assert without([(1, 10**12)], [2]) == [(1, 1), (3, 10**12)]  # never spelled out
    assert format_ranges(ranges) == "3-5, 7, 9"
    assert parse_ranges("3-5, 7, 9") == ranges
    assert describe({"world/state": "3-5, 7", "world/event": "2"}) == (
        "world/state steps 3-5, 7 (4); world/event seq 2 (1)"
    )
    assert describe({"world/state": "garbled"}) == "world/state steps garbled"


@pytest.mark.parametrize("text", ["", "5-3", "3, 2", "3-4, 5", "-1", "x"])
def test_what_is_not_ranges_in_order_is_refused(text: str) -> None:
    with pytest.raises(ValueError):
        parse_ranges(text)
