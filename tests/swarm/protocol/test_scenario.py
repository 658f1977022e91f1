"""swarm.protocol.scenario: the paper's eight scenarios, the TOML schema and its errors."""

from __future__ import annotations

import math
import tomllib

import pytest

from swarm.errors import ScenarioError
from swarm.protocol.faults import plan_from_dict
from swarm.protocol.scenario import (
    BUILTIN,
    Obstacle,
    Target,
    commented_toml,
    load_scenario,
    parse_value,
    parse_values,
    scenario_from_dict,
    scenario_from_toml,
    with_overrides,
)

NAMES = ["fig7", "fig8", "fig9", "fig10", "fig11", "fig12", "fig13", "fig14"]
START_X = [1.25, 1.75, 2.25, 2.75, 3.25, 3.75, 4.25, 4.75]
FIG14 = [
    (-2.2, -1.6),
    (-1.0, 0.8),
    (-0.6, 1.6),
    (-0.2, 4.0),
    (0.2, 4.0),
    (0.6, 1.6),
    (1.0, 0.8),
    (2.2, -1.6),
]


def test_exactly_the_eight_builtins():
    assert sorted(BUILTIN) == sorted(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_common_parameters(name):
    s = BUILTIN[name]
    assert s.name == name
    assert s.n == 8
    assert [r.x for r in s.robots] == pytest.approx(START_X)
    assert all(r.y == 5.0 for r in s.robots)
    assert all(r.theta == pytest.approx(-math.pi / 2) for r in s.robots)
    c = s.control
    assert (c.tau_chain, c.tau_target, c.delta, c.repulsion_distance_m, c.formation_norm) == (
        4.0,
        2.0,
        200.0,
        0.3,
        3.0,
    )
    assert c.omega_rad_s == pytest.approx(2 * math.pi / 2.5)
    assert (c.osc_gain, c.osc_center_rad, c.osc_amplitude_rad, c.osc_decay_gain) == pytest.approx(
        (4.0, -math.pi / 2, math.pi, 10.0)
    )
    assert s.dt_s == 0.005
    assert s.duration_s == 30.0
    assert s.steps == 6000


@pytest.mark.parametrize(
    "name, heading",
    [
        ("fig7", "ccw"),
        ("fig8", "cw"),
        ("fig9", "osc"),
        ("fig10", "osc_decay"),
        ("fig11", "ccw"),
        ("fig12", "ccw"),
        ("fig13", "ccw"),
        ("fig14", "ccw"),
    ],
)
def test_heading_policies(name, heading):
    assert BUILTIN[name].control.heading == heading


@pytest.mark.parametrize(
    "name, target, obstacles",
    [
        ("fig7", Target(3.0, 2.0), ()),
        ("fig8", Target(3.0, 2.0), ()),
        ("fig9", Target(3.0, 2.0), ()),
        ("fig10", Target(3.0, 2.0), ()),
        ("fig11", Target(4.5, 3.2, -0.1, -0.05), ()),
        ("fig12", Target(3.0, 2.0), (Obstacle(2.0, 3.5, 0.5),)),
        ("fig13", Target(3.0, 1.5), (Obstacle(1.5, 4.0, 0.5), Obstacle(4.5, 4.0, 0.5))),
        ("fig14", Target(3.0, 2.0), ()),
    ],
)
def test_target_and_obstacles(name, target, obstacles):
    assert BUILTIN[name].target == target
    assert BUILTIN[name].obstacles == obstacles


def test_formation_rules():
    for name in NAMES[:-1]:
        assert BUILTIN[name].control.formation == "reactive"
        assert BUILTIN[name].control.fixed_formation_vectors == ()
    c = BUILTIN["fig14"].control
    assert c.formation == "fixed"
    assert [tuple(v) for v in c.fixed_formation_vectors] == FIG14


@pytest.mark.parametrize("name", NAMES)
def test_toml_round_trip(name):
    s = BUILTIN[name]
    assert scenario_from_dict(tomllib.loads(s.to_toml()), "roundtrip") == s


def test_load_scenario_builtin_and_file(tmp_path):
    assert load_scenario("fig12") is BUILTIN["fig12"]
    path = tmp_path / "mini.toml"
    path.write_text(
        'name = "mini"\n'
        "duration_s = 2.0\n"
        "[target]\nx = 1.0\ny = 2.0\n"
        "[robots]\nn = 3\n"
        '[control]\nheading = "osc"\ntau_target = 1.0\n'
        "[[obstacles]]\nx = 0.0\ny = 0.0\nradius_m = 0.25\n",
        encoding="utf-8",
    )
    s = load_scenario(str(path))
    assert s.name == "mini"
    assert s.target == Target(1.0, 2.0)
    # 3 robots 0.5 m apart centred on TARGET's x = 1, on the default line y = 5, heading -pi/2
    assert [(r.x, r.y) for r in s.robots] == [(0.5, 5.0), (1.0, 5.0), (1.5, 5.0)]
    assert all(r.theta == pytest.approx(-math.pi / 2) for r in s.robots)
    assert s.obstacles == (Obstacle(0.0, 0.0, 0.25),)
    assert s.control.heading == "osc"
    assert s.control.tau_target == 1.0
    assert s.control.tau_chain == 4.0  # default
    assert s.steps == 400


def test_load_scenario_written_by_to_toml(tmp_path):
    path = tmp_path / "fig14.toml"
    path.write_text(BUILTIN["fig14"].to_toml(), encoding="utf-8")
    assert load_scenario(str(path)) == BUILTIN["fig14"]


BASE = 'name = "bad"\n[target]\nx = 3.0\ny = 2.0\n[robots]\nn = 3\n'


@pytest.mark.parametrize(
    "extra, field",
    [
        ("[control]\ntua_chain = 4.0\n", "control.tua_chain"),
        ('[control]\ntau_chain = "four"\n', "control.tau_chain"),
        ("[control]\ntau_chain = true\n", "control.tau_chain"),
        ("[[obstacles]]\nx = 1.0\ny = 1.0\nradius_m = -0.5\n", "obstacles[0].radius_m"),
        ('[control]\nheading = "spin"\n', "control.heading"),
        (
            '[control]\nformation = "fixed"\nfixed_formation_vectors = [[1.0, 0.0], [0.0, 1.0]]\n',
            "control.fixed_formation_vectors",
        ),
        ('[control]\nformation = "fixed"\n', "control.fixed_formation_vectors"),
        ('[control]\nformation = "mesh"\n', "control.formation"),
        ("[body]\nsensing_range_m = 0.0\n", "body.sensing_range_m"),
        ("[body]\nwheel_radius = 0.02\n", "body.wheel_radius"),
        ("colour = 3\n", "colour"),
    ],
)
def test_bad_fields_are_named(tmp_path, extra, field):
    # the top-level key must precede the tables, so put top-level extras first
    text = extra + BASE if not extra.startswith("[") else BASE + extra
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    assert field in str(info.value)


def test_missing_required_fields_are_named():
    with pytest.raises(ScenarioError, match="name"):
        scenario_from_dict({"target": {"x": 1.0, "y": 1.0}}, "mem")
    with pytest.raises(ScenarioError, match=r"target\.y"):
        scenario_from_dict({"name": "a", "target": {"x": 1.0}}, "mem")


def test_invalid_toml_syntax(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "x\n[target\n', encoding="utf-8")
    with pytest.raises(ScenarioError, match="TOML") as info:
        load_scenario(str(path))
    assert "broken.toml" in str(info.value)


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    assert "nope.toml" in str(info.value)


def test_with_n_five():
    s = BUILTIN["fig7"].with_n(5)
    assert s.n == 5
    # centred on TARGET's x = 3: 3 - 0.5*2 = 2.0 ... 4.0
    assert [r.x for r in s.robots] == pytest.approx([2.0, 2.5, 3.0, 3.5, 4.0])
    assert all(r.y == 5.0 and r.theta == pytest.approx(-math.pi / 2) for r in s.robots)
    assert s.control == BUILTIN["fig7"].control
    assert s.target == BUILTIN["fig7"].target
    # and a scenario with obstacles keeps them
    assert BUILTIN["fig12"].with_n(5).obstacles == BUILTIN["fig12"].obstacles


def test_with_n_same_n_and_too_few():
    assert BUILTIN["fig7"].with_n(8) == BUILTIN["fig7"]
    with pytest.raises(ScenarioError):
        BUILTIN["fig7"].with_n(1)


def test_with_n_on_fixed_formation_raises():
    with pytest.raises(ScenarioError, match="fixed"):
        BUILTIN["fig14"].with_n(5)


# -- dotted overrides -------------------------------------------------------------------------


def test_override_nothing_is_the_same_scenario():
    fig7 = BUILTIN["fig7"]
    assert with_overrides(fig7, {}) is fig7
    assert with_overrides(fig7, {"duration_s": 30.0}) == fig7


def test_override_a_gain_a_body_field_and_the_duration():
    s = with_overrides(
        BUILTIN["fig7"],
        {"control.tau_chain": 1.5, "body.sensing_range_m": 2, "duration_s": 4},
    )
    assert s.control.tau_chain == 1.5
    assert s.body.sensing_range_m == 2.0
    assert s.duration_s == 4.0
    assert s.control.tau_target == BUILTIN["fig7"].control.tau_target


@pytest.mark.parametrize("path", ["n", "robots.n"])
def test_override_n_puts_robots_on_the_start_line(path):
    s = with_overrides(BUILTIN["fig7"], {path: 5})
    assert s == BUILTIN["fig7"].with_n(5)


def test_override_an_array_element_and_a_fault_seed():
    s = with_overrides(BUILTIN["fig13"], {"obstacles.1.radius_m": 0.25, "faults.seed": 3})
    assert s.obstacles[1] == Obstacle(4.5, 4.0, 0.25)
    assert s.faults.seed == 3


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"control.tau_chian": 1.0}, r"^cell: control\.tau_chian: unknown field$"),
        ({"control.tau_chain": -1.0}, r"^cell: control\.tau_chain: must be > 0, got -1$"),
        ({"control.tau_chain": "fast"}, r"control\.tau_chain: expected a number, got 'fast'"),
        ({"duration_s.x": 1.0}, r"^cell: duration_s: is a value, not a table$"),
        ({"obstacles.0.radius_m": 1.0}, r"^cell: obstacles\.0: no such element"),
        ({"control..tau_chain": 1.0}, r"not a dotted field path"),
        ({"n": 1}, r"robots\.n: must be an integer >= 2, got 1"),
        ({"warp.speed": 9}, r"^cell: warp: unknown field$"),
    ],
)
def test_bad_override_is_one_line_naming_the_field(overrides, message):
    with pytest.raises(ScenarioError, match=message):
        with_overrides(BUILTIN["fig7"], overrides, "cell")


def test_override_n_on_fixed_formation_is_refused():
    with pytest.raises(ScenarioError, match="fixed_formation_vectors"):
        with_overrides(BUILTIN["fig14"], {"n": 6})


@pytest.mark.parametrize(
    ("text", "values"),
    [
        ("1.5,2,4", [1.5, 2, 4]),
        ("ccw,cw", ["ccw", "cw"]),
        ("true", [True]),
        ("[1, 2], [3, 4]", [[1, 2], [3, 4]]),
    ],
)
def test_parse_values_from_the_command_line(text, values):
    assert parse_values(text) == values


def test_parse_value_keeps_text_that_is_no_toml():
    assert parse_value("osc_decay") == "osc_decay"
    assert parse_value("0.25") == 0.25


@pytest.mark.parametrize("name", NAMES)
def test_commented_toml_loads_back_and_has_one_robot_per_line(name):
    scenario = BUILTIN[name]
    text = commented_toml(scenario)
    assert scenario_from_toml(text, "commented") == scenario
    lines = text.splitlines()
    robot_lines = [line for line in lines if line.rstrip().endswith(("# R1", "# R8"))]
    assert len(robot_lines) >= 2
    assert "tau_chain = 4.0                   # chain attraction tau_ij, 1/s" in lines
    assert "sensing_range_m = 1.0             # robots this close sense each other, m" in lines


def test_commented_toml_keeps_a_fault_plan():
    plan = {"seed": 3, "rules": [{"on": "robot/*/cmd", "drop": 0.1, "delay_ms": 20.0}]}
    scenario = BUILTIN["fig7"].with_faults(plan_from_dict(plan, "plan"))
    assert scenario_from_toml(commented_toml(scenario), "commented") == scenario
