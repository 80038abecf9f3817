"""The model a relocation plan was planned and checked with, recorded in plan.json (``model``).

A relocation plan carries its model as other plans do (:mod:`stratopt.config.model_record`), so
that ``stratopt simulate`` re-simulates it without the problem file and reports a file that
changed since. The record (``kind: relocation``) holds

``problem``
    The problem file's content as loaded (its ``world:`` and ``sensing:`` sections included):
    the prior geometry, the world, the fingers, the limits and the parameters; the models are
    rebuilt from it by the same loader and schema as the file (never ``eval``).
``belief``
    The run's believed object (model B ``belief:`` vertices; then the problem's object is the
    world), or null.
``states``, ``inputs``, ``fingers``, ``surfaces``
    The names, in order.
``strata``
    The generated strata of the world's model: ``{name: {state: rate}}`` (the nonzero rates as
    text), the dynamics the plan is re-simulated on.

The hash is :func:`stratopt.plan.record_hash` of the record (plan.json ``model_hash``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from stratopt.config.errors import ConfigError
from stratopt.config.yaml_positions import PositionedDocument, load_yaml
from stratopt.errors import StratoptError
from stratopt.plan import record_hash

RECORD_KIND = "relocation"
"""``model.kind`` of a relocation plan's record."""


def is_relocation_record(record: Any) -> bool:
    """True for the ``model`` of a relocation plan."""
    return isinstance(record, Mapping) and record.get("kind") == RECORD_KIND


def relocation_record(problem_data: Mapping[str, Any], belief, truth) -> dict[str, Any]:
    """The record of a run whose problem file reads ``problem_data``, with the run's believed
    polygon ``belief`` (model B ``belief:``; None otherwise) and its true model ``truth``."""
    strata = {}
    for name, st in truth.system.strata.items():
        strata[name] = {
            str(x): str(r) for x, r in zip(truth.states, list(st.dynamics), strict=True) if r != 0
        }
    return {
        "kind": RECORD_KIND,
        "manipulation_kind": truth.kind,
        "problem": _plain(problem_data),
        "belief": None if belief is None else [list(map(float, v)) for v in belief.vertices],
        "states": truth.state_names,
        "inputs": truth.input_names,
        "fingers": list(truth.finger_names),
        "surfaces": list(truth.surface_names),
        "strata": strata,
    }


def run_record(run) -> dict[str, Any]:
    """The record of a loaded relocation run (its problem file read again as data)."""
    data = load_yaml(Path(run.problem_path)).data
    return relocation_record(data, run.belief if _run_has_belief(run) else None, run.truth)


def _run_has_belief(run) -> bool:
    """A model B run whose ``belief:`` replaces the problem's object as the prior."""
    path = getattr(run, "path", None)
    if path is None or run.truth.kind != "regrasp":
        return False
    data = load_yaml(Path(path)).data
    return isinstance(data, dict) and data.get("belief") is not None


def truth_from_record(record: Mapping[str, Any], source: str):
    """The true model of a relocation record (``world:`` applied; the problem's object when the
    record has a ``belief``), rebuilt by the problem loader; its hash checked by the plan."""
    from stratopt.config.relocation import _problem, _world_document

    data = record.get("problem")
    if not isinstance(data, Mapping):
        raise StratoptError(f"{source}: model.problem: expected the problem's mapping")
    doc = PositionedDocument(source, dict(data), {})
    try:
        wdoc = _world_document(doc)
        model = _problem(wdoc if wdoc is not None else doc)
    except ConfigError as exc:
        raise StratoptError(
            f"{source}: the recorded relocation model does not load: {exc}"
        ) from None
    if list(model.state_names) != list(record.get("states", [])):
        raise StratoptError(f"{source}: model.states differ from the recorded problem's")
    return model


def file_record_hash(problem_path: Path, record: Mapping[str, Any]) -> str:
    """The hash of the record the problem file at ``problem_path`` gives now (with the plan's
    recorded ``belief``): different from the plan's when the file changed."""
    from stratopt.config.relocation import _problem, _world_document

    doc = load_yaml(problem_path)
    wdoc = _world_document(doc)
    truth = _problem(wdoc if wdoc is not None else doc)
    belief = record.get("belief")
    poly = None
    if belief is not None:
        from stratopt.manipulation.regrasp import Polygon

        poly = Polygon(tuple(tuple(v) for v in belief))
    return record_hash(relocation_record(doc.data, poly, truth))


def _plain(value: Any) -> Any:
    """JSON-ready copy of YAML data (mappings, lists, numbers, strings, booleans, null)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float | int | str | bool) or value is None:
        return value
    return str(value)


__all__ = [
    "RECORD_KIND",
    "file_record_hash",
    "is_relocation_record",
    "relocation_record",
    "run_record",
    "truth_from_record",
]
