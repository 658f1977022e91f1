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
import functools
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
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

    def decode(self, raw: Any, header: Header) -> Any:
        """The checked value; raises :class:`FieldError` (located by the caller) if it is not."""
        ...

    def fast(self, raw: str, me: str) -> Fast | None:
        """Source code of the common case, for the compiled decoders: a condition on the
        variable named ``raw`` under which it is valid, and the expression of its value then
        (``me`` names this type in that code). Anything else goes to :meth:`decode`, which
        stays the one definition of what is valid."""
        ...


class Fast(NamedTuple):
    condition: str
    value: str


class FieldError(MessageError):
    """A value that failed its check. It is located from the inside out as it unwinds
    (``.neighbors``, ``[0]``), so a message that decodes builds no location strings."""

    def __init__(self, detail: str, path: str = "") -> None:
        super().__init__(f"{path}: {detail}")
        self.detail, self.path = detail, path

    def within(self, segment: str) -> FieldError:
        return FieldError(self.detail, segment + self.path)


def located(decode: Callable[[Any, Header], Any], raw: Any, key: str, header: Header) -> Any:
    """``decode(raw)``, a failure located at ``.key``."""
    try:
        return decode(raw, header)
    except FieldError as exc:
        raise exc.within(f".{key}") from None


def _fails(decode: Callable[[Any, Header], Any], raw: Any, header: Header) -> bool:
    try:
        decode(raw, header)
    except FieldError:
        return True
    return False


def as_is(value: Any) -> Any:
    """The encoding of a value that goes on the wire as it is (the codec skips the call)."""
    return value


def _type_name(raw: Any) -> str:
    return type(raw).__name__


def _is_number(raw: Any) -> bool:
    """An int or a float, not a bool (msgpack gives exactly these types)."""
    kind = type(raw)
    return kind is float or kind is int


def _finite_float(raw: str) -> str:
    """A condition: ``raw`` is a finite float (inf - inf and nan - nan are nan, never 0)."""
    return f"type({raw}) is float and {raw} - {raw} == 0.0"


def _at_least(raw: str, me: str, minimum: float | None) -> str:
    """The rest of a condition: ``raw`` is at least the type's minimum, when it has one."""
    return "" if minimum is None else f" and {raw} >= {me}.minimum"


def _check_minimum(value: float, minimum: float | None) -> None:
    if minimum is not None and value < minimum:
        raise FieldError(f"{value!r} is below the minimum {minimum!r}")


@dataclass(frozen=True)
class Integer:
    minimum: int | None = None
    doc: str = "int"

    encode = staticmethod(as_is)

    def fast(self, raw: str, me: str) -> Fast:
        return Fast(f"type({raw}) is int{_at_least(raw, me, self.minimum)}", raw)

    def decode(self, raw: Any, header: Header) -> int:
        if type(raw) is not int:  # msgpack gives exactly int (a bool is not one)
            raise FieldError(f"expected an integer, got {_type_name(raw)}")
        _check_minimum(raw, self.minimum)
        return raw


@dataclass(frozen=True)
class Number:
    """A finite float; an int on the wire is read as its float (and a Python int is sent as
    it is, as msgpack always did)."""

    minimum: float | None = None
    doc: str = "float"

    encode = staticmethod(as_is)

    def fast(self, raw: str, me: str) -> Fast:
        return Fast(f"{_finite_float(raw)}{_at_least(raw, me, self.minimum)}", raw)

    def decode(self, raw: Any, header: Header) -> float:
        if not _is_number(raw):
            raise FieldError(f"expected a number, got {_type_name(raw)}")
        if not math.isfinite(raw):
            raise FieldError(f"not finite ({raw})")
        _check_minimum(raw, self.minimum)
        return float(raw)


@dataclass(frozen=True)
class Exactly:
    """A value of one msgpack type, as it is: :data:`BOOLEAN`, :data:`BYTES`."""

    py_type: type
    doc: str
    noun: str

    encode = staticmethod(as_is)

    def fast(self, raw: str, me: str) -> Fast:
        return Fast(f"type({raw}) is {me}.py_type", raw)

    def decode(self, raw: Any, header: Header) -> Any:
        if not isinstance(raw, self.py_type):
            raise FieldError(f"expected {self.noun}, got {_type_name(raw)}")
        return raw


_NUMBER = Number()

BOOLEAN = Exactly(bool, "bool", "a boolean")
BYTES = Exactly(bytes, "bytes", "bytes")


@dataclass(frozen=True)
class Text:
    """A string, one of ``choices`` when they are given."""

    choices: tuple[str, ...] = ()
    doc: str = "string"

    encode = staticmethod(as_is)

    def fast(self, raw: str, me: str) -> Fast:
        among = f" and {raw} in {me}.choices" if self.choices else ""
        return Fast(f"type({raw}) is str{among}", raw)

    def decode(self, raw: Any, header: Header) -> str:
        if not isinstance(raw, str):
            raise FieldError(f"expected a string, got {_type_name(raw)}")
        if self.choices and raw not in self.choices:
            raise FieldError(f"{raw!r} is not one of {', '.join(self.choices)}")
        return raw


@dataclass(frozen=True)
class Pair:
    """Two finite numbers as a msgpack array ``[a, b]``; ``labels`` name them (for the docs
    and for JSON, which shows them as an object)."""

    labels: tuple[str, str] = ("x", "y")

    @property
    def doc(self) -> str:
        return f"[{', '.join(self.labels)}]"

    encode = staticmethod(as_is)  # msgpack writes a tuple as the array a list would be

    def fast(self, raw: str, me: str) -> Fast:
        a, b = f"{raw}[0]", f"{raw}[1]"
        shape = f"type({raw}) is list and len({raw}) == 2"
        return Fast(f"{shape} and {_finite_float(a)} and {_finite_float(b)}", f"({a}, {b})")

    def decode(self, raw: Any, header: Header) -> tuple[float, float]:
        if not isinstance(raw, (list, tuple)) or len(raw) != 2:
            raise FieldError(f"expected {self.doc}")
        a, b = raw
        if not (_is_number(a) and _is_number(b) and math.isfinite(a) and math.isfinite(b)):
            raise FieldError("expected two finite numbers")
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

    def fast(self, raw: str, me: str) -> None:
        return None

    def decode(self, raw: Any, header: Header) -> tuple[float, float]:
        first, second = self.labels
        number = _NUMBER.decode
        return (
            located(number, raw.get(first), first, header),
            located(number, raw.get(second), second, header),
        )


@dataclass(frozen=True)
class Nullable:
    """``inner`` or nil (a missing entry reads as nil too)."""

    inner: WireType

    @property
    def doc(self) -> str:
        return f"{self.inner.doc} or nil"

    def encode(self, value: Any) -> Any:
        return None if value is None else self.inner.encode(value)

    def fast(self, raw: str, me: str) -> Fast | None:
        inner = self.inner.fast(raw, f"{me}.inner")
        if inner is None:
            return None
        return Fast(
            f"{raw} is None or ({inner.condition})", f"None if {raw} is None else {inner.value}"
        )

    def decode(self, raw: Any, header: Header) -> Any:
        return None if raw is None else self.inner.decode(raw, header)


@dataclass(frozen=True)
class ListOf:
    item: WireType

    @property
    def doc(self) -> str:
        return f"[{self.item.doc}, …]"

    def encode(self, value: list[Any]) -> list[Any]:
        encode = self.item.encode
        return list(value) if encode is as_is else list(map(encode, value))

    @functools.cached_property
    def common(self) -> Callable[[list[Any], Header], list[Any] | None] | None:
        """The items that are the item type's common case, decoded in one comprehension
        (all of them when the list is, None if one failed inside; None if the item type has
        no common case)."""
        return list_decoder(self.item)

    @functools.cached_property
    def each(self) -> _Decoder:
        return value_decoder(self.item)

    def fast(self, raw: str, me: str) -> Fast | None:
        if self.common is None:
            return None
        items = f"{raw}_items"
        common = f"({items} := {me}.common({raw}, header)) is not None"
        return Fast(f"type({raw}) is list and {common} and len({items}) == len({raw})", items)

    def decode(self, raw: Any, header: Header) -> list[Any]:
        if not isinstance(raw, list):
            raise FieldError(f"expected a list of {self.item.doc}")
        decode = self.each
        try:
            return [decode(v, header) for v in raw]
        except FieldError as exc:
            index = next(k for k, v in enumerate(raw) if _fails(decode, v, header))
            raise exc.within(f"[{index}]") from None


@dataclass(frozen=True)
class RobotPayload:
    """A message carried for robot i: ``[i, payload]``, the payload exactly as on the bus."""

    doc: str = "[i, bytes]"

    encode = staticmethod(as_is)  # msgpack writes a tuple as the array a list would be

    def fast(self, raw: str, me: str) -> Fast:
        robot, payload = f"{raw}[0]", f"{raw}[1]"
        shape = f"type({raw}) is list and len({raw}) == 2"
        return Fast(
            f"{shape} and type({robot}) is int and {robot} >= 1 and type({payload}) is bytes",
            f"({robot}, {payload})",
        )

    def decode(self, raw: Any, header: Header) -> tuple[int, bytes]:
        if (
            not isinstance(raw, list)
            or len(raw) != 2
            or isinstance(raw[0], bool)
            or not isinstance(raw[0], int)
            or raw[0] < 1
            or not isinstance(raw[1], bytes)
        ):
            raise FieldError("expected [robot id >= 1, payload bytes]")
        return (raw[0], raw[1])


@dataclass(frozen=True)
class Counts:
    """Named running totals, a map string → int; ``names`` are the ones defined today (a
    reader keeps names it does not know)."""

    names: tuple[Named, ...]
    doc: str = "map string → int"

    encode = staticmethod(as_is)

    def fast(self, raw: str, me: str) -> None:
        return None

    def decode(self, raw: Any, header: Header) -> dict[str, int]:
        if not isinstance(raw, dict) or not all(
            isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool)
            for k, v in raw.items()
        ):
            raise FieldError("expected a map of string to integer")
        return dict(raw)


@dataclass(frozen=True)
class Record:
    """A nested map declared as a dataclass of its own (a robot's pose, a fault item); one
    that has header fields (telemetry) takes them from the message it rides in."""

    cls: type[Any]

    @property
    def doc(self) -> str:
        return str(self.cls.__name__)

    @functools.cached_property
    def encode(self) -> Callable[[Any], dict[str, Any]]:
        """The compiled encoder of ``cls`` itself (one per pose of a 1,000-robot state: the
        lookup by the value's type cost a third of it)."""
        return _encoder(self.cls, top=False)

    @functools.cached_property
    def fields(self) -> Callable[[dict[str, Any], Header], Any]:
        return record_decoder(self.cls)

    def fast(self, raw: str, me: str) -> Fast:
        return Fast(f"type({raw}) is dict", f"{me}.fields({raw}, header)")

    def decode(self, raw: Any, header: Header) -> Any:
        if not isinstance(raw, dict):
            raise FieldError("expected a map")
        return self.fields(raw, header)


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


VERSION = Wire(
    Integer(),
    f"format version, currently {FORMAT_VERSION}; a receiver rejects any other",
    key="v",
)


class Slot(NamedTuple):
    """A declared field of a dataclass, as the codec compiles it."""

    attr: str
    key: str
    wire: Wire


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


# -- compiled codecs ---------------------------------------------------------------------
# Every message on the bus is encoded and decoded here, several per robot per step, so each
# class's declarations are compiled once into one function that reads or writes its fields
# without a loop over them: a field's common case (a finite float, an int, a list of two
# floats) is checked inline from its type's ``fast`` source, anything else goes to the type's
# own ``decode``, which stays the definition of what is valid and of every error message.

_Decoder = Callable[[Any, Header], Any]
_RECORD_DECODERS: dict[type[Any], Callable[[dict[str, Any], Header], Any]] = {}
_MESSAGE_DECODERS: dict[type[Any], Callable[[dict[str, Any]], Any]] = {}
_RECORD_ENCODERS: dict[type[Any], Callable[[Any], dict[str, Any]]] = {}
_MESSAGE_ENCODERS: dict[type[Any], Callable[[Any], dict[str, Any]]] = {}


def _compiled(source: str, namespace: dict[str, Any], name: str) -> Any:
    exec(compile(source, f"<swarm.protocol.wire {name}>", "exec"), namespace)
    return namespace[name]


def value_decoder(item: WireType) -> _Decoder:
    """``item.decode`` with its common case inline (for the items of a list)."""
    fast = item.fast("raw", "item")
    if fast is None:
        return item.decode
    source = (
        "def decode(raw, header):\n"
        f"    if {fast.condition}:\n"
        f"        return {fast.value}\n"
        "    return item.decode(raw, header)\n"
    )
    return _compiled(source, {"item": item}, "decode")  # type: ignore[no-any-return]


def list_decoder(item: WireType) -> Callable[[list[Any], Header], list[Any] | None] | None:
    """The items of a list that are ``item``'s common case, decoded in one comprehension
    (None if ``item`` has no common case)."""
    fast = item.fast("raw", "item")
    if fast is None:
        return None
    # An item that fails inside (a record's field) gives None: the caller's slow path then
    # says which item it was.
    source = (
        "def every(items, header):\n"
        "    try:\n"
        f"        return [{fast.value} for raw in items if {fast.condition}]\n"
        "    except FieldError:\n"
        "        return None\n"
    )
    return _compiled(source, {"item": item, "FieldError": FieldError}, "every")  # type: ignore[no-any-return]


def _field_lines(
    key: str, spec: Wire, var: str, default: str | None, namespace: dict[str, Any]
) -> list[str]:
    """Source that reads the field ``key`` of ``obj`` into ``var``, checked."""
    me = f"type_{var}"
    namespace[me] = spec.type
    lines = [f"at = {key!r}", f"v = get({key!r})"]
    indent = ""
    if default is not None:
        lines += [f"if v is None and {key!r} not in obj:", f"    {var} = {default}()", "else:"]
        indent = "    "
    if spec.into:
        lines.append(f"{indent}if type(v) is not dict: raise FieldError('expected a map')")
    fast = spec.type.fast("v", me)
    decode = f"{me}.decode(v, header)"
    value = decode if fast is None else f"{fast.value} if {fast.condition} else {decode}"
    return [*lines, f"{indent}{var} = {value}"]


def _default_of(cls: type[Any], attr: str) -> Callable[[], Any]:
    declared = next(f for f in dataclasses.fields(cls) if f.name == attr)
    if declared.default_factory is not dataclasses.MISSING:
        return declared.default_factory
    value = declared.default
    return lambda: value


def _decoder_source(cls: type[Any], top: bool, namespace: dict[str, Any]) -> str:
    body = ["get = obj.get"]
    if top:
        body.append("header = {}")
        for name, spec in HEADER.items():
            body += _field_lines(name, spec, f"h_{name}", None, namespace)
        body.append("header = {" + ", ".join(f"{n!r}: h_{n}" for n in HEADER) + "}")
        args = [f"{name}=h_{name}" for name in header_fields_of(cls)]
    else:
        args = [f"{name}=header[{name!r}]" for name in header_fields_of(cls)]
    for index, slot in enumerate(slots_of(cls)):
        default = None
        if slot.wire.optional:
            default = f"default_{index}"
            namespace[default] = _default_of(cls, slot.attr)
        body += _field_lines(slot.key, slot.wire, f"f{index}", default, namespace)
        args.append(f"{slot.attr}=f{index}")
    # Built the way the dataclass's __init__ would, without its frozen __setattr__ per field
    # (that cost more than reading the fields).
    body.append("value = new(cls)")
    for arg in args:
        attr, expr = arg.split("=", 1)
        namespace[f"set_{attr}"] = cls.__dict__[attr].__set__
        body.append(f"set_{attr}(value, {expr})")
    inner = "\n".join(f"        {line}" for line in body)
    signature = "obj" if top else "obj, header"
    return (
        f"def decode({signature}):\n"
        "    at = ''\n"
        "    try:\n"
        f"{inner}\n"
        "    except FieldError as exc:\n"
        "        raise exc.within('.' + at) from None\n"
        "    return value\n"
    )


def _decoder(cls: type[Any], top: bool) -> Callable[..., Any]:
    compiled = _MESSAGE_DECODERS if top else _RECORD_DECODERS
    found = compiled.get(cls)
    if found is None:
        namespace = {"cls": cls, "FieldError": FieldError, "new": object.__new__}
        found = compiled[cls] = _compiled(_decoder_source(cls, top, namespace), namespace, "decode")
    return found


def record_decoder(cls: type[Any]) -> Callable[[dict[str, Any], Header], Any]:
    """A nested map's decoder: its fields from ``obj``, its header fields from ``header``."""
    return _decoder(cls, top=False)


def _message_decoder(cls: type[Any]) -> Callable[[dict[str, Any]], Any]:
    """A message's decoder: ``v`` aside (see :func:`unpack`), its header and fields."""
    return _decoder(cls, top=True)


def _passes_through(wire_type: WireType) -> bool:
    """Its value goes to msgpack as it is: a plain value, or a list or nullable of plain
    values (msgpack writes a tuple as the array a list would be, None as nil), so the codec
    skips the call and the copy."""
    if isinstance(wire_type, ListOf | Nullable):
        inner = wire_type.item if isinstance(wire_type, ListOf) else wire_type.inner
        return _passes_through(inner)
    return wire_type.encode is as_is


def _map_source(
    cls: type[Any],
    top: bool,
    namespace: dict[str, Any],
    read: Callable[[str], str],
    encoded: Mapping[str, str] | None = None,
) -> str:
    """The expression of ``cls``'s map on the wire, each attribute's value read by
    ``read(attr)``, or given already in its wire form by ``encoded[attr]``: the one place the
    order and the keys of a map are written."""
    items = [f"{VERSION.key!r}: {FORMAT_VERSION}"] if top else []
    items += [f"{name!r}: {read(name)}" for name in HEADER] if top else []
    groups: dict[str, list[str]] = {}
    for index, slot in enumerate(slots_of(cls)):
        if encoded and slot.attr in encoded:
            attr = encoded[slot.attr]
        elif _passes_through(slot.wire.type):
            attr = read(slot.attr)
        else:
            encode = f"encode_{cls.__name__}_{index}"
            namespace[encode] = slot.wire.type.encode
            attr = f"{encode}({read(slot.attr)})"
        groups.setdefault(slot.key, []).append(f"**{attr}" if slot.wire.into else attr)
    for key, parts in groups.items():
        merged = parts[0] if len(parts) == 1 and not parts[0].startswith("**") else None
        items.append(f"{key!r}: {merged or '{' + ', '.join(parts) + '}'}")
    return "{" + ", ".join(items) + "}"


def _rows_source(cls: type[Any], namespace: dict[str, Any]) -> tuple[str, str]:
    """(the map of one row of ``cls`` from variables ``c_<attr>``, the loop's targets)."""
    row_map = _map_source(cls, False, namespace, lambda attr: f"c_{attr}")
    return row_map, "".join(f"c_{slot.attr}, " for slot in slots_of(cls))


def _encoder_source(cls: type[Any], top: bool, namespace: dict[str, Any]) -> str:
    expr = _map_source(cls, top, namespace, lambda attr: f"value.{attr}")
    return f"def encode(value):\n    return {expr}\n"


def _encoder(cls: type[Any], top: bool) -> Callable[[Any], dict[str, Any]]:
    compiled = _MESSAGE_ENCODERS if top else _RECORD_ENCODERS
    found = compiled.get(cls)
    if found is None:
        namespace: dict[str, Any] = {}
        found = compiled[cls] = _compiled(_encoder_source(cls, top, namespace), namespace, "encode")
    return found


_ROWS_ENCODERS: dict[tuple[type[Any], str], Callable[..., Any]] = {}


def _rows_encoder(cls: type[Any]) -> Callable[..., list[bytes]]:
    found = _ROWS_ENCODERS.get((cls, ""))
    if found is None:
        namespace: dict[str, Any] = {"pack": msgpack.Packer(use_bin_type=True).pack}
        expr = _map_source(cls, True, namespace, lambda a: a if a in HEADER else f"c_{a}")
        row = "".join(f"c_{slot.attr}, " for slot in slots_of(cls))
        source = (
            f"def encode_rows({', '.join(HEADER)}, columns):\n"
            f"    return [pack({expr}) for {row} in zip(*columns, strict=True)]\n"
        )
        found = _ROWS_ENCODERS[cls, ""] = _compiled(source, namespace, "encode_rows")
    return found


def encode_rows(
    cls: type[Message], header: Sequence[Any], columns: Sequence[Sequence[Any]]
) -> list[bytes]:
    """The payloads of messages of ``cls`` that share one ``header`` (seq, step, t_s,
    wall_ns): message i's declared fields are ``columns[k][i]``, k in declaration order. The
    bytes are those of building each message and encoding it, without building it (the world
    sends one observation per robot per step)."""
    return _rows_encoder(cls)(*header, columns)


def _records_encoder(cls: type[Any], attr: str) -> Callable[..., bytes]:
    found = _ROWS_ENCODERS.get((cls, attr))
    if found is None:
        slot = next(slot for slot in slots_of(cls) if slot.attr == attr)
        items = slot.wire.type
        if not (isinstance(items, ListOf) and isinstance(items.item, Record)):
            raise TypeError(f"{cls.__name__}.{attr} is not a list of records")
        namespace: dict[str, Any] = {"pack": msgpack.Packer(use_bin_type=True).pack}
        row_map, row = _rows_source(items.item.cls, namespace)
        records = f"[{row_map} for {row} in zip(*columns, strict=True)]"
        expr = _map_source(cls, True, namespace, lambda a: f"fields[{a!r}]", {attr: records})
        source = f"def encode(fields, columns):\n    return pack({expr})\n"
        found = _ROWS_ENCODERS[cls, attr] = _compiled(source, namespace, "encode")
    return found


def encode_with_records(
    cls: type[Message], fields: Mapping[str, Any], attr: str, columns: Sequence[Sequence[Any]]
) -> bytes:
    """The payload of a message of ``cls`` whose list of records ``attr`` is given as
    columns (record i's declared fields are ``columns[k][i]``) and every other field and the
    header by name in ``fields``: the bytes of building the message and its records and
    encoding it, without building them (the world's state holds a pose per robot)."""
    return _records_encoder(cls, attr)(fields, columns)


def _message_map(value: Any) -> dict[str, Any]:
    """A message as the map that goes on the wire: ``v``, the header, the fields."""
    return _encoder(type(value), top=True)(value)


def _records_in(wire_type: WireType) -> Iterator[type[Any]]:
    if isinstance(wire_type, Record):
        yield wire_type.cls
        for slot in slots_of(wire_type.cls):
            yield from _records_in(slot.wire.type)
    elif isinstance(wire_type, Nullable):
        yield from _records_in(wire_type.inner)
    elif isinstance(wire_type, ListOf):
        wire_type.common  # noqa: B018 - compiled now, not on the first list read
        yield from _records_in(wire_type.item)


def prepare(*classes: type[Message]) -> None:
    """Compile the codecs of these messages (and of the records inside them) now, so that the
    first of each is not slower than the rest: a real-time world missed its first periods
    compiling them (steps 1-12 of 2,000 at 200 Hz)."""
    for cls in classes:
        _message_decoder(cls)
        _encoder(cls, top=True)
        if slots_of(cls):  # a header alone has no columns
            _rows_encoder(cls)
        for slot in slots_of(cls):
            for record in _records_in(slot.wire.type):
                record_decoder(record)
                _encoder(record, top=False)


class Message:
    """A top-level bus message: its dataclass declares the fields after the header; ``KIND``
    names it in errors (its key, relative to the run)."""

    __slots__ = ()
    KIND: ClassVar[str]

    def encode(self) -> bytes:
        return msgpack.packb(_message_map(self), use_bin_type=True)  # type: ignore[no-any-return]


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
    try:
        return _message_decoder(cls)(obj)  # type: ignore[no-any-return]
    except FieldError as exc:
        raise MessageError(f"{cls.KIND}{exc.path}: {exc.detail}") from None


def decode_message(cls: type[M], payload: bytes) -> M:
    """A message of class ``cls`` from its payload, every field checked."""
    return decode_map(cls, unpack(payload, cls.KIND))
