"""Errors a user can act on. The CLI turns each into one line on stderr and exit code 2.

The library speaks of its own parameters. Where a message suggests another value for one
(``missing_rgb='grey'``), it says so through :class:`Suggestion`, and the command line shows
the option of the same name instead (``--missing-rgb grey``). Where it suggests another job of
the project (verify a data set), it says so through :class:`Step`, and the command line names
its command instead.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Suggestion:
    """Another value for a parameter that would get past the error: ``param`` (a library keyword,
    also the name of the command-line option that sets it), ``value``, and what it does."""
    param: str
    value: object
    effect: str = ""

    def text(self, flag_of=None) -> str:
        flag = flag_of(self.param) if flag_of else None
        setting = f"{flag} {self.value}" if flag else f"{self.param}={self.value!r}"
        return f"{setting} {self.effect}".strip()


@dataclass(frozen=True)
class Step:
    """A next step that gets past an error, where it is another job of the project: ``job`` names
    it (a command line shows its own command for the job instead), ``text`` says it in the
    library's words."""
    job: str
    text: str

    def render(self, command_of=None) -> str:
        return (command_of(self.job) if command_of else None) or self.text


#: the next steps the library suggests, in its words (the command line names its commands)
VERIFY = Step("verify", "verify the data set (asdflow_gt.verify lists every problem)")
RESUME_SPLIT = Step("resume-split", "build the split again into the same folder to resume it")
MAKE_SAMPLES = Step("make-samples", "check it with asdflow_gt.check_camera_frame, make samples of it with "
                                    "asdflow_gt.run_capture")


class InputError(ValueError):
    """Bad input (a capture, a sample, a prediction, a config): the message names the file and the problem."""

    def __init__(self, message: str, path=None, *, param: str | None = None,
                 suggestion: Suggestion | None = None, step: Step | None = None):
        self.path = None if path is None else str(path)
        self.message = message
        self.param = param
        self.suggestion = suggestion
        self.step = step
        super().__init__(self.line())

    def line(self, flag_of=None, command_of=None) -> str:
        """The one-line message. ``param`` (the parameter whose value is wrong) opens it, and
        ``flag_of(param)`` gives a parameter's command-line option to name instead; a
        :class:`Step` ends it, ``command_of(job)`` the words for it to use instead."""
        text = self.message
        if self.param:
            text = f"{(flag_of(self.param) if flag_of else None) or self.param} {text}"
        if self.suggestion is not None:
            text = f"{text} ({self.suggestion.text(flag_of)})"
        if self.step is not None:
            text = f"{text}; {self.step.render(command_of)}"
        return f"{self.path}: {text}" if self.path else text


def require_dir(path, what: str):
    """``Path(path)`` if it is a directory; else :class:`InputError` naming it: "``what`` directory
    is missing", or "is a file, not a ``what`` directory"."""
    from pathlib import Path
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"is a file, not a {what} directory" if path.exists() else f"{what} directory is missing",
                         path)
    return path


def require_file(path, name=None):
    """``Path(path)`` if it is a regular file (or a link to one); else :class:`InputError` naming
    ``name`` (default: the path): "file is missing", or what stands there instead (a folder, a
    device or fifo)."""
    import stat
    from pathlib import Path
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except OSError:
        raise InputError("file is missing", name or path) from None
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a fifo" if stat.S_ISFIFO(mode) else "a device or socket"
        raise InputError(f"is {kind}, not a file", name or path)
    return path


class LevelOverflowError(InputError):
    """More occlusion levels than the sample format holds, with the overflow policy 'error'."""


class WorkerError(RuntimeError):
    """A worker process died (killed, out of memory, a crash in native code): the run stops, and a
    rerun resumes it. The CLI prints the message and exits with code 1."""


__all__ = ["MAKE_SAMPLES", "RESUME_SPLIT", "VERIFY", "InputError", "LevelOverflowError", "Step", "Suggestion",
           "WorkerError", "require_dir", "require_file"]
