"""The typed reader of plain data: frozen dataclass records from dicts, naming the key path in every error.

The inverse of :func:`asdflow_gt.capture.records.to_dict` for records whose fields are scalars
(``str``, ``int``, ``float``, optionally ``None``), nested records, vectors (checked by the
records themselves) and tuples of records: a tuple field names its item record in its metadata,
``field(metadata={"items": Waypoint})``. Errors are ``ValueError("rig.cameras[0].width: expected
an integer, got 'abc'")``.
"""
from __future__ import annotations

import dataclasses
import types
import typing

__all__ = ["from_dict"]


def from_dict(cls, data: dict, where: str = ""):
    """Build dataclass ``cls`` from a plain dict; ``where`` is the key path of ``data`` (empty at
    the top level, where errors say ``cls``'s name in lower case). Unknown and missing keys,
    scalars of the wrong type and every error of the records' own checks raise ``ValueError``
    naming the path."""
    label = where or cls.__name__.lower()
    if not isinstance(data, dict):
        raise ValueError(f"{label}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields), key=str)
    if unknown:
        raise ValueError(f"{label}: unknown key(s) {', '.join(map(str, unknown))} "
                         f"(known: {', '.join(sorted(fields))})")
    missing = [f.name for f in fields.values() if f.name not in data and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ValueError(f"{label}: missing key(s) {', '.join(missing)}")
    kwargs = {}
    for k, v in data.items():
        hint = hints[k]
        sub = f"{where}.{k}" if where else k
        _check_scalar(hint, v, sub)
        items = fields[k].metadata.get("items")
        if dataclasses.is_dataclass(hint):
            v = from_dict(hint, v, sub)
        elif items is not None:
            if not isinstance(v, list):
                raise ValueError(f"{sub}: expected a list, got {type(v).__name__}")
            v = tuple(from_dict(items, x, f"{sub}[{i}]") for i, x in enumerate(v))
        kwargs[k] = v
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{label}: {exc}") from None


def _check_scalar(hint, value, where: str) -> None:
    """Raise ``ValueError`` naming ``where`` unless ``value`` suits a scalar type hint (str, int,
    float, optionally None); other hints (records, lists, vectors) are checked by their records.
    Booleans are no numbers here, and an integer must be integral (480.0 is accepted)."""
    args = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    base = [a for a in args if a is not type(None)]
    if len(base) != 1 or base[0] not in (str, int, float):
        return
    kind, nullable = base[0], type(None) in args
    if value is None and nullable:
        return
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok = {str: isinstance(value, str),
          int: number and float(value).is_integer(),
          float: number}[kind]
    if not ok:
        what = {str: "a string", int: "an integer", float: "a number"}[kind]
        raise ValueError(f"{where}: expected {what}{' or null' if nullable else ''}, got {value!r}")
