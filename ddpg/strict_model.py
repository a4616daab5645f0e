"""The base of every configuration model, and how a model's field reads to a person."""

from __future__ import annotations

import types
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict
from pydantic.fields import FieldInfo


class ConfigModel(BaseModel):
    """Forbids unknown keys, so a typo in a preset or a ``--set`` fails loudly instead of being
    ignored; NaN and infinities are refused; assignments are validated too."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)


# -- how a field reads to a person: the configuration reference and the strategies' parameters
# (the CLI's flags, the form) share these, so a rule reads the same everywhere.

_BOUNDS = (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤"), ("multiple_of", "multiple of"))


def unwrap(annotation: Any) -> Any:
    """``Annotated[T, ...]`` -> ``T``."""
    while get_origin(annotation) is Annotated:
        annotation = get_args(annotation)[0]
    return annotation


def is_union(annotation: Any) -> bool:
    return get_origin(annotation) in (Union, types.UnionType)


def value_text(value: Any) -> str:
    """A value as a preset or ``--set`` writes it: a TOML literal (None, which TOML lacks, reads ``None``)."""
    if isinstance(value, BaseModel):
        value = value.model_dump(exclude_none=True)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return f"{value:_}" if abs(value) >= 10_000 else str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {value_text(v)}" for k, v in value.items()) + " }"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    return str(value)


def type_text(annotation: Any) -> str:
    """``float``, ``int | none``, ``list[int]``, ``"a" | "b"``; a model is a ``table``."""
    annotation = unwrap(annotation)
    if annotation is None or annotation is type(None):
        return "none"
    if get_origin(annotation) is Literal:
        return " | ".join(value_text(choice) for choice in get_args(annotation))
    if is_union(annotation):
        return " | ".join(type_text(a) for a in get_args(annotation))
    origin = get_origin(annotation)
    if origin in (list, tuple, set, frozenset):
        return f"{origin.__name__}[{', '.join(type_text(a) for a in get_args(annotation))}]"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "table"
    return getattr(annotation, "__name__", str(annotation))


def _bounds(metadata: list[Any]) -> list[str]:
    found = []
    for item in metadata:
        for attr, symbol in _BOUNDS:
            value = getattr(item, attr, None)
            if value is not None:
                found.append(f"{symbol} {value_text(value)}")
        if getattr(item, "pattern", None) is not None:
            found.append(f"matches `{item.pattern}`")
    return found


def _lengths(metadata: list[Any], unit: str) -> list[str]:
    low = next((m.min_length for m in metadata if getattr(m, "min_length", None) is not None), None)
    high = next((m.max_length for m in metadata if getattr(m, "max_length", None) is not None), None)
    if low is not None and high is not None:
        return [f"{low}–{high} {unit}"]
    if low is not None:
        return [f"at least {low} {unit}"]
    if high is not None:
        return [f"at most {high} {unit}"]
    return []


def _item_metadata(annotation: Any) -> list[Any]:
    """Constraints on a collection's items, from ``list[Annotated[int, Field(...)]]``."""
    items = []
    for arg in get_args(unwrap(annotation)):
        for meta in get_args(arg)[1:] if get_origin(arg) is Annotated else ():
            items += meta.metadata if isinstance(meta, FieldInfo) else [meta]
    return items


def rule_text(field: FieldInfo) -> str:
    """The field's bounds and lengths as a person reads them: ``> 0``, ``≥ 0, ≤ 1``,
    ``1–8 items, each ≥ 1, ≤ 4096``; "" for none. Whether None is allowed is the type's
    (``type_text``), not the rule's."""
    annotation = unwrap(field.annotation)
    unit = "items" if get_origin(annotation) in (list, tuple, set, frozenset) else "characters"
    parts = _bounds(field.metadata) + _lengths(field.metadata, unit)
    item_bounds = _bounds(_item_metadata(annotation))
    if item_bounds:
        parts.append("each " + ", ".join(item_bounds))
    return ", ".join(parts)
