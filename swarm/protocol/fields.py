"""Typed reads from one TOML table, for scenario files and fault plans alike: every error is
one line naming the file and the field (``my.toml: control.tua_chain: unknown field``)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from swarm.errors import SwarmError


class Fields:
    """One table; ``finish()`` rejects any key that no read asked for (a typo)."""

    def __init__(self, table: Any, where: str, source: str, error: type[SwarmError]) -> None:
        if not isinstance(table, dict):
            raise error(f"{source}: {where or 'top level'}: expected a table")
        self.table = table
        self.where = where
        self.source = source
        self.error = error
        self.used: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, why: str) -> SwarmError:
        return self.error(f"{self.source}: {self._name(key)}: {why}")

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str) -> Any:
        self.used.add(key)
        return self.table[key]

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        minimum: float = -math.inf,
        maximum: float = math.inf,
        positive: bool = False,
    ) -> float:
        if key not in self.table:
            if default is None:
                raise self.fail(key, "missing")
            return default
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(key, "must be finite")
        if positive and value <= 0:
            raise self.fail(key, f"must be > 0, got {value:g}")
        if not minimum <= value <= maximum:
            bound = (
                f"between {minimum:g} and {maximum:g}"
                if math.isfinite(maximum)
                else f">= {minimum:g}"
            )
            raise self.fail(key, f"must be {bound}, got {value:g}")
        return value

    def text(self, key: str, default: str | None = None, *, choices: tuple[str, ...] = ()) -> str:
        if key not in self.table:
            if default is None:
                raise self.fail(key, "missing")
            return default
        value = self.raw(key)
        if not isinstance(value, str):
            raise self.fail(key, f"expected a string, got {value!r}")
        if choices and value not in choices:
            raise self.fail(key, f"{value!r} is not one of {', '.join(choices)}")
        return value

    def strings(self, key: str) -> list[str]:
        """A string or an array of strings, as a list (empty when absent)."""
        if key not in self.table:
            return []
        value = self.raw(key)
        items = [value] if isinstance(value, str) else value
        if not isinstance(items, list) or not all(isinstance(v, str) for v in items):
            raise self.fail(key, f"expected a string or an array of strings, got {value!r}")
        return items

    def table_of(self, key: str) -> Fields:
        sub = self.raw(key) if key in self.table else {}
        return Fields(sub, self._name(key), self.source, self.error)

    def tables(self, key: str) -> list[Fields]:
        """An array of tables (``[[key]]``), each read as its own Fields."""
        value = self.raw(key) if key in self.table else []
        if not isinstance(value, list):
            raise self.fail(key, f"expected an array of tables [[{key}]]")
        return [
            Fields(item, f"{self._name(key)}[{k}]", self.source, self.error)
            for k, item in enumerate(value)
        ]

    def finish(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise self.fail(unknown[0], "unknown field")


def read_toml(path: Path, error: type[SwarmError]) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not a text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
