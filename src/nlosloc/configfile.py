"""Frozen config dataclasses to and from TOML tables, validated as the session reader validates.

A config file holds only the keys it changes; every other field keeps its
default. An unknown key, a value of the wrong type or one the dataclass itself
refuses (its ``__post_init__``) raises :class:`ConfigError` with the file, the
dotted key and what was expected. Angles are in the units of the field (rad);
tuples are TOML arrays.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path

from nlosloc._toml import tomllib
from nlosloc.errors import NlosError


class ConfigError(NlosError, ValueError):
    """A config file or table is invalid."""


def as_finite(v) -> float | None:
    """``v`` as a float when it is a finite real number (not a bool), else None.

    An integer too large for a float (a TOML or JSON file may hold one of 400
    digits) is not finite.
    """
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    try:
        f = float(v)
    except OverflowError:
        return None
    return f if math.isfinite(f) else None


def shown(v) -> str:
    """A value for a one-line message: its repr, cut to 40 characters (a long integer named)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**30:
        return "an integer too large for a float"
    return repr(v)[:40]


def require_positive(cfg, *names: str) -> None:
    """Raise :class:`ConfigError` unless every field ``names`` of ``cfg`` is finite and > 0."""
    for name in names:
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < math.inf:
            raise ConfigError(f"{name}: expected a finite number > 0, got {v!r}")


def require_finite(cfg, *names: str) -> None:
    """Raise :class:`ConfigError` unless every field ``names`` of ``cfg`` is a finite number."""
    for name in names:
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ConfigError(f"{name}: expected a finite number, got {v!r}")


def config_from_dict(cls, data: dict, source: str = "config", prefix: str = ""):
    """An instance of the frozen dataclass ``cls`` from a (nested) table.

    Parameters
    ----------
    cls : dataclass type
    data : dict
        Keys are field names; a dataclass-typed field takes a sub-table.
    source : str
        Named in errors (the file).
    prefix : str
        Dotted path of this table in the file (for errors).

    Returns
    -------
    cls instance
    """
    if not isinstance(data, dict):
        raise ConfigError(
            f"{source}: [{prefix.rstrip('.') or 'top'}]: expected a table, got {data!r}"
        )
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for key, value in data.items():
        where = f"{prefix}{key}"
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(f"{source}: {where}: unknown key (expected one of {known})")
        kind = hints[key]
        if dataclasses.is_dataclass(kind):
            kwargs[key] = config_from_dict(kind, value, source, f"{where}.")
        else:
            kwargs[key] = _value(kind, value, source, where)
    try:
        return cls(**kwargs)
    except (NlosError, ValueError, TypeError) as e:
        raise ConfigError(f"{source}: [{prefix.rstrip('.') or 'top'}]: {e}") from None


def read_toml(path, error=ConfigError, what: str = "config") -> dict:
    """The table of a TOML file, or ``error`` with one line naming the file and the problem.

    ``what`` names the kind of file in the message (``no such scene file``).
    """
    p = Path(path)
    if not p.is_file():
        raise error(f"{p}: no such {what} file")
    try:
        return tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as e:
        raise error(f"{p}: malformed TOML: {e}") from None
    except UnicodeDecodeError:
        raise error(f"{p}: not a text file") from None
    except RecursionError:
        raise error(f"{p}: malformed TOML: nested too deeply") from None
    except ValueError as e:  # an integer of more digits than Python converts
        raise error(f"{p}: malformed TOML: {e}") from None


def load_config(cls, path):
    """Read a TOML file into the frozen dataclass ``cls`` (see :func:`config_from_dict`)."""
    return config_from_dict(cls, read_toml(path), str(path))


def config_to_dict(cfg) -> dict:
    """The table of a config dataclass: every field, nested dataclasses as sub-tables."""
    out: dict[str, object] = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = config_to_dict(v)
        elif isinstance(v, tuple):
            out[f.name] = [float(x) if isinstance(x, float) else x for x in v]
        elif isinstance(v, bool | int | str):
            out[f.name] = v
        else:
            out[f.name] = float(v)
    return out


def config_to_toml(cfg) -> str:
    """TOML text of :func:`config_to_dict` (scalars first, then each sub-table)."""
    lines: list[str] = []
    _emit(config_to_dict(cfg), "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _emit(table: dict, name: str, lines: list[str]) -> None:
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
    if name:
        lines.append(f"\n[{name}]")
    for k, v in scalars.items():
        lines.append(f"{k} = {_toml(v)}")
    for k, v in table.items():
        if isinstance(v, dict):
            _emit(v, f"{name}.{k}" if name else k, lines)


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, float) and not math.isfinite(v):
        return "inf" if v > 0 else ("-inf" if v < 0 else "nan")
    return repr(v)


def _value(kind, value, source: str, where: str):
    """``value`` checked against the field's annotation (float, int, bool, str, tuple)."""
    origin = typing.get_origin(kind)
    if origin in (typing.Union, types.UnionType):
        members = [a for a in typing.get_args(kind) if a is not type(None)]
        kind = members[0] if len(members) == 1 else kind
        origin = typing.get_origin(kind)
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: {where}: expected true or false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: {where}: expected an integer, got {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{source}: {where}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{source}: {where}: expected a finite number, got {value!r}")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: {where}: expected a string, got {value!r}")
        return value
    if origin is tuple or kind is tuple:
        args = typing.get_args(kind)
        if not isinstance(value, list):
            raise ConfigError(f"{source}: {where}: expected an array, got {value!r}")
        if args and args[-1] is not Ellipsis and len(args) != len(value):  # fixed length
            raise ConfigError(
                f"{source}: {where}: expected an array of {len(args)}, got {len(value)}"
            )
        item = args[0] if args else float
        return tuple(_value(item, v, source, f"{where}[{i}]") for i, v in enumerate(value))
    raise ConfigError(f"{source}: {where}: cannot be set from a file")
