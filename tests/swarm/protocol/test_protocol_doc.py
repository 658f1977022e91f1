"""docs/PROTOCOL.md's tables and the message declarations say the same: every message's fields
(name, type, unit, in wire order), the envelope, and every enumeration (event kinds, counts,
roles, fault actions). A field, kind or count added to the code alone fails here."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

import pytest

from swarm.protocol import messages
from swarm.protocol.wire import HEADER, VERSION, Message, Named, PairInMap, Wire, slots_of

PROTOCOL_MD = Path(__file__).resolve().parents[3] / "docs" / "PROTOCOL.md"

Row = tuple[str, ...]

RECORDS: tuple[type[Any], ...] = (
    messages.Observation,
    messages.Command,
    messages.Telemetry,
    messages.WorldStep,
    messages.WorldState,
    messages.RobotPose,
    messages.WorldEvent,
    messages.FaultReport,
    messages.FaultItem,
    messages.LogLine,
)
ENUMERATIONS: dict[str, type[Named]] = {
    "Roles": messages.Role,
    "Event kinds": messages.EventKind,
    "Counts": messages.Count,
    "Fault actions": messages.FaultAction,
    "Log levels": messages.LogLevel,
}
ENVELOPE = "Messages"


def tables(markdown: str) -> dict[str, list[Row]]:
    """The first table under each heading, by the heading's title (the text before any
    parenthesis or comma): its rows after the header and separator, cells without backticks."""
    out: dict[str, list[Row]] = {}
    title, rows = "", None
    for line in [*markdown.splitlines(), ""]:
        heading = re.match(r"#+\s+(.*)", line)
        if heading:
            title = re.split(r"\s*[(,]", heading.group(1))[0].strip()
        elif line.startswith("|") and title not in out:
            rows = [] if rows is None else rows
            rows.append(tuple(c.strip().replace("`", "") for c in line.strip("| ").split("|")))
            continue
        if rows is not None:
            out[title], rows = rows[2:], None
    return out


def _unit(spec: Wire) -> str:
    return spec.unit or "—"


def field_rows(cls: type[Any]) -> list[Row]:
    """(name, type, unit) of each field on the wire, in wire order; the parts of one map
    (WorldState's target) as one row."""
    rows: dict[str, Row] = {}
    for slot in slots_of(cls):
        spec = slot.wire
        if isinstance(spec.type, PairInMap) and slot.key in rows:
            _, doc, unit = rows[slot.key]
            rows[slot.key] = (slot.key, f"{doc[:-1]}, {spec.type.doc}}}", f"{unit}, {spec.unit}")
        elif isinstance(spec.type, PairInMap):
            rows[slot.key] = (slot.key, f"{{{spec.type.doc}}}", _unit(spec))
        else:
            rows[slot.key] = (slot.key, spec.type.doc, _unit(spec))
    return list(rows.values())


def envelope_rows() -> list[Row]:
    envelope = {VERSION.key: VERSION, **HEADER}
    return [(name, spec.type.doc, _unit(spec)) for name, spec in envelope.items()]


def documented() -> dict[str, list[Row]]:
    return tables(PROTOCOL_MD.read_text(encoding="utf-8"))


@pytest.mark.parametrize("cls", RECORDS, ids=lambda c: c.__name__)
def test_each_message_table_lists_its_declared_fields(cls: type[Any]) -> None:
    doc = documented()
    assert cls.__name__ in doc, f"docs/PROTOCOL.md has no table under a heading {cls.__name__}"
    assert [row[:3] for row in doc[cls.__name__]] == field_rows(cls)


def test_the_envelope_table_lists_the_header() -> None:
    assert [row[:3] for row in documented()[ENVELOPE]] == envelope_rows()


@pytest.mark.parametrize("title", ENUMERATIONS)
def test_each_enumeration_table_lists_its_members(title: str) -> None:
    doc = documented()
    assert title in doc, f"docs/PROTOCOL.md has no table under a heading {title}"
    assert [row[0] for row in doc[title]] == [str(m) for m in ENUMERATIONS[title]]


def test_every_message_is_checked_against_the_docs() -> None:
    declared = {
        obj
        for obj in vars(messages).values()
        if isinstance(obj, type) and dataclasses.is_dataclass(obj) and slots_of(obj)
    }
    assert declared == set(RECORDS)
    named = {
        obj for obj in vars(messages).values() if isinstance(obj, type) and issubclass(obj, Named)
    }
    assert named - {Named} == set(ENUMERATIONS.values())


@pytest.mark.parametrize("cls", [c for c in RECORDS if issubclass(c, Message)], ids=str)
def test_a_message_names_exactly_the_header_besides_its_declared_fields(cls: type[Any]) -> None:
    plain = [f.name for f in dataclasses.fields(cls) if "wire" not in f.metadata]
    assert sorted(plain) == sorted(HEADER)
