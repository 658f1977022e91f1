"""The ``swarm`` command's first lines: Ctrl-C is held from here until the command is ready.

Importing the command line and parsing its arguments take most of a second on a loaded
machine; a Ctrl-C then was a traceback from deep inside an import, or a silent exit 130 from
the parser, never the line a command owes (``swarm up``: ``nothing recorded to FILE``). So a
Ctrl-C is only remembered while the command starts, and raised as KeyboardInterrupt once it
runs (:func:`release`, called by every command), where it is answered. Only the interpreter's
own start, before these lines, is out of reach. This module imports nothing of swarm's."""

from __future__ import annotations

import signal
from types import FrameType


class _Held:
    """The SIGINT handler while the command starts: it remembers, and raises nothing."""

    def __init__(self) -> None:
        self.pressed = False

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.pressed = True


def hold() -> None:
    """From now on a Ctrl-C is remembered, not raised, until :func:`release`."""
    signal.signal(signal.SIGINT, _Held())


def release() -> None:
    """Ctrl-C is KeyboardInterrupt again; one pressed while held is raised now. Nothing
    happens where nothing was held (the command run in-process, by a test or a library)."""
    handler = signal.getsignal(signal.SIGINT)
    if isinstance(handler, _Held):
        signal.signal(signal.SIGINT, signal.default_int_handler)
        if handler.pressed:
            raise KeyboardInterrupt


def main() -> None:
    """The ``swarm`` command (and ``python -m swarm``)."""
    hold()
    from swarm.cli import app

    app()
