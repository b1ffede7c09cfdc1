"""Declarative schemas of the JSON files we read from elsewhere, and the one check against them.

A schema says, per key, what its value must be (a type, a range, a set of choices, a shape) and
whether the key is required or optional with a default. :func:`validate` checks a parsed value
against one, right after parsing and before anything uses it, and raises one
:class:`~asdflow_gt.errors.InputError` naming the file, the key as a dotted path
(``cameras.left.width``, ``objects[2].instance_id``) and what was expected::

    key 'cameras.left.width': expected a positive integer, got 'wide'

It only checks: the readers convert and default the values themselves, and keep their own checks
of what a schema cannot say (a pose's rotation, a frame listed twice, a meta.json against its
channels). :func:`rows` and :func:`markdown_table` describe a schema for the documentation.

Each file's schema lives beside its reader: ``CAPTURE_JSON`` and ``POSES_JSON`` in
:mod:`asdflow_gt.capture.reader`, ``META_JSON`` in :mod:`asdflow_gt.sample`, ``MANIFEST_JSON`` in
:mod:`asdflow_gt.dataset.manifest`, ``SPLIT_YAML`` (split files) in :mod:`asdflow_gt.splits.config`,
``SCENE_YAML`` (scene files, YAML or JSON) in :mod:`asdflow_gt.render.scene.files`; and the channels of a prediction EXR, by their type names
(``PREDICTION_CHANNELS`` in :mod:`asdflow_gt.eval.predictions`).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from ..errors import InputError

__all__ = ["NAME", "REQUIRED", "Absent", "Any", "Bool", "Field", "Fields", "Int", "List", "MapOf", "Matrix", "Nullable", "Number",
           "Spec", "Str", "markdown_table", "rows", "validate"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: the default of a :class:`Field` that must be present
REQUIRED = _Required()


class Absent(str):
    """The default of a :class:`Field` given as words: what it means when the key is absent
    (``Absent("the channels' size")``), where no one value stands for it."""


class _Bad(Exception):
    """One value against its spec: the dotted key and what was expected (raised inside :func:`validate`)."""

    def __init__(self, key: str, text: str):
        super().__init__(key, text)
        self.key, self.text = key, text


def shown(value) -> str:
    """A value as an error message shows it: its repr, cut at 40 characters; a mapping or list by
    its kind."""
    if isinstance(value, dict):
        return f"a mapping of {len(value)} key(s)" if value else "an empty mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}" if value else "an empty list"
    if value is None:
        return "null"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class Spec:
    """What a value must be. ``what`` is its description, as messages and the docs say it."""
    what = "a value"

    def check(self, value, key: str) -> None:
        """Raise :class:`_Bad` when ``value`` is not this spec's."""

    def fail(self, value, key: str):
        raise _Bad(key, f"expected {self.what}, got {shown(value)}")

    def children(self, key: str):
        """The documented keys below this one: ``(dotted key, Field)``."""
        return ()


@dataclass(frozen=True)
class Any(Spec):
    """Any JSON value (what the format leaves open)."""
    what: str = "any value"


@dataclass(frozen=True)
class Bool(Spec):
    what = "true or false"

    def check(self, value, key):
        if not isinstance(value, bool):
            self.fail(value, key)


@dataclass(frozen=True)
class Int(Spec):
    """An integer in ``lo..hi`` (None: unbounded); ``integral_float`` also takes 96.0 for 96 (not 96.5,
    not a string, not true)."""
    lo: int | None = None
    hi: int | None = None
    integral_float: bool = False

    @property
    def what(self) -> str:
        if self.hi is None:
            name = {None: "an integer", 0: "a non-negative integer", 1: "a positive integer"}.get(
                self.lo, f"an integer >= {self.lo}")
        else:
            name = f"an integer in {self.lo}..{self.hi}" if self.lo is not None else f"an integer <= {self.hi}"
        return name

    def check(self, value, key):
        if not _is_int(value):
            if not (self.integral_float and isinstance(value, float) and math.isfinite(value) and value.is_integer()):
                self.fail(value, key)
        if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            self.fail(value, key)


@dataclass(frozen=True)
class Number(Spec):
    """A finite number (an integer or a float, not true/false); ``positive``: > 0; ``lo``: >= lo;
    ``hi``: <= hi."""
    positive: bool = False
    lo: float | None = None
    hi: float | None = None

    @property
    def what(self) -> str:
        if self.positive:
            return "a positive finite number" if self.hi is None else f"a positive finite number <= {self.hi:g}"
        if self.hi is not None:
            return f"a finite number <= {self.hi:g}" if self.lo is None else f"a finite number in {self.lo:g}..{self.hi:g}"
        return "a finite number" if self.lo is None else f"a finite number >= {self.lo:g}"

    def check(self, value, key):
        if not _is_number(value) or (self.positive and value <= 0) or (self.lo is not None and value < self.lo) \
                or (self.hi is not None and value > self.hi):
            self.fail(value, key)


@dataclass(frozen=True)
class Str(Spec):
    """A string: one of ``choices``, or matching ``pattern`` (described by ``meaning``), non-empty
    where ``nonempty``."""
    choices: tuple = ()
    pattern: str | None = None
    meaning: str | None = None
    nonempty: bool = False

    @property
    def what(self) -> str:
        if self.choices:
            return " or ".join(repr(c) for c in self.choices)
        if self.meaning:
            return self.meaning
        return "a non-empty string" if self.nonempty else "a string"

    def check(self, value, key):
        if not isinstance(value, str) or (self.choices and value not in self.choices) \
                or (self.nonempty and not value) or (self.pattern and not re.fullmatch(self.pattern, value)):
            self.fail(value, key)


#: a name that becomes a folder or file name: no '/', '\\' or control characters, not '.' or '..'
NAME = Str(pattern=r"(?!\.\.?$)[^/\\\x00-\x1f]+", meaning="a plain name (no '/', '\\' or control characters, "
                                                          "not '.' or '..')")


@dataclass(frozen=True)
class Nullable(Spec):
    """``spec``'s value, or null."""
    spec: Spec

    @property
    def what(self) -> str:
        return f"{self.spec.what} or null"

    def check(self, value, key):
        if value is not None:
            self.spec.check(value, key)

    def children(self, key):
        return self.spec.children(key)


@dataclass(frozen=True)
class Matrix(Spec):
    """A ``rows`` x ``cols`` matrix: a list of ``rows`` lists of ``cols`` finite numbers, each of
    magnitude at most ``limit`` where one is given."""
    rows: int
    cols: int
    limit: float | None = None

    @property
    def what(self) -> str:
        size = f", each within +-{self.limit:g}" if self.limit is not None else ""
        return f"a {self.rows} x {self.cols} matrix (a list of {self.rows} lists of {self.cols} finite numbers{size})"

    def check(self, value, key):
        if not (isinstance(value, list) and len(value) == self.rows
                and all(isinstance(r, list) and len(r) == self.cols and all(map(_is_number, r)) for r in value)):
            self.fail(value, key)
        if self.limit is not None and any(abs(v) > self.limit for r in value for v in r):
            self.fail(value, key)


@dataclass(frozen=True)
class List(Spec):
    """A list of ``item`` values: exactly ``length`` of them, or at least ``min_len``; ``what``
    describes it (default: from the item)."""
    item: Spec
    length: int | None = None
    min_len: int = 0
    about: str | None = None

    @property
    def what(self) -> str:
        if self.about:
            return self.about
        n = f"a list of {self.length}" if self.length is not None else ("a non-empty list" if self.min_len else "a list")
        if isinstance(self.item, Any):
            return n
        return f"{n} of mappings" if isinstance(self.item, Fields) else f"{n}, each {self.item.what}"

    def check(self, value, key):
        if not isinstance(value, list) or (self.length is not None and len(value) != self.length) \
                or len(value) < self.min_len:
            self.fail(value, key)
        item = self.item
        if isinstance(item, Any):
            return
        for i, v in enumerate(value):
            item.check(v, f"{key}[{i}]")

    def children(self, key):
        return self.item.children(f"{key}[i]")


@dataclass(frozen=True)
class Field:
    """One key of a :class:`Fields` mapping: its spec, its default (:data:`REQUIRED`: it must be
    there) and a few words of what it means (the docs' table)."""
    spec: Spec
    default: object = REQUIRED
    doc: str = ""

    @property
    def required(self) -> bool:
        return self.default is REQUIRED


@dataclass(frozen=True)
class Fields(Spec):
    """A mapping with known keys (``fields``: name -> :class:`Field`); other keys are allowed where
    ``extra`` (the format lets writers add keys), else an error."""
    fields: dict
    extra: bool = True
    what: str = "a mapping"

    def check(self, value, key):
        if not isinstance(value, dict):
            self.fail(value, key)
        for name, f in self.fields.items():
            sub = f"{key}.{name}" if key else name
            if name in value:
                f.spec.check(value[name], sub)
            elif f.required:
                raise _Bad(sub, "is missing")
        if not self.extra:
            unknown = sorted(set(value) - set(self.fields), key=str)
            if unknown:
                raise _Bad(f"{key}.{unknown[0]}" if key else str(unknown[0]),
                           f"is not a known key (known: {', '.join(self.fields)})")

    def children(self, key):
        for name, f in self.fields.items():
            sub = f"{key}.{name}" if key else name
            yield sub, f
            yield from f.spec.children(sub)


@dataclass(frozen=True)
class MapOf(Spec):
    """A mapping of names the writer chooses (cameras by name, objects by id) to ``value``;
    ``name`` (a :class:`Str`) says what a name must be, ``placeholder`` how the docs write one;
    ``min_len``: at least that many entries."""
    value: Spec
    name: Str = field(default_factory=Str)
    placeholder: str = "{name}"
    min_len: int = 0

    @property
    def what(self) -> str:
        n = "a non-empty mapping" if self.min_len else "a mapping"
        return f"{n} of {self.placeholder} to {self.value.what}"

    def check(self, value, key):
        if not isinstance(value, dict) or len(value) < self.min_len:
            self.fail(value, key)
        for k, v in value.items():
            sub = f"{key}.{k}"
            if not isinstance(k, str) or not (not self.name.pattern or re.fullmatch(self.name.pattern, k)):
                raise _Bad(sub, f"expected {self.name.what} as the key, got {shown(k)}")
            self.value.check(v, sub)

    def children(self, key):
        return self.value.children(f"{key}.{self.placeholder}")


def validate(value, schema: Spec, path, what: str = "a JSON object", noun: str = "key"):
    """``value`` (a parsed file's content) if it is ``schema``'s, else :class:`InputError` naming
    ``path``, the key and what was expected. ``what`` names the top level's kind in that message,
    ``noun`` what a key is (``channel`` for the channels of an EXR, by their type names)."""
    if isinstance(schema, Fields) and not isinstance(value, dict):
        raise InputError(f"expected {what}, got {type(value).__name__}", path)
    try:
        schema.check(value, "")
    except _Bad as bad:
        sep = " " if bad.text == "is missing" else ": "
        raise InputError(f"{noun} {bad.key!r}{sep}{bad.text}", path) from None
    return value


def rows(schema: Spec) -> list[tuple[str, str, str, str]]:
    """``(dotted key, 'yes' or the default, what it must be, what it means)`` of every documented
    key of ``schema``, depth first."""
    out = []
    for key, f in schema.children(""):
        need = "yes" if f.required else f"no, {_default_text(f.default)}"
        out.append((key, need, f.spec.what, f.doc))
    return out


def _default_text(default) -> str:
    if isinstance(default, Absent):
        return str(default)
    if default is None:
        return "none"
    if isinstance(default, str):
        return f"`{default}`" if default else '`""`'
    if isinstance(default, (dict, list)):
        return f"`{default!r}`".replace("'", '"')
    return f"`{default}`"


def markdown_table(schema: Spec) -> str:
    """The documentation's table of ``schema``'s keys (:func:`rows`), as Markdown."""
    lines = ["| key | required | value | meaning |", "|---|---|---|---|"]
    for key, need, what, doc in rows(schema):
        lines.append(f"| `{key}` | {need} | {what.replace('|', '/')} | {doc} |")
    return "\n".join(lines) + "\n"
