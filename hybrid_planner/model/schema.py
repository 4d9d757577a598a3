"""The scenario file's schema, stated once: each key of a table is a dataclass field whose
`key(...)` metadata gives its type, default, range, when it is written back and when it counts
in the content hash, and what it means. The table's keys, its reader, its TOML lines and its
hashed dictionary are all derived from the fields (scenario.py), so a new key is one field.

`Reader` is typed access to one TOML table that remembers where it is, for error messages.
"""

from __future__ import annotations

import difflib
import json
import math
from dataclasses import MISSING, Field, dataclass, field, fields
from typing import Any

import tomli_w

from ..errors import InputError
from ..io import control_character

#: No coordinate or length may exceed this (km): ten times round the Earth, far beyond any
#: mission, yet small enough that squares and fourth powers of it stay finite.
MAX_KM = 1.0e7
#: Strengths and weights stay below this, so that costs stay finite.
MAX_FACTOR = 1.0e30

#: Heights above the terrain a band may ask for (m): beyond it is not low-altitude flight.
MAX_AGL = 20000.0

#: When a key is written back (`written`) or kept in the hashed dictionary (`hashed`):
#: always; only when truthy ("set": a 0 or false is left out); only when not None ("given");
#: only when it differs from the field's default ("changed"); never.
WHEN = ("always", "set", "given", "changed", "never")


class _NoDefault:
    def __repr__(self) -> str:
        return "NO_DEFAULT"


#: A Key's file_default when the field's own default is the file's.
NO_DEFAULT = _NoDefault()


@dataclass(frozen=True)
class Key:
    kind: str
    """number, integer, text or flag."""
    doc: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    file_default: Any = NO_DEFAULT
    """The file's default where the constructor has none (a threat's strength)."""
    written: str = "always"
    hashed: str = "always"


def key(kind: str, default: Any = MISSING, *, factory: Any = MISSING, **spec) -> Any:
    """A dataclass field that is a key of its table (see Key); `default` (or `factory`) as
    dataclasses take it (neither: required)."""
    meta = {"key": Key(kind, **spec)}
    if factory is not MISSING:
        return field(default_factory=factory, metadata=meta)
    if default is MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def _spec(f: Field) -> Key | None:
    return f.metadata.get("key")


def keys(cls) -> tuple[str, ...]:
    """The table's keys, in the order the dataclass declares them."""
    return tuple(f.name for f in fields(cls) if _spec(f) is not None)


def specs(cls) -> list[tuple[str, Key, Any]]:
    """(name, Key, the file's default or MISSING) of each key of the table."""
    out = []
    for f in fields(cls):
        spec = _spec(f)
        if spec is not None:
            default = spec.file_default if spec.file_default is not NO_DEFAULT else f.default
            if default is MISSING and f.default_factory is not MISSING:
                default = f.default_factory()
            out.append((f.name, spec, default))
    return out


def read(r: "Reader", cls, defaults: dict[str, Any] | None = None,
         skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """The values of the table's keys read by `r` (each checked by its Key), as keyword
    arguments for `cls`; `defaults` overrides the file's defaults (a threat's name); the keys
    in `skip` are the caller's to read."""
    out = {}
    for name, spec, default in specs(cls):
        if name in skip:
            continue
        default = (defaults or {}).get(name, default)
        if default is None:  # optional: read only where given
            out[name] = _value(r, name, spec, ...) if r.has(name) else None
        else:
            out[name] = _value(r, name, spec, ... if default is MISSING else default)
    return out


def _value(r: "Reader", name: str, spec: Key, default: Any) -> Any:
    if spec.kind == "number":
        return r.number(name, default, lo=spec.lo, hi=spec.hi, lo_open=spec.lo_open,
                        hi_open=spec.hi_open)
    if spec.kind == "integer":
        return r.integer(name, default, lo=None if spec.lo is None else int(spec.lo))
    if spec.kind == "text":
        return r.text(name, default, choices=spec.choices)
    if spec.kind == "point":
        x, y = r.vector(name, 2, default)
        return (x, y)
    if spec.kind == "flag":
        value = r.raw(name, default)
        if not isinstance(value, bool):
            raise r.fail(name, f"must be true or false, got {type(value).__name__}")
        return value
    raise ValueError(f"unknown key kind {spec.kind!r}")  # pragma: no cover - a schema bug


def _keep(when: str, value: Any, default: Any) -> bool:
    if when == "set":
        return bool(value)
    if when == "given":
        return value is not None
    if when == "changed":
        return value != default
    return when == "always"


def hashed(cls, data: dict[str, Any]) -> dict[str, Any]:
    """`asdict` of a table pruned as the content hash counts it: fields that are no keys
    dropped, keys kept by their `hashed` rule (older scenarios' hashes stay as they were)."""
    return {name: data[name] for name, spec, default in specs(cls)
            if _keep(spec.hashed, data[name], default)}


def toml_value(value: Any, kind: str = "") -> str:
    """A TOML value as scenario files write it (a number of kind "number" as a float)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return toml_string(value)
    if kind == "point" or isinstance(value, (tuple, list)):
        return "[" + ", ".join(repr(float(x)) for x in value) + "]"
    if kind == "number":
        return repr(float(value))
    if isinstance(value, int):
        return json.dumps(value)
    return repr(value)


def toml_lines(obj, skip: tuple[str, ...] = ()) -> list[str]:
    """`key = value` lines of a table's keys, each where its `written` rule keeps it."""
    return [f"{name} = {toml_value(getattr(obj, name), spec.kind)}"
            for name, spec, default in specs(type(obj))
            if name not in skip and _keep(spec.written, getattr(obj, name), default)]


def toml_string(text: str) -> str:
    """A TOML basic string of `text`, written by a TOML writer (tomli-w): every character
    TOML allows as it is, the rest escaped (json.dumps would write a character beyond the
    Basic Multilingual Plane as a surrogate pair, which TOML rejects)."""
    return tomli_w.dumps({"v": text}).split("=", 1)[1].strip()


def describe(cls, skip_kinds: tuple[str, ...] = ()) -> list[str]:
    """One line per key (but those of `skip_kinds`): name, type, default or range, and what
    it means."""
    lines = []
    for name, spec, default in specs(cls):
        if spec.kind in skip_kinds:
            continue
        bounds = []
        if spec.lo is not None:
            bounds.append(f"{'>' if spec.lo_open else '>='} {spec.lo:g}")
        if spec.hi is not None:
            bounds.append(f"{'<' if spec.hi_open else '<='} {spec.hi:g}")
        if spec.choices:
            bounds.append("one of " + ", ".join(spec.choices))
        shown = "required" if default is MISSING else "optional" if default is None else \
            f"default {default:g}" if spec.kind == "number" else f"default {toml_value(default)}"
        lines.append(f"{name} ({spec.kind}, {shown}{'; ' + ', '.join(bounds) if bounds else ''})"
                     f"{': ' + spec.doc if spec.doc else ''}")
    return lines


class Reader:
    """Typed access to one TOML table that remembers where it is, for error messages.

    `known` lists the table's keys: an unknown one is reported before anything else (a typo
    must never surface as "required" or fall back to a default), with the nearest known key.
    """

    def __init__(self, source: str, table: dict[str, Any], prefix: str = "",
                 known: tuple[str, ...] | None = None) -> None:
        self.source, self.table, self.prefix = source, table, prefix
        self.used: set[str] = set()
        if known is not None:
            for key in table:
                if key not in known:
                    raise self.unknown(key, known)

    def path(self, key: str) -> str:
        if key.startswith("["):  # an item of a list: zones[0].polygon[3]
            return f"{self.prefix}{key}"
        return f"{self.prefix}.{key}" if self.prefix else key

    def fail(self, key: str, reason: str) -> InputError:
        return InputError(self.source, self.path(key), reason)

    def unknown(self, key: str, known: tuple[str, ...]) -> InputError:
        """An unknown key is named in the reason; the field is the table that holds it."""
        return InputError(self.source, self.prefix, unknown_key_reason(key, known))

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.table:
            if default is ...:
                raise self.fail(key, "is required")
            return default
        return self.table[key]

    def number(self, key: str, default: Any = ..., *, lo: float | None = None,
               hi: float | None = None, lo_open: bool = False, hi_open: bool = False) -> float:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"must be a number, got {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(key, f"must be finite, got {value}")
        if lo is not None and (value < lo or (lo_open and value == lo)):
            raise self.fail(key, f"must be {'>' if lo_open else '>='} {lo:g}, got {value:g}")
        if hi is not None and (value > hi or (hi_open and value == hi)):
            raise self.fail(key, f"must be {'<' if hi_open else '<='} {hi:g}, got {value:g}")
        return value

    def integer(self, key: str, default: Any = ..., *, lo: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {type(value).__name__}")
        if lo is not None and value < lo:
            raise self.fail(key, f"must be >= {lo}, got {value}")
        return value

    def text(self, key: str, default: Any = ..., *, choices: tuple[str, ...] = (),
             multiline: bool = False) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.fail(key, f"must be a string, got {type(value).__name__}")
        bad = control_character(value, allow="\n\t" if multiline else "")
        if bad is not None:
            raise self.fail(key, f"contains the control character {bad!r}")
        if choices and value not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def vector(self, key: str, size: int, default: Any = ...) -> tuple[float, ...]:
        value = self.raw(key, default)
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(key, f"must be a list of {size} numbers")
        out = []
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                raise self.fail(f"{key}[{i}]", f"must be a number, got {type(item).__name__}")
            if not math.isfinite(item):
                raise self.fail(f"{key}[{i}]", f"must be finite, got {item}")
            if abs(item) > MAX_KM:
                raise self.fail(f"{key}[{i}]", f"must be within +-{MAX_KM:g}, got {item:g}")
            out.append(float(item))
        return tuple(out)

    def table_of(self, key: str, known: tuple[str, ...]) -> Reader | None:
        value = self.raw(key, None)
        if value is None:
            return None
        if not isinstance(value, dict):
            raise self.fail(key, "must be a table")
        return Reader(self.source, value, self.path(key), known)

    def close(self) -> None:
        """Unknown keys are errors, not warnings: a typo must not silently fall back to a default."""
        for key in self.table:
            if key not in self.used:
                raise self.unknown(key, tuple(self.used))


def unknown_key_reason(key: str, known: tuple[str, ...]) -> str:
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    return f"unknown key {key!r}" + (f" (did you mean {close[0]!r}?)" if close else "")
