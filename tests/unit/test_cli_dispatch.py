"""The one CLI pattern: a command module per subcommand, a default command, and a command whose
optional dependency is missing saying what to install."""

from __future__ import annotations

import argparse
import sys
import types
from types import SimpleNamespace

import pytest

from railobs.cli.dispatch import MissingDependencyError, dispatch
from railobs.config import ConfigError


def _command(doc: str, outcome: object) -> SimpleNamespace:
    def add_arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--value", type=int, default=0)

    def run(args: argparse.Namespace) -> int:
        if isinstance(outcome, Exception):
            raise outcome
        return int(args.value)

    return SimpleNamespace(__doc__=doc, add_arguments=add_arguments, run=run)


COMMANDS = {
    "serve": _command("Serve.", None),
    "export": _command("Export to a format.", MissingDependencyError("needs foo: pip install foo")),
    "load": _command("Load a file.", ConfigError("x.toml", "key", "wrong")),
}


def test_a_command_runs_and_arguments_naming_no_command_go_to_the_default() -> None:
    assert dispatch("tool", "A tool.", COMMANDS, ["serve", "--value", "3"]) == 3
    assert dispatch("tool", "A tool.", COMMANDS, ["--value", "4"], default="serve") == 4
    assert dispatch("tool", "A tool.", COMMANDS, [], default="serve") == 0


def test_a_missing_dependency_or_a_config_mistake_is_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert dispatch("tool", "A tool.", COMMANDS, ["export"]) == 2
    assert capsys.readouterr().err.strip() == "tool export: needs foo: pip install foo"
    assert dispatch("tool", "A tool.", COMMANDS, ["load"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tool load: ") and "x.toml" in err and "key" in err


def test_the_help_lists_each_command_by_its_docstring(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        dispatch("tool", "A tool.", COMMANDS, ["--help"], default="serve")
    shown = capsys.readouterr().out
    assert "Export to a format." in shown and "Without a command: tool serve." in shown


def test_a_command_given_by_module_name_is_imported_only_to_run_or_to_list(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The monitor of a fleet does not load the observers the daemon's modules import."""
    module = types.ModuleType("dispatch_test_serve", "Serve.")
    module.add_arguments = COMMANDS["serve"].add_arguments  # type: ignore[attr-defined]
    module.run = COMMANDS["serve"].run  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "dispatch_test_serve", module)
    lazy = {"serve": "dispatch_test_serve", "broken": "no.such.module"}
    assert dispatch("tool", "A tool.", lazy, ["serve", "--value", "5"]) == 5  # broken: unloaded
    with pytest.raises(ModuleNotFoundError):
        dispatch("tool", "A tool.", lazy, ["--help"])  # the list loads every command
