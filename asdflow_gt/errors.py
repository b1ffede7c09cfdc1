"""Errors a user can act on. The CLI turns each into one line on stderr and exit code 2."""
from __future__ import annotations


class InputError(ValueError):
    """Bad input (a capture, a sample, a prediction, a config): the message names the file and the problem."""

    def __init__(self, message: str, path=None):
        self.path = None if path is None else str(path)
        super().__init__(f"{self.path}: {message}" if self.path else message)


class LevelOverflowError(InputError):
    """More occlusion levels than the sample format holds, with ``--overflow error``."""


class WorkerError(RuntimeError):
    """A worker process died (killed, out of memory, a crash in native code): the run stops, and a
    rerun resumes it. The CLI prints the message and exits with code 1."""
