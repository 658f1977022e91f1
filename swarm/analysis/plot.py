"""The paper's figures for a recorded run (Yamaguchi 2003, Figs. 7-14).

:func:`plot_run` draws three figures from a :class:`~swarm.logs.runlog.RunLog`:

- ``<name>-trajectories``: like the paper's (a) panels, each robot's path with its body (a
  circle of ``body.radius_m``) and a heading mark drawn every ``BODY_EVERY_S`` seconds,
  TARGET (and its path when it moves) and the obstacles, to scale in metres; the starts are
  labelled R1..Rn;
- ``<name>-formation``: like the (b) panels, the final formation: bodies, headings, the chain
  R1-R2-...-Rn as a line, TARGET and the obstacles, with the start line for reference;
- ``<name>-timeseries``: each robot's distance to TARGET, its formation error (distance from
  its final position relative to TARGET) and its wheel speeds phi1_dot, phi2_dot.

matplotlib is optional (``pip install 'swarm[plot]'``): it is imported when plot_run is called,
and only its object-oriented API with the Agg canvas is used, so no pyplot state or GUI
backend is touched.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from swarm.errors import SwarmError
from swarm.logs.runlog import FloatArray, RunLog

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

BODY_EVERY_S = 2.0
"""Interval between the robot bodies drawn along the trajectories (s)."""
HEADING_MARK = 1.6
"""Length of a heading mark, in body radii from the centre (so it shows past the body)."""
MAX_POINTS = 3000
"""Samples drawn per line at most, which keeps the SVG files small: paths take every k-th
step, time series each bucket's extremes (:func:`extremes`)."""
FIELD_WIDTH_IN = 7.5
"""Width of the trajectory and formation figures (in); their height follows the field."""
WHEEL_LINEAR_RAD_S = 10.0
"""The wheel-speed panels are linear within +- this (rad/s) and logarithmic beyond."""
TARGET_COLOR = "#d62728"
OBSTACLE_FACE = "#b0b0b0"
OBSTACLE_EDGE = "#606060"
START_COLOR = "#7f7f7f"


def _require_matplotlib() -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise SwarmError("swarm plot needs matplotlib: pip install 'swarm[plot]'") from None


def _new_figure(width_in: float, height_in: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def robot_colors(n: int) -> list[tuple[float, float, float, float]]:
    """One colour per robot: tab10 up to ten robots, then evenly spaced along turbo."""
    from matplotlib import colormaps

    if n <= 10:
        cmap = colormaps["tab10"]
        return [cmap(i) for i in range(n)]
    cmap = colormaps["turbo"]
    return [cmap(0.05 + 0.9 * i / (n - 1)) for i in range(n)]


def _stride(count: int) -> int:
    return max(1, math.ceil(count / MAX_POINTS))


def extremes(values: FloatArray, max_points: int = MAX_POINTS) -> npt.NDArray[np.intp]:
    """Indices of ``values`` (1-D) to draw at most about ``max_points`` of them without losing
    a peak: the minimum and the maximum of every bucket of consecutive samples, in order, and
    the first and last sample. (Plain striding would alias a chattering signal away.)"""
    count = len(values)
    buckets = max(1, max_points // 2)
    if count <= max_points:
        return np.arange(count)
    size = math.ceil(count / buckets)
    whole = (count // size) * size
    grid = values[:whole].reshape(-1, size)
    base = np.arange(grid.shape[0]) * size
    picks = [base + np.argmin(grid, axis=1), base + np.argmax(grid, axis=1)]
    if whole < count:
        tail = values[whole:]
        picks.append(np.array([whole + int(np.argmin(tail)), whole + int(np.argmax(tail))]))
    picks.append(np.array([0, count - 1]))
    return np.unique(np.concatenate(picks))


def _series(log: RunLog) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(t_s, poses, wheels, target) cut to the samples every array has."""
    k = min(len(log.t_s), log.poses.shape[1], log.wheels.shape[1], len(log.target))
    return log.t_s[:k], log.poses[:, :k], log.wheels[:, :k], log.target[:k]


def _title(log: RunLog, what: str) -> str:
    s = log.scenario
    first = f"{s.name}: {what}"
    return f"{first}\n{s.description}" if s.description else first


def _draw_obstacles(ax: Axes, log: RunLog) -> None:
    from matplotlib.patches import Circle

    for k, o in enumerate(log.scenario.obstacles):
        ax.add_patch(
            Circle(
                (o.x, o.y),
                o.radius_m,
                facecolor=OBSTACLE_FACE,
                edgecolor=OBSTACLE_EDGE,
                lw=1.0,
                alpha=0.8,
                zorder=1,
                label="obstacle" if k == 0 else None,
            )
        )


def _draw_body(
    ax: Axes,
    x: float,
    y: float,
    theta: float,
    radius: float,
    color: tuple[float, float, float, float],
    *,
    filled: bool,
    zorder: float = 3,
) -> None:
    from matplotlib.patches import Circle

    ax.add_patch(
        Circle(
            (x, y),
            radius,
            facecolor=color if filled else "white",
            edgecolor="black" if filled else color,
            lw=0.8,
            alpha=0.9,
            zorder=zorder,
        )
    )
    tip = HEADING_MARK * radius
    ax.plot(
        [x, x + tip * math.cos(theta)],
        [y, y + tip * math.sin(theta)],
        color="black" if filled else color,
        lw=1.0,
        solid_capstyle="butt",
        zorder=zorder + 0.1,
    )


def _draw_target(ax: Axes, target: FloatArray, moving: bool) -> None:
    if moving:
        k = _stride(len(target))
        ax.plot(
            target[::k, 0],
            target[::k, 1],
            color=TARGET_COLOR,
            lw=1.0,
            ls="--",
            zorder=2,
            label="TARGET path",
        )
        ax.plot(*target[0], marker="o", mfc="none", mec=TARGET_COLOR, ms=8, zorder=5)
        ax.annotate(
            "TARGET (t = 0)",
            target[0],
            xytext=(6, 6),
            textcoords="offset points",
            color=TARGET_COLOR,
            fontsize=8,
        )
    end = target[-1]
    ax.plot(*end, marker="x", color=TARGET_COLOR, ms=10, mew=2.5, zorder=6, label="TARGET")
    ax.annotate(
        "TARGET",
        end,
        xytext=(7, -12),
        textcoords="offset points",
        color=TARGET_COLOR,
        fontsize=9,
        fontweight="bold",
    )


def _frame(fig: Figure, ax: Axes, points: FloatArray, log: RunLog, margin_m: float = 0.35) -> None:
    """Equal-aspect axes in metres around ``points`` (k x 2) and every obstacle; the figure
    takes the field's proportions so that little of it is blank."""
    boxes = [points.min(axis=0), points.max(axis=0)]
    lo, hi = boxes[0].copy(), boxes[1].copy()
    for o in log.scenario.obstacles:
        lo = np.minimum(lo, [o.x - o.radius_m, o.y - o.radius_m])
        hi = np.maximum(hi, [o.x + o.radius_m, o.y + o.radius_m])
    ax.set_xlim(lo[0] - margin_m, hi[0] + margin_m)
    ax.set_ylim(lo[1] - margin_m, hi[1] + margin_m)
    width_m, height_m = hi - lo + 2 * margin_m
    width_in = FIELD_WIDTH_IN
    fig.set_size_inches(width_in, min(max(width_in * height_m / width_m + 0.9, 4.0), 10.0))
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.4, alpha=0.5)


def _trajectories(log: RunLog) -> Figure:
    t, poses, _, target = _series(log)
    n = poses.shape[0]
    radius = log.scenario.body.radius_m
    colors = robot_colors(n)
    moving = bool(np.ptp(target, axis=0).max() > 1e-9)
    fig = _new_figure(FIELD_WIDTH_IN, FIELD_WIDTH_IN)
    ax = fig.add_subplot()
    _draw_obstacles(ax, log)
    marks = np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, BODY_EVERY_S))
    marks = np.unique(np.clip(marks, 0, len(t) - 1))
    k = _stride(len(t))
    for i in range(n):
        xy = poses[i, :, :2]
        path = np.vstack([xy[::k], xy[-1:]])
        ax.plot(path[:, 0], path[:, 1], color=colors[i], lw=1.1, zorder=2)
        for m in marks:
            x, y, theta = (float(v) for v in poses[i, m])
            _draw_body(ax, x, y, theta, radius, colors[i], filled=False)
        x, y, theta = (float(v) for v in poses[i, -1])
        _draw_body(ax, x, y, theta, radius, colors[i], filled=True, zorder=4)
        x0, y0, theta0 = (float(v) for v in poses[i, 0])
        ax.annotate(
            f"R{i + 1}",
            (x0, y0),
            xytext=(-6.0 * math.cos(theta0), -6.0 * math.sin(theta0) + 4.0),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=9,
            color=colors[i],
            fontweight="bold",
        )
    _draw_target(ax, target, moving)
    everything = np.vstack([poses[:, :, :2].reshape(-1, 2), target])
    _frame(fig, ax, everything, log)
    ax.set_title(
        _title(log, f"trajectories, 0-{t[-1]:.0f} s (bodies every {BODY_EVERY_S:g} s)"),
        fontsize=11,
    )
    return fig


def _formation(log: RunLog) -> Figure:
    t, poses, _, target = _series(log)
    n = poses.shape[0]
    radius = log.scenario.body.radius_m
    colors = robot_colors(n)
    final = poses[:, -1]
    start = poses[:, 0]
    goal = target[-1]
    fig = _new_figure(FIELD_WIDTH_IN, FIELD_WIDTH_IN)
    ax = fig.add_subplot()
    _draw_obstacles(ax, log)
    ax.plot(
        start[:, 0], start[:, 1], color=START_COLOR, ls="--", lw=1.0, zorder=2, label="start line"
    )
    ax.plot(
        start[:, 0],
        start[:, 1],
        ls="none",
        marker="o",
        ms=5,
        mfc="white",
        mec=START_COLOR,
        zorder=3,
    )
    for i in range(n):
        ax.annotate(
            f"R{i + 1}",
            (float(start[i, 0]), float(start[i, 1])),
            xytext=(0, 6),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=8,
            color=START_COLOR,
        )
    ax.plot(final[:, 0], final[:, 1], color="#2ca02c", lw=1.4, zorder=3, label="chain R1-Rn")
    for i in range(n):
        x, y, theta = (float(v) for v in final[i])
        _draw_body(ax, x, y, theta, radius, colors[i], filled=True, zorder=4)
        away = np.array([x, y]) - goal
        norm = float(np.hypot(*away))
        direction = away / norm if norm > 1e-9 else np.array([0.0, 1.0])
        ax.annotate(
            f"R{i + 1}",
            (x, y),
            xytext=tuple(14.0 * direction),
            textcoords="offset points",
            ha="center",
            va="center",
            fontsize=9,
            fontweight="bold",
            color=colors[i],
        )
    _draw_target(ax, target[-1:], moving=False)
    everything = np.vstack([final[:, :2], start[:, :2], goal[None]])
    _frame(fig, ax, everything, log)
    ax.legend(loc="best", fontsize=8, framealpha=0.9)
    ax.set_title(_title(log, f"final formation at t = {t[-1]:.1f} s"), fontsize=11)
    return fig


def _timeseries(log: RunLog) -> Figure:
    t, poses, wheels, target = _series(log)
    n = poses.shape[0]
    colors = robot_colors(n)
    relative = poses[:, :, :2] - target[None, :, :]
    distance = np.hypot(relative[..., 0], relative[..., 1])
    error = np.hypot(*(relative - relative[:, -1:, :]).transpose(2, 0, 1))
    fig = _new_figure(9.0, 10.0)
    axes = fig.subplots(4, 1, sharex=True)
    panels: Sequence[tuple[FloatArray, str]] = (
        (distance, "distance to TARGET [m]"),
        (error, "formation error [m]"),
        (wheels[..., 0], "φ̇₁ (phi1_dot) [rad/s]\nsymlog, linear in grey band"),
        (wheels[..., 1], "φ̇₂ (phi2_dot) [rad/s]\nsymlog, linear in grey band"),
    )
    for ax, (values, label) in zip(axes, panels, strict=True):
        for i in range(n):
            keep = extremes(values[i])
            ax.plot(t[keep], values[i, keep], color=colors[i], lw=0.9, label=f"R{i + 1}")
        ax.set_ylabel(label)
        ax.grid(True, lw=0.4, alpha=0.5)
    for ax in axes[2:]:
        # the start-up transient is tens of times the steady wheel speed: linear within
        # +-WHEEL_LINEAR_RAD_S, logarithmic beyond, so both can be read
        ax.set_yscale("symlog", linthresh=WHEEL_LINEAR_RAD_S, linscale=1.5)
        ax.axhspan(-WHEEL_LINEAR_RAD_S, WHEEL_LINEAR_RAD_S, color="0.93", zorder=0, lw=0)
    axes[1].set_title(
        "formation error: |(p_i - TARGET)(t) - (p_i - TARGET)(end)|", fontsize=9, loc="left"
    )
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(float(t[0]), float(t[-1]))
    fig.legend(
        *axes[0].get_legend_handles_labels(),
        loc="outside right upper",
        fontsize=8,
        title="robot",
    )
    fig.suptitle(_title(log, "distance to TARGET, formation error and wheel speeds"), fontsize=11)
    return fig


FIGURES = ("trajectories", "formation", "timeseries")


def plot_run(
    log: RunLog,
    out_dir: Path,
    formats: Sequence[str] = ("png", "svg"),
    *,
    prefix: str | None = None,
    dpi: int = 150,
) -> list[Path]:
    """Write the three figures of ``log`` to ``out_dir`` in every format; return the paths.

    Files are named ``<prefix>-<figure>.<format>`` with ``prefix`` the scenario's name by
    default (``fig7-trajectories.png``, ``fig7-formation.svg``, ...). Raises SwarmError when
    matplotlib is missing or a format is not one matplotlib writes.
    """
    _require_matplotlib()
    if not formats:
        raise SwarmError("swarm plot: no output format given")
    if len(log.t_s) == 0 or log.poses.shape[1] == 0:
        raise SwarmError(f"{log.paths[0] if log.paths else 'run'}: no world states to plot")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    supported = FigureCanvasAgg.get_supported_filetypes()
    for fmt in formats:
        if fmt not in supported:
            raise SwarmError(
                f"swarm plot: format {fmt!r} is not one of {', '.join(sorted(supported))}"
            )
    out_dir = Path(out_dir)
    name = prefix or log.scenario.name
    builders = {"trajectories": _trajectories, "formation": _formation, "timeseries": _timeseries}
    written: list[Path] = []
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SwarmError(f"{out_dir}: cannot create: {exc.strerror}") from None
    for figure in FIGURES:
        fig = builders[figure](log)
        for fmt in formats:
            path = out_dir / f"{name}-{figure}.{fmt}"
            try:
                fig.savefig(path, format=fmt, dpi=dpi, bbox_inches="tight", pad_inches=0.12)
            except OSError as exc:
                raise SwarmError(f"{path}: cannot write: {exc.strerror}") from None
            written.append(path)
    return written
