"""The ``sb3-mapf`` command line.

Each subcommand is a module under :mod:`sb3_mapf.commands` that defines ``NAME``,
``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``; this file only builds
the parser from the modules listed in ``COMMAND_MODULES`` and dispatches. Modules are
imported lazily so that ``sb3-mapf --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from types import ModuleType

from sb3_mapf import __version__
from sb3_mapf.untrusted import DiskFullError, UntrustedFileError

# Order is the order shown by --help.
COMMAND_MODULES: tuple[str, ...] = (
    "sb3_mapf.commands.train",
    "sb3_mapf.commands.evaluate",
    "sb3_mapf.commands.render",
    "sb3_mapf.commands.plot",
    "sb3_mapf.commands.benchmark",
    "sb3_mapf.commands.tune",
    "sb3_mapf.commands.scen",
    "sb3_mapf.commands.validate",
)


def _load_commands() -> dict[str, ModuleType]:
    modules = (importlib.import_module(name) for name in COMMAND_MODULES)
    return {module.NAME: module for module in modules}


def build_parser(commands: dict[str, ModuleType] | None = None) -> argparse.ArgumentParser:
    commands = _load_commands() if commands is None else commands
    parser = argparse.ArgumentParser(
        prog="sb3-mapf",
        description="Train, evaluate, render and tune MADDPG/MATD3 teams on multi-agent path finding maps.",
    )
    parser.add_argument("--version", action="version", version=f"sb3-mapf {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in commands.items():
        module.add_arguments(sub.add_parser(name, help=module.HELP, description=module.HELP))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    commands = _load_commands()
    parser = build_parser(commands)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(commands[args.command].run(args))
    except (UntrustedFileError, DiskFullError) as exc:
        # a file from elsewhere that a command did not name itself, or a full disk: one line, no traceback
        print(f"sb3-mapf: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
