"""The ``asdflow-gt`` command line: parsing only; every command calls library functions.

One module per command in this package; ``COMMANDS`` lists them (name -> "module:function"),
and each is imported only when used.

Errors a user can fix (:class:`asdflow_gt.errors.InputError`, bad options) print one line on
stderr and exit with code 2, without a traceback; a worker process that dies
(:class:`asdflow_gt.errors.WorkerError`) prints one line and exits with code 1. Anything else is a
bug of ours, not bad input: it keeps its traceback and exits with code 1.
"""
from __future__ import annotations

import importlib
import sys

import click

from ..errors import InputError, WorkerError

COMMANDS = {
    "from-capture": "asdflow_gt.cli.from_capture:from_capture",
    "check-capture": "asdflow_gt.cli.check_capture:check_capture",
    "stats": "asdflow_gt.cli.stats:stats",
    "realism": "asdflow_gt.cli.realism:realism",
    "evaluate": "asdflow_gt.cli.evaluate:evaluate",
    "baseline": "asdflow_gt.cli.baseline:baseline",
    "build-split": "asdflow_gt.cli.build_split:build_split",
    "pack": "asdflow_gt.cli.pack:pack",
    "verify": "asdflow_gt.cli.verify:verify",
    "export": "asdflow_gt.cli.export:export",
    "show": "asdflow_gt.cli.show:show",
    "track": "asdflow_gt.cli.track:track",
    "point-tracks": "asdflow_gt.cli.point_tracks:point_tracks_command",
    "render-sequence": "asdflow_gt.cli.render_sequence:render_sequence",
    "blender-capture": "asdflow_gt.cli.blender_capture:blender_capture",
}


class LazyGroup(click.Group):
    def list_commands(self, ctx):
        return sorted(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        module, attr = COMMANDS[name].split(":")
        return getattr(importlib.import_module(module), attr)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="asdflow-gt")
def cli():
    """Ground truth for amodal optical flow (layered, occlusion-ordered flow M0..M7)."""


def _flag_namer(argv):
    """``param -> '--option'`` for the options of the command that ran (for suggestions)."""
    args = sys.argv[1:] if argv is None else list(argv)
    name = next((a for a in args if not a.startswith("-")), None)
    if name not in COMMANDS:
        return None
    command = cli.get_command(None, name)
    flags = {p.name: p.opts[0] for p in command.params if isinstance(p, click.Option)}
    return flags.get


def _drop_no_samples_hint(record) -> bool:
    """A logging filter: a command that finds no samples of a direction stops with one line that
    says what the data holds (:func:`asdflow_gt.dataset.reader.no_samples_error`); the reader's
    own warning of it would be a second line."""
    from ..dataset.reader import NO_SAMPLES_HINT
    return not getattr(record, NO_SAMPLES_HINT, False)


#: what the command line says for a next step the library names (:class:`asdflow_gt.errors.Step`)
STEP_WORDS = {
    "verify": "run asdflow-gt verify on it for every problem",
    "resume-split": "rerun build-split with the same output folder to resume it",
    "make-samples": "check it with `asdflow-gt check-capture`, make samples with `from-capture`",
}


def step_words(job: str) -> str | None:
    """The command line's words for the library's next step ``job``."""
    return STEP_WORDS.get(job)


def main(argv=None) -> int:
    import logging
    reader_log = logging.getLogger("asdflow_gt.dataset.reader")
    reader_log.addFilter(_drop_no_samples_hint)          # for this command only
    try:
        return _main(argv)
    finally:
        reader_log.removeFilter(_drop_no_samples_hint)


def _main(argv) -> int:
    try:
        rv = cli.main(args=argv, prog_name="asdflow-gt", standalone_mode=False)
        if isinstance(rv, int) and not isinstance(rv, bool):   # ctx.exit(n) comes back as n
            return rv
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return 130
    except click.UsageError as exc:            # a bad option or argument: one line, like any input error
        where = exc.ctx.command_path if exc.ctx is not None else "asdflow-gt"
        click.echo(f"{where}: error: {exc.format_message()} (see {where} --help)", err=True)
        return 2
    except click.ClickException as exc:
        click.echo(f"asdflow-gt: error: {exc.format_message()}", err=True)
        return 2
    except InputError as exc:                  # bad input only: a bug of ours keeps its traceback
        click.echo(f"asdflow-gt: error: {exc.line(_flag_namer(argv), step_words)}", err=True)
        return 2
    except WorkerError as exc:
        click.echo(f"asdflow-gt: error: {exc}", err=True)
        return 1
    except click.exceptions.Exit as exc:
        return exc.exit_code
    return 0


def _exit_on_termination() -> None:
    """SIGTERM (``kill``, a cluster's scheduler) and SIGHUP (a closed terminal) raise
    ``SystemExit(128 + signal)`` in the main thread instead of ending the process where it stands,
    so that every cleanup runs as for Ctrl-C: staging folders and temporary files are removed,
    child processes are stopped. A second such signal ends the process at once. A signal the
    caller set to be ignored (``nohup``) stays ignored."""
    import signal

    def handler(signum, frame):
        signal.signal(signum, signal.SIG_DFL)
        raise SystemExit(128 + signum)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) == signal.SIG_DFL:
            signal.signal(sig, handler)


def entry() -> int:
    """The ``asdflow-gt`` executable: :func:`main` in a process that runs only our code, so
    trimesh's package import is deferred (see :mod:`asdflow_gt.render.gl.deferred`); SIGTERM and
    SIGHUP clean up as Ctrl-C does (:func:`_exit_on_termination`)."""
    from ..render import defer_trimesh_init
    defer_trimesh_init()
    _exit_on_termination()
    return main()


__all__ = ["COMMANDS", "LazyGroup", "cli", "entry", "main"]
