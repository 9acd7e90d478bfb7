"""The scenario's field declarations (grinding.config.fields) and the checks made from them."""

import dataclasses
import typing

import pytest

from grinding.config import LoadScenario
from grinding.config.fields import ScenarioError, ScenarioFields, _Unwrapped
from grinding.config.scenario import Scenario

FIELDS = list(ScenarioFields(Scenario))


def _BadValues(name: str, f: dataclasses.Field, hint) -> list[str]:
    """Override values that break the declaration of one field (YAML text)."""
    meta = f.metadata
    hint, _ = _Unwrapped(hint)
    is_list = typing.get_origin(hint) is list
    bad = []
    for key, step in (("gt", 0), ("ge", -1), ("lt", 0), ("le", 1)):
        if meta.get(key) is not None:
            bad.append(repr(meta[key] + step))
    if meta.get("choices"):
        bad.append("not_a_choice")
    if is_list:
        n = meta.get("length") or 1
        bad = [f"[{', '.join([v] * n)}]" for v in bad]
        if meta.get("length"):
            bad.append(f"[{', '.join(['0.0'] * (meta['length'] + 1))}]")
    return bad


CASES = [(name, value) for name, f, hint in FIELDS if "unit" in f.metadata
         and not name.startswith("task.raster.") for value in _BadValues(name, f, hint)]


def test_every_field_is_declared_with_a_meaning():
    undeclared = [name for name, f, _ in FIELDS if not f.metadata.get("doc", "").strip()]
    assert not undeclared, f"fields without a Field(doc=...): {undeclared}"


@pytest.mark.parametrize("name, value", CASES)
def test_a_value_breaking_its_declaration_is_one_line_naming_the_field(name, value):
    with pytest.raises(ScenarioError) as e:
        LoadScenario(overrides=[f"{name}={value}"])
    message = str(e.value)
    assert len(message.splitlines()) == 1
    assert f"'{name}" in message, message
