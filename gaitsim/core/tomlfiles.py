"""Reading the project's TOML files (parameters, contact and walk settings, trajectories): one place
for the errors that name the file, and for laying a user's tables over the defaults."""
from __future__ import annotations

import math
import tomllib
from pathlib import Path


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict:
    """The file's tables; an unreadable or malformed file raises `error` naming it."""
    try:
        return tomllib.loads(Path(path).read_text())
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


def overlay(settings: dict, user: dict, where: str, error: type[Exception]) -> None:
    """Update `settings` table by table from `user`, refusing tables and fields it does not have."""
    for table, values in user.items():
        if table not in settings:
            raise error(f"{where}: unknown table [{table}]; expected {sorted(settings)}")
        if not isinstance(values, dict):
            raise error(f"{where}: [{table}] must be a table")
        for key in values:
            if key not in settings[table]:
                raise error(f"{where}: [{table}]: unknown field '{key}'; expected {sorted(settings[table])}")
        settings[table].update(values)


def finite_number(value, where: str, field: str, error: type[Exception], positive: bool = False,
                  nonneg: bool = False) -> float:
    """`value` as a float, else `error` naming the file (`where`) and the field."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise error(f"{where}: field '{field}' must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise error(f"{where}: field '{field}' must be positive, got {value!r}")
    if nonneg and value < 0:
        raise error(f"{where}: field '{field}' must not be negative, got {value!r}")
    return float(value)
