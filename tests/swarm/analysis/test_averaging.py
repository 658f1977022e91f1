"""det M^ of Section 3.5: constant heading 0, uniform turning 0.25, oscillation in between."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from robot_agent.heading import HeadingPolicy
from swarm.analysis.averaging import (
    DET_M_HAT_FLAG,
    DET_M_HAT_MAX,
    constant_heading_robots,
    det_m_hat,
    det_m_hat_series,
    det_m_hat_windows,
    flagged_windows,
    window_end_times,
)
from swarm.logs.runlog import RunLog
from swarm.protocol.scenario import BUILTIN

DT = 0.005
PERIOD_S = 2.5
OMEGA = 2 * math.pi / PERIOD_S


def _turning(seconds: float, omega: float = OMEGA, theta0: float = -math.pi / 2) -> np.ndarray:
    t = np.arange(round(seconds / DT)) * DT
    return theta0 + omega * t


def _osc(seconds: float, amplitude_rad: float = math.pi) -> np.ndarray:
    """The heading the osc policy makes (theta_dot = k (theta0 + A sin(w t) - theta))."""
    policy = HeadingPolicy("osc", amplitude_rad=amplitude_rad)
    theta = -math.pi / 2
    out = []
    for k in range(round(seconds / DT)):
        out.append(theta)
        theta += DT * policy.rate(k * DT, theta, 1.0)
    return np.array(out)


def _by_hand(theta: np.ndarray) -> float:
    c, s = np.cos(theta), np.sin(theta)
    m = np.array([[np.mean(c * c), np.mean(c * s)], [np.mean(c * s), np.mean(s * s)]])
    return float(np.linalg.det(m))


# -- det_m_hat ------------------------------------------------------------------------------


@pytest.mark.parametrize("heading", [0.0, -math.pi / 2, 1.234, 7.0])
def test_constant_heading_gives_zero(heading):
    assert det_m_hat(np.full(500, heading)) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("omega", [OMEGA, -OMEGA])
def test_uniform_rotation_over_a_full_turn_gives_a_quarter(omega):
    theta = _turning(PERIOD_S, omega)
    assert det_m_hat(theta) == pytest.approx(0.25, abs=1e-12)
    assert det_m_hat(theta) == pytest.approx(DET_M_HAT_MAX, abs=1e-12)
    # half a turn already spreads 2 theta once round the circle
    assert det_m_hat(_turning(PERIOD_S / 2, omega)) == pytest.approx(0.25, abs=1e-12)


def _bessel_j0(x: float) -> float:
    phi = np.linspace(0.0, 2 * np.pi, 4000, endpoint=False)
    return float(np.mean(np.cos(x * np.sin(phi))))


@pytest.mark.parametrize("amplitude", [math.pi, math.pi / 2, math.pi / 4])
def test_osc_policy_is_in_between(amplitude):
    """In steady state theta = theta0' + A sin(w t - lag), so det M^ = (1 - J0(2 A)^2) / 4.

    The paper's osc (A0 = pi, filtered to A = 2.66 rad by the k = 4 tracking) sweeps almost a
    full turn: det M^ = 0.249, barely below uniform turning's 0.25."""
    theta = _osc(4 * PERIOD_S, amplitude)[-round(PERIOD_S / DT) :]  # one steady period
    value = det_m_hat(theta)
    assert DET_M_HAT_FLAG < value < DET_M_HAT_MAX - 1e-4
    assert value == pytest.approx(_by_hand(theta), abs=1e-12)
    swept = (theta.max() - theta.min()) / 2
    assert value == pytest.approx((1 - _bessel_j0(2 * swept) ** 2) / 4, abs=2e-3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_the_matrix_definition(seed):
    theta = np.random.default_rng(seed).uniform(-1.0, 2.0, size=300)
    assert det_m_hat(theta) == pytest.approx(_by_hand(theta), abs=1e-12)
    assert 0.0 <= det_m_hat(theta) <= 0.25


def test_small_sweep_is_about_the_variance():
    theta = 0.3 + 0.05 * np.sin(np.linspace(0, 2 * np.pi, 1000, endpoint=False))
    assert det_m_hat(theta) == pytest.approx(np.var(theta), rel=0.01)


def test_det_m_hat_rejects_bad_input():
    with pytest.raises(ValueError):
        det_m_hat(np.array([]))
    with pytest.raises(ValueError):
        det_m_hat(np.zeros((2, 3)))


# -- windows ----------------------------------------------------------------------------------


def test_windows_match_det_m_hat_per_window():
    rng = np.random.default_rng(4)
    h = np.cumsum(rng.normal(scale=0.05, size=(3, 1000)), axis=1)
    series = det_m_hat_windows(h, 200)
    assert series.shape == (3, 5)
    for i in range(3):
        for w in range(5):
            assert series[i, w] == pytest.approx(det_m_hat(h[i, 200 * w : 200 * (w + 1)]))
    sliding = det_m_hat_windows(h, 200, 50)
    assert sliding.shape == (3, 17)
    assert sliding[1, 3] == pytest.approx(det_m_hat(h[1, 150:350]))
    one = det_m_hat_windows(h[0], 200)
    assert one.shape == (5,)
    assert det_m_hat_windows(h, 2000).shape == (3, 0)
    with pytest.raises(ValueError):
        det_m_hat_windows(h, 0)


def _log(headings: np.ndarray) -> RunLog:
    """A RunLog holding only what det_m_hat_series reads: times and true headings."""
    n, steps = headings.shape
    scenario = BUILTIN["fig7"]
    scenario = replace(scenario, robots=scenario.robots[:n])
    poses = np.zeros((n, steps, 3))
    poses[:, :, 2] = headings
    return RunLog(
        paths=[Path("synthetic.mcap")],
        scenario=scenario,
        run="synthetic",
        t_s=np.arange(steps) * DT,
        steps=np.arange(steps, dtype=np.int64),
        poses=poses,
        wheels=np.zeros((n, steps, 2)),
        target=np.zeros((steps, 2)),
        held_commands=0,
        telemetry={},
        live=np.ones((n, steps), dtype=np.bool_),
        heard_steps={},
        events=[],
        faults=[],
        topics={},
        metadata={},
        malformed=0,
        truncated=False,
    )


def test_series_from_a_log_tells_the_three_policies_apart():
    seconds = 10 * PERIOD_S
    headings = np.stack(
        [np.full(round(seconds / DT), -math.pi / 2), _turning(seconds), _osc(seconds)]
    )
    log = _log(headings)
    series = det_m_hat_series(log, PERIOD_S)
    assert series.shape == (3, 10)
    np.testing.assert_allclose(series[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(series[1], 0.25, atol=1e-9)
    assert np.all(series[2, 1:] > DET_M_HAT_FLAG)
    assert np.all(series[2, 1:] < DET_M_HAT_MAX - 1e-4)
    # the default window is one period of the scenario's heading policy (fig7: ccw, 2.5 s)
    np.testing.assert_allclose(det_m_hat_series(log), series)
    np.testing.assert_allclose(window_end_times(log, PERIOD_S), PERIOD_S * np.arange(1, 11) - DT)
    assert det_m_hat_series(log, PERIOD_S, 0.5).shape == (3, 46)
    assert window_end_times(log, PERIOD_S, 0.5).shape == (46,)
    flags = flagged_windows(series)
    assert flags.dtype == np.bool_
    assert flags[0].all() and not flags[1].any() and not flags[2, 1:].any()
    assert constant_heading_robots(series) == [1]
    with pytest.raises(ValueError):
        det_m_hat_series(log, 0.0)


def test_osc_decay_that_stops_turning_is_not_a_constant_heading_robot():
    series = np.array([[0.2, 0.1, 0.005, 0.0], [0.0, 0.0, 0.0, 0.0]])
    assert constant_heading_robots(series) == [2]
    assert constant_heading_robots(np.zeros((2, 0))) == []
