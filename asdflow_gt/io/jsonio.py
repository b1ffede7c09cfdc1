"""JSON files of the project: one canonical encoding (sorted keys, no NaN) written atomically, a
reader whose errors name the file, the plain-JSON form of a record, and the short content hash of
a config."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import sys
from pathlib import Path

import numpy as np

from ..errors import InputError, require_file
from .files import write_file

_NUMBER_LIST = re.compile(r"\[\s*((?:-?[0-9.eE+-]+,\s*)*-?[0-9.eE+-]+)\s*\]")


def json_bytes(obj, *, inline_number_lists: bool = False) -> bytes:
    """The canonical encoding: sorted keys, one-space indent, no NaN; byte-identical reruns.
    ``inline_number_lists`` puts each list of numbers on one line (long histograms stay legible)."""
    text = json.dumps(obj, indent=1, sort_keys=True, allow_nan=False)
    if inline_number_lists:
        text = _NUMBER_LIST.sub(lambda m: "[" + re.sub(r",\s+", ", ", m.group(1)) + "]", text)
    return (text + "\n").encode()


def write_json(path, obj, *, inline_number_lists: bool = False) -> Path:
    """Write ``obj`` canonically to ``path`` through a temporary name (never half written)."""
    return write_file(path, json_bytes(obj, inline_number_lists=inline_number_lists))


#: the environment variable that raises the size ceiling of the text files we parse (MB)
TEXT_LIMIT_ENV = "ASDFLOW_MAX_TEXT_MB"
#: the default ceiling: a JSON or YAML file we read (capture.json, poses.json, meta.json, manifests,
#: scene and split files) larger than this is refused before it is parsed
TEXT_LIMIT_MB = 64


def text_limit() -> int:
    """The size ceiling of a parsed text file, in bytes (``$ASDFLOW_MAX_TEXT_MB``, default 64)."""
    value = os.environ.get(TEXT_LIMIT_ENV)
    try:
        mb = float(value) if value else TEXT_LIMIT_MB
    except ValueError:
        raise InputError(f"${TEXT_LIMIT_ENV} must be a number of megabytes, got {value!r}") from None
    return int(mb * 1e6)


def check_text_size(size: int, where, kind: str = "JSON") -> None:
    """A text of ``size`` bytes may be parsed: at most :func:`text_limit`; else one line naming it."""
    limit = text_limit()
    if size > limit:
        raise InputError(f"{size / 1e6:.1f} MB of {kind}, more than the {limit / 1e6:g} MB a file we parse may "
                         f"hold (${TEXT_LIMIT_ENV} raises it)", where)


#: deeper nesting of flow collections (``[`` / ``{``) than this is refused before parsing: YAML's
#: parser would recurse that deep (seconds of work before its RecursionError); no file of ours nests
#: beyond a few levels
MAX_NESTING = 200


def check_nesting(text: str, where, kind: str = "YAML") -> None:
    """One line naming ``where`` when ``text`` opens more than :data:`MAX_NESTING` brackets or
    braces without closing them (counted over the whole text, quotes included: an estimate from
    above, so a file that passes is never deeper)."""
    import numpy as np
    raw = np.frombuffer(text.encode("utf-8", "surrogatepass"), np.uint8)
    step = (np.isin(raw, (ord("["), ord("{"))).astype(np.int32) - np.isin(raw, (ord("]"), ord("}"))))
    if raw.size and int(np.cumsum(step).max()) > MAX_NESTING:
        raise InputError(f"not valid {kind} here (nested too deeply: more than {MAX_NESTING} levels)", where)


def read_text(path, kind: str = "JSON") -> str:
    """A text file's content, its size checked first (:func:`check_text_size`); missing, not UTF-8:
    :class:`InputError` naming it."""
    path = require_file(path)
    check_text_size(path.stat().st_size, path, kind)
    try:
        return path.read_text()
    except UnicodeDecodeError:
        raise InputError(f"not valid {kind} (not UTF-8 text)", path) from None


def parse_json(text, where):
    """The JSON value of ``text`` (str or bytes, size checked first); invalid JSON, or nesting too
    deep for the parser: :class:`InputError` naming ``where``."""
    check_text_size(len(text), where)
    try:
        return json.loads(text)
    except ValueError as exc:         # JSONDecodeError, UnicodeDecodeError, an integer of too many digits
        raise InputError(f"not valid JSON ({parse_problem(exc)})", where) from None
    except RecursionError:
        raise InputError("not valid JSON here (nested too deeply)", where) from None


def parse_problem(exc: ValueError) -> str:
    """A parser's complaint in a few words (Python's own for an integer of too many digits is
    about its settings, not the file)."""
    text = str(exc)
    if "integer string conversion" in text:
        return f"a number of more than {sys.get_int_max_str_digits()} digits"
    return text.splitlines()[0] if text else type(exc).__name__


def read_json(path):
    """The JSON value in ``path``; :class:`InputError` naming the file if it is missing, too large
    (:func:`check_text_size`), nested too deeply or invalid."""
    path = Path(path)
    return parse_json(read_text(path), path)


def to_dict(record) -> dict:
    """Plain-JSON dict of a record (numpy arrays become nested lists, int keys become strings).

    A field with ``metadata={"omit_default": True}`` is left out while it holds its default: a key
    added to a record later keeps the dicts (and hashes) of records that do not use it unchanged."""
    def keep(x, f) -> bool:
        return f.repr and not (f.metadata.get("omit_default") and getattr(x, f.name) == f.default)

    def conv(x):
        if dataclasses.is_dataclass(x):
            return {f.name: conv(getattr(x, f.name)) for f in dataclasses.fields(x) if keep(x, f)}
        if isinstance(x, np.ndarray):
            return x.tolist()
        if isinstance(x, dict):
            return {str(k): conv(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [conv(v) for v in x]
        if isinstance(x, np.generic):
            return x.item()
        return x
    return conv(record)


def short_hash(obj) -> str:
    """The first 16 hex digits of the sha256 of ``obj``'s compact sorted-key JSON (config hashes)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


__all__ = ["MAX_NESTING", "TEXT_LIMIT_ENV", "TEXT_LIMIT_MB", "check_nesting", "check_text_size", "json_bytes", "parse_json", "parse_problem", "read_json", "read_text",
           "short_hash", "text_limit", "to_dict", "write_json"]
