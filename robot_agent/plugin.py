"""Loading a robot's control law by its ``module:Class`` path, and holding it to the interface
of swarm/protocol/controller.py: whatever a plug-in does wrong becomes one :class:`LawFailure`
whose message says what, never an exception that takes the robot down."""

from __future__ import annotations

import importlib
import math
from typing import Any

from swarm.errors import SwarmError
from swarm.protocol.controller import ControlLaw, Decision, Sensed, Setup


class LawFailure(SwarmError):
    """A law that cannot be loaded, raised, or returned something that is not a Decision."""


def load_law(setup: Setup) -> ControlLaw:
    """The law ``setup.class_path`` names, built for this robot; LawFailure if it cannot be."""
    module_name, _, attribute = setup.class_path.partition(":")
    try:
        found: Any = importlib.import_module(module_name)
        for part in attribute.split("."):
            found = getattr(found, part)
    except Exception as exc:  # a plug-in's import may raise anything
        raise LawFailure(f"cannot import: {_said(exc)}") from None
    try:
        law = found(setup)
    except Exception as exc:
        raise LawFailure(f"raised while starting: {_said(exc)}") from None
    if not callable(getattr(law, "step", None)):
        raise LawFailure(f"built a {type(law).__name__}, which has no step(sensed) method")
    return law  # type: ignore[no-any-return]


def decide(law: ControlLaw, sensed: Sensed) -> Decision:
    """The law's decision for one step, checked: two finite wheel speeds and finite telemetry."""
    try:
        decision: Any = law.step(sensed)
    except Exception as exc:
        raise LawFailure(f"raised at step {sensed.observation.step}: {_said(exc)}") from None
    if not isinstance(decision, Decision):
        raise LawFailure(
            f"returned a {type(decision).__name__} at step {sensed.observation.step}, "
            "not a swarm.protocol.controller.Decision"
        )
    if _plain(decision):
        return decision
    problem = _bad_value(decision)
    if problem:
        raise LawFailure(f"returned {problem} at step {sensed.observation.step}")
    (vx, vy), (fx, fy) = decision.v_desired, decision.formation
    return Decision(  # plain floats and tuples, as the wire wants them
        float(decision.phi1_dot_rad_s),
        float(decision.phi2_dot_rad_s),
        (float(vx), float(vy)),
        (float(fx), float(fy)),
        float(decision.theta_dot_rad_s),
    )


def _plain(decision: Decision) -> bool:
    """Whether it is already what the wire wants: finite floats, pairs as tuples (the cheap
    check every step of a well-behaved law takes)."""
    v, f = decision.v_desired, decision.formation
    if type(v) is not tuple or type(f) is not tuple or len(v) != 2 or len(f) != 2:
        return False
    values = (decision.phi1_dot_rad_s, decision.phi2_dot_rad_s, decision.theta_dot_rad_s, *v, *f)
    return all(type(x) is float for x in values) and all(map(math.isfinite, values))


def _bad_value(decision: Decision) -> str | None:
    numbers = {
        "phi1_dot_rad_s": decision.phi1_dot_rad_s,
        "phi2_dot_rad_s": decision.phi2_dot_rad_s,
        "theta_dot_rad_s": decision.theta_dot_rad_s,
    }
    for name in ("v_desired", "formation"):
        pair = getattr(decision, name)
        if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
            return f"{name} = {pair!r}, not a pair (x, y)"
        numbers[f"{name}.x"], numbers[f"{name}.y"] = pair
    for name, value in numbers.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{name} = {value!r}, not a number"
        if not math.isfinite(value):
            return f"{name} = {value!r}"
    return None


def _said(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__
