"""swarm.private: files and folders only this user can open, from their first moment."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from swarm.errors import PrivateFileError
from swarm.logs.writer import McapLog
from swarm.private import open_private, private_dir, write_private
from tests.file_modes import born_private, modes


def test_a_secret_and_its_folder_are_private_from_their_first_moment(tmp_path: Path) -> None:
    with born_private() as opened:
        folder = private_dir(tmp_path / "a" / "b")
        write_private(folder / "key", "secret\n")
        with open_private(folder / "log", "ab") as log:
            log.write(b"line\n")
    assert opened == []
    assert modes(folder) == {".": 0o700, "key": 0o600, "log": 0o600}
    assert (folder / "key").read_text() == "secret\n"


def test_the_harness_sees_a_secret_made_then_chmod_ed(tmp_path: Path) -> None:
    """What the modes of a finished file cannot show: open to all until its chmod."""
    with born_private() as opened:
        path = tmp_path / "key"
        path.write_text("secret\n")
        path.chmod(0o600)
    assert opened == [f"{path}: 0666 until a chmod to 0600"]


def test_rewriting_makes_a_new_file_an_earlier_reader_cannot_follow(tmp_path: Path) -> None:
    path = tmp_path / "key"
    path.write_text("old\n")
    path.chmod(0o644)
    with path.open() as held:
        write_private(path, "new\n")
        assert held.read() == "old\n"
        held.seek(0)
        assert held.read() == "old\n"
    assert path.read_text() == "new\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_a_link_planted_in_place_of_a_secret_is_not_written_through(tmp_path: Path) -> None:
    target = tmp_path / "elsewhere"
    target.write_text("theirs\n")
    planted = tmp_path / "key"
    planted.symlink_to(target)
    write_private(planted, "secret\n")
    assert target.read_text() == "theirs\n"
    assert not planted.is_symlink() and planted.read_text() == "secret\n"
    (tmp_path / "log").symlink_to(target)
    with pytest.raises(OSError):
        open_private(tmp_path / "log", "ab")
    assert target.read_text() == "theirs\n"


def test_a_log_goes_on_and_one_left_open_by_an_older_release_is_closed(tmp_path: Path) -> None:
    log = tmp_path / "world.log"
    log.write_text("first run\n")
    log.chmod(0o644)
    with open_private(log, "ab") as out:
        out.write(b"restarted\n")
    assert log.read_text() == "first run\nrestarted\n"
    assert stat.S_IMODE(log.stat().st_mode) == 0o600
    with open_private(Path(os.devnull), "ab") as out:  # a child whose log nobody keeps
        out.write(b"dropped\n")


def test_a_folder_of_ours_left_open_is_closed(tmp_path: Path) -> None:
    folder = tmp_path / "logs"
    folder.mkdir()
    folder.chmod(0o755)
    private_dir(folder)
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700


def test_a_folder_of_another_user_is_refused(tmp_path: Path) -> None:
    if os.geteuid() == 0:
        theirs = tmp_path / "theirs"
        theirs.mkdir(mode=0o755)
        os.chown(theirs, 65534, 65534)  # nobody's
    else:
        theirs = Path("/")  # root's
    before = stat.S_IMODE(theirs.stat().st_mode)
    with pytest.raises(PrivateFileError, match="belongs to another user"):
        private_dir(theirs)
    assert stat.S_IMODE(theirs.stat().st_mode) == before


def test_a_recording_is_born_private(tmp_path: Path) -> None:
    """It holds everything the bus carried, each process's log lines too."""
    path = tmp_path / "run.mcap"
    with born_private() as opened:
        mcap = McapLog(str(path), library="test")
        mode_while_written = stat.S_IMODE(path.stat().st_mode)
        mcap.finish()
    assert opened == []
    assert mode_while_written == 0o600
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
