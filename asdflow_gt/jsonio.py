"""JSON files of the project: one canonical encoding (sorted keys, no NaN) written atomically, and
a reader whose errors name the file."""
from __future__ import annotations

import json
import os
from pathlib import Path

from .errors import InputError


def json_bytes(obj) -> bytes:
    """The canonical encoding: sorted keys, one-space indent, no NaN; byte-identical reruns."""
    return (json.dumps(obj, indent=1, sort_keys=True, allow_nan=False) + "\n").encode()


def write_json(path, obj) -> Path:
    """Write ``obj`` to ``path`` through a temporary name in the same folder (never half written)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        tmp.write_bytes(json_bytes(obj))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def read_json(path):
    """The JSON value in ``path``; :class:`InputError` naming the file if it is missing or invalid."""
    path = Path(path)
    if not path.is_file():
        raise InputError("file is missing", path)
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not valid JSON ({exc})", path) from None
