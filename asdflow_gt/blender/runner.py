"""Finding Blender's environment and running the worker in it.

``bpy`` 5.0.1 needs Python 3.11 and numpy < 2, so it has an environment of its own (``make
blender`` creates ``.venv-blender`` beside the package's). The package never imports ``bpy``: it
runs :mod:`.inside.main` with that environment's Python, as a child process that dies with its
parent, and reads what it wrote. One job is one Blender start; inside :func:`serving`, jobs go to
one Blender process that stays up (Blender's start is a second or two, and the refusal of a
broken scene takes less).
"""
from __future__ import annotations

import contextlib
import json
import logging
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from ..errors import InputError, WorkerError
from ..io import write_file
from .inside.shared import EXIT_MISSING, FINAL_EVENTS, SERVE

log = logging.getLogger(__name__)

__all__ = ["BLENDER_ENV_VAR", "SETUP_COMMAND", "blender_python", "run_worker", "serving"]

#: environment variable naming the Python that has bpy (overrides the default location)
BLENDER_ENV_VAR = "ASDFLOW_BLENDER_PYTHON"
#: what creates the environment
SETUP_COMMAND = "make blender"
#: the script Blender's Python runs
WORKER = Path(__file__).with_name("inside") / "main.py"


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


class _Worker:
    """One Blender process: ``main.py JOB`` (one job) or ``main.py --serve`` (jobs on its stdin).
    The events pipe exists from construction (jobs name its descriptor); :meth:`start` starts it."""

    def __init__(self, tmp: Path):
        self.python = blender_python()
        self.tmp = tmp
        self.log_path = tmp / "blender.log"
        self.read_fd, self.write_fd = os.pipe()
        self.proc = None

    def start(self, job_path: Path | None) -> None:
        """``job_path``: the one job; None: serve jobs from stdin."""
        scratch = self.tmp / "tmp"               # Blender's own temporary folder: removed with ours,
        scratch.mkdir()                          # also when the worker is killed
        args = [str(self.python), str(WORKER), str(job_path) if job_path is not None else SERVE]
        self._log = open(self.log_path, "wb")
        try:
            self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL if job_path is not None else subprocess.PIPE,
                                         stdout=self._log, stderr=subprocess.STDOUT, pass_fds=(self.write_fd,),
                                         preexec_fn=_dies_with(os.getpid()), cwd=self.tmp,
                                         env=dict(os.environ, TMPDIR=str(scratch)))
        except OSError as exc:
            os.close(self.read_fd)
            self._log.close()
            raise InputError(f"the Blender environment cannot run ({exc}); recreate it with "
                             f"`{SETUP_COMMAND}`") from None
        finally:
            os.close(self.write_fd)              # the child holds its own copy of the number
        self.events = os.fdopen(self.read_fd)

    def job(self, job_path: Path | None, *, where, progress) -> tuple[dict | None, int]:
        """Send one job (``job_path``; None: the one it was started with) and read its events up
        to its final one: (the last event, None at a crash; the log's length at the job's start)."""
        start = self.log_path.stat().st_size
        if job_path is not None:
            try:
                self.proc.stdin.write(f"{job_path}\n".encode())
                self.proc.stdin.flush()
            except BrokenPipeError:
                return None, start
        last = None
        for line in self.events:
            event = json.loads(line)
            if event["event"] == "progress" and progress is not None:
                progress(event["done"], event["total"])
            elif event["event"] == "warning":
                log.warning("%s: %s", where or "blender", event["message"])
            last = event
            if event["event"] in FINAL_EVENTS:
                break
        return last, start

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def close(self, kill: bool = False) -> int:
        """End the process (its stdin closed: a served one ends; ``kill``: at once); its exit code."""
        if kill:
            self.proc.kill()
        elif self.proc.stdin is not None:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()
        code = self.proc.wait()
        self.events.close()
        self._log.close()
        return code


class _Served:
    """The Blender process of a :func:`serving` block (a fresh one after a crash)."""

    def __init__(self, tmp: Path):
        self.tmp, self.procs, self.current = tmp, [], None

    def worker(self) -> _Worker:
        if self.current is None or not self.current.alive():
            home = self.tmp / f"worker-{len(self.procs)}"
            home.mkdir()
            self.current = _Worker(home)
            self.current.start(None)
            self.procs.append(self.current)
        return self.current


_serve: _Served | None = None


@contextlib.contextmanager
def serving():
    """Run every Blender job started inside this block (``blender_capture``,
    ``render_capture_blender``) in one Blender process, started at the first job and ended with
    the block. A job that crashes Blender ends that process; the next job starts a fresh one."""
    global _serve
    if _serve is not None:                       # nested: the outer block serves
        yield
        return
    with tempfile.TemporaryDirectory(prefix="asdflow-blender-serve-") as tmp:
        _serve = _Served(Path(tmp))
        try:
            yield
        finally:
            procs, _serve = _serve.procs, None
            for p in procs:
                if p.alive():
                    p.close()


def run_worker(job: dict, *, where=None, progress=None) -> dict:
    """Run the worker on ``job`` (see :mod:`.inside.main`); returns its ``done`` event.

    ``progress(done, total)`` is called per rendered camera-frame. A refusal of the worker becomes
    an :class:`InputError` naming ``where``; a crash an :class:`~asdflow_gt.errors.WorkerError`
    carrying the tail of Blender's log (its traceback)."""
    with tempfile.TemporaryDirectory(prefix="asdflow-blender-job-") as tmp:
        tmp = Path(tmp)
        job_path = tmp / "job.json"
        w = _serve.worker() if _serve is not None else _Worker(tmp)
        write_file(job_path, json.dumps(dict(job, events_fd=w.write_fd)))
        try:
            if _serve is None:
                w.start(job_path)
            last, start = w.job(job_path if _serve is not None else None, where=where, progress=progress)
        except BaseException:
            if w.proc is not None:
                w.close(kill=True)
            raise
        if _serve is not None and last is not None and last["event"] in ("done", "refused"):
            code = 0 if last["event"] == "done" else None          # it stays up for the next job
        else:
            code = w.close(kill=_serve is not None)
        with open(w.log_path, "rb") as f:
            f.seek(start)
            text = f.read().decode(errors="replace")
    log.debug("blender worker log:\n%s", text)
    if last is not None and last["event"] == "refused":
        raise InputError(last["message"], last.get("path") or where)
    if code == EXIT_MISSING or (last is not None and last["event"] == "missing"):
        raise InputError(f"the Blender environment at {w.python} has no usable bpy "
                         f"({(last or {}).get('message', '')}); recreate it with `{SETUP_COMMAND}`")
    if code != 0 or last is None or last["event"] != "done":
        tail = "\n".join(text.splitlines()[-40:])
        raise WorkerError(f"the Blender worker failed (exit {code}); the end of its log:\n{tail}")
    return last
