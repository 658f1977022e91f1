"""Loading a law by its module:Class path and holding it to the interface; a robot whose law
fails reports it once and holds still."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from robot_agent.controller import Controller, RobotConfig
from robot_agent.plugin import LawFailure, decide, load_law
from robot_agent.yamaguchi import Yamaguchi
from swarm.protocol.controller import Decision, Sensed, Setup
from swarm.protocol.messages import Observation
from swarm.protocol.scenario import BUILTIN

SETUP = Setup.from_scenario(BUILTIN["fig7"], 1)


def _obs(step: int = 0) -> Observation:
    return Observation(
        seq=step + 1,
        step=step,
        t_s=step * 0.005,
        encoders_rad=(0.0, 0.0),
        neighbors=[(0.5, 0.0)],
        others=[],
        obstacles=[],
        target=(0.0, -3.0),
    )


class Returns:
    """A law that returns whatever it is built with."""

    def __init__(self, value: Any) -> None:
        self.value = value

    def step(self, sensed: Sensed) -> Any:
        return self.value


def test_the_default_law_is_the_paper_law():
    assert isinstance(load_law(SETUP), Yamaguchi)


@pytest.mark.parametrize(
    "class_path, message",
    [
        ("no_such_module_anywhere:Law", "cannot import: ModuleNotFoundError"),
        ("robot_agent.yamaguchi:NoSuchClass", "cannot import: AttributeError"),
        ("math:pi", "raised while starting: TypeError"),
        ("builtins:str", "built a str, which has no step(sensed) method"),
    ],
)
def test_a_law_that_cannot_be_loaded_says_why(class_path, message):
    with pytest.raises(LawFailure, match=re.escape(message)):
        load_law(replace(SETUP, class_path=class_path))


def test_a_law_with_a_param_it_does_not_know_fails_to_start():
    with pytest.raises(LawFailure, match=r"params\.tau: not a gain"):
        load_law(replace(SETUP, params={"tau": 1.0}))


@pytest.mark.parametrize(
    "returned, message",
    [
        ((1.0, 2.0), "returned a tuple at step 0, not a"),
        (Decision(math.nan, 0.0), "phi1_dot_rad_s = nan"),
        (Decision(0.0, math.inf), "phi2_dot_rad_s = inf"),
        (Decision(0.0, 0.0, theta_dot_rad_s="1"), "theta_dot_rad_s = '1', not a number"),
        (Decision(0.0, 0.0, v_desired=(1.0,)), r"v_desired = \(1.0,\), not a pair"),
        (Decision(0.0, 0.0, formation=(0.0, math.nan)), "formation.y = nan"),
    ],
)
def test_a_bad_decision_is_a_failure_naming_the_field(returned, message):
    with pytest.raises(LawFailure, match=message):
        decide(Returns(returned), Sensed(_obs(), 0.0))


def test_a_decision_of_ints_and_lists_comes_back_as_floats_and_tuples():
    got = decide(Returns(Decision(1, 2, [3, 4], [5, 6], 7)), Sensed(_obs(), 0.0))
    assert got == Decision(1.0, 2.0, (3.0, 4.0), (5.0, 6.0), 7.0)
    assert isinstance(got.v_desired, tuple) and isinstance(got.phi1_dot_rad_s, float)


def test_per_robot_params_change_the_paper_law_gains():
    law = load_law(replace(SETUP, params={"tau_chain": 6, "heading": "cw"}))
    assert isinstance(law, Yamaguchi)
    assert law.gains.tau_chain == 6.0 and law.heading.kind == "cw"
    with pytest.raises(LawFailure, match=r"params\.heading"):
        load_law(replace(SETUP, params={"heading": "spin"}))


def test_a_robot_whose_law_fails_reports_once_and_holds_still():
    lines: list[str] = []
    controller = Controller(
        RobotConfig(replace(SETUP, class_path="tests.e2e.broken_laws:Raises")), lines.append
    )
    first = controller.step(_obs(0))
    assert first is not None and first.phi1_dot == 5.0 and not lines
    for step in range(100, 110):
        command = controller.step(_obs(step))
        assert command is not None and (command.phi1_dot, command.phi2_dot) == (0.0, 0.0)
        assert command.telemetry is not None and command.telemetry.v_desired == (0.0, 0.0)
    assert lines == [
        "robot 1: controller tests.e2e.broken_laws:Raises failed: raised at step 100: "
        "ZeroDivisionError: float division by zero; the robot holds still"
    ]
    assert controller.failure == lines[0]


def test_a_robot_whose_law_does_not_load_holds_still_from_the_start():
    lines: list[str] = []
    controller = Controller(RobotConfig(replace(SETUP, class_path="nope:Law")), lines.append)
    assert len(lines) == 1 and "cannot import" in lines[0]
    command = controller.step(_obs(0))
    assert command is not None and (command.phi1_dot, command.phi2_dot) == (0.0, 0.0)


def test_the_readme_example_law_drives_at_target():
    readme = (Path(__file__).parents[2] / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Write your own controller", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    namespace: dict[str, Any] = {}
    exec(compile(code, "README.md", "exec"), namespace)
    law = namespace["GoToTarget"](replace(SETUP, params={"speed_mps": 0.5}))
    ahead = decide(law, Sensed(replace(_obs(), target=(2.0, 0.0)), 0.0))
    assert ahead.v_desired == (0.5, 0.0) and ahead.phi1_dot_rad_s == ahead.phi2_dot_rad_s
    hidden = decide(law, Sensed(replace(_obs(), target=None), 0.0))
    assert hidden.v_desired == (0.0, 0.0) and hidden.phi1_dot_rad_s > 0 > hidden.phi2_dot_rad_s
