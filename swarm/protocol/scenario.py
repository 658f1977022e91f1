"""Scenarios: the paper's eight (fig7 ... fig14) built in, and the same schema in TOML files.

A scenario file is a TOML document with the sections shown by ``swarm scenarios --show NAME``.
Every field is checked; an unknown or ill-typed field raises :class:`ScenarioError` whose
message names it, so a broken file stops ``swarm up`` before any process starts.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from swarm.errors import ScenarioError
from swarm.protocol.faults import FaultPlan, FaultPlanError, plan_from_dict
from swarm.protocol.fields import Fields

HEADING_POLICIES = ("ccw", "cw", "osc", "osc_decay", "constant")
FORMATION_RULES = ("reactive", "fixed")

BUILTIN_LAW = "robot_agent.yamaguchi:Yamaguchi"
"""The paper's law (swarm/protocol/controller.py has the interface every law implements)."""
_CLASS_PATH = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")

Params = Mapping[str, Any]
"""A law's parameters: TOML values (finite numbers, booleans, strings, arrays of them)."""


@dataclass(frozen=True)
class Obstacle:
    """A disc obstacle in the static frame."""

    x: float
    y: float
    radius_m: float


@dataclass(frozen=True)
class RobotStart:
    """Initial pose, static frame; the robot is told only ``theta`` (its odometry origin)."""

    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class Control:
    """Gains of eq. (1) and the rules for the formation vector and heading (docs/MODEL.md §2)."""

    tau_chain: float = 4.0
    tau_target: float = 2.0
    delta: float = 200.0
    repulsion_distance_m: float = 0.3
    formation_norm: float = 3.0
    formation: str = "reactive"
    fixed_formation_vectors: tuple[tuple[float, float], ...] = ()
    heading: str = "ccw"
    omega_rad_s: float = 2.0 * math.pi / 2.5
    osc_gain: float = 4.0
    osc_center_rad: float = -math.pi / 2.0
    osc_amplitude_rad: float = math.pi
    osc_decay_gain: float = 10.0


@dataclass(frozen=True)
class Law:
    """A control law by its ``module:Class`` path, with its parameters."""

    class_path: str = BUILTIN_LAW
    params: Params = field(default_factory=dict)


@dataclass(frozen=True)
class ControllerTable:
    """``[controller]``: the law every robot runs, and per-robot overrides (``robots.ID``) whose
    class, if given, replaces it and whose params are laid over its params."""

    law: Law = field(default_factory=Law)
    robots: Mapping[int, Law] = field(default_factory=dict)
    """robot id -> its override; an override's class_path "" keeps the table's class."""

    def for_robot(self, robot_id: int) -> Law:
        own = self.robots.get(robot_id)
        if own is None:
            return self.law
        return Law(own.class_path or self.law.class_path, {**self.law.params, **own.params})

    @property
    def is_builtin(self) -> bool:
        return self == ControllerTable()

    def with_law(self, class_path: str, robot_id: int | None = None) -> ControllerTable:
        """This table with every robot's (or one robot's) class set, its params kept."""
        if robot_id is None:
            return ControllerTable(Law(class_path, self.law.params))
        own = self.robots.get(robot_id, Law(""))
        return replace(self, robots={**self.robots, robot_id: Law(class_path, own.params)})

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"class": self.law.class_path}
        if self.law.params:
            out["params"] = dict(self.law.params)
        if self.robots:
            out["robots"] = {str(i): _law_dict(law) for i, law in sorted(self.robots.items())}
        return out


def _law_dict(law: Law) -> dict[str, Any]:
    out: dict[str, Any] = {"class": law.class_path} if law.class_path else {}
    if law.params:
        out["params"] = dict(law.params)
    return out


@dataclass(frozen=True)
class Body:
    """Robot geometry and sensing; R and W cancel out of the motion (docs/MODEL.md §3.1, §8.4)."""

    wheel_radius_m: float = 0.02
    half_wheelbase_m: float = 0.05
    radius_m: float = 0.05
    sensing_range_m: float = 1.0


@dataclass(frozen=True)
class Target:
    x: float
    y: float
    vx_mps: float = 0.0
    vy_mps: float = 0.0


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    robots: tuple[RobotStart, ...]
    target: Target
    obstacles: tuple[Obstacle, ...] = ()
    control: Control = field(default_factory=Control)
    controller: ControllerTable = field(default_factory=ControllerTable)
    body: Body = field(default_factory=Body)
    dt_s: float = 0.005
    duration_s: float = 30.0
    command_timeout_s: float = 1.0
    command_hold_s: float = 0.5
    observation_timeout_s: float = 0.25
    faults: FaultPlan = field(default_factory=FaultPlan)

    @property
    def n(self) -> int:
        return len(self.robots)

    @property
    def steps(self) -> int:
        return round(self.duration_s / self.dt_s)

    def with_n(self, n: int) -> Scenario:
        """The same scenario with n robots on the start line, 0.5 m apart, centred on TARGET's x.

        Only reactive formation vectors scale to any n; fixed ones are given per robot.
        """
        if n == self.n:
            return self
        if n < 2:
            raise ScenarioError(f"-n {n}: the chain needs at least 2 robots")
        if self.control.formation != "reactive":
            raise ScenarioError(
                f"-n {n}: scenario {self.name!r} has fixed formation vectors for "
                f"{self.n} robots; only reactive scenarios take another -n"
            )
        line_y = self.robots[0].y
        theta = self.robots[0].theta
        return replace(self, robots=start_line(n, self.target.x, line_y, theta))

    def with_faults(self, plan: FaultPlan, source: str = "fault plan") -> Scenario:
        """This scenario with ``plan`` added to its own fault plan (plan's seed wins); errors
        name ``source``."""
        merged = self.faults.merged(plan)
        merged.check_robots(self.n, source)
        return replace(self, faults=merged)

    def with_law(self, class_path: str, robot_id: int | None = None) -> Scenario:
        """This scenario with every robot's law (or robot ``robot_id``'s) a ``module:Class``;
        raises ScenarioError naming ``--controller`` for a bad path or id."""
        where = f"--controller {class_path if robot_id is None else f'{robot_id}={class_path}'!r}"
        if not _CLASS_PATH.match(class_path):
            raise ScenarioError(f"{where}: {_not_a_class_path(class_path)}")
        if robot_id is not None and not 1 <= robot_id <= self.n:
            raise ScenarioError(f"{where}: no robot {robot_id} (the scenario has 1..{self.n})")
        return replace(self, controller=self.controller.with_law(class_path, robot_id))

    def with_duration(self, duration_s: float) -> Scenario:
        if not (duration_s > 0 and math.isfinite(duration_s)):
            raise ScenarioError(f"--duration {duration_s}: must be a positive number of seconds")
        return replace(self, duration_s=duration_s)

    # -- (de)serialisation in the TOML schema ----------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        c = self.control
        control: dict[str, Any] = {
            "tau_chain": c.tau_chain,
            "tau_target": c.tau_target,
            "delta": c.delta,
            "repulsion_distance_m": c.repulsion_distance_m,
            "formation_norm": c.formation_norm,
            "formation": c.formation,
            "heading": c.heading,
            "omega_rad_s": c.omega_rad_s,
            "osc_gain": c.osc_gain,
            "osc_center_rad": c.osc_center_rad,
            "osc_amplitude_rad": c.osc_amplitude_rad,
            "osc_decay_gain": c.osc_decay_gain,
        }
        if c.fixed_formation_vectors:
            control["fixed_formation_vectors"] = [list(v) for v in c.fixed_formation_vectors]
        b = self.body
        extra: dict[str, Any] = {}
        if not self.controller.is_builtin:
            extra["controller"] = self.controller.to_dict()
        if not self.faults.empty:
            extra["faults"] = self.faults.to_dict()
        return {
            "name": self.name,
            "description": self.description,
            "dt_s": self.dt_s,
            "duration_s": self.duration_s,
            "command_timeout_s": self.command_timeout_s,
            "command_hold_s": self.command_hold_s,
            "observation_timeout_s": self.observation_timeout_s,
            "target": {
                "x": self.target.x,
                "y": self.target.y,
                "vx_mps": self.target.vx_mps,
                "vy_mps": self.target.vy_mps,
            },
            "robots": {"start": [[r.x, r.y, r.theta] for r in self.robots]},
            "obstacles": [{"x": o.x, "y": o.y, "radius_m": o.radius_m} for o in self.obstacles],
            "control": control,
            "body": {
                "wheel_radius_m": b.wheel_radius_m,
                "half_wheelbase_m": b.half_wheelbase_m,
                "radius_m": b.radius_m,
                "sensing_range_m": b.sensing_range_m,
            },
            **extra,
        }

    def to_toml(self) -> str:
        return _dumps_toml(self.to_dict())

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


# -- validation of the TOML schema ----------------------------------------------------------


def _fields(table: Any, where: str, source: str) -> Fields:
    return Fields(table, where, source, ScenarioError)


def _vectors(value: Any, fields: Fields, key: str, width: int) -> list[tuple[float, ...]]:
    if not isinstance(value, list):
        raise fields.fail(key, f"expected a list of [{'x, y' if width == 2 else 'x, y, theta'}]")
    out = []
    for k, item in enumerate(value):
        ok = (
            isinstance(item, list)
            and len(item) == width
            and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                for c in item
            )
        )
        if not ok:
            raise fields.fail(f"{key}[{k}]", f"expected {width} finite numbers, got {item!r}")
        out.append(tuple(float(c) for c in item))
    return out


def scenario_from_dict(data: dict[str, Any], source: str) -> Scenario:
    """Build a Scenario from the TOML schema, or raise ScenarioError naming the bad field."""
    top = _fields(data, "", source)
    name = top.text("name")
    description = top.text("description", "")
    dt_s = top.number("dt_s", 0.005, positive=True)
    duration_s = top.number("duration_s", 30.0, positive=True)
    command_timeout_s = top.number("command_timeout_s", 1.0, positive=True)
    command_hold_s = top.number("command_hold_s", 0.5, positive=True)
    observation_timeout_s = top.number("observation_timeout_s", 0.25, positive=True)
    t = top.table_of("target")
    target = Target(t.number("x"), t.number("y"), t.number("vx_mps", 0.0), t.number("vy_mps", 0.0))
    t.finish()
    robots = _robots_from(top.table_of("robots"), target, source)
    obstacles = []
    for o in top.tables("obstacles"):
        obstacles.append(
            Obstacle(o.number("x"), o.number("y"), o.number("radius_m", positive=True))
        )
        o.finish()
    control = _control_from(top.table_of("control"), len(robots))
    controller = _controller_from(top.table_of("controller"), len(robots))
    body = _body_from(top.table_of("body"))
    faults = FaultPlan()
    if top.has("faults"):
        try:
            faults = plan_from_dict(top.raw("faults"), source)
            faults.check_robots(len(robots), source)
        except FaultPlanError as exc:
            raise ScenarioError(str(exc)) from None
    top.finish()
    if duration_s < dt_s:
        raise ScenarioError(f"{source}: duration_s: shorter than one step dt_s = {dt_s}")
    return Scenario(
        name=name,
        description=description,
        robots=robots,
        target=target,
        obstacles=tuple(obstacles),
        control=control,
        controller=controller,
        body=body,
        dt_s=dt_s,
        duration_s=duration_s,
        command_timeout_s=command_timeout_s,
        command_hold_s=command_hold_s,
        observation_timeout_s=observation_timeout_s,
        faults=faults,
    )


def _robots_from(r: Fields, target: Target, source: str) -> tuple[RobotStart, ...]:
    """``[robots]``: explicit starts, or ``n`` robots on a line facing TARGET's side."""
    if r.has("start"):
        starts = _vectors(r.raw("start"), r, "start", 3)
        robots = tuple(RobotStart(*s) for s in starts)
    else:
        count = r.number("n", 8.0, positive=True)
        if count != int(count) or count < 2:
            raise r.fail("n", f"must be an integer >= 2, got {count}")
        robots = start_line(
            int(count), target.x, r.number("line_y", 5.0), r.number("theta", -math.pi / 2)
        )
    r.finish()
    if len(robots) < 2:
        raise ScenarioError(f"{source}: robots.start: the chain needs at least 2 robots")
    return robots


def _control_from(c: Fields, n: int) -> Control:
    """``[control]``: the gains and rules, each defaulting to fig7's."""
    defaults = Control()
    formation = c.text("formation", defaults.formation, choices=FORMATION_RULES)
    fixed: tuple[tuple[float, float], ...] = ()
    if c.has("fixed_formation_vectors"):
        fixed = tuple(
            (v[0], v[1])
            for v in _vectors(c.raw("fixed_formation_vectors"), c, "fixed_formation_vectors", 2)
        )
    if formation == "fixed" and len(fixed) != n:
        raise c.fail(
            "fixed_formation_vectors",
            f"formation = 'fixed' needs one vector per robot ({n}), got {len(fixed)}",
        )
    control = Control(
        tau_chain=c.number("tau_chain", defaults.tau_chain, positive=True),
        tau_target=c.number("tau_target", defaults.tau_target, positive=True),
        delta=c.number("delta", defaults.delta, minimum=0.0),
        repulsion_distance_m=c.number(
            "repulsion_distance_m", defaults.repulsion_distance_m, positive=True
        ),
        formation_norm=c.number("formation_norm", defaults.formation_norm, minimum=0.0),
        formation=formation,
        fixed_formation_vectors=fixed,
        heading=c.text("heading", defaults.heading, choices=HEADING_POLICIES),
        omega_rad_s=c.number("omega_rad_s", defaults.omega_rad_s),
        osc_gain=c.number("osc_gain", defaults.osc_gain, positive=True),
        osc_center_rad=c.number("osc_center_rad", defaults.osc_center_rad),
        osc_amplitude_rad=c.number("osc_amplitude_rad", defaults.osc_amplitude_rad, minimum=0.0),
        osc_decay_gain=c.number("osc_decay_gain", defaults.osc_decay_gain, minimum=0.0),
    )
    c.finish()
    return control


def _controller_from(c: Fields, n: int) -> ControllerTable:
    """``[controller]``: ``class = "module:Class"``, ``params``, and ``robots.ID`` overrides."""
    law = _law_from(c, BUILTIN_LAW)
    robots: dict[int, Law] = {}
    overrides = c.table_of("robots")
    for key in list(overrides.table):
        if not key.isdigit() or not 1 <= int(key) <= n:
            raise overrides.fail(key, f"not a robot id 1..{n}")
        robot = overrides.table_of(key)
        robots[int(key)] = _law_from(robot, "")
        robot.finish()
        overrides.used.add(key)
    overrides.finish()
    c.finish()
    return ControllerTable(law, robots)


def _law_from(table: Fields, default_class: str) -> Law:
    class_path = table.text("class", default_class)
    if class_path and not _CLASS_PATH.match(class_path):
        raise table.fail("class", _not_a_class_path(class_path))
    params = table.raw("params") if table.has("params") else {}
    if not isinstance(params, dict):
        raise table.fail("params", f"expected a table, got {params!r}")
    for key, value in params.items():
        if not _param_ok(value):
            raise table.fail(
                f"params.{key}",
                f"expected a finite number, boolean, string or array of them, got {value!r}",
            )
    return Law(class_path, dict(params))


def _param_ok(value: Any) -> bool:
    if isinstance(value, list):
        return all(_param_ok(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return isinstance(value, (bool, int, str))


def _not_a_class_path(text: str) -> str:
    return f"{text!r} is not a module:Class path like my_laws.greedy:GoToTarget"


def _body_from(b: Fields) -> Body:
    """``[body]``: wheel and body geometry and the sensing range."""
    body_defaults = Body()
    body = Body(
        wheel_radius_m=b.number("wheel_radius_m", body_defaults.wheel_radius_m, positive=True),
        half_wheelbase_m=b.number(
            "half_wheelbase_m", body_defaults.half_wheelbase_m, positive=True
        ),
        radius_m=b.number("radius_m", body_defaults.radius_m, positive=True),
        sensing_range_m=b.number("sensing_range_m", body_defaults.sensing_range_m, positive=True),
    )
    b.finish()
    return body


def start_line(
    n: int, center_x: float, y: float, theta: float, spacing_m: float = 0.5
) -> tuple[RobotStart, ...]:
    """n robots on y, ``spacing_m`` apart, centred on ``center_x``, all heading ``theta``."""
    x0 = center_x - spacing_m * (n - 1) / 2.0
    return tuple(RobotStart(x0 + spacing_m * k, y, theta) for k in range(n))


# -- the paper's scenarios (docs/MODEL.md §5) ----------------------------------------------

FIG14_FORMATION_VECTORS = (
    (-2.2, -1.6),
    (-1.0, 0.8),
    (-0.6, 1.6),
    (-0.2, 4.0),
    (0.2, 4.0),
    (0.6, 1.6),
    (1.0, 0.8),
    (2.2, -1.6),
)


def _paper(
    name: str,
    description: str,
    *,
    target: Target = Target(3.0, 2.0),
    obstacles: tuple[Obstacle, ...] = (),
    heading: str = "ccw",
    fixed: tuple[tuple[float, float], ...] = (),
) -> Scenario:
    control = Control(
        heading=heading, formation="fixed" if fixed else "reactive", fixed_formation_vectors=fixed
    )
    return Scenario(
        name=name,
        description=description,
        robots=start_line(8, 3.0, 5.0, -math.pi / 2),
        target=target,
        obstacles=obstacles,
        control=control,
    )


BUILTIN: dict[str, Scenario] = {
    s.name: s
    for s in (
        _paper("fig7", "static TARGET, robots rotate counter-clockwise (Fig. 7)"),
        _paper("fig8", "static TARGET, robots rotate clockwise (Fig. 8)", heading="cw"),
        _paper("fig9", "static TARGET, robots oscillate their heading (Fig. 9)", heading="osc"),
        _paper(
            "fig10", "static TARGET, oscillation decays with |v~| (Fig. 10)", heading="osc_decay"
        ),
        _paper(
            "fig11",
            "TARGET moves at (-0.1, -0.05) m/s from (4.5, 3.2) (Fig. 11)",
            target=Target(4.5, 3.2, -0.1, -0.05),
        ),
        _paper(
            "fig12",
            "one obstacle hides TARGET from R1 and R2 at the start (Fig. 12)",
            obstacles=(Obstacle(2.0, 3.5, 0.5),),
        ),
        _paper(
            "fig13",
            "the troop passes between two obstacles (Fig. 13)",
            target=Target(3.0, 1.5),
            obstacles=(Obstacle(1.5, 4.0, 0.5), Obstacle(4.5, 4.0, 0.5)),
        ),
        _paper(
            "fig14",
            "fixed formation vectors make a triangle (Fig. 14)",
            fixed=FIG14_FORMATION_VECTORS,
        ),
    )
}

# The paper's reported final state for fig7 (eqs. 25-27), R1..R8, static frame.
PAPER_FIG7_FORMATION_X = (-0.86, -2.87, -1.99, -0.79, 0.49, 1.75, 2.77, 1.15)
PAPER_FIG7_FORMATION_Y = (-2.87, 0.86, 2.24, 2.89, 2.96, 2.43, 1.15, -2.77)
PAPER_FIG7_RELATIVE_X = (-0.69, -0.81, -0.63, -0.27, 0.17, 0.56, 0.79, 0.72)
PAPER_FIG7_RELATIVE_Y = (-0.32, 0.24, 0.71, 0.97, 0.99, 0.77, 0.33, -0.25)


def _dumps_toml(data: Mapping[str, Any]) -> str:
    """``data`` as a TOML document. tomli_w is imported here, not with the module: a robot
    reads its scenario and never writes one."""
    import tomli_w

    return tomli_w.dumps(data)


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or a TOML (or JSON) file by path."""
    if name_or_path in BUILTIN:
        return BUILTIN[name_or_path]
    path = Path(name_or_path)
    if not path.exists():
        known = ", ".join(BUILTIN)
        raise ScenarioError(f"scenario {name_or_path!r}: no such built-in ({known}) or file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read: {exc}") from None
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ScenarioError(
            f"{path}: not valid {'JSON' if path.suffix == '.json' else 'TOML'}: {exc}"
        ) from None
    return scenario_from_dict(data, str(path))


def scenario_from_toml(text: str, source: str) -> Scenario:
    """A scenario from TOML text (e.g. the one the world serves on the bus)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    return scenario_from_dict(data, source)


# -- overrides: one field of a scenario set by its dotted path ---------------------------------

ROBOT_COUNT_PATHS = ("n", "robots.n")
"""Paths that set the number of robots: n on the scenario's start line, 0.5 m apart."""


def with_overrides(
    scenario: Scenario, overrides: Mapping[str, Any], source: str = "override"
) -> Scenario:
    """``scenario`` with each field named by its dotted path in its TOML form set to the value
    (``control.tau_chain``, ``body.sensing_range_m``, ``duration_s``, ``obstacles.0.radius_m``,
    ``n`` or ``robots.n``), every value checked as in a scenario file: a bad path or value raises
    ScenarioError naming ``source`` and the field."""
    if not overrides:
        return scenario
    data = scenario.to_dict()
    for path, value in overrides.items():
        if path in ROBOT_COUNT_PATHS:
            first = scenario.robots[0]
            data["robots"] = {"n": value, "line_y": first.y, "theta": first.theta}
        else:
            set_dotted(data, path, value, source)
    return scenario_from_dict(data, source)


def set_dotted(data: dict[str, Any], path: str, value: Any, source: str) -> None:
    """Set ``data[a][b][c] = value`` for path ``a.b.c`` (a number indexes an array), making
    missing tables on the way; whether the field exists is left to the schema's check."""
    parts = path.split(".")
    if not all(parts):
        raise ScenarioError(f"{source}: {path!r}: not a dotted field path like control.tau_chain")
    node: Any = data
    for depth, part in enumerate(parts):
        where = ".".join(parts[: depth + 1])
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(
                    f"{source}: {where}: no such element (the array has {len(node)})"
                )
            key: Any = int(part)
        elif isinstance(node, dict):
            key = part
            if not last:
                node.setdefault(key, {})
        else:
            raise ScenarioError(f"{source}: {'.'.join(parts[:depth])}: is a value, not a table")
        if last:
            node[key] = value
        else:
            node = node[key]


def parse_value(text: str) -> Any:
    """A value written on the command line: a TOML literal (``1.5``, ``9``, ``true``,
    ``[1, 2]``), else the text itself (``ccw``)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def parse_values(text: str) -> list[Any]:
    """Comma-separated values (``1.5,2,4`` or ``ccw,cw``), each as :func:`parse_value`."""
    try:
        values: list[Any] = tomllib.loads(f"v = [{text}]")["v"]
    except tomllib.TOMLDecodeError:
        values = [parse_value(v) for v in text.split(",") if v.strip()]
    return values


# -- a scenario as a file to read and edit -----------------------------------------------------

FIELD_NOTES = {
    "dt_s": "simulation step, s",
    "duration_s": "simulated time of the run, s",
    "command_timeout_s": "lockstep: wait (wall s), then hold the last command",
    "command_hold_s": "stop a robot on a command older than this, sim s",
    "observation_timeout_s": "real time: stop after no observation this long, s",
    "obstacles": "none; add [[obstacles]] tables: x, y, radius_m (m)",
    "target.x": "m",
    "target.y": "m",
    "target.vx_mps": "velocity, m/s",
    "target.vy_mps": "m/s",
    "obstacles.x": "centre, m",
    "obstacles.y": "m",
    "obstacles.radius_m": "m",
    "control.tau_chain": "chain attraction tau_ij, 1/s",
    "control.tau_target": "TARGET attraction tau, 1/s",
    "control.delta": "repulsion coefficient delta, 1/s",
    "control.repulsion_distance_m": "repulsion distance D, m",
    "control.formation_norm": "|d| of reactive formation vectors, m/s",
    "control.formation": f"{' or '.join(FORMATION_RULES)}",
    "control.heading": f"{', '.join(HEADING_POLICIES)}",
    "control.omega_rad_s": "omega of ccw, cw and osc, rad/s",
    "control.osc_gain": "k of osc, 1/s",
    "control.osc_center_rad": "theta_0 of osc, rad",
    "control.osc_amplitude_rad": "A_0 of osc, rad",
    "control.osc_decay_gain": "g of osc_decay, A = min(pi, g |v~|), rad s/m",
    "body.wheel_radius_m": "R, m",
    "body.half_wheelbase_m": "W, half the wheel distance, m",
    "body.radius_m": "drawn only, m",
    "body.sensing_range_m": "robots this close sense each other, m",
}
"""What each field of the TOML form means, with its unit (docs/MODEL.md has the equations)."""

TABLE_NOTES = {
    "target": "TARGET, static frame",
    "robots": "starts, static frame; or n, line_y, theta: a line 0.5 m apart",
    "obstacles": "a disc obstacle, static frame",
    "control": "the law: eq. (1)'s gains, formation and heading (docs/MODEL.md §2)",
    "controller": "the control law each robot runs (README: Write your own controller)",
    "body": "geometry and sensing; R and W cancel out of the motion",
    "faults": "the fault plan (README: Fault injection)",
}
ROW_NOTES = {
    "robots.start": "per robot: [x (m), y (m), theta (rad)]",
    "control.fixed_formation_vectors": "per robot: [x, y] (m/s), static frame",
}
NOTE_COLUMN = 34


def commented_toml(scenario: Scenario) -> str:
    """The scenario as a TOML file for a person: every field with its meaning and unit, one
    robot per line. Loads back to the same scenario."""
    data = scenario.to_dict()
    lines = [f"# {scenario.name}: {scenario.description}", "# swarm up --scenario THIS_FILE.toml"]
    lines += ["", *_commented_fields(_scalars(data), "")]
    for key, value in data.items():
        if key in ("faults", "controller"):  # nested tables: TOML's own layout
            lines += ["", f"# {TABLE_NOTES[key]}", _dumps_toml({key: value}).strip()]
        elif isinstance(value, dict):
            lines += ["", *_note_line(TABLE_NOTES.get(key)), f"[{key}]"]
            lines += _commented_fields(value, key)
        elif isinstance(value, list) and all(isinstance(item, dict) for item in value):
            for item in value:
                lines += ["", *_note_line(TABLE_NOTES.get(key)), f"[[{key}]]"]
                lines += _commented_fields(item, key)
    return "\n".join(lines) + "\n"


def _scalars(table: Mapping[str, Any]) -> dict[str, Any]:
    return {
        k: v
        for k, v in table.items()
        if not isinstance(v, dict)
        and not (isinstance(v, list) and v and all(isinstance(i, dict) for i in v))
    }


def _commented_fields(table: Mapping[str, Any], where: str) -> list[str]:
    lines = []
    for key, value in _scalars(table).items():
        path = f"{where}.{key}" if where else key
        rows = isinstance(value, list) and value and all(isinstance(v, list) for v in value)
        if rows:  # one robot per line
            lines += [*_note_line(ROW_NOTES.get(path)), f"{key} = ["]
            lines += [
                _noted(f"    {toml_inline(row)},", f"R{k}") for k, row in enumerate(value, start=1)
            ]
            lines.append("]")
        else:
            lines.append(_noted(f"{key} = {toml_inline(value)}", FIELD_NOTES.get(path)))
    return lines


def _note_line(note: str | None) -> list[str]:
    return [f"# {note}"] if note else []


def _noted(text: str, note: str | None) -> str:
    return f"{text.ljust(NOTE_COLUMN - 1)} # {note}" if note else text


def toml_inline(value: Any) -> str:
    """One TOML value on one line (arrays and tables inline)."""
    if isinstance(value, list):
        return "[" + ", ".join(toml_inline(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_inline(v)}" for k, v in value.items()) + " }"
    return _dumps_toml({"v": value})[4:].strip()
