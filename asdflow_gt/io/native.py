"""Output that native libraries write straight to file descriptors 1 and 2 (OpenEXR's C library
prints its own line for a corrupt chunk, its Python binding a warning on stdout, libpng one for a
bad filter byte): caught, so that a command's stderr holds only its own one-line error, and
handed to the caller, which folds what matters into that line."""
from __future__ import annotations

import os
import sys
import tempfile
import threading
from contextlib import contextmanager

_native_lock = threading.Lock()
_native_users = 0
_native_saved: dict = {}
_native_sink = None


@contextmanager
def native_output_captured():
    """Send what native code writes to file descriptors 1 and 2 (OpenEXR's C library prints a
    line of its own for a corrupt chunk, its Python binding a warning on stdout) to a private file
    for the duration; yields a callable that returns what was written since entry. Nested and
    concurrent users share one redirection (counted)."""
    global _native_users, _native_sink
    with _native_lock:
        if _native_users == 0:
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (AttributeError, ValueError, OSError):
                    pass
            if _native_sink is None:
                _native_sink = tempfile.TemporaryFile()
            _native_sink.seek(0)
            _native_sink.truncate()
            for fd in (1, 2):
                try:
                    _native_saved[fd] = os.dup(fd)
                except OSError:          # a closed descriptor: nothing to hide
                    continue
                os.dup2(_native_sink.fileno(), fd)
        _native_users += 1
        start = os.lseek(_native_sink.fileno(), 0, os.SEEK_END)

    def text() -> str:
        with _native_lock:
            end = os.lseek(_native_sink.fileno(), 0, os.SEEK_END)
            return os.pread(_native_sink.fileno(), max(end - start, 0), start).decode("utf-8", "replace")
    try:
        yield text
    finally:
        with _native_lock:
            _native_users -= 1
            if _native_users == 0:
                for fd, saved in _native_saved.items():
                    os.dup2(saved, fd)
                    os.close(saved)
                _native_saved.clear()


__all__ = ["native_output_captured"]
