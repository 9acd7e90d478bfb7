"""Loading a scenario: strict YAML, ``--set`` overrides, then validation.

A scenario file is YAML with one or more named scenarios at its root; YAML
anchors and merge keys derive variants. A misspelled key, a wrong type or an
invalid value is a :class:`ScenarioError` naming the field.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from grinding.config.outputs import WriteText
from grinding.config.scenario import (
    DEFAULT_SCENARIO_FILE,
    DEFAULT_SCENARIO_NAME,
    Scenario,
    ScenarioError,
)
from grinding.config.validation import OneLine, ValidateScenario

# What the YAML parser raises on bad text besides YAMLError (a date like
# 2001-02-30 is a ValueError; deep nesting a RecursionError).
_PARSE_ERRORS = (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError)


def _ParseProblem(e: Exception) -> str:
    """What a failed YAML parse says, in one line, with the line and column if known."""
    problem = getattr(e, "problem", None) or (str(e).splitlines() or [type(e).__name__])[0]
    mark = getattr(e, "problem_mark", None)
    if mark is None:
        return problem
    return f"{problem} (line {mark.line + 1}, column {mark.column + 1})"


class ScenarioYamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats: ``1e5``, ``1.0e5``, ``1E-3``, ``-2.5e-4``.

    PyYAML follows YAML 1.1, where a float needs a dot and a signed exponent
    (``1.0e+5``), so ``1e5`` would be the string "1e5"; users type the former.
    Integers stay integers.
    """


ScenarioYamlLoader.yaml_implicit_resolvers = {
    key: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:float"]
    for key, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
ScenarioYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def LoadYaml(text: str):
    """YAML text as Python data, numbers read as YAML 1.2 reads them (ScenarioYamlLoader)."""
    return yaml.load(text, Loader=ScenarioYamlLoader)  # noqa: S506 (a safe loader)


def _SchemaFields(schema) -> dict[str, typing.Any] | None:
    """The field names and types of a dataclass or a Drake serializable (or an optional one)."""
    schema = _Unwrapped(schema)
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    if schema is MultibodyPlantConfig:
        return {f.name: f.type for f in MultibodyPlantConfig.__fields__}
    return None


def _TypeName(hint) -> str:
    return getattr(hint, "__name__", str(hint))


def _Unwrapped(hint):
    """X for an optional type hint X | None; the hint itself otherwise."""
    args = typing.get_args(hint)
    others = [a for a in args if a is not type(None)]
    return others[0] if len(args) == 2 and len(others) == 1 else hint


def _CheckValue(value, hint, dotted: str) -> None:
    """Raises ScenarioError if ``value`` cannot be a ``hint``, naming the field."""
    if value is None and _Unwrapped(hint) is not hint:
        return
    hint = _Unwrapped(hint)
    if _SchemaFields(hint) is not None:
        if not isinstance(value, dict):
            raise ScenarioError(f"scenario field '{dotted}': must be a group of fields")
        _CheckKeys(value, hint, dotted)
        return
    origin = typing.get_origin(hint)
    if origin is list:
        (item,) = typing.get_args(hint)
        if not isinstance(value, list):
            raise ScenarioError(f"scenario field '{dotted}': must be a list, got {value!r}")
        for i, v in enumerate(value):
            _CheckValue(v, item, f"{dotted}[{i}]")
        return
    ok = {
        float: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
        int: lambda v: isinstance(v, int) and not isinstance(v, bool),
        bool: lambda v: isinstance(v, bool),
        str: lambda v: isinstance(v, str),
    }.get(hint)
    if ok is not None and not ok(value):
        raise ScenarioError(
            f"scenario field '{dotted}': expected {_TypeName(hint)}, got {value!r}"
        )


def _CheckKeys(data, schema, path: str) -> None:
    """Raises ScenarioError naming the first unknown or mistyped field."""
    fields = _SchemaFields(schema)
    if fields is None or not isinstance(data, dict):
        return
    for key, value in data.items():
        dotted = f"{path}.{key}" if path else str(key)
        if key not in fields:
            raise ScenarioError(
                f"unknown scenario field '{dotted}' (known: {', '.join(fields)})"
            )
        _CheckValue(value, fields[key], dotted)


def _ParseOverride(text: str) -> tuple[list[str], typing.Any]:
    if "=" not in text:
        raise ScenarioError(f"--set {text!r}: expected dotted.path=value")
    key, value = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ScenarioError(f"--set {text!r}: empty field name")
    try:
        parsed = LoadYaml(value) if value.strip() else None
    except _PARSE_ERRORS as e:
        raise ScenarioError(
            f"--set {key.strip()}: cannot parse value {value!r}: {_ParseProblem(e)}") from None
    return parts, parsed


def _ApplyOverride(data: dict, parts: list[str], value) -> None:
    node = data
    schema = Scenario
    for i, part in enumerate(parts):
        fields = _SchemaFields(schema)
        dotted = ".".join(parts[: i + 1])
        if fields is None or part not in fields:
            raise ScenarioError(f"--set: unknown scenario field {dotted!r}")
        if i == len(parts) - 1:
            node[part] = value
        else:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ScenarioError(f"--set: {dotted!r} is not a group of fields")
            node, schema = child, fields[part]


def LoadScenario(
    filename: str | Path | None = None,
    *,
    name: str | None = None,
    overrides: typing.Sequence[str] = (),
    text: str | None = None,
) -> Scenario:
    """Loads, overrides and validates a scenario: the first call of every script.

    Everything else (``MakeStation``, ``MakeController``, ``BuildClosedLoop``,
    ``RunScenario``) takes the scenario this returns.

    Args:
        filename: A scenario YAML file whose root maps names to scenarios;
            defaults to the project's ``models/scenarios`` file.
        name: Which scenario of the file; default ``Paper``, or the file's
            only scenario if it holds one (a run's ``scenario.yaml``,
            :func:`WriteScenario`).
        overrides: ``dotted.path=value`` strings, applied in order.
        text: YAML text of one scenario (its root is the scenario) used instead
            of a file; fields it omits keep their defaults.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: With a one-line message naming the file, field or value.
    """
    try:
        return _LoadScenario(filename, name, overrides, text)
    except ScenarioError as e:  # a value quoted in the message may hold a line break
        raise ScenarioError(OneLine(str(e))) from None


def _LoadScenario(filename, name, overrides, text) -> Scenario:
    if text is not None:
        try:
            data = LoadYaml(text)
        except _PARSE_ERRORS as e:
            raise ScenarioError(f"scenario text is not valid YAML: {_ParseProblem(e)}") from None
        data = {} if data is None else data
        source = "scenario text"
    else:
        path = Path(filename) if filename is not None else DEFAULT_SCENARIO_FILE
        if not path.is_file():
            raise ScenarioError(f"scenario file not found: {path}")
        try:
            document = LoadYaml(path.read_text())
        except (OSError, UnicodeDecodeError) as e:
            raise ScenarioError(f"scenario file {path} is unreadable: {e}") from None
        except _PARSE_ERRORS as e:
            raise ScenarioError(
                f"scenario file {path} is not valid YAML: {_ParseProblem(e)}") from None
        if name is None:
            name = DefaultScenarioName(list(document) if isinstance(document, dict) else [])
        if not isinstance(document, dict) or name not in document:
            known = ", ".join(map(str, document)) if isinstance(document, dict) else "none"
            raise ScenarioError(
                f"scenario {name!r} not found in {path} (scenarios: {known})"
            )
        data = document[name]
        data = {} if data is None else data
        source = f"{path}:{name}"
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a mapping of fields")
    for override in overrides:
        _ApplyOverride(data, *_ParseOverride(override))
    _CheckKeys(data, Scenario, "")
    task = data.get("task")
    if isinstance(task, dict) and task.get("raster") is not None and "waypoints_m" not in task:
        # A raster replaces the default waypoints (a written scenario omits the null).
        task["waypoints_m"] = None
    try:
        scenario = yaml_load_typed(schema=Scenario, data=yaml.safe_dump(data))
    except (RuntimeError, ValueError, TypeError, OverflowError) as e:
        raise ScenarioError(f"{source}: {_ParseProblem(e)}") from None
    ValidateScenario(scenario)
    return scenario


def WriteScenario(path: str | Path, scenario: Scenario, name: str) -> None:
    """Writes a scenario file holding ``scenario`` (every field) as its only scenario, ``name``.

    :func:`LoadScenario` (``grinding-sim --scenario PATH``) reads it back to
    an equal scenario, without a name: every run writes its own
    ``scenario.yaml`` so. Written atomically (grinding.config.outputs).
    """
    fields = yaml.safe_load(yaml_dump_typed(scenario))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    WriteText(path,
              "# A scenario, every field (grinding/config/scenario.py documents them): rerun it\n"
              f"# with grinding-sim --scenario {path.name}\n"
              + yaml.safe_dump({name: fields}, sort_keys=False, default_flow_style=None))


def ScenarioNames(filename: str | Path | None = None) -> list[str]:
    """The names of the scenarios in a scenario file (default: the project's); [] if unreadable."""
    path = Path(filename) if filename is not None else DEFAULT_SCENARIO_FILE
    try:
        document = LoadYaml(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return []
    return [str(k) for k in document] if isinstance(document, dict) else []


def DefaultScenarioName(names: typing.Sequence[str]) -> str:
    """The scenario LoadScenario takes without a name: ``Paper``, or a file's only one."""
    return str(names[0]) if len(names) == 1 else DEFAULT_SCENARIO_NAME
