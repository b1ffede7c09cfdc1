"""Finding Blender's environment and running the worker script in it.

``bpy`` 5.0.1 needs Python 3.11 and numpy < 2, so it has an environment of its own (``make
blender`` creates ``.venv-blender`` beside the package's). The package never imports ``bpy``: it
runs :mod:`.worker` with that environment's Python, as a child process that dies with its parent,
and reads what it wrote.
"""
from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from ..errors import InputError, WorkerError

log = logging.getLogger(__name__)

__all__ = ["BLENDER_ENV_VAR", "SETUP_COMMAND", "blender_python", "run_worker"]

#: environment variable naming the Python that has bpy (overrides the default location)
BLENDER_ENV_VAR = "ASDFLOW_BLENDER_PYTHON"
#: what creates the environment
SETUP_COMMAND = "make blender"
WORKER = Path(__file__).with_name("worker.py")
_MISSING_EXIT = 3


def _default_python() -> Path:
    return Path(__file__).resolve().parents[2] / ".venv-blender" / "bin" / "python"


def blender_python() -> Path:
    """The Python interpreter that has ``bpy``: ``$ASDFLOW_BLENDER_PYTHON``, else
    ``.venv-blender/bin/python`` of the source tree. :class:`InputError` (saying how to create
    it) when there is none."""
    value = os.environ.get(BLENDER_ENV_VAR)
    path = Path(value) if value else _default_python()
    if not path.is_file():
        where = f"${BLENDER_ENV_VAR} = {value}" if value else str(path)
        raise InputError(f"the Blender environment is missing (no Python with bpy at {where}); create it with "
                         f"`{SETUP_COMMAND}` in the asdflow-gt source tree, or set ${BLENDER_ENV_VAR}")
    return path


def _dies_with(parent: int):
    """The ``preexec_fn`` that makes the worker die with ``parent`` (Linux: the kernel sends it
    SIGKILL when the parent exits, however it exits). It runs in the child between fork and exec;
    a parent already gone by then ends the child at once."""
    def preexec() -> None:
        if sys.platform.startswith("linux"):
            import ctypes
            import signal
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)   # PR_SET_PDEATHSIG
        if os.getppid() != parent:
            os._exit(1)
    return preexec


def run_worker(job: dict, *, where=None, progress=None) -> dict:
    """Run the worker on ``job`` (see :mod:`.worker`); returns its ``done`` event.

    ``progress(done, total)`` is called per rendered camera-frame. A refusal of the worker becomes
    an :class:`InputError` naming ``where``; a crash an :class:`~asdflow_gt.errors.WorkerError`
    carrying the tail of Blender's log (its traceback)."""
    python = blender_python()
    read_fd, write_fd = os.pipe()
    with tempfile.TemporaryDirectory(prefix="asdflow-blender-job-") as tmp:
        job_path = Path(tmp) / "job.json"
        job_path.write_text(json.dumps(dict(job, events_fd=write_fd)))
        log_path = Path(tmp) / "blender.log"
        scratch = Path(tmp) / "tmp"              # Blender's own temporary folder: removed with ours,
        scratch.mkdir()                          # also when the worker is killed
        with open(log_path, "wb") as log_file:
            try:
                proc = subprocess.Popen([str(python), str(WORKER), str(job_path)], stdin=subprocess.DEVNULL,
                                        stdout=log_file, stderr=subprocess.STDOUT, pass_fds=(write_fd,),
                                        preexec_fn=_dies_with(os.getpid()), cwd=tmp,
                                        env=dict(os.environ, TMPDIR=str(scratch)))
            except OSError as exc:
                os.close(read_fd)
                raise InputError(f"the Blender environment cannot run ({exc}); recreate it with "
                                 f"`{SETUP_COMMAND}`") from None
            finally:
                os.close(write_fd)
            last = None
            try:
                with os.fdopen(read_fd) as events:
                    for line in events:
                        event = json.loads(line)
                        if event["event"] == "progress" and progress is not None:
                            progress(event["done"], event["total"])
                        elif event["event"] == "warning":
                            log.warning("%s: %s", where or "blender", event["message"])
                        last = event
                code = proc.wait()
            except BaseException:
                proc.kill()
                proc.wait()
                raise
        text = log_path.read_text(errors="replace")
    log.debug("blender worker log:\n%s", text)
    if last is not None and last["event"] == "refused":
        raise InputError(last["message"], last.get("path") or where)
    if code == _MISSING_EXIT or (last is not None and last["event"] == "missing"):
        raise InputError(f"the Blender environment at {python} has no usable bpy ({(last or {}).get('message', '')}); "
                         f"recreate it with `{SETUP_COMMAND}`")
    if code != 0 or last is None or last["event"] != "done":
        tail = "\n".join(text.splitlines()[-40:])
        raise WorkerError(f"the Blender worker failed (exit {code}); the end of its log:\n{tail}")
    return last
