"""pandas DataFrames of a run (one row per robot per recorded step) and of an experiment's
results table (one row per run). pandas is the optional ``data`` extra: it is imported only
here, when a frame is asked for.

    from swarm.logs.frames import run_frame, results_frame
    poses = run_frame("runs/gains/tau_chain=2,n=6,seed=1/fig7.mcap")
    poses[poses.robot == 1].plot(x="t_s", y="distance_to_target_m")
    results = results_frame("runs/gains")       # its results.csv
    results.groupby("n").converged.mean()
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm.errors import LogError, MissingExtra
from swarm.logs.runlog import RunLog, read_run

if TYPE_CHECKING:
    import pandas as pd

RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"

RUN_COLUMNS = (
    "t_s",
    "step",
    "robot",
    "x_m",
    "y_m",
    "theta_rad",
    "phi1_dot_rad_s",
    "phi2_dot_rad_s",
    "target_x_m",
    "target_y_m",
    "rel_x_m",
    "rel_y_m",
    "distance_to_target_m",
)
"""Columns of :func:`run_frame`: static frame; rel_* are the robot's position minus TARGET's."""


def pandas() -> ModuleType:
    """The pandas module, or a one-line error saying how to get it."""
    try:
        return importlib.import_module("pandas")
    except ImportError:
        raise MissingExtra(
            "pandas is not installed: pip install 'swarm[data]' (or pip install pandas)"
        ) from None


def run_columns(log: RunLog) -> dict[str, Any]:
    """The columns of :func:`run_frame` as flat numpy arrays, time-major (every robot at the
    first step, then every robot at the next...)."""
    n, steps = log.n, len(log.t_s)
    poses = log.poses.transpose(1, 0, 2)  # steps x n x 3
    wheels = log.wheels.transpose(1, 0, 2)
    target = np.repeat(log.target, n, axis=0)
    rel = poses[..., :2].reshape(-1, 2) - target
    return {
        "t_s": np.repeat(log.t_s, n),
        "step": np.repeat(log.steps, n),
        "robot": np.tile(np.arange(1, n + 1), steps),
        "x_m": poses[..., 0].ravel(),
        "y_m": poses[..., 1].ravel(),
        "theta_rad": poses[..., 2].ravel(),
        "phi1_dot_rad_s": wheels[..., 0].ravel(),
        "phi2_dot_rad_s": wheels[..., 1].ravel(),
        "target_x_m": target[:, 0],
        "target_y_m": target[:, 1],
        "rel_x_m": rel[:, 0],
        "rel_y_m": rel[:, 1],
        "distance_to_target_m": np.hypot(rel[:, 0], rel[:, 1]),
    }


def run_frame(run: RunLog | str | Path) -> pd.DataFrame:
    """A run (a RunLog, or an MCAP file and its parts) as a long table: one row per robot per
    recorded step, columns :data:`RUN_COLUMNS`; ``frame.attrs`` has the run id and scenario."""
    pd = pandas()
    log = run if isinstance(run, RunLog) else read_run(run, kinds={"state"})
    frame = pd.DataFrame(run_columns(log), columns=list(RUN_COLUMNS))
    frame.attrs["run"] = log.run
    frame.attrs["scenario"] = log.scenario.name
    return frame


def results_frame(path: str | Path) -> pd.DataFrame:
    """An experiment's results (its folder, or its results.csv / results.parquet) as a table
    with one row per run."""
    pd = pandas()
    path = Path(path)
    if path.is_dir():
        path = path / RESULTS_CSV
    if not path.is_file():
        raise LogError(f"{path}: no such results table (an experiment writes {RESULTS_CSV})")
    try:
        if path.suffix == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path)
    except (ValueError, OSError, ImportError) as exc:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise LogError(f"{path}: cannot read as a results table: {why}") from None
