"""swarm.analysis.plot.plot_run: the three figures in every format, matplotlib optional."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from swarm.analysis.plot import extremes, plot_run
from swarm.errors import SwarmError
from swarm.logs.runlog import read_run
from tests.swarm.runlog_fixture import FixtureRun, write_run_log

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_writes_three_figures_in_png_and_svg(fig7_run: FixtureRun, tmp_path: Path) -> None:
    log = read_run(fig7_run.path)
    written = plot_run(log, tmp_path / "figures")
    names = [p.name for p in written]
    assert names == [
        "fig7-trajectories.png",
        "fig7-trajectories.svg",
        "fig7-formation.png",
        "fig7-formation.svg",
        "fig7-timeseries.png",
        "fig7-timeseries.svg",
    ]
    for path in written:
        assert path.parent == tmp_path / "figures"
        if path.suffix == ".png":
            assert path.read_bytes()[:8] == PNG_MAGIC
        else:
            root = ET.parse(path).getroot()
            assert root.tag.endswith("svg")
    svg = (tmp_path / "figures" / "fig7-trajectories.svg").read_text()
    for text in ("R1", "R8", "TARGET", "fig7", "x [m]", "y [m]"):
        assert text in svg, text
    timeseries = (tmp_path / "figures" / "fig7-timeseries.svg").read_text()
    for text in ("distance to TARGET [m]", "formation error [m]", "phi1_dot", "phi2_dot", "t [s]"):
        assert text in timeseries, text


@pytest.mark.parametrize("scenario", ["fig11", "fig13", "fig14"])
def test_moving_target_obstacles_and_fixed_formation(tmp_path: Path, scenario: str) -> None:
    run = write_run_log(tmp_path / "run.mcap", scenario, 60, observations=False, extra=False)
    written = plot_run(read_run(run.path), tmp_path, formats=("svg",), prefix="x")
    assert [p.name for p in written] == [
        "x-trajectories.svg",
        "x-formation.svg",
        "x-timeseries.svg",
    ]
    trajectories = written[0].read_text()
    if scenario == "fig11":
        assert "TARGET (t = 0)" in trajectories  # its path is drawn
    formation = written[1].read_text()
    if scenario == "fig13":
        assert "obstacle" in formation  # in the legend


def test_missing_matplotlib_is_one_line(
    fig7_run: FixtureRun, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = read_run(fig7_run.path)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    with pytest.raises(SwarmError) as caught:
        plot_run(log, tmp_path)
    assert str(caught.value) == "swarm plot needs matplotlib: pip install 'swarm[plot]'"
    assert not list(tmp_path.iterdir())


def test_import_does_not_need_matplotlib() -> None:
    code = (
        "import sys; sys.modules['matplotlib'] = None; import swarm.analysis.plot; "
        "assert callable(swarm.analysis.plot.plot_run)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_unknown_format_is_refused_before_anything_is_written(
    fig7_run: FixtureRun, tmp_path: Path
) -> None:
    log = read_run(fig7_run.path)
    with pytest.raises(SwarmError, match=r"format 'bmpx' is not one of"):
        plot_run(log, tmp_path, formats=("png", "bmpx"))
    assert not list(tmp_path.iterdir())


def test_extremes_keeps_every_peak() -> None:
    rng = np.random.default_rng(3)
    values = rng.normal(size=10_001)
    values[4321] = 50.0
    values[777] = -50.0
    keep = extremes(values, max_points=1000)
    assert len(keep) <= 1004
    assert np.all(np.diff(keep) > 0)
    assert {0, 777, 4321, 10_000} <= set(keep.tolist())
    assert list(extremes(np.arange(5.0))) == [0, 1, 2, 3, 4]
