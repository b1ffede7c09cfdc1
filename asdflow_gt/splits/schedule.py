"""Where a split's sequence tasks run: in this process, on local worker processes (the standard
library's process pool), or on a dask.distributed cluster through joblib's dask backend.

Every backend runs :func:`~.tasks.build_sequence` and yields each task's run facts as it finishes;
the bytes of the data set do not depend on the backend.
"""
from __future__ import annotations

import contextlib
import os
import sys
from typing import Iterator

from ..errors import InputError, WorkerError
from ..io.files import pid_alive
from .tasks import build_sequence

__all__ = ["WORKER_THREAD_ENV", "die_with_parent", "sequence_tasks", "worker_environment", "worker_start_method"]

#: environment of parallel workers (one core each): EXR compression on one thread, and Mesa's
#: llvmpipe rasterising in the calling thread (LP_NUM_THREADS=0) instead of a thread per core
WORKER_THREAD_ENV = {"ASDFLOW_EXR_THREADS": "1", "LP_NUM_THREADS": "0"}
#: what a forkserver imports once, before it forks workers: the task's module
_PRELOAD = [build_sequence.__module__]


@contextlib.contextmanager
def worker_environment():
    """:data:`WORKER_THREAD_ENV` in ``os.environ`` while workers start (they inherit it), each
    variable unless the user has set it; the environment is restored on leaving."""
    saved = {k: os.environ.get(k) for k in WORKER_THREAD_ENV}
    for k, v in WORKER_THREAD_ENV.items():
        os.environ[k] = saved[k] or v
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def worker_start_method(requested: str | None = None) -> str:
    """How local workers start: ``fork`` where it is safe, else ``forkserver`` (``spawn`` where
    neither exists). A forked worker starts at once with this process's modules already imported;
    the others start a new interpreter. Fork is safe when this process runs one Python thread and
    has started none of the native thread pools or GL state a child would inherit broken: no
    OpenGL stack, no OpenCV, OpenEXR's thread pool off (the CLI's parent process, which imports
    only what it schedules with, qualifies)."""
    import multiprocessing
    import sys
    import threading
    if requested is not None:
        return requested
    methods = multiprocessing.get_all_start_methods()
    exr = sys.modules.get("OpenEXR")
    safe = (threading.active_count() == 1 and not any(m in sys.modules for m in ("OpenGL", "pyrender", "cv2"))
            and (exr is None or exr.global_thread_count() == 0))
    if "fork" in methods and safe:
        return "fork"
    return "forkserver" if "forkserver" in methods else "spawn"


def _local_pool(config: dict, todo: list, out: str, jobs: int, method: str | None) -> Iterator[dict]:
    """Run the sequence tasks on ``jobs`` local processes (the standard library's process pool),
    yielding each task's facts as it finishes. A worker that dies (killed, out of memory, a crash
    in the GL driver) stops the run with :class:`~asdflow_gt.errors.WorkerError`."""
    import concurrent.futures as cf
    import multiprocessing
    method = worker_start_method(method)
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(_PRELOAD)
    pool = cf.ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),))
    try:
        futures = {pool.submit(build_sequence, config, i, out): i for i in todo}
        for f in cf.as_completed(futures):
            try:
                fact = f.result()
            except cf.process.BrokenProcessPool:
                raise WorkerError(f"a worker process died while building sequence {futures[f]} (killed, out of "
                                  f"memory, or a crash in the OpenGL driver); rerun to resume") from None
            yield dict(fact, start_method=method)
    except BaseException:
        # an error, Ctrl-C or a dead worker: stop the other workers now rather than after their
        # current sequence (which, at 1080p, can take minutes); a rerun redoes what they had
        _terminate_workers(pool)
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _worker_init(parent: int) -> None:
    """Start of a pool worker: it never outlives the process that started the run, it ends at once
    when the run stops it (SIGTERM: a forked worker would inherit the CLI's handler, which turns
    SIGTERM into a SystemExit that waits for the current render), and it runs only our code
    (trimesh's package import deferred)."""
    import signal
    from ..render import defer_trimesh_init
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)
    die_with_parent(parent)
    defer_trimesh_init()


def die_with_parent(parent: int) -> None:
    """End this process when ``parent`` (the process that started the run) dies, even by SIGKILL.

    On Linux the kernel sends SIGKILL when this process's parent exits (``PR_SET_PDEATHSIG``); a
    forkserver's children get it when the forkserver exits, which it does when the run's process
    is gone. Elsewhere a daemon thread watches for the parent to change. If the parent is already
    gone when this runs, the process exits at once."""
    original = os.getppid()
    if sys.platform.startswith("linux"):
        import ctypes
        import signal
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)          # PR_SET_PDEATHSIG
    else:
        import threading
        import time

        def watch():
            while os.getppid() == original:
                time.sleep(0.5)
            os._exit(1)
        threading.Thread(target=watch, name="asdflow-parent-watch", daemon=True).start()
    if original == 1 or not pid_alive(parent):
        os._exit(1)


def _terminate_workers(pool) -> None:
    """End a process pool's workers at once (Python 3.14 has ``terminate_workers``; before, the
    pool's processes are only reachable through its ``_processes`` table)."""
    if hasattr(pool, "terminate_workers"):
        pool.terminate_workers()
        return
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.join(timeout=10)


def _dask_tasks(config: dict, todo: list, out: str, jobs: int) -> Iterator[dict]:
    """Run the sequence tasks on the dask.distributed client in use, through joblib's dask backend."""
    import joblib
    with joblib.parallel_config(backend="dask"):
        calls = (joblib.delayed(build_sequence)(config, i, out) for i in todo)
        yield from joblib.Parallel(return_as="generator_unordered", n_jobs=jobs)(calls)


def _dask_client(stack: contextlib.ExitStack, scheduler: str | None, cluster: str | None, jobs: int) -> None:
    """Enter a dask.distributed client on ``stack``: of the scheduler at ``scheduler``, or of a new
    LocalCluster of ``jobs`` one-thread worker processes (``cluster='local'``)."""
    from ..extras import require
    require("dask.distributed")
    from dask.distributed import Client, LocalCluster
    if cluster == "local":
        local = stack.enter_context(LocalCluster(n_workers=max(jobs, 1), threads_per_worker=1,
                                                 processes=True, dashboard_address=None))
        stack.enter_context(Client(local))
    else:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:       # no scheduler there, a bad address
            raise InputError(f"cannot reach the dask scheduler at {scheduler!r} ({type(exc).__name__}: "
                             f"{str(exc).splitlines()[0] if str(exc) else 'no answer'})", param="scheduler") from None
        stack.enter_context(client)


@contextlib.contextmanager
def sequence_tasks(config: dict, todo: list, out: str, *, jobs: int = 1, scheduler: str | None = None,
                   cluster: str | None = None, start_method: str | None = None) -> Iterator[Iterator[dict]]:
    """A context manager yielding the run facts of :func:`~.tasks.build_sequence` ``(config, i, out)``
    for every ``i`` in ``todo``, as they finish, on the backend the arguments choose.

    ``scheduler`` (an address) or ``cluster='local'``: dask.distributed through joblib; else
    ``jobs > 1``: local processes (:func:`worker_start_method`, or ``start_method``); else this
    process, in order. Parallel workers start inside :func:`worker_environment`; the cluster client
    (if any) lives until the block ends.
    """
    with contextlib.ExitStack() as stack:
        if jobs > 1 or scheduler or cluster:
            stack.enter_context(worker_environment())       # before any worker starts
        if scheduler or cluster:
            _dask_client(stack, scheduler, cluster, jobs)
            yield _dask_tasks(config, todo, out, jobs)
        elif jobs > 1:
            yield _local_pool(config, todo, out, jobs, start_method)
        else:
            yield (build_sequence(config, i, out) for i in todo)
