"""Load YAML into plain Python data while remembering where every key and item was written.

The file is composed with :class:`yaml.SafeLoader` into a node tree, which is then converted by
hand: mappings to ``dict`` (keys always ``str``, as written), sequences to ``list`` and scalars
through the safe constructors. For every mapping entry and sequence item, the position of its key
and of its value, and the style of a scalar value (plain or quoted), are recorded under the path of
keys and indices that leads to it, e.g. ``("strata", "S1", "dynamics", "x")``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from stratopt import budget
from stratopt.config.errors import ConfigError, ErrorDetail
from stratopt.expr import SourceLocation
from stratopt.inputs import MAX_YAML_BYTES, InputFileError, read_input_text

__all__ = [
    "MAX_DEPTH",
    "MAX_NODES",
    "Mark",
    "NodeInfo",
    "PathKey",
    "PositionedDocument",
    "format_path",
    "load_yaml",
]

MAX_NODES = budget.MAX_YAML_NODES
"""Largest number of nodes built from one document (:data:`stratopt.budget.MAX_YAML_NODES`):
counted on the parser's events before the node tree is composed, and again while converting
(aliases expand there: the guard against alias bombs)."""
_NODE_EVENTS = (yaml.ScalarEvent, yaml.AliasEvent, yaml.CollectionStartEvent)
MAX_DEPTH = 64
"""Deepest nesting of mappings and sequences (the bundled files nest at most 5 deep)."""
_QUOTED_STYLES = frozenset({"'", '"'})
_BLOCK_STYLES = frozenset({"|", ">"})
_MERGE_TAG = "tag:yaml.org,2002:merge"

PathKey = tuple[str | int, ...]
ModelT = TypeVar("ModelT", bound=BaseModel)
_SHOWN_INPUT_LENGTH = 60


@dataclass(frozen=True)
class Mark:
    """A 1-based (line, column) position."""

    line: int
    column: int

    @classmethod
    def from_yaml(cls, mark: yaml.Mark) -> Mark:
        """Convert a 0-based PyYAML mark."""
        return cls(mark.line + 1, mark.column + 1)


@dataclass(frozen=True)
class NodeInfo:
    """Where a mapping entry or sequence item was written.

    Attributes
    ----------
    key : Mark
        Position of the key (of the item itself for sequence items).
    value : Mark
        Position where the value starts.
    style : str or None
        Scalar style of the value: None (plain), ``"'"``, ``'"'``, ``"|"``, ``">"``; None for
        mappings and sequences.
    """

    key: Mark
    value: Mark
    style: str | None = None


def format_path(path: Sequence[str | int]) -> str:
    """Dotted field name of a path: ``("waypoints", 2, "t")`` -> ``"waypoints[2].t"``."""
    text = ""
    for part in path:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += f".{part}" if text else str(part)
    return text


class PositionedDocument:
    """Plain data of a YAML document together with the positions of its entries.

    Parameters
    ----------
    file : str
        File name as shown in messages.
    data : Any
        The converted document.
    positions : dict[PathKey, NodeInfo]
        Positions by path; the root is under ``()``.
    """

    def __init__(self, file: str, data: Any, positions: dict[PathKey, NodeInfo]) -> None:
        self.file = file
        self.data = data
        self.positions = positions

    def info(self, path: Sequence[str | int]) -> NodeInfo | None:
        """Position of ``path`` or of its longest recorded prefix."""
        key = tuple(path)
        while key not in self.positions and key:
            key = key[:-1]
        return self.positions.get(key)

    def line(self, path: Sequence[str | int]) -> int | None:
        """Line of the key of ``path`` (or of the closest enclosing entry)."""
        info = self.info(path)
        return None if info is None else info.key.line

    def error(self, path: Sequence[str | int], reason: str, **kwargs: Any) -> ConfigError:
        """A :class:`ConfigError` at the key of ``path``."""
        return ConfigError(
            reason, file=self.file, line=self.line(path), field=format_path(path) or None, **kwargs
        )

    def location(self, path: Sequence[str | int]) -> SourceLocation:
        """Where the text of the scalar at ``path`` starts, for expression parsing.

        The column points at the first character of the text (after the opening quote of a
        quoted scalar); it is None for block scalars, whose text starts on a later line.
        """
        field = format_path(path) or None
        key = tuple(path)
        info = self.positions.get(key)
        if info is None:
            return SourceLocation(self.file, self.line(path), None, field)
        if info.style in _BLOCK_STYLES:
            return SourceLocation(self.file, info.value.line + 1, None, field)
        offset = 1 if info.style in _QUOTED_STYLES else 0
        return SourceLocation(self.file, info.value.line, info.value.column + offset, field)

    def validate(self, model: type[ModelT], context: dict[str, Any] | None = None) -> ModelT:
        """Validate the data against a pydantic model, mapping its errors to file lines.

        Raises
        ------
        ConfigError
            For the first error, with the others listed in ``details``.
        """
        try:
            return model.model_validate(self.data, context=context)
        except ValidationError as exc:
            errors = [self._describe(error) for error in exc.errors()]
        first, rest = errors[0], errors[1:]
        raise ConfigError(
            first[2],
            file=self.file,
            line=first[0],
            field=first[1],
            details=[ErrorDetail(line, field, reason) for line, field, reason in rest],
        )

    def _describe(self, error: Any) -> tuple[int | None, str | None, str]:
        path: list[str | int] = []
        current = self.data
        for part in error["loc"]:
            if (
                isinstance(current, dict)
                and isinstance(part, str)
                and part in current
                or (
                    isinstance(current, list) and isinstance(part, int) and 0 <= part < len(current)
                )
            ):
                current = current[part]
            else:
                continue
            path.append(part)
        kind = error["type"]
        ctx = error.get("ctx") or {}
        message = str(error["msg"])
        field_path = list(path)
        if kind == "missing":
            missing = error["loc"][-1]
            field_path.append(missing)
            message = f"missing required key {missing!r}"
        elif kind == "unknown_key":
            path.append(ctx["key"])
            field_path = list(path)
        else:
            message = message.removeprefix("Value error, ")
            value = error.get("input")
            if isinstance(value, (str, int, float)) and len(repr(value)) <= _SHOWN_INPUT_LENGTH:
                message += f" (got {value!r})"
        return self.line(path), format_path(field_path) or None, message


class _Converter:
    """Convert a composed node tree into plain data, recording positions."""

    def __init__(self, loader: yaml.SafeLoader, file: str) -> None:
        self.loader = loader
        self.file = file
        self.positions: dict[PathKey, NodeInfo] = {}
        self.count = 0
        self.open_nodes: set[int] = set()
        """Ids of the collections being converted (an alias to one of them is a cycle)."""

    def fail(self, mark: yaml.Mark, path: PathKey, reason: str) -> ConfigError:
        return ConfigError(
            reason,
            file=self.file,
            line=mark.line + 1,
            column=mark.column + 1,
            field=format_path(path) or None,
        )

    def convert(self, node: yaml.Node, path: PathKey) -> Any:
        self.count += 1
        if MAX_NODES.exceeded(self.count):
            raise self.fail(
                node.start_mark, path, f"document has more nodes than {MAX_NODES.describe()}"
            )
        if len(path) > MAX_DEPTH:
            raise self.fail(node.start_mark, path, f"document is nested more than {MAX_DEPTH} deep")
        if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
            if id(node) in self.open_nodes:
                raise self.fail(
                    node.start_mark, path, "recursive alias (an anchor used inside itself)"
                )
            self.open_nodes.add(id(node))
            try:
                if isinstance(node, yaml.MappingNode):
                    return self.mapping(node, path)
                return self.sequence(node, path)
            finally:
                self.open_nodes.discard(id(node))
        try:
            return self.loader.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            raise self.fail(node.start_mark, path, f"invalid value: {exc}") from None
        except ValueError:  # an integer with more digits than Python converts (4300)
            raise self.fail(
                node.start_mark, path, f"invalid value: a number of {len(node.value)} characters"
            ) from None

    def record(self, path: PathKey, key: yaml.Node, value: yaml.Node) -> None:
        style = value.style if isinstance(value, yaml.ScalarNode) else None
        self.positions[path] = NodeInfo(
            Mark.from_yaml(key.start_mark), Mark.from_yaml(value.start_mark), style
        )

    def mapping(self, node: yaml.MappingNode, path: PathKey) -> dict[str, Any]:
        result: dict[str, Any] = {}
        first_line: dict[str, int] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise self.fail(key_node.start_mark, path, "mapping keys must be plain names")
            if key_node.tag == _MERGE_TAG:
                raise self.fail(key_node.start_mark, path, "merge keys (<<) are not supported")
            key = str(key_node.value)
            here = key_node.start_mark.line + 1
            if key in result:
                raise self.fail(
                    key_node.start_mark,
                    (*path, key),
                    f"duplicate key {key!r} (first given on line {first_line[key]})",
                )
            first_line[key] = here
            child = (*path, key)
            self.record(child, key_node, value_node)
            result[key] = self.convert(value_node, child)
        return result

    def sequence(self, node: yaml.SequenceNode, path: PathKey) -> list[Any]:
        items: list[Any] = []
        for index, item in enumerate(node.value):
            child = (*path, index)
            self.record(child, item, item)
            items.append(self.convert(item, child))
        return items


def _check_flow_depth(text: str, file: str) -> None:
    """Refuse flow collections (``[...]``, ``{...}``) nested more than :data:`MAX_DEPTH` deep
    before PyYAML parses them: its parser takes seconds on a few thousand nested brackets and ends
    in its recursion limit. A linear scan; quoted strings and comments are skipped (roughly: the
    scan only needs to be conservative about a depth far beyond any real file)."""
    depth = 0
    line = 1
    quote = ""
    comment = False
    for char in text:
        if char == "\n":
            line += 1
            comment = False
            continue
        if comment:
            continue
        if quote:
            if char == quote:
                quote = ""
            continue
        if char in "'\"":
            quote = char
        elif char == "#":
            comment = True
        elif char in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                raise ConfigError(
                    f"YAML is nested more than {MAX_DEPTH} deep", file=file, line=line
                )
        elif char in "]}":
            depth = max(0, depth - 1)


_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's safe loader where PyYAML has it: it composes a 1 MiB file (the largest read,
``MAX_YAML_BYTES``) about 5 times faster than the pure-Python one (a 600 kB problem of 4096
strata: 1.0 s instead of 4.8 s), which keeps the refusal of a large file within the budget's
10 s; the same safe constructors and resolvers either way."""


def _yaml_hint(problem: str) -> str:
    if "\\t" in problem or "\t" in problem:
        return " (use spaces for indentation, not tabs)"
    if "block end" in problem or "mapping values are not allowed" in problem:
        return " (check the indentation and the ':' after each key)"
    if "flow" in problem or "expected ',' or ']'" in problem or "expected ',' or '}'" in problem:
        return " (check for an unclosed bracket or a missing comma)"
    return ""


class _SyntaxError(Exception):
    """The fast loader found invalid YAML (it is parsed again for the message)."""


def _count_nodes(text: str, file: str, loader_class: type[yaml.SafeLoader]) -> None:
    """Refuse a document of more than :data:`MAX_NODES` nodes before its tree is built.

    Composing is the expensive step (about 7 us a node with libyaml, 250,000 nodes in a 1 MiB
    file took 3.5 s; the events alone 0.5 s), so the parser's events are counted first (a
    scalar, an alias or the start of a collection is one node) and the scan stops at the limit.
    Invalid YAML is left to the composer, which reports it with its position.
    """
    scanner = loader_class(text)
    count = 0
    try:
        while scanner.check_event():
            if isinstance(scanner.get_event(), _NODE_EVENTS):
                count += 1
                if MAX_NODES.exceeded(count):
                    raise ConfigError(
                        f"document has more nodes than {MAX_NODES.describe()}", file=file
                    )
    except (yaml.YAMLError, RecursionError):
        return
    finally:
        scanner.dispose()


def _compose(
    text: str, file: str, loader_class: type[yaml.SafeLoader]
) -> tuple[Any, dict[PathKey, NodeInfo]]:
    """Compose ``text`` with ``loader_class`` into plain data and the positions of its entries.

    Raises
    ------
    ConfigError
        As :func:`load_yaml`.
    _SyntaxError
        Invalid YAML found by a loader other than :class:`yaml.SafeLoader`.
    """
    try:
        loader = loader_class(text)  # the pure-Python reader checks the characters here
    except yaml.YAMLError as exc:
        if loader_class is not yaml.SafeLoader:
            raise _SyntaxError from None
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        position = getattr(exc, "position", None)
        line = mark.line + 1 if mark is not None else None
        if line is None and isinstance(position, int):
            line = text.count("\n", 0, position) + 1
        reason = getattr(exc, "reason", None) or str(exc).splitlines()[0]
        raise ConfigError(f"invalid YAML: {reason}", file=file, line=line) from None
    try:
        _count_nodes(text, file, loader_class)
        try:
            root = loader.get_single_node()
        except RecursionError:
            if loader_class is not yaml.SafeLoader:
                raise _SyntaxError from None
            mark = loader.get_mark()
            raise ConfigError(
                "YAML is nested too deeply (the parser's recursion limit)",
                file=file,
                line=mark.line + 1,
                column=mark.column + 1,
            ) from None
        if root is None:
            raise ConfigError("file is empty; expected a YAML mapping", file=file, line=1)
        converter = _Converter(loader, file)
        converter.positions[()] = NodeInfo(
            Mark.from_yaml(root.start_mark), Mark.from_yaml(root.start_mark)
        )
        data = converter.convert(root, ())
    except yaml.YAMLError as exc:
        if loader_class is not yaml.SafeLoader:
            raise _SyntaxError from None
        if not isinstance(exc, yaml.MarkedYAMLError):
            raise ConfigError(f"invalid YAML: {exc}", file=file) from None
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or "invalid YAML"
        reason = f"invalid YAML: {problem}"
        if exc.context:
            context_line = f" line {exc.context_mark.line + 1}" if exc.context_mark else ""
            reason += f" ({exc.context}{context_line})"
        reason += _yaml_hint(problem)
        line = mark.line + 1 if mark is not None else None
        column = mark.column + 1 if mark is not None else None
        raise ConfigError(reason, file=file, line=line, column=column) from None
    finally:
        loader.dispose()
    return data, converter.positions


def load_yaml(path: str | Path, *, display_name: str | None = None) -> PositionedDocument:
    """Read a YAML file into a :class:`PositionedDocument`.

    Parameters
    ----------
    path : str or Path
        The file.
    display_name : str, optional
        Name of the file in messages (default ``str(path)``).

    Returns
    -------
    PositionedDocument
        Data (a mapping at the top level) and positions.

    Raises
    ------
    ConfigError
        If the file cannot be read, is not valid YAML (with the line and column of the problem),
        has duplicate keys, or is not a mapping at the top level.
    """
    file = display_name if display_name is not None else str(path)
    try:
        text = read_input_text(path, MAX_YAML_BYTES, "YAML file")
    except InputFileError as exc:
        raise ConfigError(exc.reason, file=file) from None
    _check_flow_depth(text, file)
    try:
        data, positions = _compose(text, file, _LOADER)
    except _SyntaxError:  # parse it again for the pure-Python parser's message and hints
        data, positions = _compose(text, file, yaml.SafeLoader)
    if not isinstance(data, dict):
        kind = type(data).__name__
        raise ConfigError(
            f"expected a mapping (key: value lines) at the top level, got {kind}",
            file=file,
            line=1,
        )
    return PositionedDocument(file, data, positions)
