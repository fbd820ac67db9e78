"""Typed access to a parsed study file, with messages that name the key and the file.

:class:`StudyReader` is what every table's reader (:mod:`imubio.study.tables`,
:mod:`imubio.study.sets`, :mod:`imubio.study.parse`) asks for its values: a key of the right
type, one of a few choices, a number > 0, a list of channel names, a file that exists. A key a
table does not take (:data:`imubio.study.study_schema.KEYS`: a typo, a key in the wrong table)
is refused with the keys the table takes and a "did you mean".
"""

from __future__ import annotations

import difflib
from pathlib import Path

import numpy as np

from imubio.errors import StudyError
from imubio.files.tables import TableLayout
from imubio.study.study_schema import KEYS, SCHEMA

__all__ = ["StudyReader", "is_number"]

_LAYOUT_KEYS = tuple(SCHEMA["imu.layout"])


def is_number(value) -> bool:
    """A TOML integer or float (TOML booleans are Python bools, which are not numbers here)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class StudyReader:
    """Typed access to a parsed study with messages that name the key and the file."""

    def __init__(self, doc: dict, where: Path):
        self.doc, self.where = doc, where

    def suggest(self, key: str, valid) -> str:
        """``"; did you mean 'x'?"`` for the nearest valid key, or where else the key belongs."""
        close = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.6)
        if close:
            return f"; did you mean {close[0]!r}?"
        homes = [t for t, keys in KEYS.items() if key in keys and t]
        return f"; {key!r} belongs in [{homes[0]}]" if homes else ""

    def refuse_unknown(self, table: dict, name: str) -> None:
        """Raise when ``table`` holds a key :data:`KEYS` does not list for it."""
        valid = KEYS[name]
        for key in table:
            if key not in valid:
                where = f"[{name}]" if name else "the top level"
                raise StudyError(f"{self.where}: {where} has an unknown key {key!r}"
                                 f"{self.suggest(key, valid)} ({where} takes {', '.join(valid)})")

    def table(self, key: str, required: bool = True) -> dict:
        value = self.doc.get(key)
        if value is None and not required:
            return {}
        if not isinstance(value, dict):
            got = "missing" if value is None else f"{value!r}, not a table"
            raise StudyError(f"{self.where}: the [{key}] table is {got}; see data/study.toml "
                             "for a complete example")
        self.refuse_unknown(value, key)
        return value

    def get(self, table: dict, dotted: str, kind, default=...):
        key = dotted.rsplit(".", 1)[-1]
        if key not in table:
            if default is ...:
                raise StudyError(f"{self.where}: {dotted} is missing")
            return default
        value = table[key]
        if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise StudyError(f"{self.where}: {dotted} is {value!r}; expected {names}")
        return value

    def choice(self, table: dict, dotted: str, options: tuple, default):
        """An optional string that must be one of ``options``."""
        value = self.get(table, dotted, str, default)
        if value is not None and value not in options:
            raise StudyError(f"{self.where}: {dotted} is {value!r}; it must be one of "
                             f"{', '.join(repr(o) for o in options)}"
                             + self.suggest(value, options))
        return value

    def names(self, table: dict, dotted: str, count: int, expected: str) -> tuple[str, ...]:
        value = self.get(table, dotted, list)
        if len(value) != count or not all(isinstance(v, str) and v for v in value):
            raise StudyError(f"{self.where}: {dotted} is {value!r}; expected {expected}")
        if len(set(value)) != len(value):
            raise StudyError(f"{self.where}: {dotted} names a channel twice ({value}); each axis "
                             "needs its own channel")
        return tuple(value)

    def numbers(self, table: dict, dotted: str, count: int, expected: str) -> np.ndarray | None:
        """An optional list of ``count`` finite numbers, or None when the key is absent."""
        key = dotted.rsplit(".", 1)[-1]
        if key not in table:
            return None
        value = table[key]
        if (not isinstance(value, list) or len(value) != count
                or not all(is_number(v) for v in value) or not np.all(np.isfinite(value))):
            raise StudyError(f"{self.where}: {dotted} is {value!r}; expected {expected}")
        return np.asarray(value, dtype=float)

    def positive(self, table: dict, dotted: str, default: float, allow_zero: bool = False) -> float:
        """An optional number > 0 (or ≥ 0), with the key named when it is not."""
        key = dotted.rsplit(".", 1)[-1]
        value = table.get(key, default)
        if not is_number(value) or not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
            bound = "≥ 0" if allow_zero else "> 0"
            raise StudyError(f"{self.where}: {dotted} is {value!r}; expected a number {bound}")
        return float(value)

    def rails(self, table: dict, dotted: str) -> tuple[float, float] | None:
        """Optional output limits (low, high) of a sensor, in the study's IMU units."""
        pair = self.numbers(table, dotted, 2, "two numbers (low, high): where the output clips")
        if pair is None:
            return None
        if not pair[0] < pair[1]:
            raise StudyError(f"{self.where}: {dotted} is {list(pair)}; low must be below high")
        return float(pair[0]), float(pair[1])

    def existing(self, relative: str, what: str) -> Path:
        path = (self.where.parent / relative).resolve()
        if not path.exists():
            raise StudyError(f"{self.where}: {what} names {relative!r}, which does not exist "
                             f"(looked for {path})")
        return path

    def layout(self, parent: dict, key: str, time_column: str | None) -> TableLayout:
        """The :class:`~imubio.files.tables.TableLayout` a sub-table (``imu.layout``, ``optical.layout``)
        describes, its keys checked."""
        table = self.get(parent, key, dict, {})
        self.refuse_unknown(table, key)
        # a rate without a time column: time is index / rate (TOML has no null to say "none")
        kw = {"time_column": None if "rate_hz" in table and "time_column" not in table else time_column}
        for k in _LAYOUT_KEYS:
            if k in table:
                kw[k] = table[k]
        try:
            return TableLayout(**kw)
        except (TypeError, ValueError) as err:
            raise StudyError(f"{self.where}: [{key}] is not a valid table layout: {err}") from None
