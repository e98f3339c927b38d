"""One pattern for the three commands (``railobs``, ``railobs-sim``, ``railobs-gateway``), cantools'
own: each subcommand is a module with ``add_arguments(parser)`` and ``run(args) -> int``, its help
the first line of its docstring. Given by its module's name, a command is imported only when it
runs or the help lists it: ``railobs-gateway monitor`` does not load the observers (1.3 s and
160 MB that a watcher of a fleet has no use for).

A subcommand whose optional dependency is missing is listed all the same and, when run, raises
:class:`MissingDependencyError`, which says what to install: exit status 2, one line, no traceback.
So does a :class:`~railobs.config.ConfigError` (a file, a key, what is wrong with it).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

from railobs.config import ConfigError
from railobs.exit_status import EXIT_BAD_INPUT


class MissingDependencyError(RuntimeError):
    """An optional package a command needs is not installed; the message says which and how."""


class Command(Protocol):
    __doc__: str | None

    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def run(self, args: argparse.Namespace) -> int: ...


def summary(command: Any) -> str:
    """The first line of a command module's docstring: its help."""
    return (command.__doc__ or "").strip().splitlines()[0] if command.__doc__ else ""


def _loaded(command: Command | str) -> Command:
    return importlib.import_module(command) if isinstance(command, str) else command


def dispatch(
    prog: str,
    description: str,
    commands: Mapping[str, Command | str],
    argv: Sequence[str] | None = None,
    *,
    default: str | None = None,
) -> int:
    """Parse ``argv`` (the process's if None) into one of ``commands`` (each a module, or a
    module's name) and run it. With ``default``, arguments that name no command are that
    command's (``railobs-gateway --config F`` runs the daemon)."""
    arguments = list(sys.argv[1:] if argv is None else argv)
    if default is not None and not (arguments and arguments[0] in {*commands, "-h", "--help"}):
        arguments.insert(0, default)
    epilog = None if default is None else f"Without a command: {prog} {default}."
    parser = argparse.ArgumentParser(prog=prog, description=description, epilog=epilog)
    subcommands = parser.add_subparsers(dest="command", required=True)
    chosen = arguments[0] if arguments and arguments[0] in commands else None
    for name, command in commands.items():
        if chosen is not None and name != chosen:
            subcommands.add_parser(name)  # named, not loaded: another command runs
            continue
        module = _loaded(command)
        sub = subcommands.add_parser(name, help=summary(module), description=summary(module))
        module.add_arguments(sub)
    args = parser.parse_args(arguments)
    try:
        return int(_loaded(commands[args.command]).run(args))
    except (MissingDependencyError, ConfigError) as error:
        print(f"{prog} {args.command}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
