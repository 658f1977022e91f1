"""The averaged system of Section 3.5: det M^ tells whether a robot's heading varies enough.

Over a window, M^_i = mean of [[cos² θ, cos θ sin θ], [cos θ sin θ, sin² θ]] (θ the robot's
heading). The robot moves only along its heading, so on average it follows M^_i v~; M^_i is
invertible (det M^_i > 0) exactly when the heading varies, and a robot whose heading is constant
(det M^_i = 0) stalls wherever v~ is perpendicular to it. Since cos² = (1 + cos 2θ)/2,
sin² = (1 - cos 2θ)/2 and cos sin = sin 2θ / 2,

    det M^ = (1 - |mean e^{2iθ}|²) / 4,

which is 0 for a constant heading and at most 0.25, reached when 2θ is spread evenly round the
circle (uniform turning over whole turns). For a heading sweeping a small range it is about the
variance of θ (rad²).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from swarm.logs.runlog import FloatArray, RunLog

BoolArray = npt.NDArray[np.bool_]

DET_M_HAT_FLAG = 0.01
"""det M^ below this flags a window as "heading (nearly) constant": the robot can stall
(the heading's spread is then under about 0.1 rad, 6 degrees). Uniform turning gives 0.25."""

DET_M_HAT_MAX = 0.25
"""The largest det M^ can be (its trace is 1): uniform turning over whole turns."""


def heading_period_s(log: RunLog) -> float:
    """One period of the heading policy: robots turning keep a ripple at this period, so
    convergence is judged on averages over it (the averaged system of Section 3.5)."""
    c = log.scenario.control
    return (
        1.0 if c.heading == "constant" or c.omega_rad_s == 0 else 2 * math.pi / abs(c.omega_rad_s)
    )


def det_m_hat(theta: FloatArray) -> float:
    """det M^ of the headings ``theta`` (1-D, rad) sampled evenly over one window."""
    t = np.asarray(theta, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"expected a non-empty 1-D array of headings, got shape {t.shape}")
    c = float(np.mean(np.cos(2.0 * t)))
    s = float(np.mean(np.sin(2.0 * t)))
    return max(0.0, (1.0 - (c * c + s * s)) / 4.0)


def det_m_hat_windows(headings: FloatArray, window: int, step: int | None = None) -> FloatArray:
    """det M^ over windows of ``window`` samples, starting every ``step`` samples (default:
    consecutive, non-overlapping windows), for headings of shape (n, samples) or (samples,).

    Returns (n, windows) (or (windows,) for 1-D input); a window that would run past the end is
    left out, so fewer samples than one window give no windows.
    """
    h = np.asarray(headings, dtype=np.float64)
    flat = h.ndim == 1
    h2 = h[None, :] if flat else h
    if h2.ndim != 2:
        raise ValueError(f"expected headings of shape (n, samples), got {h.shape}")
    step = window if step is None else step
    if window < 1 or step < 1:
        raise ValueError(f"window ({window}) and step ({step}) must be >= 1 sample")
    samples = h2.shape[1]
    starts = np.arange(0, samples - window + 1, step) if samples >= window else np.arange(0)
    zero = np.zeros((h2.shape[0], 1))
    cum_c = np.concatenate([zero, np.cumsum(np.cos(2.0 * h2), axis=1)], axis=1)
    cum_s = np.concatenate([zero, np.cumsum(np.sin(2.0 * h2), axis=1)], axis=1)
    c = (cum_c[:, starts + window] - cum_c[:, starts]) / window
    s = (cum_s[:, starts + window] - cum_s[:, starts]) / window
    out = np.maximum(0.0, (1.0 - (c * c + s * s)) / 4.0)
    return np.asarray(out[0] if flat else out, dtype=np.float64)


def _samples(log: RunLog, seconds: float) -> int:
    dt = float(np.median(np.diff(log.t_s))) if len(log.t_s) > 1 else log.scenario.dt_s
    return max(1, round(seconds / dt))


def det_m_hat_series(
    log: RunLog, window_s: float | None = None, step_s: float | None = None
) -> FloatArray:
    """det M^ of every robot (rows R1..Rn) over windows of ``window_s`` (default: one period of
    the scenario's heading policy), from the true headings the world recorded
    (``log.poses[:, :, 2]``). Windows start every ``step_s`` (default ``window_s``:
    consecutive windows; smaller: sliding). n x windows; see :func:`window_end_times`."""
    window_s = heading_period_s(log) if window_s is None else window_s
    if not (window_s > 0 and math.isfinite(window_s)):
        raise ValueError(f"window_s must be a positive number of seconds, got {window_s}")
    window = _samples(log, window_s)
    step = window if step_s is None else _samples(log, step_s)
    return det_m_hat_windows(log.poses[:, :, 2], window, step)


def window_end_times(
    log: RunLog, window_s: float | None = None, step_s: float | None = None
) -> FloatArray:
    """The time (s) of the last sample of each window of :func:`det_m_hat_series`."""
    window_s = heading_period_s(log) if window_s is None else window_s
    window = _samples(log, window_s)
    step = window if step_s is None else _samples(log, step_s)
    samples = len(log.t_s)
    starts = np.arange(0, samples - window + 1, step) if samples >= window else np.arange(0)
    return np.asarray(log.t_s[starts + window - 1], dtype=np.float64)


def flagged_windows(series: FloatArray, threshold: float = DET_M_HAT_FLAG) -> BoolArray:
    """True where det M^ is below ``threshold`` (heading nearly constant in that window); same
    shape as ``series``."""
    return np.asarray(np.asarray(series) < threshold, dtype=np.bool_)


def constant_heading_robots(series: FloatArray, threshold: float = DET_M_HAT_FLAG) -> list[int]:
    """Robots (1-based) whose det M^ stays below ``threshold`` in every window: they never turn
    enough for the averaged system to hold, and stall where v~ is perpendicular to them.

    (A robot that stops turning once it has converged, e.g. osc_decay, is flagged only in its
    last windows, not in all of them.)"""
    s = np.asarray(series)
    if s.ndim != 2 or s.shape[1] == 0:
        return []
    return [i + 1 for i in range(s.shape[0]) if bool(np.all(s[i] < threshold))]
