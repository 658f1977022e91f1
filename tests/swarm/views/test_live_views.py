"""What ``swarm up`` shows while its run starts: a line saying how far it has got (processes
started, on the bus, tokens seen), redrawn on a terminal and printed every 2 s in a log, then
one line when the world takes its first step, then the dashboard."""

from __future__ import annotations

import io
from collections.abc import Iterator

import pytest
import zenoh
from rich.console import Console

from swarm.bus.session import BusConfig, LivelinessWatch, open_session
from swarm.protocol.scenario import load_scenario
from swarm.views.live_views import LiveViews, StartShown, start_line

FIG7 = load_scenario("fig7").with_n(256)


def _start(started: int, joined: int, tokens: int, done: bool = False) -> StartShown:
    return StartShown(started, joined, 259, tokens, 258, elapsed_s=12.4, done=done)


@pytest.fixture
def session() -> Iterator[zenoh.Session]:
    session = open_session(BusConfig())
    yield session
    session.close()


def _views(session: zenoh.Session, run_id: str, console: Console) -> LiveViews:
    watch = LivelinessWatch(session, run_id)
    return LiveViews(console, session, watch, FIG7, run_id, quiet=False, foxglove_port=None)


def test_the_start_line_says_processes_tokens_and_time() -> None:
    assert start_line(_start(140, 126, 3)) == (
        "starting: 140/259 processes started, 126 on the bus, 3/258 tokens seen (12 s)"
    )
    assert start_line(_start(259, 259, 258, done=True)) == (
        "started: 259 processes, 258/258 tokens seen, first step after 12.4 s"
    )


def test_in_a_log_the_start_is_a_line_every_2_s_then_one_when_it_is_done(
    session: zenoh.Session, run_id: str
) -> None:
    out = io.StringIO()
    views = _views(session, run_id, Console(file=out, width=200, color_system=None))
    views.tick(start=_start(4, 1, 0))
    views.tick(start=_start(8, 4, 0))  # within 2 s of the last line: not printed
    assert views.shows_start
    views.tick(start=_start(259, 259, 258, done=True))
    assert not views.shows_start
    views.tick(start=_start(259, 259, 258, done=True))  # told once
    views.stop()
    lines = out.getvalue().splitlines()
    assert lines == [start_line(_start(4, 1, 0)), start_line(_start(259, 259, 258, done=True))]


def test_on_a_terminal_the_start_line_is_redrawn_in_place(
    session: zenoh.Session, run_id: str
) -> None:
    out = io.StringIO()
    console = Console(file=out, width=200, force_terminal=True, color_system=None)
    views = _views(session, run_id, console)
    views.tick(start=_start(4, 1, 0))
    views.stop()
    assert start_line(_start(4, 1, 0)) in out.getvalue()


def test_quiet_shows_no_start(session: zenoh.Session, run_id: str) -> None:
    out = io.StringIO()
    watch = LivelinessWatch(session, run_id)
    console = Console(file=out, width=200, color_system=None)
    views = LiveViews(console, session, watch, FIG7, run_id, quiet=True, foxglove_port=None)
    assert not views.shows_start
    views.tick(start=_start(4, 1, 0))
    views.stop()
    assert out.getvalue() == ""
