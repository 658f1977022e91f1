"""Files and folders only this user can open, from their first moment.

A file written with ``open`` and then set to 0600 is, in between, as the umask left it
(0644, or 0666 under umask 0): another local user who opens it then keeps what it holds. So
a secret is created 0600 by ``os.open`` itself, as a new file (``O_EXCL``, never through a
link: a file planted under its name is refused, not written into) that replaces any earlier
one, and its folder is created 0700. Every key, credential, process log and recording of the
project is written through here.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import BinaryIO, Literal

from swarm.errors import PrivateFileError

FILE_MODE = 0o600
DIR_MODE = 0o700
_CREATE = os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC


def private_dir(path: Path) -> Path:
    """``path`` as a folder only this user can open: created 0700 (its missing parents as
    the umask makes them), or set to 0700 if it exists and is this user's. A folder of
    another user's is refused: its owner could read whatever is written in it."""
    path.mkdir(mode=DIR_MODE, parents=True, exist_ok=True)
    found = path.stat()
    if found.st_uid != os.geteuid():
        raise PrivateFileError(
            f"{path}: belongs to another user (uid {found.st_uid}), who could read the "
            "secrets written in it"
        )
    if stat.S_IMODE(found.st_mode) != DIR_MODE:
        path.chmod(DIR_MODE)
    return path


def open_private(path: Path, mode: Literal["wb", "ab"]) -> BinaryIO:
    """``path`` open for writing, readable by this user only. ``wb``: a new file 0600 in
    place of any earlier one (a descriptor someone holds on that one sees none of what is
    written now). ``ab``: appended to (a process log across restarts); made 0600 if it is a
    file of ours left open by an older release. Raises OSError as ``open`` does."""
    if mode == "wb":
        path.unlink(missing_ok=True)
        fd = os.open(path, _CREATE | os.O_EXCL, FILE_MODE)
    else:
        fd = os.open(path, _CREATE | os.O_APPEND, FILE_MODE)
        try:
            found = os.fstat(fd)
            if stat.S_ISREG(found.st_mode) and stat.S_IMODE(found.st_mode) & 0o077:
                os.fchmod(fd, FILE_MODE)
        except OSError:
            os.close(fd)
            raise
    return os.fdopen(fd, mode)


def write_private(path: Path, text: str) -> Path:
    """``text`` (UTF-8) as the whole of ``path``, a new file only this user can read."""
    with open_private(path, "wb") as out:
        out.write(text.encode("utf-8"))
    return path
