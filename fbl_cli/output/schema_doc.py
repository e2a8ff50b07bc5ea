"""The study file's field reference, generated from the pydantic schema so it cannot drift.

``python -m fbl_cli.output.schema_doc`` writes ``docs/study_fields.md``; ``--check`` exits 1 when the
committed file differs from what the schema gives (tests/test_schema_doc.py runs the same check).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import types
import typing
from pathlib import Path

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from fbl_cli.schema import Study

DEFAULT_PATH = Path("docs") / "study_fields.md"  # run from the repository root
_UNIT = re.compile(r"\s*\[([^\]]*)\]\s*$")
_BOUNDS = ((at.Gt, "gt", "> {}"), (at.Ge, "ge", ">= {}"), (at.Lt, "lt", "< {}"), (at.Le, "le", "<= {}"),
           (at.MinLen, "min_length", "length >= {}"), (at.MaxLen, "max_length", "length <= {}"))
MAX_DEFAULT = 80  # characters of a default shown in the table; longer ones are summarised


def _is_model(tp) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _union_args(tp) -> tuple | None:
    origin = typing.get_origin(tp)
    return typing.get_args(tp) if origin is typing.Union or origin is types.UnionType else None


def type_text(tp) -> str:
    """A field's type in YAML terms: number, text, list of X, one of 'a' | 'b', a model's name."""
    if tp is float:
        return "number"
    if tp is int:
        return "integer"
    if tp is bool:
        return "true/false"
    if tp is str:
        return "text"
    if tp is type(None):
        return "null"
    if _is_model(tp):
        return f"[{tp.__name__}](#{tp.__name__.lower()})"
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Annotated:
        info = next((a for a in args[1:] if isinstance(a, FieldInfo)), None)
        inner = type_text(args[0])
        return f"{inner}, chosen by `{info.discriminator}`" if info is not None and info.discriminator else inner
    if origin is typing.Literal:
        return " | ".join(f"`{json.dumps(a)}`" for a in args)
    union = _union_args(tp)
    if union is not None:
        return " or ".join(type_text(a) for a in union)
    if origin in (tuple, list):
        if len(args) == 2 and args[1] is Ellipsis or origin is list:
            return f"list of {type_text(args[0])}"
        return "[" + ", ".join(type_text(a) for a in args) + "]"
    if origin is dict:
        return f"mapping of {type_text(args[0])} to {type_text(args[1])}"
    return getattr(tp, "__name__", str(tp))


def models_in(tp) -> list[type[BaseModel]]:
    """The schema models a type annotation refers to, in the order they appear."""
    if _is_model(tp):
        return [tp]
    out = []
    for arg in typing.get_args(tp):
        if not isinstance(arg, FieldInfo):
            out += models_in(arg)
    return out


def default_text(field: FieldInfo) -> str:
    """The default as it would be written in YAML, 'required' without one, a summary when long."""
    if field.is_required():
        return "required"
    value = field.default_factory() if field.default_factory is not None else field.default
    if value is PydanticUndefined:
        return "required"
    if _is_model(type(value)):
        return f"the {type(value).__name__} defaults"
    data = [v.model_dump(mode="json") if isinstance(v, BaseModel) else v for v in value] \
        if isinstance(value, (tuple, list)) else value
    text = json.dumps(data, separators=(", ", ": "))
    if len(text) <= MAX_DEFAULT:
        return f"`{text}`"
    names = [d.get("name") for d in data if isinstance(d, dict)] if isinstance(data, list) else []
    if names and all(names):
        return f"{len(names)} items: " + ", ".join(f"`{n}`" for n in names)
    return f"`{text[:MAX_DEFAULT]}...`"


def constraint_text(field: FieldInfo) -> str:
    parts = []
    for meta in field.metadata:
        for cls, attr, fmt in _BOUNDS:
            if isinstance(meta, cls):
                parts.append(fmt.format(getattr(meta, attr)))
    return ", ".join(parts)


def split_unit(description: str | None) -> tuple[str, str]:
    """('text', 'unit') from a description ending in '[unit]'; '(units per X)' names a model; else no unit."""
    text = (description or "").strip()
    match = _UNIT.search(text)
    if match:
        return text[:match.start()].strip(), match.group(1)
    if "(units per" in text:
        return text, "see the model"
    return text, "not stated"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def model_section(model: type[BaseModel], used_at: list[str]) -> list[str]:
    """A heading, the model's docstring and a table of its fields."""
    doc = " ".join((model.__doc__ or "").strip().split("\n\n")[0].split())
    lines = [f"## {model.__name__}", "", doc, "", "Used at: " + ", ".join(f"`{p}`" for p in used_at), "",
             "| field | type | default | allowed | unit | description |", "|---|---|---|---|---|---|"]
    for name, field in model.model_fields.items():
        text, unit = split_unit(field.description)
        lines.append(f"| `{field.alias or name}` | {_cell(type_text(field.annotation))} | {_cell(default_text(field))} "
                     f"| {constraint_text(field)} | {_cell(unit)} | {_cell(text)} |")
    return lines + [""]


def _container_suffix(tp) -> str:
    """How a path continues into a field's items: '[]' for a list, '.<name>' for a mapping, '' otherwise."""
    union = _union_args(tp)
    for t in union if union is not None else (tp,):
        origin = typing.get_origin(t)
        if origin in (tuple, list) and models_in(t):
            return "[]"
        if origin is dict and models_in(t):
            return ".<name>"
    return ""


def collect(root: type[BaseModel]) -> dict[type[BaseModel], list[str]]:
    """Every model reachable from ``root`` (breadth first) with every YAML path where it appears."""
    found: dict[type[BaseModel], list[str]] = {root: ["(top level)"]}
    queue = [(root, "")]
    while queue:  # the schema has no cycles, so every path is visited once
        model, prefix = queue.pop(0)
        for name, field in model.model_fields.items():
            where = f"{prefix}{field.alias or name}" + _container_suffix(field.annotation)
            for sub in models_in(field.annotation):
                paths = found.setdefault(sub, [])
                if where not in paths:
                    paths.append(where)
                    queue.append((sub, f"{where}."))
    return found


def generate(root: type[BaseModel] = Study) -> str:
    """The whole reference as Markdown."""
    lines = ["# Study file fields", "",
             "Generated from the pydantic schema (`fbl_cli/schema/`) by `python -m fbl_cli.output.schema_doc`; "
             "do not edit by hand (a test compares this file with the schema). Every quantity is SI; the unit "
             "column is the one the schema's description states. Unknown keys are refused.", ""]
    models = collect(root)
    lines += ["Models: " + ", ".join(f"[{m.__name__}](#{m.__name__.lower()})" for m in models), ""]
    for model, used_at in models.items():
        lines += model_section(model, used_at)
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fbl_cli.output.schema_doc", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_PATH, help="Markdown file to write")
    parser.add_argument("--check", action="store_true", help="exit 1 if the file differs from the schema")
    args = parser.parse_args(argv)
    text = generate()
    if args.check:
        current = args.out.read_text(encoding="utf-8") if args.out.is_file() else ""
        if current != text:
            print(f"{args.out}: out of date; run python -m fbl_cli.output.schema_doc", file=sys.stderr)
            return 1
        return 0
    from fbl_cli.output.files import atomic_write_text

    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
