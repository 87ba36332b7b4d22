"""Configuration files: TOML into frozen dataclasses, with errors that name the field.

Every configuration of the workbench (hardware design, scenario, study) is a tree of frozen
dataclasses whose fields all have documented defaults. :func:`from_dict` builds one from a plain
dict (as read from TOML), refusing unknown keys and wrong types with the dotted name of the field;
:func:`to_dict` goes back, so a manifest or report can record a configuration exactly as used.
It lives in the ground floor because every package reads configurations the same way.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import sys
import types
import typing
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .errors import ConfigError


#: a configuration file is small; a larger one is not read into memory
MAX_TOML_BYTES = 4 << 20


def load_toml(path: str | Path) -> dict:
    """Read a TOML file into a dict, validated as a file: it must be a plain file (not a
    directory or FIFO, which would hang the read) of at most :data:`MAX_TOML_BYTES`, UTF-8 text,
    valid TOML.

    Raises
    ------
    ConfigError
        naming the file and the defect.
    """
    from .files import read_text

    p = Path(path)
    text = read_text(p, "configuration file", ConfigError, MAX_TOML_BYTES)
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise ConfigError(f"{p}: nested too deeply to be a configuration") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None

def _convert(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is typing.Union or origin is types.UnionType:
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: invalid value {value!r}")
    if origin in (tuple, list):
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
            return tuple(_convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        inner = args[0] if args else Any
        out = [_convert(v, inner, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if isinstance(tp, type) and hasattr(tp, "parse") and isinstance(value, (str, tp)):
        try:
            return value if isinstance(value, tp) else tp.parse(value)
        except Exception as exc:  # noqa: BLE001 - re-raised with the field name
            raise ConfigError(f"{where}: {exc}") from None
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return from_dict(tp, value, where)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        if isinstance(value, tp):
            return value
        names = [m.name for m in tp]
        if isinstance(value, str) and value.upper() in names:
            return tp[value.upper()]
        raise ConfigError(f"{where}: {value!r} is not one of {', '.join(names)}")
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ConfigError(f"{where}: cannot read {value!r} as {getattr(tp, '__name__', tp)}")


def from_dict(cls: type, data: dict | None, where: str = "") -> Any:
    """Build dataclass ``cls`` from ``data``; unknown keys and wrong types raise ConfigError.

    Missing keys take the field defaults. ``where`` prefixes field names in messages
    (e.g. ``"fft.scaling"``). After construction the dataclass's own ``__post_init__``
    validation runs, and a ``ValueError`` it raises is re-raised as ConfigError.
    """
    data = dict(data or {})
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        prefix = f"{where}." if where else ""
        raise ConfigError(
            f"unknown configuration key {prefix}{unknown[0]} (known: {', '.join(sorted(fields))})"
        )
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(value, hints[name], f"{where}.{name}" if where else name)
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        msg = str(exc)
        if where and not msg.startswith(where):
            parent, _, own = where.rpartition(".")
            if parent and msg.startswith(own + "."):
                # the table's own check names its fields "table.field": prefix what lies above it
                raise ConfigError(f"{parent}.{msg}") from None
            raise ConfigError(f"{where}.{msg}") from None
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{where + ': ' if where else ''}{exc}") from None


#: Field metadata of a field added to a configuration after manifests recording it were committed:
#: :func:`to_dict` writes it only when it differs from its default, so a manifest (a golden set, a
#: study's record) of a design that leaves it alone stays byte-identical; reading such a record
#: back gives the default, so nothing is lost.
RECORD_IF_SET = {"record": "if_set"}


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING


def _recorded(obj: Any, f: dataclasses.Field) -> bool:
    return f.metadata.get("record") != "if_set" or getattr(obj, f.name) != _default(f)


def to_dict(obj: Any) -> Any:
    """A dataclass tree as plain JSON/TOML-able values (enums by name, formats as text); a field
    marked :data:`RECORD_IF_SET` only when it is not at its default."""
    if hasattr(obj, "parse") and hasattr(obj, "word") and hasattr(obj, "frac"):
        return str(obj)  # a fixed-point Format, as its text form "s16.15"
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj) if _recorded(obj, f)}
    if isinstance(obj, enum.Enum):
        return obj.name
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


def replace_path(obj: Any, dotted: str, value: Any) -> Any:
    """Return a copy of dataclass tree ``obj`` with field ``a.b.c`` set (validated) to ``value``."""
    head, _, rest = dotted.partition(".")
    if not dataclasses.is_dataclass(obj) or head not in {f.name for f in dataclasses.fields(obj)}:
        raise ConfigError(f"unknown configuration key {dotted}")
    if rest:
        return dataclasses.replace(obj, **{head: replace_path(getattr(obj, head), rest, value)})
    d = to_dict(obj)
    d[head] = to_dict(value)
    return from_dict(type(obj), d)
