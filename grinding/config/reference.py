"""The scenario's reference page, ``docs/scenario.md``, generated from the field declarations.

Every field of :class:`~grinding.config.scenario.Scenario` is declared once
(:func:`grinding.config.fields.Field`: its default, unit, bounds or choices
and meaning); this module writes them out as Markdown tables, one per section,
with a table of contents. The page is committed and a test regenerates it and
compares, so it cannot drift from the code. Regenerate it with::

    python -m grinding.config.reference docs/scenario.md
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import typing

from pydrake.multibody.plant import MultibodyPlantConfig

from grinding.config.fields import BoundsText, ChoicesText, _Unwrapped
from grinding.config.outputs import WriteText
from grinding.config.scenario import Scenario

REGENERATE_COMMAND = "python -m grinding.config.reference docs/scenario.md"

_TOP_LEVEL = "Top level"


def _Yaml(value) -> str:
    """A value as it would be written in a scenario file (YAML flow style)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_Yaml(v) for v in value) + "]"
    if isinstance(value, MultibodyPlantConfig):
        default = MultibodyPlantConfig()
        changed = [f"{f.name}: {_Yaml(getattr(value, f.name))}"
                   for f in MultibodyPlantConfig.__fields__
                   if getattr(value, f.name) != getattr(default, f.name)]
        return "{" + ", ".join(changed) + "}"
    return str(value)


def _Default(f: dataclasses.Field):
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return f.default


def _TypeText(hint) -> str:
    inner, optional = _Unwrapped(hint)
    if typing.get_origin(inner) is list:
        (item,) = typing.get_args(inner)
        text = f"list[{_TypeText(item)}]"
    else:
        text = getattr(inner, "__name__", str(inner))
    return f"{text} or null" if optional else text


def _AllowedText(meta: typing.Mapping, hint) -> str:
    """The bounds, choices and length of a field, in words; "" if it has none."""
    inner, _ = _Unwrapped(hint)
    item = inner
    parts = []
    if typing.get_origin(inner) is list:
        (item,) = typing.get_args(inner)
        if meta.get("length") is not None:
            parts.append(f"{meta['length']} numbers")
    if meta.get("choices"):
        parts.append(ChoicesText(meta["choices"]))
    bounds = BoundsText(meta, item is int)
    if bounds:
        parts.append(f"each {bounds}" if item is not inner else bounds)
    return ", ".join(parts)


def _Cell(text: str) -> str:
    """Text safe in a Markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _Sections(cls=Scenario, prefix: str = "", title: str | None = None, note: str = ""):
    """(section name, section docstring, [(dotted name, field, hint)]), depth first.

    ``note`` is added to the section's text: what the field holding it says.
    """
    hints = typing.get_type_hints(cls)
    own, nested = [], []
    for f in dataclasses.fields(cls):
        inner, _ = _Unwrapped(hints[f.name])
        if dataclasses.is_dataclass(inner):
            note = f.metadata.get("doc", "")
            if f.default is None:
                note += " Optional: null by default."
            nested.append((f"{prefix}{f.name}", inner, note.strip()))
        else:
            own.append((f"{prefix}{f.name}", f, hints[f.name]))
    name = title or prefix.rstrip(".")
    doc = (cls.__doc__ or "").strip().split("\n\n")[0]
    result = [(name, " ".join(f"{doc} {note}".split()), own)] if own else []
    for dotted, inner, inner_note in nested:
        result += _Sections(inner, f"{dotted}.", note=inner_note)
    return result


def _Anchor(title: str) -> str:
    """GitHub's anchor for a heading: lower case, spaces as dashes, punctuation dropped."""
    kept = "".join(c for c in title.lower() if c.isalnum() or c in " -_")
    return kept.replace(" ", "-")


def ReferenceMarkdown() -> str:
    """The text of ``docs/scenario.md``: every scenario field, grouped by section.

    Returns:
        Markdown: a table of contents, then per section a table of each field's
        dotted name, type, default, unit, allowed values and meaning.
    """
    sections = _Sections(Scenario, "", _TOP_LEVEL)
    sections = [s for s in sections if s[0] != _TOP_LEVEL] + [
        s for s in sections if s[0] == _TOP_LEVEL]
    count = sum(len(s[2]) for s in sections)
    lines = [
        "# Scenario reference",
        "",
        "<!-- Generated from the field declarations in grinding/config/scenario.py: "
        "do not edit. -->",
        f"<!-- Regenerate: {REGENERATE_COMMAND} -->",
        "",
        f"Every field of a scenario ({count} of them), as declared in "
        "`grinding/config/scenario.py` (`Field(...)`: default, unit, bounds, meaning). "
        "A scenario file (`models/scenarios/grinding.scenarios.yaml`) sets them by section; "
        "`--set section.field=value` sets one from the command line. The loader checks each "
        "value against its declaration (*Allowed*) and the rules that tie fields together "
        "(`grinding/config/validation.py`); an error is one line naming the field. "
        "Units: `-` is a dimensionless ratio, an empty unit a count, a name or a switch.",
        "",
        "## Contents",
        "",
    ]
    for name, _, fields in sections:
        title = name if name == _TOP_LEVEL else f"`{name}`"
        lines.append(f"- [{title}](#{_Anchor(name)}) ({len(fields)})")
    for name, doc, fields in sections:
        lines += ["", f"## {name}", ""]
        if doc:
            lines += [doc, ""]
        lines += ["| Field | Type | Default | Unit | Allowed | Meaning |",
                  "|---|---|---|---|---|---|"]
        for dotted, f, hint in fields:
            meta = f.metadata
            default = _Default(f)
            shown = f"`{_Cell(_Yaml(default))}`"
            if isinstance(default, MultibodyPlantConfig):
                shown += " (Drake's defaults otherwise)"
            row = (f"`{dotted}`", _TypeText(hint), shown,
                   meta.get("unit", ""), _AllowedText(meta, hint), meta.get("doc", ""))
            lines.append("| " + " | ".join(_Cell(c) for c in row) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Writes the reference page to PATH (atomically), or prints it."""
    parser = argparse.ArgumentParser(
        prog="python -m grinding.config.reference",
        description="Generate the scenario's reference page from its field declarations.")
    parser.add_argument("path", nargs="?", help="where to write it (docs/scenario.md); "
                        "without it, print it")
    args = parser.parse_args(argv)
    text = ReferenceMarkdown()
    if args.path:
        WriteText(args.path, text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
