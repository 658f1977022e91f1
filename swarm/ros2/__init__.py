"""A recorded run as a ROS 2 bag (``swarm export --ros2``): :mod:`swarm.ros2.messages` makes
the standard ROS 2 messages of a run, :mod:`swarm.ros2.bag` reads the recording and writes
the bag. Both need the ``ros2`` extra (rosbags, protobuf); :func:`export_ros2` says so in one
line when it is missing."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from swarm.errors import MissingExtra

if TYPE_CHECKING:
    from swarm.ros2.bag import Exported

INSTALL_HINT = "swarm export --ros2 needs the ros2 extra: pip install 'swarm[ros2]'"
_EXTRA_MODULES = ("rosbags", "google")


def export_ros2(paths: list[Path], out: Path, *, force: bool = False) -> Exported:
    """Write the run of ``paths`` as the ROS 2 bag folder ``out`` (see :mod:`swarm.ros2.bag`)."""
    try:
        from swarm.ros2.bag import write_bag
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] in _EXTRA_MODULES:
            raise MissingExtra(INSTALL_HINT) from None
        raise
    return write_bag(paths, out, force=force)
