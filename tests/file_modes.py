"""Files born private, observed from the outside.

:func:`born_private` sets the umask to 0 for its block: a file made with ``open``'s default
mode is then 0666 and a folder 0777, so a file or folder made open and only then tightened is
open to everyone in between. Every chmod in the block (``Path.chmod``, ``os.chmod``,
``os.fchmod``) is looked at before it happens, through Python's audit hooks: one that finds
its file or folder open to group or others is that pattern, and is listed. The modes every
file and folder ends with are :func:`modes`; a child process inherits the umask, not the hook.
"""

from __future__ import annotations

import contextlib
import os
import stat
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

_seen: list[str] | None = None
"""What the hook found while a block of :func:`born_private` runs; None outside one."""
_hooked = False


def _on_audit(event: str, args: tuple[Any, ...]) -> None:
    if _seen is None or event != "os.chmod":
        return
    target, new_mode, _dir_fd = args
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except (OSError, TypeError, ValueError):
        return
    if mode & 0o077:
        _seen.append(f"{target}: {mode:04o} until a chmod to {new_mode:04o}")


@contextlib.contextmanager
def born_private() -> Iterator[list[str]]:
    """umask 0 and a watch on every chmod for the block; yields the list of files and folders
    that a chmod found open to others (empty if everything was born private)."""
    global _seen, _hooked
    if not _hooked:
        sys.addaudithook(_on_audit)  # hooks stay for the process: it acts only inside a block
        _hooked = True
    seen: list[str] = []
    old_umask = os.umask(0)
    _seen = seen
    try:
        yield seen
    finally:
        _seen = None
        os.umask(old_umask)


def modes(root: Path) -> dict[str, int]:
    """The permission bits of ``root`` and of every file and folder under it, by path
    relative to ``root`` (``.`` for itself); links are not followed."""
    found = {".": stat.S_IMODE(root.lstat().st_mode)}
    for path in sorted(root.rglob("*")):
        found[str(path.relative_to(root))] = stat.S_IMODE(path.lstat().st_mode)
    return found


def loose(found: dict[str, int]) -> dict[str, str]:
    """Of :func:`modes`, those open to group or others, as octal text."""
    return {path: f"{mode:04o}" for path, mode in found.items() if mode & 0o077}
