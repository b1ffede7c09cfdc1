"""The command line's help: every command has a whole one-line summary in ``asdflow-gt --help``
and every option says what it does."""
from __future__ import annotations

import click
import pytest
from click.testing import CliRunner

from asdflow_gt.cli import COMMANDS, cli


def _commands():
    ctx = click.Context(cli)
    return [(name, cli.get_command(ctx, name)) for name in sorted(COMMANDS)]


def _listing(width: int) -> str:
    result = CliRunner().invoke(cli, ["--help"], terminal_width=width)
    assert result.exit_code == 0, result.output
    return result.output


def test_every_command_is_listed_with_its_whole_summary():
    listing = _listing(80)
    commands = listing.split("Commands:", 1)[1]
    assert "..." not in commands, commands
    for name, command in _commands():
        summary = command.short_help
        assert summary, f"{name} has no short_help"
        assert not summary.endswith("."), f"{name}: a summary is a phrase, not a sentence: {summary!r}"
        line = next((ln for ln in commands.splitlines() if ln.strip().startswith(name + " ")), None)
        assert line is not None, f"{name} is not listed:\n{commands}"
        assert line.split(None, 1)[1].strip() == summary, line     # on one line, uncut


@pytest.mark.parametrize("name,command", _commands(), ids=[n for n, _ in _commands()])
def test_every_option_has_help(name, command):
    missing = [p.opts[0] for p in command.params
               if isinstance(p, click.Option) and not p.hidden and not (p.help or "").strip()]
    assert not missing, f"{name}: options without help: {missing}"
    assert (command.help or "").strip(), f"{name} has no description"
    text = CliRunner().invoke(cli, [name, "--help"], terminal_width=100).output
    for p in command.params:
        if isinstance(p, click.Option) and p.show_default and p.default is not None and not p.is_flag:
            assert "[default: " in text, f"{name} --help shows no defaults"


def test_the_check_can_fail():
    """A command without a short summary and an option without help are what the checks above catch."""
    @click.command("probe")
    @click.option("--bare")
    def probe(bare):
        """A very long description of a probe command that goes on and on and certainly does not fit
        on one line of the listing."""
    group = click.Group(commands={"probe": probe})
    out = CliRunner().invoke(group, ["--help"], terminal_width=80).output
    assert "..." in out
    assert [p.opts[0] for p in probe.params if isinstance(p, click.Option) and not p.help] == ["--bare"]
