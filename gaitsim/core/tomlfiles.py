"""Reading the project's TOML files (parameters, contact and walk settings, trajectories): one place
for the errors that name the file, the line and the field, and for laying a user's tables over the
defaults."""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

from .datafolder import read_text

INT64 = 2**63  # TOML integers are 64-bit: the spec says a reader must refuse what it cannot hold


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict:
    """The file's tables; an unreadable or malformed file, or a number no setting can hold (an
    integer beyond 64 bits, a float that overflows, nan, inf), raises `error` naming the file, the
    line and the field."""
    text = read_text(path, error, what)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
    _refuse_unholdable(data, "", path, error)
    return data


def _refuse_unholdable(node, prefix: str, path, error) -> None:
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        field = f"{prefix}[{key}]" if isinstance(node, list) else f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, bool):
            continue
        if isinstance(value, int) and not -INT64 <= value < INT64:
            digits = len(str(abs(value)))
            raise error(f"{locate(path, field)}: field '{field}': an integer of {digits} digits is beyond "
                        "the 64-bit range of TOML integers")
        if isinstance(value, float) and not math.isfinite(value):
            raise error(f"{locate(path, field)}: field '{field}' must be a finite number, got {value} "
                        "(a literal such as 1e400 overflows to inf)")
        _refuse_unholdable(value, field, path, error)


def locate(where, field: str, value=None) -> str:
    """'FILE, line N' where `field` ('table.key', 'key' or 'table.key[i]') is written in the TOML
    file `where` (holding `value`, when given, so that a value from elsewhere is not pinned on the
    file); else `where` unchanged."""
    try:
        lines = Path(where).read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError, ValueError):
        return str(where)
    name, _, index = field.partition("[")
    *tables, key = name.split(".")
    table: list[str] = []
    for n, line in enumerate(lines, start=1):
        s = line.strip()
        if s.startswith("["):
            table = [t.strip().strip("\"'") for t in s.split("#")[0].strip().strip("[]").split(".")]
            if table == tables + [key] and value is None:  # the field is this table
                return f"{where}, line {n}"
            continue
        if "=" not in s or s.startswith("#"):
            continue
        keys = [k.strip().strip("\"'") for k in s.split("=", 1)[0].split(".")]
        if table + keys != tables + [key]:
            continue
        if value is not None:
            try:
                held = tomllib.loads(s)
                for k in keys:
                    held = held[k]
                if index:
                    held = held[int(index.rstrip("]"))]
            except (tomllib.TOMLDecodeError, KeyError, IndexError, TypeError, ValueError):
                return str(where)
            if held != value or type(held) is not type(value):
                return str(where)
        return f"{where}, line {n}"
    return str(where)


def overlay(settings: dict, user: dict, where: str, error: type[Exception]) -> None:
    """Update `settings` table by table from `user`, refusing tables and fields it does not have
    and values of another kind (a table for a number, a number for a list)."""
    for table, values in user.items():
        if table not in settings:
            raise error(f"{locate(where, table)}: unknown table [{table}]; expected {sorted(settings)}")
        if not isinstance(values, dict):
            raise error(f"{locate(where, table)}: [{table}] must be a table, got {values!r}")
        for key, value in values.items():
            if key not in settings[table]:
                raise error(f"{locate(where, f'{table}.{key}')}: [{table}]: unknown field '{key}'; "
                            f"expected {sorted(settings[table])}")
            default = settings[table][key]
            if _kind(value) != _kind(default):
                raise error(f"{locate(where, f'{table}.{key}')}: field '{table}.{key}' must be "
                            f"{_kind(default)}, got {value!r}")
        settings[table].update(values)


def _kind(value) -> str:
    if isinstance(value, bool):
        return "true or false"
    if isinstance(value, (int, float)):
        return "a finite number"
    return {str: "a string", list: "a list", dict: "a table"}.get(type(value), type(value).__name__)


def finite_number(value, where: str, field: str, error: type[Exception], positive: bool = False,
                  nonneg: bool = False) -> float:
    """`value` as a float, else `error` naming the file (`where`), its line and the field."""
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or (isinstance(value, int) and not -INT64 <= value < INT64) or not math.isfinite(value)):
        raise error(f"{locate(where, field, value)}: field '{field}' must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise error(f"{locate(where, field, value)}: field '{field}' must be positive, got {value!r}")
    if nonneg and value < 0:
        raise error(f"{locate(where, field, value)}: field '{field}' must not be negative, got {value!r}")
    return float(value)
