"""Entry point: ``helmetopt <command> ...``. Each command module has ``register``.

Building the parser imports no JAX: ``helmetopt --help`` and ``--version`` answer at
once, and each command imports its numerical modules when it runs.
"""

import argparse
import importlib
import sys

from .. import _interrupt
from . import _cache, _common, _progress
from ._common import EXIT_INTERRUPTED, fail, run_command

COMMANDS = (
    "drop",
    "evaluate",
    "compare",
    "metrics",
    "ocp",
    "optimize",
    "pareto",
    "export",
    "liner",
    "sweep",
    "neck",
    "fit_pad",
)
"""Command modules, in the order ``--help`` lists them."""

DEFERRED = {
    "optimize": "optimise a fluid-damper design (orifice schedule, stroke)",
    "pareto": "Pareto front of an objective term against stroke or a ceiling",
}
"""Command modules that still import JAX at module import, with their one-line help:
they are imported only when their command is given (or the whole parser is asked for)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        fail(message)


class _Version(argparse.Action):
    """``--version``, read from the installed package's metadata only when asked."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from .. import __version__

        sys.stdout.write(f"helmetopt {__version__}\n")
        parser.exit()


def _global_flags(parser: argparse.ArgumentParser, default) -> None:
    """Flags every command takes, before or after its name. Only the top-level parser
    has real defaults, so that a subcommand's parse cannot reset a flag given earlier."""
    parser.add_argument("--quiet", action="store_true", default=default, help="no progress messages on stderr")
    parser.add_argument(
        "--no-cache",
        action="store_true",
        default=default,
        help=f"skip the persistent compilation cache (default folder {_cache.cache_dir()}, set by "
        f"${_cache.CACHE_DIR_ENV})",
    )


def _chosen_command(argv: list[str]) -> str | None:
    """The command named in ``argv`` (the global flags take no values: the first word
    that is not a flag is the command)."""
    return next((word for word in argv if not word.startswith("-")), None)


def build_parser(command: str | None = None, everything: bool = False) -> argparse.ArgumentParser:
    """The parser of every command: a deferred command's full arguments are registered
    when it is ``command`` or with ``everything`` (the command reference, docs/commands.md)."""
    parser = _Parser(prog="helmetopt", description="Differentiable helmet energy-absorber design.")
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    _global_flags(parser, False)
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        if name in DEFERRED and not everything and command != name:
            stub = commands.add_parser(name, help=DEFERRED[name], add_help=False)
            stub.add_argument("rest", nargs=argparse.REMAINDER)
            continue
        importlib.import_module(f".{name}", __package__).register(commands)
    for subparser in set(commands.choices.values()):
        _global_flags(subparser, argparse.SUPPRESS)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    _common.COMMAND_LINE[:] = argv
    if not _interrupt.pressed_at_start():  # a press since the package's import is reported below
        _interrupt.clear()
    previous = _interrupt.install()
    try:
        return _main(argv)
    except KeyboardInterrupt:  # between run_command's own handling and here
        fail("interrupted; the files it wrote are whole (each is written whole or not at all)", EXIT_INTERRUPTED)
    finally:
        _interrupt.restore(previous)


def _main(argv: list[str]) -> int:
    try:
        _interrupt.check()  # pressed during the start-up's imports
        args = build_parser(_chosen_command(argv)).parse_args(argv)
        _progress.set_quiet(args.quiet)
        if not (args.no_cache or _cache.disabled_by_environment()):
            _cache.enable()  # imports JAX: seconds, in which a Ctrl-C only is recorded
        _interrupt.check()
    except (KeyboardInterrupt, ImportError) as error:
        # A Ctrl-C during a C extension's import (JAX's) surfaces as an ImportError.
        if isinstance(error, ImportError) and not _interrupt.pending():
            raise
        fail("interrupted before the command started; nothing was written", EXIT_INTERRUPTED)
    return run_command(args)
