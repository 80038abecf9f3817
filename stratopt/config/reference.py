"""The YAML reference: Markdown tables of every field, generated from the schemas themselves.

The documentation's reference page (``docs/`` is built with mkdocs, whose hook
``docs/hooks.py`` calls :func:`render_reference` at every build) is never written by hand, so it
cannot drift from the code:

* run configs and problem files: the pydantic models of :mod:`stratopt.config.schema` are walked
  field by field (type, default, constraint from the field's metadata; description from the field's
  docstring (:func:`attribute_docstrings`), an explicit ``Field(description=...)``, or a ``#:``
  comment above it);
* the ``limits:`` section of a problem: :data:`stratopt.timing.limits.LIMIT_KINDS`;
* finger-relocation problems and runs: the models of :mod:`stratopt.config.relocation_schema`
  (:data:`RELOCATION_SECTIONS`), walked in the same way; their ``options:`` are generated from the
  planners' option dataclasses (defaults, and descriptions from the numpy-style docstrings).

:func:`render_cli` renders a click (typer) command group as Markdown; the hook passes it the
``stratopt`` command, so the CLI page follows the commands and options as they are defined.

``python -m stratopt.config.reference`` prints the YAML reference (``--cli``: the CLI page).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import json
import re
import sys
import textwrap
import types
import typing
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import annotated_types
from pydantic import AfterValidator, BaseModel, BeforeValidator
from pydantic.fields import FieldInfo

from stratopt.config import schema

__all__ = [
    "RELOCATION_SECTIONS",
    "FieldRow",
    "markdown_docstring",
    "model_rows",
    "nested_models",
    "numpy_attributes",
    "cli_help",
    "render_cli",
    "render_reference",
    "source_strings",
    "undocumented_fields",
]

NO_DESCRIPTION = "(no description)"
"""Text shown for a field without a docstring (:func:`undocumented_fields` lists them)."""

#: Sections of a problem file that the schema keeps free-form (``dict``) and another module
#: validates with a model of its own: (field, "module:Model"). A module that is not importable
#: is left out of the page.
SEPARATE_SECTIONS: tuple[tuple[str, str], ...] = (
    ("drawing", "stratopt.config.drawing:DrawingModel"),
)

#: The relocation schemas of :mod:`stratopt.config.relocation_schema` on the page: (title, model).
RELOCATION_SECTIONS: tuple[tuple[str, str], ...] = (
    ("Multi-surface problems (model A)", "SurfacesProblemModel"),
    ("Regrasp problems (model B)", "RegraspProblemModel"),
    ("Relocation runs (model A)", "RelocationRunModel"),
    ("Regrasp runs (model B)", "RegraspRunModel"),
)

#: What the validators of :mod:`stratopt.config.schema` accept, by validator function name.
_VALIDATED_TYPES = {
    "_constant": "number",
    "_scalar": "number or expression",
    "_identifier": "name",
    "_run_name": "name",
    "_element": "Hall element",
}


@dataclass(frozen=True)
class FieldRow:
    """One row of a reference table."""

    name: str
    type: str
    default: str
    constraint: str
    description: str


# -- docstrings ---------------------------------------------------------------------------------


def markdown_docstring(text: str | None) -> str:
    """A reST/numpy docstring as Markdown: Sphinx roles become code, ``Attributes`` sections go.

    Double-backtick literals are already Markdown code spans; ``:mod:`x``` and ``:class:`~a.B```
    become ```x``` and ```B```. Numpy sections (``Attributes``, ``Parameters``, ...) are dropped:
    their content is rendered as tables.
    """
    if not text:
        return ""
    text = inspect.cleandoc(text)
    text = re.sub(r"\n(Attributes|Parameters|Raises|Returns)\n-+\n.*", "", text, flags=re.S)
    text = re.sub(r":[a-z]+:`~?([^`]+)`", lambda m: f"`{m.group(1).split('.')[-1]}`", text)
    return text.strip()


def _one_line(text: str | None) -> str:
    """Docstring text as one table cell: paragraphs joined, pipes escaped, and ``<``, ``>``
    outside code spans written as entities (``results/<name>`` is not an HTML tag)."""
    text = " ".join(markdown_docstring(text).split()).replace("|", "\\|")
    parts = re.split(r"(`+[^`]*`+)", text)
    return "".join(
        p if p.startswith("`") else p.replace("<", "&lt;").replace(">", "&gt;") for p in parts
    )


def numpy_attributes(doc: str | None) -> dict[str, str]:
    """Descriptions per name from the ``Attributes`` section of a numpy-style docstring.

    ``a, b : float`` documents both ``a`` and ``b`` with the same text.
    """
    if not doc:
        return {}
    lines = inspect.cleandoc(doc).splitlines()
    out: dict[str, str] = {}
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "Attributes") + 2
    except StopIteration:
        return out
    names: list[str] = []
    body: list[str] = []

    def flush() -> None:
        for name in names:
            out[name] = " ".join(" ".join(body).split())

    for line in lines[start:]:
        if line and not line.startswith(" "):
            if re.fullmatch(r"[A-Z][a-z]+", line.strip()):
                break  # the next section
            flush()
            names = [n.strip() for n in line.split(":")[0].split(",")]
            body = []
        else:
            body.append(line.strip())
    flush()
    return out


def attribute_docstrings(model: type[BaseModel]) -> dict[str, str]:
    """The docstrings written under the fields of ``model`` and of the models it inherits from.

    A string statement right after an annotated field (``name: type = default`` then
    ``\"\"\"text\"\"\"``) documents that field, as Sphinx and pydantic's
    ``use_attribute_docstrings`` read it; a field documented in a subclass overrides its base.
    Read from the source here, for the reference only: building every schema with
    ``use_attribute_docstrings`` walked the import stack once per model (a tenth of a second of
    every command's start, for text only the documentation uses).
    """
    out: dict[str, str] = {}
    for cls in reversed(model.__mro__):
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)) or cls is BaseModel:
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
        except (OSError, TypeError, SyntaxError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for stmt, after in zip(body, [*body[1:], None], strict=True):
            if (
                isinstance(stmt, ast.AnnAssign)
                and isinstance(stmt.target, ast.Name)
                and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)
            ):
                out[stmt.target.id] = inspect.cleandoc(after.value.value)
    return out


def _comment_descriptions(model: type[BaseModel]) -> dict[str, str]:
    """``#: text`` comments directly above the fields of ``model`` (Sphinx's attribute comments)."""
    try:
        source, first = inspect.getsourcelines(model)
    except (OSError, TypeError):
        return {}
    out: dict[str, str] = {}
    pending: list[str] = []
    for line in source:
        stripped = line.strip()
        if stripped.startswith("#:"):
            pending.append(stripped[2:].strip())
            continue
        match = re.match(r"([A-Za-z_][A-Za-z0-9_]*)\s*:", stripped)
        if match and pending:
            out[match.group(1)] = " ".join(pending)
        pending = []
    return out


# -- types, defaults and constraints ------------------------------------------------------------


def _constraint_text(metadata: Iterable[Any]) -> list[str]:
    parts: list[str] = []
    for item in metadata:
        if isinstance(item, annotated_types.Gt):
            parts.append(f"> {item.gt:g}")
        elif isinstance(item, annotated_types.Ge):
            parts.append(f">= {item.ge:g}")
        elif isinstance(item, annotated_types.Lt):
            parts.append(f"< {item.lt:g}")
        elif isinstance(item, annotated_types.Le):
            parts.append(f"<= {item.le:g}")
        elif isinstance(item, annotated_types.MinLen):
            parts.append(f"at least {item.min_length} item{'s' if item.min_length > 1 else ''}")
        elif isinstance(item, annotated_types.MaxLen):
            parts.append(f"at most {item.max_length} items")
        elif isinstance(item, (AfterValidator, BeforeValidator)) and hasattr(item.func, "limit"):
            limit = item.func.limit  # a stratopt.budget limit (stratopt.config.schema.within)
            side = ">=" if limit.is_floor else ("at most" if item.func.what else "<=")
            unit = f" {item.func.what}" if item.func.what else ""
            parts.append(f"{side} {limit.default:g}{unit} ({limit.name})")
    return parts


def _flat_metadata(metadata: Iterable[Any]) -> list[Any]:
    out: list[Any] = []
    for item in metadata:
        if isinstance(item, FieldInfo):
            out.extend(_flat_metadata(item.metadata))
        else:
            out.append(item)
    return out


def _validated_name(metadata: Iterable[Any]) -> str | None:
    for item in metadata:
        if isinstance(item, BeforeValidator):
            name = getattr(item.func, "__name__", "")
            if name in _VALIDATED_TYPES:
                return _VALIDATED_TYPES[name]
    return None


def _section_anchor(model: type[BaseModel]) -> str:
    return model.__name__.lower()


def _type_text(annotation: Any, metadata: Sequence[Any] = ()) -> str:
    """A readable YAML type for an annotation (nested constraints written inline)."""
    metadata = _flat_metadata(metadata)
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        base, *extra = typing.get_args(annotation)
        inner = _flat_metadata(extra)
        text = _type_text(base, inner)
        bounds = _constraint_text(inner)
        return f"{text} {' '.join(bounds)}" if bounds else text
    validated = _validated_name(metadata)
    if validated is not None:
        return validated
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        text = " or ".join(_type_text(a) for a in args)
        return f"{text} or null" if len(args) < len(typing.get_args(annotation)) else text
    if origin is Literal:
        return " \\| ".join(f"`{v}`" for v in typing.get_args(annotation))
    if origin in (list, tuple):
        args = typing.get_args(annotation)
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            return "[" + ", ".join(_type_text(a) for a in args) + "]"
        return f"list of {_type_text(args[0])}" if args else "list"
    if origin is dict:
        key, value = typing.get_args(annotation)
        return f"mapping {_type_text(key)} → {_type_text(value)}"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return f"mapping ([{annotation.__name__}](#{_section_anchor(annotation)}))"
    simple = {bool: "boolean", int: "integer", float: "number", str: "string", Path: "path"}
    if annotation in simple:
        return simple[annotation]
    if annotation is Any:
        return "any"
    return getattr(annotation, "__name__", str(annotation))


def _yaml_value(value: Any) -> str:
    if isinstance(value, BaseModel):
        return "(defaults below)"
    if isinstance(value, Path):
        value = str(value)
    if isinstance(value, tuple):
        value = list(value)
    return f"`{json.dumps(value)}`"


# -- rows ---------------------------------------------------------------------------------------


def model_rows(model: type[BaseModel]) -> list[FieldRow]:
    """Reference rows of the fields of a pydantic model, in declaration order."""
    comments = _comment_descriptions(model)
    docstrings = attribute_docstrings(model)
    attributes = numpy_attributes(model.__doc__)
    rows = []
    for name, info in model.model_fields.items():
        if info.is_required():
            default = "required"
        elif info.default_factory is not None:
            default = _yaml_value(info.default_factory())
        else:
            default = _yaml_value(info.default)
        constraints = _constraint_text(_flat_metadata(info.metadata))
        if typing.get_origin(info.annotation) is Literal:
            constraints.append("one of the values")
        description = (
            info.description or docstrings.get(name) or comments.get(name) or attributes.get(name)
        )
        rows.append(
            FieldRow(
                name=name,
                type=_type_text(info.annotation, info.metadata),
                default=default,
                constraint=", ".join(constraints),
                description=_one_line(description) or NO_DESCRIPTION,
            )
        )
    return rows


def nested_models(model: type[BaseModel]) -> Iterator[type[BaseModel]]:
    """Models used as the types of ``model``'s fields, and theirs (depth first, no repeats)."""
    seen: set[type] = set()

    def walk(annotation: Any) -> Iterator[type[BaseModel]]:
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            if annotation not in seen:
                seen.add(annotation)
                yield annotation
                for info in annotation.model_fields.values():
                    yield from walk(info.annotation)
            return
        for arg in typing.get_args(annotation):
            yield from walk(arg)

    for info in model.model_fields.values():
        yield from walk(info.annotation)


def undocumented_fields() -> list[str]:
    """``Model.field`` for every schema field that has no description (should be empty)."""
    from stratopt.config import relocation_schema

    missing = []
    relocation = [getattr(relocation_schema, top) for _, top in RELOCATION_SECTIONS]
    for top in (schema.RunModel, schema.ProblemModel, *relocation):
        for model in (top, *nested_models(top)):
            for row in model_rows(model):
                if row.description == NO_DESCRIPTION:
                    missing.append(f"{model.__name__}.{row.name}")
    return missing


def _table(rows: Iterable[FieldRow]) -> list[str]:
    out = ["| field | type | default | constraint | description |", "|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| `{r.name}` | {r.type} | {r.default} | {r.constraint} | {r.description} |")
    return out


def _model_section(model: type[BaseModel], heading: str, key: str | None) -> list[str]:
    title = f"`{key}:`" if key else "Top-level keys"
    out = [f"{heading} {title} {{#{_section_anchor(model)}}}", ""]
    doc = markdown_docstring(model.__doc__)
    if doc:
        out += [doc, ""]
    return [*out, *_table(model_rows(model)), ""]


def _section_keys(top: type[BaseModel], prefix: str = "") -> dict[type[BaseModel], str]:
    """The YAML path under which each nested model appears first (``a.<name>``, ``a[].b``)."""
    keys: dict[type[BaseModel], str] = {}

    def walk(annotation: Any, path: str) -> None:
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            if annotation not in keys:
                keys[annotation] = path
                for name, info in annotation.model_fields.items():
                    walk(info.annotation, f"{path}.{name}")
            return
        origin = typing.get_origin(annotation)
        args = typing.get_args(annotation)
        if origin is dict:
            walk(args[1], f"{path}.<name>")
        elif origin in (list, tuple):
            for arg in args:
                walk(arg, f"{path}[]")
        else:
            for arg in args:
                walk(arg, path)

    for name, info in top.model_fields.items():
        walk(info.annotation, f"{prefix}{name}")
    return keys


def render_reference() -> str:
    """The Markdown page of every YAML field of problem files and run configs."""
    from stratopt.expr import ALLOWED_FUNCTIONS, CONSTANTS
    from stratopt.timing import limits as limits_module

    lines = [
        "# YAML reference",
        "",
        "<!-- Generated by stratopt.config.reference.render_reference at every docs build. -->",
        "",
        "This page is generated from the schemas when the documentation is built "
        "(`stratopt/config/schema.py`, `stratopt/config/relocation_schema.py`, the limits of "
        "`stratopt/timing/limits.py`), so it lists exactly the fields the loaders "
        "accept. Print it in a terminal with `python -m stratopt.config.reference`.",
        "",
        "Conventions of every table:",
        "",
        "- unknown keys are errors that list the allowed keys; every error names the file, the "
        "line and the field;",
        "- **number**: a YAML number or a constant expression string (`pi/2`, `2*l`, `1e-9`; YAML "
        "1.1 reads `1e-9` as a string), evaluated with the problem's parameters;",
        "- **name**: a letter, then letters, digits or `_` (run and problem names may also "
        "contain `-`); names of functions and constants are reserved;",
        "- **expression**: a formula in the declared names, numbers, `+ - * / **` and the "
        "functions "
        + ", ".join(f"`{f}`" for f in sorted(ALLOWED_FUNCTIONS))
        + "; constants "
        + ", ".join(f"`{c}`" for c in sorted(CONSTANTS))
        + ". Expressions are parsed by a whitelist, never evaluated as Python;",
        "- **Hall element**: a bracket of generator numbers such as `[1,[1,2]]` (generators "
        "numbered from 1 in the order `stratopt check` prints);",
        "- **null**: YAML `null` or `~` (or the key left out).",
        "",
        "## Problem files (`problems/*.yaml`)",
        "",
    ]
    keys = _section_keys(schema.ProblemModel)
    lines += _model_section(schema.ProblemModel, "###", None)
    for model in nested_models(schema.ProblemModel):
        lines += _model_section(model, "###", keys.get(model))
    for field_name, target in SEPARATE_SECTIONS:
        module_name, _, class_name = target.partition(":")
        try:
            section = getattr(importlib.import_module(module_name), class_name)
        except (ImportError, AttributeError):
            continue
        lines += _model_section(section, "###", field_name)
        nested = _section_keys(section, prefix=f"{field_name}.")
        for model in nested_models(section):
            lines += _model_section(model, "####", nested.get(model))
    lines += [
        "### `limits:` {#limits}",
        "",
        markdown_docstring(limits_module.__doc__),
        "",
        "| section | bounds | names |",
        "|---|---|---|",
    ]
    for kind in limits_module.LIMIT_KINDS:
        names = "states" if kind.startswith("state_") else "inputs"
        bound = "acceleration" if kind.endswith("acceleration") else "velocity"
        lines.append(f"| `{kind}` | {bound} bound per {names[:-1]} (> 0, finite) | {names} |")
    lines += [
        "",
        "## Run configs (`configs/*.yaml`)",
        "",
    ]
    keys = _section_keys(schema.RunModel)
    lines += _model_section(schema.RunModel, "###", None)
    for model in nested_models(schema.RunModel):
        lines += _model_section(model, "###", keys.get(model))

    from stratopt.config import relocation as loader
    from stratopt.config import relocation_schema as rs

    lines += [
        "## Finger relocation (problems with a `manipulation:` section)",
        "",
        markdown_docstring(loader.__doc__),
        "",
        "The models and the algorithm are described in [Finger relocation](relocation.md).",
        "",
    ]
    shown = {schema.RunModel, schema.ProblemModel, *nested_models(schema.RunModel)}
    shown |= set(nested_models(schema.ProblemModel))
    for title, top in RELOCATION_SECTIONS:
        lines += [f"### {title}", ""]
        keys = _section_keys(getattr(rs, top))
        for model in (getattr(rs, top), *nested_models(getattr(rs, top))):
            if model not in shown:
                shown.add(model)
                lines += _model_section(model, "####", keys.get(model))
    return "\n".join(lines)


# -- the command line ---------------------------------------------------------------------------

#: Runs in a fresh interpreter (typer reads ``TYPER_USE_RICH`` when it is imported): prints, as
#: JSON, the plain ``--help`` text of the program and of each command, with each command's
#: docstring (for its ``Example:`` lines).
_HELP_SCRIPT = """
import contextlib, importlib, io, json, sys
import typer
app = getattr(importlib.import_module(sys.argv[1]), sys.argv[2])
program = sys.argv[3]
group = typer.main.get_command(app)

def help_text(args):
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        try:
            group.main(args=[*args, "--help"], prog_name=program, standalone_mode=False)
        except SystemExit:
            pass
    return buffer.getvalue()

commands = []
for name, command in group.commands.items():
    if getattr(command, "hidden", False):
        continue
    commands.append({
        "name": name,
        "short": command.get_short_help_str(limit=300),
        "doc": command.help or "",
        "help": help_text([name]),
    })
json.dump({"help": help_text([]), "commands": commands}, sys.stdout)
"""


def cli_help(
    module: str = "stratopt.cli", attribute: str = "app", program: str = "stratopt"
) -> dict[str, Any]:
    """The ``--help`` output of a typer program and of each of its commands.

    Runs a fresh interpreter with ``TYPER_USE_RICH=0`` and ``COLUMNS=100`` (plain, stable text).

    Returns
    -------
    dict
        ``{"help": str, "commands": [{"name", "short", "doc", "help"}, ...]}`` in command order.
    """
    import os
    import subprocess

    env = {**os.environ, "TYPER_USE_RICH": "0", "COLUMNS": "100", "NO_COLOR": "1"}
    env.pop("FORCE_COLOR", None)
    done = subprocess.run(
        [sys.executable, "-c", _HELP_SCRIPT, module, attribute, program],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"{program} --help failed: {done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout)


def render_cli(data: dict[str, Any], program: str = "stratopt") -> str:
    """The Markdown page of a command line from :func:`cli_help` output.

    Per command: its one-line summary, the ``--help`` text verbatim, and its docstring's
    ``Example:`` lines as a shell block.
    """
    lines = [
        f"# `{program}` command line",
        "",
        "<!-- Generated from the --help output of stratopt.cli at every docs build. -->",
        "",
        "This page is generated when the documentation is built, from the `--help` output of "
        f"each command, so it lists the commands and options exactly as `{program}` defines "
        "them. Exit codes are listed on the [home page](index.md#exit-codes).",
        "",
        "| command | what it does |",
        "|---|---|",
    ]
    for c in data["commands"]:
        short = " ".join(c["short"].split()).replace("|", "\\|")
        lines.append(f"| [`{program} {c['name']}`](#{program}-{c['name']}) | {short} |")
    lines += ["", "```text", f"$ {program} --help", data["help"].rstrip(), "```", ""]
    for c in data["commands"]:
        doc = inspect.cleandoc(c["doc"])
        examples = [
            ln.split(":", 1)[1].strip() for ln in doc.splitlines() if ln.startswith("Example")
        ]
        lines += [f"## `{program} {c['name']}` {{#{program}-{c['name']}}}", ""]
        first = doc.split("\n\n")[0].strip()
        if first:
            lines += [" ".join(first.split()), ""]
        if examples:
            lines += ["```bash", *examples, "```", ""]
        lines += ["```text", f"$ {program} {c['name']} --help", c["help"].rstrip(), "```", ""]
    return "\n".join(lines)


def source_strings(module: types.ModuleType) -> set[str]:
    """Every string literal in a module's source (used by the tests to check loader keys)."""
    tree = ast.parse(inspect.getsource(module))
    return {
        n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m stratopt.config.reference [--cli]``: print the YAML reference (or CLI) page."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m stratopt.config.reference",
        description="Print a generated documentation page (Markdown) to stdout.",
    )
    parser.add_argument("--cli", action="store_true", help="the command-line page instead")
    args = parser.parse_args(argv)
    page = render_cli(cli_help()) if args.cli else render_reference()
    sys.stdout.write(page + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
