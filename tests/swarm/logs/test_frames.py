"""swarm.logs.frames: a run and an experiment's results as pandas DataFrames."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from swarm.errors import LogError, MissingExtra
from swarm.logs import frames
from swarm.logs.frames import RUN_COLUMNS, results_frame, run_frame
from swarm.logs.runlog import read_run
from tests.swarm.runlog_fixture import RUN_ID, FixtureRun

pd = pytest.importorskip("pandas")


def test_run_frame_has_a_row_per_robot_per_step(fig7_run: FixtureRun) -> None:
    log = read_run(fig7_run.path)
    frame = run_frame(fig7_run.path)
    n, steps = log.n, len(log.t_s)
    assert list(frame.columns) == list(RUN_COLUMNS)
    assert len(frame) == n * steps
    assert frame.attrs == {"run": RUN_ID, "scenario": "fig7"}
    assert sorted(frame.robot.unique()) == list(range(1, n + 1))
    # robot 3 at step k is log.poses[2, k]
    r3 = frame[frame.robot == 3].reset_index(drop=True)
    assert np.array_equal(r3[["x_m", "y_m", "theta_rad"]].to_numpy(), log.poses[2])
    assert np.array_equal(r3[["phi1_dot_rad_s", "phi2_dot_rad_s"]].to_numpy(), log.wheels[2])
    assert np.array_equal(r3.t_s.to_numpy(), log.t_s)
    expected = np.hypot(*(log.poses[2, :, :2] - log.target).T)
    assert np.allclose(r3.distance_to_target_m.to_numpy(), expected)


def test_run_frame_of_a_runlog_pivots_to_time_by_robot(fig7_run: FixtureRun) -> None:
    frame = run_frame(read_run(fig7_run.path))
    wide = frame.pivot(index="t_s", columns="robot", values="distance_to_target_m")
    assert wide.shape == (fig7_run.steps + 1, 8)
    # the fixture is the real law: every robot closes in on TARGET
    assert (wide.iloc[-1] < wide.iloc[0]).all()


def test_results_frame_of_a_folder_and_of_parquet(tmp_path: Path) -> None:
    rows = pd.DataFrame(
        {"n": [6, 8], "seed": [1, 1], "converged": [True, False], "mcap": ["a", "b"]}
    )
    rows.to_csv(tmp_path / "results.csv", index=False)
    read = results_frame(tmp_path)
    assert read.equals(rows)
    assert read.converged.dtype == bool
    pytest.importorskip("pyarrow")
    rows.to_parquet(tmp_path / "results.parquet")
    assert results_frame(tmp_path / "results.parquet").equals(rows)


def test_results_frame_errors_are_one_line(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"no such results table"):
        results_frame(tmp_path)
    (tmp_path / "results.csv").write_bytes(b"")
    with pytest.raises(LogError, match=r"cannot read as a results table") as info:
        results_frame(tmp_path)
    assert "\n" not in str(info.value)


def test_without_pandas_a_one_line_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # what import sees when it is absent
    with pytest.raises(MissingExtra, match=r"pip install 'swarm\[data\]'"):
        frames.pandas()
