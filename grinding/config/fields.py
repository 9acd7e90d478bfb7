"""One declaration per scenario field: its unit, bounds and meaning, and the checks made from them.

Each field of the scenario's dataclasses is declared with :func:`Field`, which
keeps the unit, the bounds, the allowed choices and the meaning in the
field's ``metadata``. From that one declaration come

- the per-field checks of :func:`CheckFields` (type, finiteness, bounds,
  choices, list lengths), each a one-line :class:`ScenarioError` naming the
  dotted field, e.g. ``scenario field 'task.force_N': must be > 0, got -80``;
- the reference page ``docs/scenario.md`` (:mod:`grinding.config.reference`).

Rules that tie several fields together stay hand-written in
:mod:`grinding.config.validation`.
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from collections.abc import Callable, Iterator, Sequence

# Characters that str.splitlines() breaks a line at.
_LINE_BREAKS = re.compile("[\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")


def OneLine(text: str) -> str:
    """``text`` with its line breaks escaped (as repr shows them): one line."""
    return _LINE_BREAKS.sub(lambda m: repr(m.group())[1:-1], text)


class ScenarioError(ValueError):
    """A scenario file, field or value is invalid; the message names it."""


def Require(ok: bool, field_name: str, message: str) -> None:
    """Raises a one-line ScenarioError naming ``field_name`` unless ``ok``."""
    if not ok:
        raise ScenarioError(OneLine(f"scenario field '{field_name}': {message}"))


def Field(default: typing.Any = dataclasses.MISSING, *,
          factory: Callable[[], typing.Any] | None = None, unit: str = "", doc: str = "",
          gt: float | None = None, ge: float | None = None, lt: float | None = None,
          le: float | None = None, choices: Sequence[str] | None = None,
          length: int | None = None) -> typing.Any:
    """A scenario field: its default, and its unit, bounds and meaning in one place.

    Args:
        default: The default value (or ``factory``, a callable making it, for lists).
        unit: The unit of the value (or of each item of a list), e.g. "N", "m/s";
            "" for a count, a name or a switch, "-" for a dimensionless ratio.
        doc: What the field means, in a sentence or a few.
        gt, ge, lt, le: Bounds of the value (of each item of a list): >, >=, <, <=.
        choices: The strings a text field may hold.
        length: How many numbers a list holds.

    Returns:
        A ``dataclasses.field`` carrying these in its ``metadata``.
    """
    metadata = {"unit": unit, "doc": doc, "gt": gt, "ge": ge, "lt": lt, "le": le,
                "choices": tuple(choices) if choices is not None else None, "length": length}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _number(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def BoundsText(meta: typing.Mapping, is_int: bool = False) -> str:
    """The bounds of a field as the checks word them: "> 0", "in (0, 1]", "1..7"; "" if none."""
    low = ("(", meta.get("gt")) if meta.get("gt") is not None else ("[", meta.get("ge"))
    high = (")", meta.get("lt")) if meta.get("lt") is not None else ("]", meta.get("le"))
    if low[1] is not None and high[1] is not None:
        if is_int and low[0] == "[" and high[0] == "]":
            return f"{_number(low[1])}..{_number(high[1])}"
        return f"in {low[0]}{_number(low[1])}, {_number(high[1])}{high[0]}"
    if low[1] is not None:
        return f"{'>' if low[0] == '(' else '>='} {_number(low[1])}"
    if high[1] is not None:
        return f"{'<' if high[0] == ')' else '<='} {_number(high[1])}"
    return ""


def ChoicesText(choices: Sequence[str]) -> str:
    """'a' or 'b'; 'a', 'b' or 'c'."""
    quoted = [f"'{c}'" for c in choices]
    return quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"


def _IsInBounds(value: float, meta: typing.Mapping) -> bool:
    if isinstance(value, float) and not math.isfinite(value):
        return False
    checks = (("gt", lambda b: value > b), ("ge", lambda b: value >= b),
              ("lt", lambda b: value < b), ("le", lambda b: value <= b))
    return all(meta.get(key) is None or ok(meta[key]) for key, ok in checks)


def _IsNumber(value, hint) -> bool:
    if isinstance(value, bool):
        return False
    return isinstance(value, int) if hint is int else isinstance(value, (int, float))


def _Unwrapped(hint):
    """(X, True) for an optional type hint X | None; (hint, False) otherwise."""
    args = typing.get_args(hint)
    others = [a for a in args if a is not type(None)]
    if len(args) == 2 and len(others) == 1:
        return others[0], True
    return hint, False


def _CheckScalar(value, hint, meta: typing.Mapping, name: str) -> None:
    if hint is bool:
        Require(isinstance(value, bool), name, f"must be true or false, got {value!r}")
        return
    if hint is str:
        Require(isinstance(value, str), name, f"expected str, got {value!r}")
        choices = meta.get("choices")
        if choices:
            Require(value in choices, name, f"must be {ChoicesText(choices)}, got '{value}'")
        return
    if hint not in (int, float):
        return  # a type of Drake's own (plant): checked by hand
    kind = "an integer" if hint is int else "a number"
    Require(_IsNumber(value, hint), name, f"must be {kind}, got {value!r}")
    bounds = BoundsText(meta, hint is int)
    if bounds:
        Require(_IsInBounds(value, meta), name, f"must be {bounds}, got {value}")
    else:
        Require(hint is int or math.isfinite(value), name, f"must be finite, got {value}")


def _CheckList(values, item, meta: typing.Mapping, name: str) -> None:
    Require(isinstance(values, (list, tuple)), name, f"must be a list, got {values!r}")
    if item not in (int, float):
        return  # e.g. list[list[float]]: checked by hand
    ok = all(_IsNumber(v, item) and math.isfinite(v) for v in values)
    Require(ok, name, f"must hold finite numbers, got {values}")
    n = meta.get("length")
    if n is not None:
        Require(len(values) == n, name, f"must hold {n} numbers, got {len(values)}")
    for i, v in enumerate(values):
        _CheckScalar(v, item, meta, f"{name}[{i}]")


def ScenarioFields(cls, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field, typing.Any]]:
    """Every declared field of a dataclass tree: (dotted name, field, type hint), depth first.

    A nested dataclass is a section: its fields are listed, not itself.
    """
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        hint, _ = _Unwrapped(hints[f.name])
        if dataclasses.is_dataclass(hint):
            yield from ScenarioFields(hint, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", f, hints[f.name]


def CheckFields(obj, prefix: str = "") -> None:
    """Checks every field of a dataclass tree against its declaration (:func:`Field`).

    Raises:
        ScenarioError: For the first field whose value breaks its declaration.
    """
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        name = f"{prefix}{f.name}"
        value = getattr(obj, f.name)
        hint, optional = _Unwrapped(hints[f.name])
        if value is None and optional:
            continue
        if dataclasses.is_dataclass(hint):
            Require(isinstance(value, hint), name, "must be a group of fields")
            CheckFields(value, f"{name}.")
            continue
        if "unit" not in f.metadata:
            continue  # not declared with Field
        if typing.get_origin(hint) is list:
            (item,) = typing.get_args(hint)
            _CheckList(value, item, f.metadata, name)
        else:
            _CheckScalar(value, hint, f.metadata, name)
