"""The one codec of every bus message: field types, the header, encode, decode and validation.

swarm/protocol/messages.py declares each message as a frozen dataclass whose fields carry a
:class:`Wire` in their metadata (type, unit, meaning); everything here works from those
declarations, so a field is written once. A message on the wire is a msgpack map: the format
version ``v``, the :data:`HEADER` fields, then the declared fields in declaration order.
Decoding raises :class:`MessageError` naming the field on anything else (not msgpack, wrong
version, wrong type, NaN or infinite number, out of a declared range).
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, ClassVar, NamedTuple, Protocol, Self, TypeVar

import msgpack

from swarm.errors import MessageError

FORMAT_VERSION = 2

Header = Mapping[str, Any]
"""The header values of the message being decoded, for nested maps that share them."""


class Named(StrEnum):
    """A name that goes on the wire, with what it means (for the JSON Schemas and the docs);
    an enumeration's members are the values a field may take."""

    meaning: str

    def __new__(cls, value: str, meaning: str) -> Self:
        member = str.__new__(cls, value)
        member._value_ = value
        member.meaning = meaning
        return member


class WireType(Protocol):
    """How one field's value goes on the wire and comes back, checked."""

    @property
    def doc(self) -> str:
        """The type as docs/PROTOCOL.md's tables spell it."""
        ...

    def encode(self, value: Any) -> Any: ...

    def decode(self, raw: Any, where: str, header: Header) -> Any: ...


def as_is(value: Any) -> Any:
    """The encoding of a value that goes on the wire as it is (the codec skips the call)."""
    return value


def _type_name(raw: Any) -> str:
    return type(raw).__name__


def _is_number(raw: Any) -> bool:
    """An int or a float, not a bool (msgpack gives exactly these types)."""
    kind = type(raw)
    return kind is float or kind is int


def _check_minimum(value: float, minimum: float | None, where: str) -> None:
    if minimum is not None and value < minimum:
        raise MessageError(f"{where}: {value!r} is below the minimum {minimum!r}")


@dataclass(frozen=True)
class Integer:
    minimum: int | None = None
    doc: str = "int"

    encode = staticmethod(as_is)

    def decode(self, raw: Any, where: str, header: Header) -> int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise MessageError(f"{where}: expected an integer, got {_type_name(raw)}")
        _check_minimum(raw, self.minimum, where)
        return raw


@dataclass(frozen=True)
class Number:
    """A finite float; an int on the wire is read as its float (and a Python int is sent as
    it is, as msgpack always did)."""

    minimum: float | None = None
    doc: str = "float"

    encode = staticmethod(as_is)

    def decode(self, raw: Any, where: str, header: Header) -> float:
        if not _is_number(raw):
            raise MessageError(f"{where}: expected a number, got {_type_name(raw)}")
        if not math.isfinite(raw):
            raise MessageError(f"{where}: not finite ({raw})")
        _check_minimum(raw, self.minimum, where)
        return float(raw)


@dataclass(frozen=True)
class Exactly:
    """A value of one msgpack type, as it is: :data:`BOOLEAN`, :data:`BYTES`."""

    py_type: type
    doc: str
    noun: str

    encode = staticmethod(as_is)

    def decode(self, raw: Any, where: str, header: Header) -> Any:
        if not isinstance(raw, self.py_type):
            raise MessageError(f"{where}: expected {self.noun}, got {_type_name(raw)}")
        return raw


BOOLEAN = Exactly(bool, "bool", "a boolean")
BYTES = Exactly(bytes, "bytes", "bytes")


@dataclass(frozen=True)
class Text:
    """A string, one of ``choices`` when they are given."""

    choices: tuple[str, ...] = ()
    doc: str = "string"

    encode = staticmethod(as_is)

    def decode(self, raw: Any, where: str, header: Header) -> str:
        if not isinstance(raw, str):
            raise MessageError(f"{where}: expected a string, got {_type_name(raw)}")
        if self.choices and raw not in self.choices:
            raise MessageError(f"{where}: {raw!r} is not one of {', '.join(self.choices)}")
        return raw


@dataclass(frozen=True)
class Pair:
    """Two finite numbers as a msgpack array ``[a, b]``; ``labels`` name them (for the docs
    and for JSON, which shows them as an object)."""

    labels: tuple[str, str] = ("x", "y")

    @property
    def doc(self) -> str:
        return f"[{', '.join(self.labels)}]"

    def encode(self, value: tuple[float, float]) -> list[float]:
        return list(value)

    def decode(self, raw: Any, where: str, header: Header) -> tuple[float, float]:
        if not isinstance(raw, (list, tuple)) or len(raw) != 2:
            raise MessageError(f"{where}: expected {self.doc}")
        a, b = raw
        if not (_is_number(a) and _is_number(b) and math.isfinite(a) and math.isfinite(b)):
            raise MessageError(f"{where}: expected two finite numbers")
        return (float(a), float(b))


@dataclass(frozen=True)
class PairInMap:
    """Two finite numbers as two entries of a map, under ``labels`` (a part of a :class:`Wire`
    whose ``into`` names the map)."""

    labels: tuple[str, str]

    @property
    def doc(self) -> str:
        return ", ".join(self.labels)

    def encode(self, value: tuple[float, float]) -> dict[str, float]:
        return dict(zip(self.labels, value, strict=True))

    def decode(self, raw: Any, where: str, header: Header) -> tuple[float, float]:
        a, b = (
            Number().decode(raw.get(label), f"{where}.{label}", header) for label in self.labels
        )
        return (a, b)


@dataclass(frozen=True)
class Nullable:
    """``inner`` or nil (a missing entry reads as nil too)."""

    inner: WireType

    @property
    def doc(self) -> str:
        return f"{self.inner.doc} or nil"

    def encode(self, value: Any) -> Any:
        return None if value is None else self.inner.encode(value)

    def decode(self, raw: Any, where: str, header: Header) -> Any:
        return None if raw is None else self.inner.decode(raw, where, header)


@dataclass(frozen=True)
class ListOf:
    item: WireType

    @property
    def doc(self) -> str:
        return f"[{self.item.doc}, …]"

    def encode(self, value: list[Any]) -> list[Any]:
        encode = self.item.encode
        return list(value) if encode is as_is else list(map(encode, value))

    def decode(self, raw: Any, where: str, header: Header) -> list[Any]:
        if not isinstance(raw, list):
            raise MessageError(f"{where}: expected a list of {self.item.doc}")
        decode = self.item.decode
        return [decode(v, f"{where}[{k}]", header) for k, v in enumerate(raw)]


@dataclass(frozen=True)
class RobotPayload:
    """A message carried for robot i: ``[i, payload]``, the payload exactly as on the bus."""

    doc: str = "[i, bytes]"

    def encode(self, value: tuple[int, bytes]) -> list[Any]:
        return list(value)

    def decode(self, raw: Any, where: str, header: Header) -> tuple[int, bytes]:
        if (
            not isinstance(raw, list)
            or len(raw) != 2
            or isinstance(raw[0], bool)
            or not isinstance(raw[0], int)
            or raw[0] < 1
            or not isinstance(raw[1], bytes)
        ):
            raise MessageError(f"{where}: expected [robot id >= 1, payload bytes]")
        return (raw[0], raw[1])


@dataclass(frozen=True)
class Counts:
    """Named running totals, a map string → int; ``names`` are the ones defined today (a
    reader keeps names it does not know)."""

    names: tuple[Named, ...]
    doc: str = "map string → int"

    encode = staticmethod(as_is)

    def decode(self, raw: Any, where: str, header: Header) -> dict[str, int]:
        if not isinstance(raw, dict) or not all(
            isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool)
            for k, v in raw.items()
        ):
            raise MessageError(f"{where}: expected a map of string to integer")
        return dict(raw)


@dataclass(frozen=True)
class Record:
    """A nested map declared as a dataclass of its own (a robot's pose, a fault item); one
    that has header fields (telemetry) takes them from the message it rides in."""

    cls: type[Any]

    @property
    def doc(self) -> str:
        return str(self.cls.__name__)

    def encode(self, value: Any) -> dict[str, Any]:
        return encode_fields(value)

    def decode(self, raw: Any, where: str, header: Header) -> Any:
        if not isinstance(raw, dict):
            raise MessageError(f"{where}: expected a map")
        shared = {name: header[name] for name in header_fields_of(self.cls)}
        return self.cls(**shared, **decode_fields(self.cls, raw, where, header))


@dataclass(frozen=True)
class Wire:
    """One declared field: its type, unit and meaning (docs/PROTOCOL.md's columns).

    ``key`` is its name on the wire when that is not the attribute's; ``into`` names the map
    it is one part of (a :class:`PairInMap`); ``optional`` lets it be missing on the wire, read
    as the attribute's default."""

    type: WireType
    meaning: str
    unit: str = ""
    key: str = ""
    into: str = ""
    optional: bool = False


def wire(
    type: WireType,
    meaning: str,
    unit: str = "",
    *,
    key: str = "",
    into: str = "",
    optional: bool = False,
) -> dict[str, Wire]:
    """The ``metadata`` of a dataclass field that goes on the wire."""
    return {"wire": Wire(type, meaning, unit, key, into, optional)}


WALL_NS = "wall_ns"
"""The header field that stamps the send time; readers peek at it in any payload."""

HEADER: dict[str, Wire] = {
    "seq": Wire(Integer(), "per-publisher sequence number, from 1"),
    "step": Wire(Integer(), "lockstep step the message belongs to"),
    "t_s": Wire(Number(), "simulated time of that step", "s"),
    WALL_NS: Wire(
        Integer(), "sender's wall clock at send (ns since the Unix epoch); latency only", "ns"
    ),
}
"""The fields every message starts with, after ``v``; a message's dataclass names them as
plain attributes, without a :class:`Wire`."""

_header_values = operator.attrgetter(*HEADER)

VERSION = Wire(
    Integer(),
    f"format version, currently {FORMAT_VERSION}; a receiver rejects any other",
    key="v",
)


class Slot(NamedTuple):
    """A declared field of a dataclass, as the codec walks it (its type's methods bound once,
    as every message on the bus goes through here)."""

    attr: str
    key: str
    wire: Wire
    encode: Callable[[Any], Any]
    decode: Callable[[Any, str, Header], Any]


_SLOTS: dict[type[Any], tuple[Slot, ...]] = {}
_HEADER_FIELDS: dict[type[Any], tuple[str, ...]] = {}


def slots_of(cls: type[Any]) -> tuple[Slot, ...]:
    """The declared fields of ``cls``, in declaration order (the order on the wire)."""
    found = _SLOTS.get(cls)
    if found is None:
        found = _SLOTS[cls] = tuple(
            Slot(
                f.name,
                f.metadata["wire"].into or f.metadata["wire"].key or f.name,
                f.metadata["wire"],
                f.metadata["wire"].type.encode,
                f.metadata["wire"].type.decode,
            )
            for f in dataclasses.fields(cls)
            if "wire" in f.metadata
        )
    return found


def header_fields_of(cls: type[Any]) -> tuple[str, ...]:
    """The header fields ``cls`` names; any other field without a :class:`Wire` is a mistake."""
    found = _HEADER_FIELDS.get(cls)
    if found is None:
        plain = tuple(f.name for f in dataclasses.fields(cls) if "wire" not in f.metadata)
        strays = [name for name in plain if name not in HEADER]
        if strays:
            raise TypeError(f"{cls.__name__}: fields {strays} have no wire declaration")
        found = _HEADER_FIELDS[cls] = plain
    return found


def encode_fields(value: Any) -> dict[str, Any]:
    """The declared fields of ``value`` as the map that goes on the wire."""
    out: dict[str, Any] = {}
    for attr, key, spec, encode, _ in slots_of(type(value)):
        if encode is as_is:
            out[key] = getattr(value, attr)
        elif spec.into:
            out.setdefault(key, {}).update(encode(getattr(value, attr)))
        else:
            out[key] = encode(getattr(value, attr))
    return out


def decode_fields(
    cls: type[Any], obj: dict[str, Any], where: str, header: Header
) -> dict[str, Any]:
    """The declared fields of ``cls`` read and checked from ``obj``, by attribute name."""
    out: dict[str, Any] = {}
    for attr, key, spec, _, decode in slots_of(cls):
        raw = obj.get(key)
        if raw is None and spec.optional and key not in obj:
            continue  # the attribute's default
        if spec.into and not isinstance(raw, dict):
            raise MessageError(f"{where}.{key}: expected a map")
        out[attr] = decode(raw, f"{where}.{key}", header)
    return out


class Message:
    """A top-level bus message: its dataclass declares the fields after the header; ``KIND``
    names it in errors (its key, relative to the run)."""

    __slots__ = ()
    KIND: ClassVar[str]

    def encode(self) -> bytes:
        obj: dict[str, Any] = {VERSION.key: FORMAT_VERSION}
        obj.update(zip(HEADER, _header_values(self), strict=True))
        obj.update(encode_fields(self))
        return msgpack.packb(obj, use_bin_type=True)  # type: ignore[no-any-return]


M = TypeVar("M", bound=Message)


def unpack_map(payload: bytes, kind: str) -> dict[str, Any]:
    """A payload's msgpack map, whatever it holds."""
    try:
        obj = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise MessageError(f"{kind}: not msgpack ({type(exc).__name__})") from None
    if not isinstance(obj, dict):
        raise MessageError(f"{kind}: expected a map, got {_type_name(obj)}")
    return obj


def unpack(payload: bytes, kind: str) -> dict[str, Any]:
    """A payload's map, once its format version is checked: the one place ``v`` is read."""
    obj = unpack_map(payload, kind)
    version = obj.get(VERSION.key)
    if isinstance(version, bool) or not isinstance(version, int) or version != FORMAT_VERSION:
        raise MessageError(f"{kind}: format version {version!r}, expected {FORMAT_VERSION}")
    return obj


def decode_map(cls: type[M], obj: dict[str, Any]) -> M:
    """A message of class ``cls`` from its unpacked map (see :func:`unpack`), every field
    checked."""
    kind = cls.KIND
    header = {
        name: spec.type.decode(obj.get(name), f"{kind}.{name}", {}) for name, spec in HEADER.items()
    }
    return cls(**header, **decode_fields(cls, obj, kind, header))


def decode_message(cls: type[M], payload: bytes) -> M:
    """A message of class ``cls`` from its payload, every field checked."""
    return decode_map(cls, unpack(payload, cls.KIND))
